"""Where the default map's compile time goes: set-up, tracing, lowering and XLA's compile (or the
persistent cache's load), for one batch of the map's cells, in this process; then the same batch as the
commands compile it, its traced program exported or loaded (`spong_mj.programs`).  Prints figures.

  python bench/compile_phases.py --cache /tmp/cc     # run twice: the second run is a cache hit
  PYTHONPATH=/path/to/old/src python bench/compile_phases.py --cache /tmp/cc-old   # a baseline
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True, help="JAX's persistent compilation cache folder")
    ap.add_argument("--engine", default="mjx", choices=("mjx", "analytic"))
    ap.add_argument("--cells", type=int, default=668, help="cells per batch (default 668: the default map on 4 devices)")
    ap.add_argument("--devices", type=int, default=4, help="CPU devices (default 4, as the commands split 2 cores)")
    args = ap.parse_args()
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={args.devices}"
    t0 = time.perf_counter()
    import jax

    jax.config.update("jax_compilation_cache_dir", args.cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    from spong_mj.batch import BatchRunner, CellSpec, input_dtype
    from spong_mj.mapconfig import sweep_config
    from spong_mj.model import load_model
    from spong_mj.programs import FOLDER, ProgramCache

    config = sweep_config("pfl1", engine=args.engine)
    runner = BatchRunner(load_model(None), config.controller_config(), CellSpec(gains=tuple(config.gain_axes())),
                         duration=config.duration, dt=config.dt, x0=config.x0, engine=config.engine,
                         rule=config.rule())
    shapes = {n: jax.ShapeDtypeStruct((runner.pad(args.cells),), input_dtype(n, runner.dtype), sharding=runner._sharding)
              for n in runner.cells.names()}
    t1 = time.perf_counter()
    traced = runner._fn.trace(shapes)
    t2 = time.perf_counter()
    lowered = traced.lower()
    t3 = time.perf_counter()
    lowered.compile()
    t4 = time.perf_counter()
    print(f"{args.engine}, {args.devices} CPU devices, {args.cells} cells: imports and set-up {t1 - t0:.2f} s,"
          f" trace {t2 - t1:.2f} s, lower {t3 - t2:.2f} s, compile {t4 - t3:.2f} s")
    # what the commands do: the exported program of spong_mj.programs, loaded where a run before saved it
    programs = ProgramCache(Path(args.cache) / FOLDER)
    t5 = time.perf_counter()
    _, how = programs.compile(runner._fn, shapes, runner._program)
    print(f"  through spong_mj.programs: program {how}, then compiled, in {time.perf_counter() - t5:.2f} s")


if __name__ == "__main__":
    main()
