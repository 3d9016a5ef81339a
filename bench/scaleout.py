"""Wall time of the default map (`make map`'s sweep) on 1, 2 and 4 forced CPU devices and with 2 processes.

    python bench/scaleout.py [--out bench/results/scaleout_cpu.json] [--args "--engine analytic"]

Each run is a fresh `python -m spong_mj.sweep` (compile cache off, so every run compiles); devices are
forced with XLA_FLAGS=--xla_force_host_platform_device_count=N, processes join through jax.distributed
on localhost.  All runs must give the same map (checked).  On a 2-core CPU more devices or processes
cannot add arithmetic: the figures say what the sharding and the coordination cost.  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def environment(devices: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "XLA_FLAGS")}
    env["SPONG_MJ_COMPILE_CACHE"] = "off"
    env["SPONG_MJ_HOST_DEVICES"] = "off"  # the device count is what this bench sets
    if devices > 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    return env


def sweep(out: Path, extra: list[str], devices: int = 1, processes: int = 1) -> float:
    command = [sys.executable, "-m", "spong_mj.sweep", "--no-progress", "--out", str(out), *extra]
    t0 = time.perf_counter()
    if processes == 1:
        procs = [subprocess.Popen(command, env=environment(devices), stdout=subprocess.PIPE, stderr=subprocess.PIPE)]
    else:
        with socket.socket() as s:
            s.bind(("localhost", 0))
            port = s.getsockname()[1]
        procs = [subprocess.Popen([*command, "--coordinator", f"localhost:{port}", "--num-processes", str(processes),
                                   "--process-id", str(i)], env=environment(devices), stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE) for i in range(processes)]
    errors = [p.communicate()[1] for p in procs]
    wall = time.perf_counter() - t0
    if any(p.returncode for p in procs):
        raise SystemExit(b"\n".join(errors).decode()[-3000:])
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--args", default="", help="extra sweep options (default: none, the default map on MJX)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "scaleout_cpu.json"))
    args = parser.parse_args()
    import spong_mj as sm

    extra = shlex.split(args.args)
    rows, maps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for devices, processes in ((1, 1), (2, 1), (4, 1), (1, 2)):
            out = Path(tmp) / f"d{devices}p{processes}.npz"
            wall = sweep(out, extra, devices, processes)
            ds = sm.open_map(out)
            maps.append(ds)
            timing = ds.attrs["timing"]
            rows.append({"devices_per_process": devices, "processes": processes, "wall_s": wall,
                         "compile_s": timing["compile_s"], "run_s": timing["run_s"]})
            print(f"{devices} device(s) x {processes} process(es): wall {wall:6.1f} s (process 0: compile"
                  f" {timing['compile_s']:.1f} s, stepping {timing['run_s']:.1f} s)", flush=True)
    same = all(np.array_equal(m[k].values, maps[0][k].values, equal_nan=True) for m in maps for k in maps[0].data_vars)
    print(f"all maps identical: {same}")
    result = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
              "sweep_args": extra, "rows": rows, "identical": same}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
