#!/usr/bin/env bash
# The GPU benchmarks, one script: each stage named on the command line runs in turn, in one lease.
# On the device machine, from the repository root, with .whl/ carried (the MuJoCo and MJX wheels, trimesh,
# which MJX 3.17 imports, and ml_dtypes, this code's pin):
#   bash bench/gpu.sh STAGE...                   (figures printed; logs, maps and JSON under $OUT)
#   BASE=_base bash bench/gpu.sh STAGE...        (stages marked [BASE]: this code beside older code, its src and
#                                                 models in $BASE, e.g. `mkdir _base && git archive COMMIT src
#                                                 models | tar -x -C _base`, untracked)
# Stages (the script each replaced in brackets; README's sections quote their figures):
#   quick          the two below, which need no BASE: large, accelerators (accelerators alone: 4.8 min on one H200)
#   large          --preset large on both engines, cross-checked (gpu_session.sh sweep)
#   accelerators   bench/accelerators.py --gpu: each GPU accelerator on and off, alternating (ROUNDS, default 3)
#   throughput     bench/sweep_throughput.py --gpu (gpu_session.sh bench; VARIANTS, BATCHES)
#   latency        [BASE] the large preset's commands, cold and warm, beside older code (gpu_latency.sh)
#   scores         score maps and the large preset cold and cached, the score groups, profiles (gpu_scores.sh)
#   first-run      [BASE] first runs: the robustness map (compile threads or not), the large maps (gpu_first_run.sh)
#   first-map      [BASE] the robustness map's first runs alternating with compile_threads=1 and older code
#                  (gpu_first_map.sh)
#   startup        [BASE] the large maps' start-up beside older code; ml_dtypes; CUDA beside imports; XLA GPU
#                  options and --unroll 2 unless QUICK=1 (gpu_startup.sh)
#   drawer         [BASE] the warm analytic large map beside older code (e.g. 58bb465, the last with the drawing
#                  process), alternating (ROUNDS, default 6), its imports and profile (gpu_drawer.sh)
#   large-mjx      [BASE] the MJX large map cold (or WARM=1) beside older code (ROUNDS pairs, default 2)
#                  (gpu_large_mjx.sh)
#   xla-flags      XLA GPU flags on the MJX batch's stepping (bench/gpu_mjx_profile.py) (gpu_xla_flags.sh)
#   zarr           the 8192 x 8192 analytic Sigma1 map into a zarr store beside the same map into an .npz (the
#                  whole command, its stepping, the peak host memory), and whether their arrays are equal
#                  (needs the zarr, numcodecs, google_crc32c and donfig wheels in .whl/ too)
# The set-up, before the first stage, installs the wheels once into /tmp/site (ml_dtypes into
# /tmp/site-new, which only this code's runs see) and keeps Python's bytecode, as a user's install does (the
# device machine sets PYTHONDONTWRITEBYTECODE=1: about 0.7 s of every command compiling modules from source).
set -uo pipefail
ROOT=$PWD OUT=${OUT:-/tmp/out} NEW=/tmp/site-new:/tmp/site:$PWD/src  # NEW: this code's PYTHONPATH
[ $# -gt 0 ] || { sed -n '2,/^set -uo/p' "$0" | sed '$d'; exit 2; }

setup() {  # once, before the first stage
  unset PYTHONDONTWRITEBYTECODE
  python3 -m pip install -q --no-index --no-deps --no-cache-dir --upgrade --target /tmp/site $(ls .whl/*.whl | grep -v ml_dtypes)
  python3 -m pip install -q --no-index --no-deps --no-cache-dir --upgrade --target /tmp/site-new .whl/ml_dtypes*.whl
  export MUJOCO_GL=disable PYTHONUNBUFFERED=1
  mkdir -p "$OUT" /tmp/run && cd /tmp/run
  TIMEFORMAT="%R"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  PYTHONPATH=$NEW python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
}

need_base() {  # the stage compares with the older code in $BASE (a folder relative to the repository root)
  BASE=$(cd "$ROOT" && cd "${BASE:?stage $1 compares with older code: set BASE}" && pwd) || exit 2
}

timed() {  # LABEL CODE CACHE COMMAND...: CODE new or base, CACHE the SPONG_MJ_COMPILE_CACHE; prints the command's
  # whole wall time and the lines of the map's own report; its output in /tmp/run/LABEL.log
  local label=$1 code=$2 cache=$3; shift 3
  local path=$NEW wall
  [ "$code" = base ] && path=/tmp/site:$BASE/src
  wall=$( { time env PYTHONPATH=$path SPONG_MJ_COMPILE_CACHE=$cache "$@" > "/tmp/run/$label.log" 2>&1 ; } 2>&1 )
  echo "== $label ($code code): whole command $wall s; $(grep -E '^wall|rror' "/tmp/run/$label.log" | head -n 3)"
}

same_maps() {  # A B ...: whether each map's arrays equal the first's (paths under /tmp/run, without .npz)
  PYTHONPATH=$NEW python3 - "$@" <<'PY'
import sys, numpy as np, spong_mj as sm
ref = sm.open_map(f"/tmp/run/{sys.argv[1]}.npz")
for name in sys.argv[2:]:
    try:
        ds = sm.open_map(f"/tmp/run/{name}.npz")
        same = all(np.array_equal(ds[k].values, ref[k].values, equal_nan=True) for k in ref.data_vars)
        print(f"{name} vs {sys.argv[1]}: same arrays {same}")
    except Exception as exc:
        print(f"{name} vs {sys.argv[1]}: {type(exc).__name__}: {exc}")
PY
}

# the large preset in the fused kernel's MJX and analytic maps, and the Sigma1 128 x 128 robustness score map
LARGE="python3 -m spong_mj.sweep --preset large --no-progress --force"
LARGE_ANALYTIC="python3 -m spong_mj.sweep --preset large --engine analytic --no-progress --force"
SCORE_MAP="python3 -m spong_mj.sweep --controller pfl1 --kp 4:48:128 --kd 1:15:128 --score robustness --no-progress"
# `python -m spong_mj.sweep` with the score map's groups compiled one after another
SERIAL="import functools, sys, spong_mj.studies.scores.maps as m; from spong_mj.cli import run; from spong_mj.cli.sweep import main
m.score_map = functools.partial(m.score_map, compile_threads=1); raise SystemExit(run('spong_mj.sweep', main, sys.argv[1:]))"

stage_large() {
  timed large_mjx new /tmp/cc-large $LARGE --out large_pfl1.npz
  timed large_analytic new /tmp/cc-large $LARGE_ANALYTIC --out large_pfl1_analytic.npz
  PYTHONPATH=$NEW python3 -m spong_mj.sweep --compare large_pfl1.npz large_pfl1_analytic.npz
  cp large_pfl1.npz large_pfl1_analytic.npz "$OUT"/
}

stage_accelerators() {
  PYTHONPATH=$NEW python3 "$ROOT/bench/accelerators.py" --gpu --rounds "${ROUNDS:-3}" --out "$OUT/accelerators_gpu.json"
}

stage_throughput() {
  PYTHONPATH=$NEW python3 "$ROOT/bench/sweep_throughput.py" --gpu --steps 1000 --max-seconds 8 --json "$OUT/bench_gpu.json" \
    --variants "${VARIANTS:-stock-mjx,mjx-smooth,mjx,analytic,analytic-pallas,mujoco-c,mujoco-rollout}" \
    ${BATCHES:+--batches $BATCHES}
}

stage_latency() {  # "cold": a fresh process with an empty compilation cache; "warm": the same command again
  need_base latency
  rm -rf /tmp/cache-new /tmp/cache-base /tmp/cache-new2
  timed baseline_mjx_cold base /tmp/cache-base ${LARGE/ --force/} --out base_mjx.npz
  timed new_mjx_cold new /tmp/cache-new ${LARGE/ --force/} --out new_mjx.npz
  timed new_mjx_warm new /tmp/cache-new $LARGE --out new_mjx.npz
  timed baseline_analytic base /tmp/cache-base ${LARGE_ANALYTIC/ --force/} --out base_analytic.npz
  timed new_analytic_cold new /tmp/cache-new2 ${LARGE_ANALYTIC/ --force/} --out new_analytic.npz
  timed new_analytic_warm new /tmp/cache-new2 $LARGE_ANALYTIC --out new_analytic.npz
  PYTHONPATH=$NEW python3 -m spong_mj.sweep --compare base_mjx.npz new_mjx.npz
  PYTHONPATH=$NEW python3 -m spong_mj.sweep --compare base_analytic.npz new_analytic.npz
  same_maps base_mjx new_mjx
  same_maps base_analytic new_analytic
  PYTHONPATH=$NEW python3 - "$OUT" <<'PY'
import json, sys, spong_mj as sm
rows = {name: sm.open_map(f"/tmp/run/{name}.npz").attrs["timing"]
        for name in ("base_mjx", "new_mjx", "base_analytic", "new_analytic")}
json.dump(rows, open(f"{sys.argv[1]}/timing.json", "w"), indent=1)
print(json.dumps(rows, indent=1))
PY
}

stage_scores() {  # issue 5/7's target first: the Sigma1 128 x 128 robustness map's whole command, cold then cached
  timed map_pfl1_128 new /tmp/cc $SCORE_MAP --out pfl1_robustness.npz
  timed map_pfl1_128_again new /tmp/cc $SCORE_MAP --out pfl1_robustness_again.npz
  cp pfl1_robustness.npz pfl1_robustness.png "$OUT"/ 2>/dev/null
  # issue 3/7: the large preset on both engines, cold and cached
  timed analytic_cold new /tmp/cc ${LARGE_ANALYTIC/ --force/} --out a.npz
  timed analytic_warm new /tmp/cc $LARGE_ANALYTIC --out a.npz
  timed mjx_cold new /tmp/cc-mjx ${LARGE/ --force/} --out m.npz
  timed mjx_warm new /tmp/cc-mjx $LARGE --out m.npz
  # then what explains the figures: each disturbance group of the score map alone, a profile of the analytic map
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc python3 "$ROOT/bench/score_groups.py" --json "$OUT/score_groups.json" 2>&1 \
    | tail -n 9
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc python3 -m cProfile -o /tmp/run/analytic.prof ${LARGE_ANALYTIC#python3 } \
    --out a.npz > /dev/null 2>&1
  python3 -c "import pstats; pstats.Stats('/tmp/run/analytic.prof').sort_stats('cumulative').print_stats(28)" | tail -n 36
  PYTHONPATH=$NEW python3 -X importtime -c "import spong_mj.cli.sweep" 2> /tmp/run/imp.txt; sort -t'|' -k2 -n /tmp/run/imp.txt | tail -4
  # the MJX map's step loop as one CUDA graph (XLA's command buffers for while loops): the same map expected
  timed mjx_cmdbuf new /tmp/cc-mjx env XLA_FLAGS=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL \
    ${LARGE/ --force/} --out m_cmdbuf.npz
  same_maps m m_cmdbuf
  same_maps pfl1_robustness pfl1_robustness_again
  PYTHONPATH=$NEW python3 - "$OUT" <<'PY'
import json, sys, numpy as np, spong_mj as sm
rows = {}
for name in ("pfl1_robustness", "pfl1_robustness_again"):
    try:
        ds = sm.open_map(f"/tmp/run/{name}.npz")
    except Exception as exc:
        print(name, "missing", exc); continue
    n = ds["robustness"].size * ds.attrs["runs_per_cell"]
    steps = round(ds.attrs["settings"]["duration"] / ds.attrs["settings"]["dt"])
    t = ds.attrs["timing"]
    rows[name] = {"cells": int(ds["robustness"].size), "rollouts": int(n), "wall_s": t["wall_s"], "run_s": t["run_s"],
                  "steps_per_s": n * steps / t["run_s"], "best": float(np.nanmax(ds["robustness"].values)),
                  "programs": t.get("programs")}
    print(name, rows[name])
json.dump(rows, open(f"{sys.argv[1]}/gpu_scores.json", "w"), indent=1)
PY
}

stage_first_run() {  # the robustness map as the command runs it and with compile_threads=1; the large maps
  need_base first-run
  timed map_base base /tmp/cc-base $SCORE_MAP --out map_base.npz
  timed map_new new /tmp/cc-new $SCORE_MAP --out map_new.npz
  timed map_serial new /tmp/cc-serial python3 -c "$SERIAL" ${SCORE_MAP#python3 -m spong_mj.sweep} --out map_serial.npz
  timed map_new_again new /tmp/cc-new $SCORE_MAP --out map_new_again.npz
  same_maps map_base map_new map_serial map_new_again
  timed analytic_cold new /tmp/cc-a $LARGE_ANALYTIC --out a.npz
  timed analytic_warm new /tmp/cc-a $LARGE_ANALYTIC --out a.npz
  timed analytic_warm2 new /tmp/cc-a $LARGE_ANALYTIC --out a.npz
  timed analytic_base_warm base /tmp/cc-a-base $LARGE_ANALYTIC --out a.npz
  timed analytic_base_warm2 base /tmp/cc-a-base $LARGE_ANALYTIC --out a.npz
  timed large_mjx_cold new /tmp/cc-l $LARGE --out l.npz
  timed large_mjx_warm new /tmp/cc-l $LARGE --out l.npz
  # where the warm analytic command goes: imports, the map, the PNG
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc-a python3 -X importtime ${LARGE_ANALYTIC#python3 } --out a.npz \
    2> /tmp/run/imp.txt > /dev/null
  sort -t'|' -k2 -n /tmp/run/imp.txt | tail -n 12
  PYTHONPATH=$NEW python3 - <<'PY'
import time
t = time.perf_counter(); import spong_mj as sm; from spong_mj.viz import plots; t1 = time.perf_counter()
ds = sm.open_map("/tmp/run/a.npz"); t2 = time.perf_counter()
plots.plot_map(ds, "/tmp/run/a_again.png"); t3 = time.perf_counter()
plots.plot_map(ds, "/tmp/run/a_again.png"); t4 = time.perf_counter()
print(f"import plots {t1 - t:.2f} s, open the map {t2 - t1:.2f} s, plot_map first {t3 - t2:.2f} s, again {t4 - t3:.2f} s")
PY
  cp /tmp/run/map_new.png "$OUT"/ 2>/dev/null
}

stage_first_map() {  # each run with an empty cache, alternating: this code, compile_threads=1, the older code
  need_base first-map
  for round in 1 2; do
    timed "default$round" new "/tmp/first_map/cache_default$round" $SCORE_MAP --out "default$round.npz"
    timed "serial$round" new "/tmp/first_map/cache_serial$round" python3 -c "$SERIAL" \
      ${SCORE_MAP#python3 -m spong_mj.sweep} --out "serial$round.npz"
    timed "base$round" base "/tmp/first_map/cache_base$round" $SCORE_MAP --out "base$round.npz"
  done
  same_maps base1 default1 serial1 default2 serial2 base2
}

stage_startup() {
  need_base startup
  echo "-- ml_dtypes: the machine's and this code's pin (pyproject.toml), and the time to import each"
  for path in /tmp/site /tmp/site-new:/tmp/site; do
    PYTHONPATH=$path python3 -c "
import time; t = time.perf_counter(); import numpy; t1 = time.perf_counter(); import ml_dtypes; t2 = time.perf_counter()
import jax; t3 = time.perf_counter(); jax.numpy.ones(2).block_until_ready()
print(f'ml_dtypes {ml_dtypes.__version__} (numpy {numpy.__version__}): import {t2 - t1:.2f} s, then jax {t3 - t2:.2f} s')"
  done
  python3 -c "import importlib.metadata as m; print('jax', m.version('jax'), [r for r in m.requires('jax') if 'ml' in r])"
  echo "-- the analytic map (--preset large --engine analytic): the first run of each, then warm, alternating"
  timed analytic_new_first new /tmp/cc-a-new $LARGE_ANALYTIC --out a_new.npz
  timed analytic_base_first base /tmp/cc-a-base $LARGE_ANALYTIC --out a_base.npz
  for i in 1 2 3; do
    timed analytic_new_warm$i new /tmp/cc-a-new $LARGE_ANALYTIC --out a_new.npz
    timed analytic_base_warm$i base /tmp/cc-a-base $LARGE_ANALYTIC --out a_base.npz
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
  timed mjx_new_cold new /tmp/cc-l-new $LARGE --out l_new.npz
  timed mjx_base_cold base /tmp/cc-l-base $LARGE --out l_base.npz
  timed mjx_new_warm new /tmp/cc-l-new $LARGE --out l_new.npz
  timed mjx_base_warm base /tmp/cc-l-base $LARGE --out l_base.npz
  if [ -z "${QUICK:-}" ]; then  # QUICK=1 leaves these out (about 90 s of device time)
    echo "-- XLA GPU options on the MJX map (each compiles anew)"
    local options='import json, sys, jax.stages as s; from spong_mj.cli import run; from spong_mj.cli.sweep import main
options, compile = json.loads(sys.argv.pop(1)), s.Lowered.compile
s.Lowered.compile = lambda self, compiler_options=None: compile(self, {**options, **(compiler_options or {})})
raise SystemExit(run("spong_mj.sweep", main, sys.argv[1:]))'
    timed mjx_no_triton_gemm new /tmp/cc-l-opt1 python3 -c "$options" '{"xla_gpu_enable_triton_gemm": false}' \
      ${LARGE#python3 -m spong_mj.sweep} --out l_opt1.npz
    timed mjx_autotune0 new /tmp/cc-l-opt2 python3 -c "$options" '{"xla_gpu_autotune_level": 0}' \
      ${LARGE#python3 -m spong_mj.sweep} --out l_opt2.npz
    timed mjx_unroll2 new /tmp/cc-l-unroll2 $LARGE --unroll 2 --out l_unroll2.npz
  fi
  same_maps a_base a_new
  same_maps l_base l_new l_opt1 l_opt2 l_unroll2
  echo "-- where the warm analytic command goes"
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc-a-new python3 -m cProfile -o /tmp/run/a.prof ${LARGE_ANALYTIC#python3 } \
    --out a_new.npz > /dev/null 2>&1
  python3 -c "import pstats; pstats.Stats('/tmp/run/a.prof').sort_stats('cumulative').print_stats(30)" | tail -n 38
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc-a-new python3 -X importtime ${LARGE_ANALYTIC#python3 } --out a_new.npz \
    2> /tmp/run/imp.txt > /dev/null
  sort -t'|' -k2 -n /tmp/run/imp.txt | tail -n 14
}

stage_drawer() {  # whole-command wall times, the PNGs and arrays of both codes, each command's own imports
  need_base drawer
  echo "CPUs: nproc $(nproc); cgroup cpu.max: $(cat /sys/fs/cgroup/cpu.max 2>/dev/null || echo none)"
  python3 - <<'PY'
import subprocess, sys, time
spin = "n = 0\nfor i in range(3 * 10**7): n += i"
for k in (1, 2, 4):
    t = time.perf_counter()
    for p in [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(k)]:
        p.wait()
    print(f"{k} busy Python processes at once: {time.perf_counter() - t:.2f} s")
PY
  timed first_new new /tmp/cc-new $LARGE_ANALYTIC --out a_new.npz
  timed first_base base /tmp/cc-base $LARGE_ANALYTIC --out a_base.npz
  for i in $(seq "${ROUNDS:-6}"); do
    timed warm_new$i new /tmp/cc-new $LARGE_ANALYTIC --out a_new.npz
    timed warm_base$i base /tmp/cc-base $LARGE_ANALYTIC --out a_base.npz
  done
  cmp a_new.png a_base.png && echo "heatmap PNGs identical"
  same_maps a_base a_new
  local code path
  for code in new base; do
    path=$NEW; [ $code = base ] && path=/tmp/site:$BASE/src
    PYTHONPATH=$path SPONG_MJ_COMPILE_CACHE=/tmp/cc-$code python3 -X importtime ${LARGE_ANALYTIC#python3 } --out a_$code.npz \
      2> imp_$code.txt > /dev/null
    echo "-- $code code: its own imports, the largest (cumulative us); matplotlib modules:" \
      "$(grep -c '| *matplotlib' imp_$code.txt), scipy.linalg modules: $(grep -c '| *scipy.linalg' imp_$code.txt)"
    sort -t'|' -k2 -n imp_$code.txt | tail -n 8
  done
  echo "-- new code under cProfile: the heatmap's share (plot_map)"
  PYTHONPATH=$NEW SPONG_MJ_COMPILE_CACHE=/tmp/cc-new python3 -m cProfile -o /tmp/run/new.prof ${LARGE_ANALYTIC#python3 } \
    --out a_new.npz > /dev/null 2>&1
  python3 -c "import pstats; pstats.Stats('/tmp/run/new.prof').sort_stats('cumulative').print_stats(25)" | tail -n 30 \
    | cut -c1-160
}

stage_large_mjx() {  # cold: each run with an empty cache of its own; WARM=1: each code fills a cache once
  need_base large-mjx
  rm -f /tmp/run/m_*.npz
  if [ "${WARM:-0}" = 1 ]; then
    rm -rf /tmp/cm-new /tmp/cm-base
    timed fill_new new /tmp/cm-new $LARGE --out fill_new.npz
    timed fill_base base /tmp/cm-base $LARGE --out fill_base.npz
  fi
  local i new base maps=()
  for i in $(seq "${ROUNDS:-2}"); do
    new=/tmp/cm-new base=/tmp/cm-base
    if [ "${WARM:-0}" != 1 ]; then  # cold: empty caches, also when the stage runs again
      new=/tmp/cm-new$i base=/tmp/cm-base$i
      rm -rf "$new" "$base"
    fi
    timed run_new$i new "$new" $LARGE --out m_new$i.npz
    timed run_base$i base "$base" $LARGE --out m_base$i.npz
    maps+=("m_new$i" "m_base$i")
  done
  same_maps "${maps[@]}"
}

stage_xla_flags() {  # each variant a fresh process (65,536 cells, 0.5 s), and whether its outputs equal the defaults'
  local variants=("" "--xla_gpu_experimental_enable_triton_heroless_priority_fusion=true"
    "--xla_gpu_experimental_enable_fusion_block_level_rewriter=true" "--xla_gpu_enable_priority_fusion=false"
    "--xla_gpu_mlir_emitter_level=0" "--xla_gpu_exhaustive_tiling_search=true" "--xla_gpu_autotune_level=0" "")
  local i
  for i in "${!variants[@]}"; do
    PYTHONPATH=$NEW XLA_FLAGS="${variants[$i]}" python3 "$ROOT/bench/gpu_mjx_profile.py" --cells 65536 --no-profile \
      --out "/tmp/run/v$i.npz" 2>&1 | grep -E "XLA_FLAGS|cells:|rror" | tr '\n' ' ' | cut -c1-400; echo
  done
  PYTHONPATH=$NEW python3 - <<'PY'
import glob, numpy as np
ref = np.load("/tmp/run/v0.npz")
for f in sorted(glob.glob("/tmp/run/v*.npz"))[1:]:
    o = np.load(f)
    print(f, "outputs identical to the defaults':", all(np.array_equal(ref[k], o[k], equal_nan=True) for k in ref.files))
PY
}

stage_zarr() {  # ZARR_N cells a side (default 8192); each command a fresh process, its peak RSS from rusage; with
  # BASE, the older code's .npz map too
  local n=${ZARR_N:-8192} run code
  for run in ${ZARR_RUNS:-zarr:new npz:new npz:base}; do  # ZARR_RUNS: which of them
    code=${run#*:}; run=${run%:*}
    [ "$code" = base ] && [ -z "${BASE:-}" ] && continue
    rm -rf "/tmp/run/big_$code.$run" "/tmp/run/big_$code.$run.partial"
    timed "big_${code}_$run" "$code" "/tmp/cc-zarr-$code" python3 -c 'import resource, subprocess, sys
r = subprocess.run(sys.argv[1:]).returncode
print("peak host memory", resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss // 1024, "MiB"); sys.exit(r)' \
      python3 -m spong_mj.sweep --engine analytic --kp 4:48:$n --kd 1:15:$n --no-progress --out "/tmp/run/big_$code.$run"
    grep -E "peak host memory|^wall" "/tmp/run/big_${code}_$run.log"
  done
  PYTHONPATH=$NEW python3 - <<'PY'
import glob, numpy as np, spong_mj as sm
a = sm.open_map("/tmp/run/big_new.zarr")
for path in sorted(glob.glob("/tmp/run/big_*.npz")):
    b = sm.open_map(path)
    print(f"big_new.zarr vs {path}: same arrays", all(np.array_equal(a[k].values, b[k].values, equal_nan=True)
                                                        for k in b.data_vars), "; chunks", a.attrs["chunk"], b.attrs["chunk"])
PY
}

stages=()
for s in "$@"; do
  if [ "$s" = quick ]; then stages+=(large accelerators); else stages+=("$s"); fi
done
for s in "${stages[@]}"; do
  declare -F "stage_${s//-/_}" > /dev/null || { echo "unknown stage $s (bash bench/gpu.sh lists them)" >&2; exit 2; }
  case " latency first-run first-map startup drawer large-mjx " in *" $s "*) need_base "$s" ;; esac
  [ "$s" = zarr ] && [ -n "${BASE:-}" ] && need_base "$s"
done
setup
for s in "${stages[@]}"; do
  echo "===== stage $s ($(date -u +%H:%M:%S) UTC)"
  "stage_${s//-/_}"
done
(cd /tmp/run && tar -czf "$OUT/logs.tgz" ./*.log 2>/dev/null)
