"""One leaderboard score card as one batch, beside the same runs done serially (issue 5/7).

    python bench/score_card.py [--controller energy] [--serial-sample 40] [--out bench/results/score_card_cpu.json]

Batch: `python -m spong_mj.score --controller LAW` as a fresh process (whole command, the
commands' default devices; compilation cache off).  Serial: the card's runs one at a time on
MuJoCo C (`spong_mj.simulate(engine="mujoco")`, the traced C loop), a random sample of them
timed and the mean scaled to all 723 (the sample's verdicts checked against the batch's).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", default="energy")
    parser.add_argument("--serial-sample", type=int, default=40)
    parser.add_argument("--out", default="bench/results/score_card_cpu.json")
    args = parser.parse_args()
    import spong_mj as sm
    from spong_mj.control import leaderboard
    from spong_mj.studies.scores import scoring

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "spong_mj.score", "--controller", args.controller, "--out", tmp,
                               "--no-compile-cache"], capture_output=True, text=True)
        batch_s = time.perf_counter() - t0
        if proc.returncode:
            sys.exit(proc.stderr)
        card = json.loads(next(Path(tmp).glob("*.json")).read_text())
    print(proc.stdout.strip())
    print(f"batch: one card, {card['run']['rollouts']} runs, whole command {batch_s:.1f} s")
    scores = scoring.score_population(args.controller)  # the batch's verdicts, per cell, in this process
    p, st = scores.plan, scores.settings
    model = sm.load_model()
    rng = np.random.default_rng(0)
    sample = rng.choice(np.arange(1, p.n_cells), size=min(args.serial_sample, p.n_cells - 1), replace=False)
    n = round(st.duration / st.dt)
    spec = leaderboard.CostSpec(n_samples=n, dt=st.dt, l1=model.params.l1, l2=model.params.l2,
                                height=leaderboard.HEIGHT * (model.params.l1 + model.params.l2))
    times, agree, checked, skipped = [], 0, 0, 0
    for i in sample:
        plant, dist = scoring.cell_run(p, int(i), model.params.as_dict())
        if plant.get("I1", 1.0) <= 0 or plant.get("I2", 1.0) <= 0:  # a level of the model criterion that MuJoCo
            skipped += 1  # refuses: the leaderboard keeps the joint's inertia, the centre-of-mass one turns < 0
            continue
        t = time.perf_counter()
        run = sm.simulate(args.controller, duration=n * st.dt, dt=st.dt, x0=st.x0, engine="mujoco", feedback="zoh",
                          torque_limit=scores.torque_limit, disturbances=dist, plant_set=plant or None)
        ok = bool(leaderboard.costs_of_trajectory(run.x, run.tau, spec).final_success)
        times.append(time.perf_counter() - t)
        ci, li = p.criterion[i], p.level[i]
        if p.criteria[ci] not in ("velocity_noise", "torque_noise"):  # one run per level: its verdict is stored
            checked += 1
            agree += int(ok == (scores.criteria[p.criteria[ci]]["level_success"][0][li] > 0.5))
    per_run = float(np.mean(times))
    serial_s = per_run * p.n_cells
    print(f"serial on MuJoCo C: {len(times)} sampled runs, {per_run:.2f} s each -> {serial_s:.0f} s for the"
          f" card's {p.n_cells} runs ({serial_s / batch_s:.0f}x the batch); {agree} of {checked} single-run verdicts agree"
          f" ({skipped} cells of a negative centre-of-mass inertia, which MuJoCo refuses, skipped)")
    report = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
              "controller": args.controller, "batch_whole_command_s": batch_s, "rollouts": p.n_cells,
              "serial_per_run_s": per_run, "serial_card_s_estimated": serial_s, "serial_sample": len(times),
              "serial_checked": checked, "serial_agree": agree, "card": {k: card[k] for k in ("performance", "robustness", "criteria")}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1, default=float))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
