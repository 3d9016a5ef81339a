"""Wall time of one 20 s Sigma1 rollout (kp = 40, kd = 8, dt = 1 ms) on the MuJoCo C closed loop.

    python bench/latency_cloop.py                 # best of 5 per feedback
    python bench/latency_cloop.py --repeat 9 --duration 20
    python bench/latency_cloop.py --drake-python /path/to/python-with-drake   # Drake's rollout interleaved

Times `spong_mj.engines.mujoco_c.simulate_mujoco` (the loop itself, as `simulate(..., engine="mujoco")`
runs it, tracing of its programs included) from the near-hanging start, for continuous
and zoh feedback, each compiled to C (what `simulate` runs, the library loaded from the
cache: the first run, which compiles it into an empty cache folder, is printed on its own)
and as the Python scalar programs (native=False, the path without a C compiler), and
prints the best and the median wall time of `--repeat` runs and
the best CPU time of the process, each figure with the machine (CPU model, logical
CPUs) and the load average before and after: on a shared machine the best figures
are the least disturbed by other work.  As in `simulate`, the controller (its LQR
design) is compiled just before each rollout: OpenBLAS's idle threads then spin for
~0.1 s, counted in the CPU time (and, on two CPUs, felt in the wall time).
With --drake-python, each repeat also runs Drake's rollout of the same closed loop
(bench/drake_rollout.py, its own process; its figure is the wall time of
simulator.AdvanceTo), one after the other with ours, so that both meet the same load;
the ratios of the best and of the median wall times are printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from spong_mj.control.metrics import SuccessRule  # noqa: E402
from spong_mj.control.supervisor import ControllerConfig, compile_controller  # noqa: E402
from spong_mj.core.steps import steps_for  # noqa: E402
from spong_mj.engines._compile import c_compiler as native  # noqa: E402
from spong_mj.engines.mujoco_c import simulate_mujoco  # noqa: E402
from spong_mj.model.mjcf import load_model  # noqa: E402

X0 = np.array([-np.pi / 2 + 0.1, 0.0, 0.0, 0.0])


def rollout_seconds(model, feedback: str, duration: float, dt: float, native: bool) -> tuple[float, float]:
    """(wall, CPU) seconds of one rollout, its steps compiled to C (native) or the Python programs."""
    law, gains, nominal = compile_controller(ControllerConfig.for_law("pfl1", kp=40.0, kd=8.0, feedback=feedback),
                                             model.params, model.torque_range)
    wall, cpu = time.perf_counter(), time.process_time()
    path = simulate_mujoco(model, law, gains, nominal, X0, steps_for(duration, dt), dt, SuccessRule(),
                           native=native)[-1]
    assert ("compiled to C" in path) == native, path
    return time.perf_counter() - wall, time.process_time() - cpu


def drake_seconds(python: str, duration: float) -> float:
    """Wall time of Drake's rollout (bench/drake_rollout.py, run by the interpreter python)."""
    proc = subprocess.run([python, str(Path(__file__).with_name("drake_rollout.py")), "--duration", str(duration)],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])["wall_s"]


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def load_average() -> str:
    return " / ".join(f"{v:.2f}" for v in os.getloadavg()) + " (1 / 5 / 15 min)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--drake-python", help="an interpreter that can import pydrake: Drake's rollout interleaved")
    args = parser.parse_args()
    model = load_model()
    machine = f"{cpu_name()}, {os.cpu_count()} logical CPUs"
    print(f"machine: {machine}; load average {load_average()}; Python {platform.python_version()},"
          f" mujoco {mujoco.__version__}")
    print(f"one {args.duration:g} s Sigma1 rollout (kp 40, kd 8) at dt = {args.dt:g} s,"
          f" best and median of {args.repeat}:")
    paths = {f"{feedback} {how}": (feedback, how == "C") for feedback in ("continuous", "zoh")
             for how in ("C", "Python")}
    os.environ[native.CACHE_ENV] = tempfile.mkdtemp(prefix="latency_cloop_")  # the first run compiles
    for feedback in ("continuous", "zoh"):
        wall, cpu = rollout_seconds(model, feedback, args.duration, args.dt, True)
        print(f"  {feedback + ' C':15s}  first run, compiling the C loop: wall {wall:.3f} s, CPU {cpu:.3f} s")
    runs = {name: [] for name in [*paths, "drake"]}
    for _ in range(args.repeat):
        for name, (feedback, compiled) in paths.items():
            runs[name].append(rollout_seconds(model, feedback, args.duration, args.dt, compiled))
        if args.drake_python:
            runs["drake"].append((drake_seconds(args.drake_python, args.duration), math.nan))
    for name, got in runs.items():
        if got:
            wall, cpu = zip(*got)
            print(f"  {name:15s}  wall: best {min(wall):.3f} s, median {statistics.median(wall):.3f} s;"
                  f"  CPU: best {min(cpu):.3f} s  [{machine}]")
    if runs["drake"]:
        drake = [w for w, _ in runs["drake"]]
        for name in paths:
            ours = [w for w, _ in runs[name]]
            print(f"  Drake / {name}: best {min(drake) / min(ours):.2f}x,"
                  f" median {statistics.median(drake) / statistics.median(ours):.2f}x")
    print(f"load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
