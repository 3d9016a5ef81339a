#!/usr/bin/env bash
# Whole-command latency of the large preset's maps on one GPU (issue 3/7), this code (with its ml_dtypes
# pin) beside an older commit (with the machine's ml_dtypes) in the same lease: the analytic map warm (its
# start-up: imports, CUDA, the PNG) and the MJX map cold and warm; whether CUDA's start overlaps with
# imports on a thread (the GIL); whether this jaxlib knows the CPU option of bench/cpu_compiler_options.py;
# and XLA GPU options and --unroll 2 on the MJX map's stepping (same arrays?).
# On the device machine, from the repository root, with .whl/ carried and the older code's src and
# models in $BASE (e.g. `mkdir _base && git archive HEAD src models | tar -x -C _base`, untracked):
#   BASE=_base bash bench/gpu_startup.sh        (QUICK=1: without the XLA GPU options and --unroll 2)
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
echo "-- ml_dtypes: the machine's and this code's pin (pyproject.toml), and the time to import each"
for path in /tmp/site /tmp/site-new:/tmp/site; do
  PYTHONPATH=$path python3 -c "
import time; t = time.perf_counter(); import numpy; t1 = time.perf_counter(); import ml_dtypes; t2 = time.perf_counter()
import jax; t3 = time.perf_counter(); jax.numpy.ones(2).block_until_ready()
print(f'ml_dtypes {ml_dtypes.__version__} (numpy {numpy.__version__}): import {t2 - t1:.2f} s, then jax {t3 - t2:.2f} s')"
done
python3 -c "import importlib.metadata as m; print('jax', m.version('jax'), [r for r in m.requires('jax') if 'ml' in r])"
echo "-- XLA's CPU option xla_cpu_use_fusion_emitters on this jaxlib (bench/cpu_compiler_options.py)"
PYTHONPATH=/tmp/site python3 - <<'PY'
import jax, jax.numpy as jnp
cpu = jax.devices("cpu")[0]
arg = jax.ShapeDtypeStruct((3,), jnp.float32, sharding=jax.sharding.SingleDeviceSharding(cpu))
try:
    jax.jit(lambda x: jnp.sin(x) * 2).lower(arg).compile(compiler_options={"xla_cpu_use_fusion_emitters": False})
    print("accepted")
except Exception as exc:
    print("refused:", type(exc).__name__, str(exc)[:200])
PY
echo "-- the analytic map (--preset large --engine analytic): the first run of each, then warm, alternating"
LARGE="python3 -m spong_mj.sweep --preset large --engine analytic --no-progress --force"
timed analytic_new_first new /tmp/cc-a-new $LARGE --out a_new.npz
timed analytic_base_first base /tmp/cc-a-base $LARGE --out a_base.npz
for i in 1 2 3; do
  timed analytic_new_warm$i new /tmp/cc-a-new $LARGE --out a_new.npz
  timed analytic_base_warm$i base /tmp/cc-a-base $LARGE --out a_base.npz
done
echo "-- CUDA's start beside imports on a thread"
for i in 1 2; do
  PYTHONPATH=/tmp/site python3 -c "
import time; t0 = time.perf_counter(); import jax; t1 = time.perf_counter(); jax.devices(); t2 = time.perf_counter()
import xarray, matplotlib.figure; t3 = time.perf_counter()
print(f'in sequence: import jax {t1-t0:.2f} s, jax.devices() {t2-t1:.2f} s, xarray+matplotlib {t3-t2:.2f} s, all {t3-t0:.2f} s')"
  PYTHONPATH=/tmp/site python3 -c "
import time, threading; t0 = time.perf_counter(); import jax; t1 = time.perf_counter()
th = threading.Thread(target=lambda: (__import__('xarray'), __import__('matplotlib.figure'))); th.start()
jax.devices(); t2 = time.perf_counter(); th.join(); t3 = time.perf_counter()
print(f'on a thread: import jax {t1-t0:.2f} s, jax.devices() {t2-t1:.2f} s (imports beside it), all {t3-t0:.2f} s')"
done
echo "-- the MJX map (--preset large): cold and warm, new and base"
LARGE_MJX="python3 -m spong_mj.sweep --preset large --no-progress --force"
timed mjx_new_cold new /tmp/cc-l-new $LARGE_MJX --out l_new.npz
timed mjx_base_cold base /tmp/cc-l-base $LARGE_MJX --out l_base.npz
timed mjx_new_warm new /tmp/cc-l-new $LARGE_MJX --out l_new.npz
timed mjx_base_warm base /tmp/cc-l-base $LARGE_MJX --out l_base.npz
if [ -z "${QUICK:-}" ]; then  # QUICK=1 leaves these out (about 90 s of device time)
echo "-- XLA GPU options on the MJX map (each compiles anew)"
WITH_OPTIONS='import json, sys, jax.stages as s; from spong_mj.cli import run; from spong_mj.cli.sweep import main
options, compile = json.loads(sys.argv.pop(1)), s.Lowered.compile
s.Lowered.compile = lambda self, compiler_options=None: compile(self, {**options, **(compiler_options or {})})
raise SystemExit(run("spong_mj.sweep", main, sys.argv[1:]))'
timed mjx_no_triton_gemm new /tmp/cc-l-opt1 python3 -c "$WITH_OPTIONS" '{"xla_gpu_enable_triton_gemm": false}' \
  --preset large --no-progress --force --out l_opt1.npz
timed mjx_autotune0 new /tmp/cc-l-opt2 python3 -c "$WITH_OPTIONS" '{"xla_gpu_autotune_level": 0}' \
  --preset large --no-progress --force --out l_opt2.npz
timed mjx_unroll2 new /tmp/cc-l-unroll2 $LARGE_MJX --unroll 2 --out l_unroll2.npz
fi
PYTHONPATH=/tmp/site-new:/tmp/site:$ROOT/src python3 - <<'PY'
import numpy as np, spong_mj as sm
def same(a, b):
    x, y = sm.open_map(f"/tmp/run/{a}.npz"), sm.open_map(f"/tmp/run/{b}.npz")
    return all(np.array_equal(x[k].values, y[k].values, equal_nan=True) for k in x.data_vars)
for a, b in (("a_new", "a_base"), ("l_new", "l_base"), ("l_opt1", "l_base"), ("l_opt2", "l_base"), ("l_unroll2", "l_base")):
    try:
        print(f"{a} vs {b}: same arrays {same(a, b)}")
    except Exception as exc:
        print(f"{a} vs {b}: {type(exc).__name__}: {exc}")
PY
echo "-- where the warm analytic command goes"
PYTHONPATH=/tmp/site-new:/tmp/site:$ROOT/src SPONG_MJ_COMPILE_CACHE=/tmp/cc-a-new python3 -m cProfile -o /tmp/run/a.prof -m spong_mj.sweep \
  --preset large --engine analytic --no-progress --force --out a_new.npz > /dev/null 2>&1
python3 -c "import pstats; pstats.Stats('/tmp/run/a.prof').sort_stats('cumulative').print_stats(30)" | tail -n 38
PYTHONPATH=/tmp/site-new:/tmp/site:$ROOT/src SPONG_MJ_COMPILE_CACHE=/tmp/cc-a-new python3 -X importtime -m spong_mj.sweep --preset large \
  --engine analytic --no-progress --force --out a_new.npz 2> /tmp/run/imp.txt > /dev/null
sort -t'|' -k2 -n /tmp/run/imp.txt | tail -n 14
(cd /tmp/run && tar -czf "$OUT/logs.tgz" ./*.log)
