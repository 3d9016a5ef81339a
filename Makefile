# The two entry points of the README: `make map` (the main job) and `make test`.
# Each creates the virtual environment .venv and installs spong_mj on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: map test browser test-fast docs validate figures scores basin robustness results clean-venv

# uv installs in about a third of pip's time (the same versions: both take the newest the pins allow);
# pip where uv cannot be had
$(BIN)/.spong_mj-installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q uv && $(BIN)/uv pip install --compile-bytecode --python $(BIN)/python -e ".[test]" \
	  || $(BIN)/python -m pip install -e ".[test]"
	touch $@

map: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.sweep

# the tests on every core, at most 8 processes (pytest-xdist), a module per process at a time (--dist loadscope:
# its fixtures are built once, not again each time the process comes back to it); one test:
# .venv/bin/python -m pytest PATH::NAME
test: $(BIN)/.spong_mj-installed browser
	$(BIN)/python -m pytest -n auto --maxprocesses 8 --dist loadscope

# the explorer's browser tests (tests/explorer, slow) drive Debian's chromium headless through its chromedriver:
# installed here where missing, as root with apt-get (CI's case); elsewhere a line says what to install
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; } || \
	  echo "make test: the browser tests need Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)"

# the tests but the slow ones (marked `slow`: subprocesses, several processes, videos, big compiles): minutes
test-fast: $(BIN)/.spong_mj-installed
	$(BIN)/python -m pytest -n auto --maxprocesses 8 --dist loadscope -m "not slow"

# the documentation site into site/ (git-ignored); every link, anchor and image checked
docs: $(BIN)/.spong_mj-installed
	$(BIN)/python -m mkdocs build --strict

validate: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.validate

# The committed results, regenerated only by these targets (the commands' defaults write under runs/).
results: figures scores basin robustness

figures: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.figures --out renders

scores: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.score --dtype float64 --out scores --force

basin: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.basin --engine analytic --rho-sweep 1,2,5,10,20,50,100,200,500,1000,3000 \
		--out sweeps/basin.npz --force

robustness: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.robustness --engine analytic --vary m2=±10:3 --vary I2=±20:3 \
		--map sweeps/robust_pfl1.npz --out sweeps/robustness.json --force

clean-venv:
	rm -rf $(VENV)
