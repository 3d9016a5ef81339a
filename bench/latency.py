"""Latency from command to answer: whole-command wall times, first and second run, beside Drake.

    python bench/latency.py [--drake-python /path/to/python-with-drake] [--out bench/results/latency_cpu.json]

Runs, each in a fresh process: `validate`, `simulate` (one 20 s Sigma1 rollout, kp = 40, kd = 8, on MuJoCo C),
`render` (a 4 s video), the default map (`make map`'s sweep; the second run recomputes it, --force) and
`sweep --verify 20` on it (the map reused, 20 cells re-simulated), twice each: the first run with an
empty JAX compilation cache and an empty folder of compiled C loops, the second with what the first kept.  Also times one 20 s Sigma1 rollout inside one process (MuJoCo C loop only, continuous and
zoh feedback) and, where an interpreter with `drake` is given (an optional benchmark dependency),
Drake's rollout of the same closed loop (bench/drake_rollout.py) in the same run.  Prints a table and
writes JSON.  Figures are for the machine it runs on; nothing here is a test.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
VERSIONS = ("numpy", "ml_dtypes", "jax", "jaxlib", "mujoco", "mujoco-mjx")  # as the commands import them
COMMANDS = {
    "validate": ["-m", "spong_mj.validate"],
    "simulate (20 s Sigma1)": ["-m", "spong_mj.simulate", "--controller", "pfl1", "--kp", "40", "--kd", "8",
                               "--duration", "20"],
    "render (4 s video)": ["-m", "spong_mj.render", "--controller", "pfl1", "--duration", "4", "--out", "{tmp}/v.mp4"],
    "default map (make map)": ["-m", "spong_mj.sweep", "--no-progress", "--force", "--out", "{tmp}/default_pfl1.npz"],
    # after the default map: its file is reused (same configuration), 20 of its cells re-simulated on MuJoCo C
    "sweep --verify 20 (default map)": ["-m", "spong_mj.sweep", "--verify", "20", "--no-progress",
                                        "--out", "{tmp}/default_pfl1.npz"],
}


def timed(args: list[str], env: dict, tmp: str) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *[a.format(tmp=tmp) for a in args]], env=env, capture_output=True,
                          text=True, cwd=tmp)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return wall


def in_process_rollouts() -> dict[str, float]:
    """One 20 s Sigma1 rollout on MuJoCo C, inside this process (after a warm-up run)."""
    import spong_mj as sm

    out = {}
    for feedback in ("continuous", "zoh"):
        sm.simulate("pfl1", kp=40, kd=8, duration=1.0, feedback=feedback)
        t0 = time.perf_counter()
        traj = sm.simulate("pfl1", kp=40, kd=8, duration=20.0, feedback=feedback)
        out[feedback] = time.perf_counter() - t0
        assert traj.captured
    return out


def drake_rollout(python: str) -> dict:
    proc = subprocess.run([python, str(HERE / "drake_rollout.py")], capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--drake-python", help="an interpreter that can import pydrake (default: none)")
    parser.add_argument("--only", help="comma-separated subset of the commands (default all)")
    parser.add_argument("--out", default=str(HERE / "results" / "latency_cpu.json"))
    args = parser.parse_args()
    names = [n for n in COMMANDS if not args.only or any(o.strip() in n for o in args.only.split(","))]
    rows = {}
    previous = Path(args.out)
    if previous.exists():  # keep the figures of commands not run this time
        rows = json.loads(previous.read_text()).get("commands", {})
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SPONG_MJ_COMPILE_CACHE": str(Path(tmp) / "jax-cache"),
               "SPONG_MJ_NATIVE_CACHE": str(Path(tmp) / "native-cache")}
        env.pop("JAX_ENABLE_X64", None)
        for name in names:
            first = timed(COMMANDS[name], env, tmp)
            second = timed(COMMANDS[name], env, tmp)
            rows[name] = {"first_s": first, "second_s": second, "measured": time.strftime("%Y-%m-%d %H:%M")}
            print(f"{name:26s} first {first:7.2f} s   second {second:7.2f} s", flush=True)
    loop = in_process_rollouts()
    print(f"one 20 s Sigma1 rollout on MuJoCo C (in-process): continuous {loop['continuous']:.3f} s,"
          f" zoh {loop['zoh']:.3f} s")
    drake = drake_rollout(args.drake_python) if args.drake_python else None
    if drake:
        print(f"the same closed loop in Drake: {json.dumps(drake)}")
    result = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "python": platform.python_version()},
              "versions": {name: importlib.metadata.version(name) for name in VERSIONS},
              "commands": rows, "mujoco_c_rollout_s": loop, "drake_rollout": drake}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
