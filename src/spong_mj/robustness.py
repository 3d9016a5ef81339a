"""`python -m spong_mj.robustness`: rank gain sets by the share of perturbed plants they capture.

Every candidate runs against the same set of plants (the controller keeps the
nominal model, the simulated plant's parameters differ: --vary, --plant-set),
with optional observation noise, delay and torque limit.  Candidates: the
paper's Sigma1 gains (16, 8) and (20, 8), the documented defaults of Sigma1,
Sigma2 and energy shaping, and the most robust cell of a robustness map
(`--map`, written by `python -m spong_mj.sweep --vary ...`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from spong_mj.batch import GAIN_AXES, BatchRunner, CellSpec, grid_inputs
from spong_mj.cli import Parser, nonnegative_float, positive_float, run, table
from spong_mj.controllers import ControllerConfig
from spong_mj.metrics import SuccessRule
from spong_mj.errors import InputError
from spong_mj.params import parse_assignment

DURATIONS = {"pfl1": 20.0, "pfl2": 60.0, "energy": 20.0}


def candidates(map_path: str | None) -> list[tuple[str, str, dict]]:
    """(label, law, gains) to rank."""
    out = [("paper Sigma1 (16, 8)", "pfl1", {"kp": 16.0, "kd": 8.0}),
           ("paper Sigma1 (20, 8)", "pfl1", {"kp": 20.0, "kd": 8.0}),
           ("Sigma1 default", "pfl1", {}), ("Sigma2 default", "pfl2", {}), ("energy default", "energy", {})]
    if map_path:
        from spong_mj.results import load_map

        coords, arrays, meta = load_map(map_path)
        if "robust_fraction" not in arrays:
            raise InputError(f"{map_path} is not a robustness map (run the sweep with --vary or --obs-noise)")
        frac = arrays["robust_fraction"]
        idx = np.unravel_index(np.argmax(frac), frac.shape)
        names = [k for k in coords if k in GAIN_AXES]
        gains = {n: float(coords[n][i]) for n, i in zip(names, idx)}
        law = meta["config"]["controller"]
        label = f"most robust of {Path(map_path).name} ({', '.join(f'{k} {v:.3g}' for k, v in gains.items())})"
        out.append((label, law, {k: v for k, v in gains.items() if k != "rho"}))
    return out


def evaluate(model, law: str, gains: dict, plants: dict[str, np.ndarray], *, duration: float, feedback: str,
             torque_limit: float, obs_noise: float, delay: int, engine: str, dtype: str, rule: SuccessRule) -> dict:
    """Verdicts of one gain set over all plants (plants[name]: that parameter's value for each plant)."""
    if not plants:
        raise InputError("no plant parameters to vary (give --vary or --plant-set)")
    config = ControllerConfig.for_law(law, **gains, feedback=feedback, torque_limit=torque_limit)
    n = len(next(iter(plants.values())))
    cells = CellSpec(plant=tuple(plants), seed=obs_noise > 0)
    runner = BatchRunner(model, config, cells, duration=duration, x0=(-math.pi / 2 + 0.1, 0.0, 0.0, 0.0),
                         engine=engine, dtype=dtype, rule=rule, noise_sigma=obs_noise, delay=delay,
                         controller_params=model.params)
    inputs = dict(plants)
    if cells.seed:
        inputs["seed"] = np.arange(n, dtype=np.uint32)
    v = runner(inputs)
    cap = v["captured"]
    return {"captured_fraction": float(cap.mean()), "n_plants": int(n),
            "median_t_capture": float(np.nanmedian(v["t_capture"])) if cap.any() else None,
            "median_peak_torque": float(np.median(v["peak_torque"][cap])) if cap.any() else None,
            "description": config.describe()}


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.cli import add_model_args, load_model_from_args
    from spong_mj.sweep import parse_vary

    parser = Parser(prog="python -m spong_mj.robustness", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    parser.add_argument("--vary", action="append", default=None, metavar="NAME=±PCT:N",
                        help="plant parameter values (repeatable; the plants are their product; default"
                             " m2=±10:3, lc2=±10:3, I2=±20:3)")
    parser.add_argument("--plant-set", action="append", default=[], metavar="NAME=VALUE",
                        help="a plant parameter different from the controller's model")
    parser.add_argument("--obs-noise", type=nonnegative_float, default=0.0, help="std of state measurement noise")
    parser.add_argument("--delay", type=int, default=0, help="measurement delay [steps]")
    parser.add_argument("--torque-limit", type=positive_float, default=math.inf)
    parser.add_argument("--feedback", choices=("continuous", "zoh"), default=None,
                        help="default continuous, zoh with noise or delay")
    parser.add_argument("--map", help="add the most robust cell of this robustness map")
    parser.add_argument("--engine", choices=("mjx", "analytic"), default="mjx")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--out", default="sweeps/robustness.json", help="JSON report (default sweeps/robustness.json)")
    add_model_args(parser)
    args = parser.parse_args(argv)
    from spong_mj.results import check_writable, provenance

    out = check_writable(args.out, (".json",))
    if args.delay < 0:
        raise InputError(f"--delay must be >= 0 steps, got {args.delay}")
    feedback = args.feedback or ("zoh" if (args.obs_noise or args.delay) else "continuous")
    varies = [parse_vary(v) for v in (args.vary or ["m2=±10:3", "lc2=±10:3", "I2=±20:3"])]
    model = load_model_from_args(args)
    base = model.params.replace(dict(parse_assignment(s) for s in args.plant_set))
    factors = {name: 1.0 + np.linspace(-pct, pct, n) / 100.0 for name, pct, n in varies}
    grid = grid_inputs(factors) if factors else {}
    plants = {name: grid[name] * getattr(base, name) for name in grid}
    for name, value in dict(parse_assignment(s) for s in args.plant_set).items():
        if name not in plants:
            plants[name] = np.full(len(next(iter(grid.values()))) if grid else 1, value)
    rule = SuccessRule()
    rows = []
    for label, law, gains in candidates(args.map):
        r = evaluate(model, law, gains, plants, duration=DURATIONS[law], feedback=feedback,
                     torque_limit=args.torque_limit, obs_noise=args.obs_noise, delay=args.delay,
                     engine=args.engine, dtype=args.dtype, rule=rule)
        rows.append({"candidate": label, "law": law, "gains": gains, **r})
        print(f"  {label}: {100 * r['captured_fraction']:.0f} % of {r['n_plants']} plants", flush=True)
    rows.sort(key=lambda r: -r["captured_fraction"])
    print(f"Plants: {', '.join(f'{n} x (1 ± {p:g} %), {k} values' for n, p, k in varies) or 'nominal'}"
          f"{'; ' + ', '.join(args.plant_set) if args.plant_set else ''}; obs noise {args.obs_noise:g},"
          f" delay {args.delay} steps, torque limit {args.torque_limit:g}, {feedback} feedback")
    print(table(["rank", "candidate", "plants captured", "median t_capture [s]", "median peak |tau| [N m]"],
                [[i + 1, r["candidate"], f"{100 * r['captured_fraction']:.0f} %",
                  "-" if r["median_t_capture"] is None else round(r["median_t_capture"], 2),
                  "-" if r["median_peak_torque"] is None else round(r["median_peak_torque"], 1)]
                 for i, r in enumerate(rows)]))
    print("(medians over the captured plants)")
    report = {"vary": [list(v) for v in varies], "plant_set": args.plant_set, "obs_noise": args.obs_noise,
              "delay": args.delay, "torque_limit": args.torque_limit, "feedback": feedback, "engine": args.engine,
              "dtype": args.dtype, "durations": DURATIONS, "rows": rows, **provenance()}
    from spong_mj.results import atomic_path

    with atomic_path(out) as tmp:
        tmp.write_text(json.dumps(report, indent=1, default=str))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.robustness", main))
