#!/usr/bin/env bash
# The large preset's MJX map on one GPU (issue 3/7), this code beside older code in $BASE, alternating in the
# same lease; the maps' arrays compared.  Cold (default): each run with an empty compilation cache of its own
# (the <= 20 s whole-command target).  WARM=1: each code fills a cache of its own once, then every run
# reuses it (exported program and XLA executable loaded).  On the device machine, from the repository root,
# with .whl/ carried and the older code's src and models in $BASE (e.g. `mkdir _base && git archive HEAD src
# models | tar -x -C _base`):
#   BASE=_base bash bench/gpu_large_mjx.sh        (ROUNDS=N pairs, default 2; WARM=1)
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
LARGE="python3 -m spong_mj.sweep --preset large --no-progress --force"
rm -f /tmp/run/m_*.npz
if [ "${WARM:-0}" = 1 ]; then
  rm -rf /tmp/cm-new /tmp/cm-base
  timed fill_new new /tmp/cm-new $LARGE --out fill_new.npz
  timed fill_base base /tmp/cm-base $LARGE --out fill_base.npz
fi
for i in $(seq "${ROUNDS:-2}"); do
  new=/tmp/cm-new base=/tmp/cm-base
  if [ "${WARM:-0}" != 1 ]; then  # cold: empty caches, also when the script runs again
    new=/tmp/cm-new$i base=/tmp/cm-base$i
    rm -rf "$new" "$base"
  fi
  timed run_new$i new "$new" $LARGE --out m_new$i.npz
  timed run_base$i base "$base" $LARGE --out m_base$i.npz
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
