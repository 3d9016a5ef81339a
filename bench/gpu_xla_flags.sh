#!/usr/bin/env bash
# XLA GPU flags on the MJX batch's stepping (bench/gpu_mjx_profile.py, 65,536 cells, 0.5 s), each variant a
# fresh process, and whether its outputs equal the defaults'.  On the device machine, from the repository
# root, with .whl/ carried:  bash bench/gpu_xla_flags.sh
set -uo pipefail
BASE=. source "$(dirname "$0")/gpu_setup.sh" > /dev/null
export PYTHONPATH=/tmp/site-new:/tmp/site:$ROOT/src
VARIANTS=("" "--xla_gpu_experimental_enable_triton_heroless_priority_fusion=true"
  "--xla_gpu_experimental_enable_fusion_block_level_rewriter=true" "--xla_gpu_enable_priority_fusion=false"
  "--xla_gpu_mlir_emitter_level=0" "--xla_gpu_exhaustive_tiling_search=true" "--xla_gpu_autotune_level=0" "")
for i in "${!VARIANTS[@]}"; do
  XLA_FLAGS="${VARIANTS[$i]}" python3 "$ROOT/bench/gpu_mjx_profile.py" --cells 65536 --no-profile --out "/tmp/run/v$i.npz" 2>&1 \
    | grep -E "XLA_FLAGS|cells:|rror" | tr '\n' ' ' | cut -c1-400; echo
done
python3 - <<'PY'
import glob, numpy as np
ref = np.load("/tmp/run/v0.npz")
for f in sorted(glob.glob("/tmp/run/v*.npz"))[1:]:
    o = np.load(f)
    print(f, "outputs identical to the defaults':", all(np.array_equal(ref[k], o[k], equal_nan=True) for k in ref.files))
PY
