#!/usr/bin/env bash
# MuJoCo 3.17 beside the newest 4.x (pyproject: mujoco>=3.17,<5; MJX mujoco-mjx==3.17.0 on both), on this machine:
# an environment for each (this environment's packages, MuJoCo swapped), then in each
#   1. the tests of the C side and of the committed maps (the model, M and the bias, the C loop, validation,
#      videos, the committed default map and score cards),
#   2. the C loop: bench/latency_cloop.py (one 20 s Sigma1 rollout, best and median of REPEAT, default 5),
#   3. `python -m spong_mj.validate` (whole command, a fresh process, ROUNDS runs alternating, default 3).
#   bash bench/mujoco_versions.sh [NEW_VERSION]      (default: the newest 4.x the registry serves)
# Figures to stdout; bench/README.md quotes them (bench/results/mujoco_versions_cpu.txt).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
NEW=${1:-4}
REPEAT=${REPEAT:-5} ROUNDS=${ROUNDS:-3}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
UV="$ROOT/.venv/bin/uv"
"$ROOT/.venv/bin/python" -m pip freeze --exclude-editable | grep -v -i '^mujoco' > "$WORK/others.txt"

make_env() {  # make_env NAME SPEC
  "$UV" venv -q --python "$ROOT/.venv/bin/python" "$WORK/$1"
  "$UV" pip install -q --compile-bytecode --python "$WORK/$1/bin/python" -r "$WORK/others.txt" "$2" "mujoco-mjx==3.17.0"
  "$UV" pip install -q --python "$WORK/$1/bin/python" --no-deps -e "$ROOT"
  echo "$1: $("$WORK/$1/bin/python" -c 'import mujoco; print("mujoco", mujoco.__version__)')"
}
make_env old "mujoco==3.17.0"
if [[ $NEW == *.* ]]; then make_env new "mujoco==$NEW"; else make_env new "mujoco>=$NEW,<$((NEW + 1))"; fi

echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) CPUs; load $(cut -d' ' -f1-3 /proc/loadavg)"
cd "$ROOT"
TESTS=(tests/model tests/engines/test_mujoco_c.py tests/studies/test_validate.py tests/viz/test_render.py
       tests/studies/test_score.py::test_cards_agree_on_analytic_mjx_and_mujoco_c
       "tests/test_api.py::test_the_committed_default_map_is_reproduced_on_a_subgrid")
for env in old new; do
  echo "== $env: the C side's tests"
  "$WORK/$env/bin/python" -m pytest -q -rf -p no:cacheprovider -n 2 "${TESTS[@]}" 2>&1 \
    | grep -E '^(FAILED|ERROR)|[0-9]+ (passed|failed)' || true
done
for env in old new; do
  echo "== $env: the C loop"
  "$WORK/$env/bin/python" bench/latency_cloop.py --repeat "$REPEAT"
done
echo "== validate, alternating (wall s of the whole command)"
for round in $(seq "$ROUNDS"); do
  for env in old new; do
    start=$(date +%s.%N)
    "$WORK/$env/bin/python" -m spong_mj.validate > /dev/null
    echo "round $round $env: $(echo "$(date +%s.%N) - $start" | bc) s"
  done
done
git status --short
