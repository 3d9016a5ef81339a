#!/usr/bin/env bash
# The large preset's MJX map from a cold cache on one GPU (issue 3/7's <= 20 s whole-command target), this
# code beside older code in $BASE, alternating in the same lease, each run with an empty compilation cache of
# its own; the maps' arrays compared.  On the device machine, from the repository root, with .whl/ carried
# and the older code's src and models in $BASE (e.g. `mkdir _base && git archive HEAD src models | tar -x -C _base`):
#   BASE=_base bash bench/gpu_cold_mjx.sh        (ROUNDS=N pairs, default 2)
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
LARGE="python3 -m spong_mj.sweep --preset large --no-progress --force"
rm -f /tmp/run/m_*.npz
for i in $(seq "${ROUNDS:-2}"); do
  rm -rf /tmp/cm-new$i /tmp/cm-base$i  # cold: empty caches, also when the script runs again
  timed cold_new$i new /tmp/cm-new$i $LARGE --out m_new$i.npz
  timed cold_base$i base /tmp/cm-base$i $LARGE --out m_base$i.npz
done
PYTHONPATH=/tmp/site-new:/tmp/site:$ROOT/src python3 - <<'PY'
import glob, numpy as np, spong_mj as sm
maps = sorted(glob.glob("/tmp/run/m_*.npz"))
print(f"{len(maps)} maps written (two a round)")
ref = sm.open_map(maps[0])
for path in maps[1:]:
    ds = sm.open_map(path)
    print(path, "arrays identical to", maps[0], all(np.array_equal(ds[k].values, ref[k].values, equal_nan=True) for k in ref.data_vars))
PY
