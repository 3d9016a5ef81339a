"""CMA-ES (spong_mj.tune) against the best cell of a dense gain map and against random search, at equal
evaluations, on the same objective (two tuned gains), over several seeds.

    python bench/tune_compare.py --controller pfl1 --torque-limit 100 --grid 16 --out bench/results/tune_compare_cpu.json
    python bench/tune_compare.py --controller energy --fixed k2=2 --torque-limit 50 \
        --out bench/results/tune_compare_energy_cpu.json

The map is `spong_mj.gain_map` over the search box (log-spaced where the tuner searches log-scaled),
with the same plants, engine and dtype: its objective per cell is the captured share of the plants
(`robust_fraction`; capture_rate) or the mean time to capture with uncaptured plants counted as the
run's duration (time).  The map is computed once (it draws nothing); the tuner and the random search
run once per seed (--seeds, from --seed), each with grid x grid evaluations.  Every figure is printed
and written to --out (JSON): each seed's run, and per method the mean, the range and the seeds that
beat or tie the map's best cell, with wall times and the machine; the map and the tuner's outputs
(convergence.png, population.png over the map) go to runs/tune_compare/NAME/ (git-ignored).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def main() -> None:
    from spong_mj.cli import run

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default="pfl1")
    ap.add_argument("--objective", choices=("capture_rate", "time"), default="capture_rate")
    ap.add_argument("--range", dest="ranges", action="append", default=[], metavar="NAME=LO:HI")
    ap.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE", help="gains held (two stay tuned)")
    ap.add_argument("--torque-limit", type=float, default=float("inf"))
    ap.add_argument("--nominal", action="store_true", help="the nominal plant only (default: the robustness plants)")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--grid", type=int, default=16, help="map cells per axis; each method gets grid^2 evaluations")
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0, help="the first seed")
    ap.add_argument("--seeds", type=int, default=5, help="runs of each method, seeds --seed, --seed + 1, ...")
    ap.add_argument("--out", default="bench/results/tune_compare_cpu.json")
    args = ap.parse_args()
    raise SystemExit(run("bench/tune_compare.py", lambda _: compare(args)))  # 2 x cores CPU devices, as the commands


def compare(args) -> int:
    import jax

    import spong_mj as sm
    from spong_mj.cli.tune import parse_range
    from spong_mj.studies.tuning.config import tune_config
    from spong_mj.studies.tuning.search import random_search, tune

    fixed = {k: float(v) for k, v in (f.split("=", 1) for f in args.fixed)}
    options = dict(objective=args.objective, ranges=dict(parse_range(r) for r in args.ranges), fixed=fixed,
                   torque_limit=args.torque_limit, duration=args.duration, population=args.population, seed=args.seed,
                   vary=() if args.nominal else None)
    config = tune_config(args.controller, **options)
    if len(config.space) != 2:
        raise sm.InputError(f"the comparison maps two gains; {len(config.space)} are tuned ({', '.join(config.names())})")
    budget = args.grid**2
    out = Path(args.out)
    folder = Path("runs") / "tune_compare" / out.stem
    axes = {d.name: (np.geomspace if d.log else np.linspace)(d.lo, d.hi, args.grid) for d in config.space}
    t0 = time.perf_counter()
    ds = sm.gain_map(config.controller, **axes, **fixed, vary=config.vary, plant_set=dict(config.plant_set),
                     torque_limit=config.torque_limit, duration=config.duration, engine=config.engine,
                     dtype=config.dtype, out=folder / "map.npz", force=True)
    map_s = time.perf_counter() - t0
    cap = ds["captured"].values.reshape(args.grid, args.grid, -1)
    times = np.where(cap, ds["t_capture"].values.reshape(cap.shape), config.duration).mean(-1)
    # the tuner's ranking: the captured share first, then the mean time (capture_rate), or the time alone
    score = -cap.mean(-1) + times / config.duration / cap.shape[-1] if args.objective == "capture_rate" else times
    i, j = np.unravel_index(np.argmin(score), score.shape)
    names = config.names()
    best_cell = {"gains": {names[0]: float(axes[names[0]][i]), names[1]: float(axes[names[1]][j])},
                 "value": float(cap.mean(-1)[i, j] if args.objective == "capture_rate" else times[i, j]),
                 "evaluations": budget, "wall_s": map_s}
    keys = ("gains", "value", "evaluations", "wall_s", "capture_rate", "mean_time")
    runs = {"cma_es": [], "random_search": []}
    for seed in range(args.seed, args.seed + args.seeds):
        seeded = tune_config(args.controller, **{**options, "seed": seed})
        tuned = tune(seeded, max_evaluations=budget, out=folder / f"tune_seed{seed}", force=True, verify=False,
                     map_path=folder / "map.npz")
        runs["cma_es"].append({"seed": seed, **{k: tuned.as_dict()[k] for k in (*keys, "generations", "runs")}})
        rand = random_search(seeded, evaluations=budget)
        runs["random_search"].append({"seed": seed, **{k: rand.as_dict()[k] for k in keys}})
        for label, r in (("CMA-ES", runs["cma_es"][-1]), ("random search", runs["random_search"][-1])):
            print(f"seed {seed} {label:14s} {args.objective} {r['value']:.4g} at"
                  f" {', '.join(f'{k} {v:.4g}' for k, v in r['gains'].items())} ({r['wall_s']:.0f} s)")
    better = (lambda v: v >= best_cell["value"]) if args.objective == "capture_rate" else (
        lambda v: v <= best_cell["value"])
    summary = {method: {"mean": float(np.mean([r["value"] for r in rs])), "min": min(r["value"] for r in rs),
                        "max": max(r["value"] for r in rs), "seeds": len(rs),
                        "at_least_the_map_s_best_cell": sum(better(r["value"]) for r in rs)}
               for method, rs in runs.items()}
    report = {"controller": args.controller, "objective": args.objective, "config": config.as_dict(),
              "grid": args.grid, "budget": budget, "map_best_cell": best_cell, "summary": summary, "runs": runs,
              "machine": {"host": platform.node(), "processor": platform.processor() or platform.machine(),
                          "devices": [str(d) for d in jax.devices()]}}
    print(f"dense map, best cell     {args.objective} {best_cell['value']:.4g} at"
          f" {', '.join(f'{k} {v:.4g}' for k, v in best_cell['gains'].items())} ({budget} cells, {map_s:.0f} s)")
    for method, m in summary.items():
        print(f"{method:24s} mean {m['mean']:.4g}, range {m['min']:.4g}..{m['max']:.4g} over {m['seeds']} seeds"
              f" ({budget} evaluations each); {m['at_least_the_map_s_best_cell']} at least the map's best cell")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=str))
    print(f"wrote {out}, {folder}/")
    return 0


if __name__ == "__main__":
    main()
