# The two entry points of the README: `make map` (the main job) and `make test`.
# Each creates the virtual environment .venv and installs spong_mj on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: map test validate figures clean-venv

$(BIN)/.spong_mj-installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[test]"
	touch $@

map: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.sweep

test: $(BIN)/.spong_mj-installed
	$(BIN)/python -m pytest

validate: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.validate

figures: $(BIN)/.spong_mj-installed
	$(BIN)/python -m spong_mj.figures

clean-venv:
	rm -rf $(VENV)
