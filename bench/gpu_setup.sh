# Sourced by the GPU scripts that time this code beside older code in $BASE (gpu_first_run.sh, gpu_startup.sh):
# installs the carried wheels (MuJoCo, MJX and trimesh, which MJX 3.17 imports and the machine lacks) into
# /tmp/site and the carried ml_dtypes wheel (this code's pin, pyproject.toml) into /tmp/site-new, which only
# this code's runs see; keeps Python's bytecode as a user's install does (the device machine sets
# PYTHONDONTWRITEBYTECODE=1: about 0.7 s of every command compiling modules from source); sets ROOT, BASE,
# OUT, works in /tmp/run, and defines
#   timed LABEL CODE CACHE COMMAND...   (CODE: new or base; CACHE: SPONG_MJ_COMPILE_CACHE)
# which prints the command's whole wall time and the lines of the map's own report.
unset PYTHONDONTWRITEBYTECODE
python3 -m pip install -q --no-index --no-deps --no-cache-dir --upgrade --target /tmp/site $(ls .whl/*.whl | grep -v ml_dtypes)
python3 -m pip install -q --no-index --no-deps --no-cache-dir --upgrade --target /tmp/site-new .whl/ml_dtypes*.whl
ROOT=$PWD BASE=$(cd "${BASE:?set BASE to the folder holding the older src and models}" && pwd) OUT=${OUT:-/tmp/out}
export MUJOCO_GL=disable PYTHONUNBUFFERED=1
mkdir -p "$OUT" /tmp/run && cd /tmp/run
TIMEFORMAT="%R"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
timed() {
  local label=$1 code=$2 cache=$3; shift 3
  local path=/tmp/site-new:/tmp/site:$ROOT/src wall
  [ "$code" = base ] && path=/tmp/site:$BASE/src
  wall=$( { time env PYTHONPATH=$path SPONG_MJ_COMPILE_CACHE=$cache "$@" > "/tmp/run/$label.log" 2>&1 ; } 2>&1 )
  echo "== $label ($code code): whole command $wall s; $(grep -E '^wall|rror' "/tmp/run/$label.log" | head -n 3)"
}
