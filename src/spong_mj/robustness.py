"""Robustness ranking: gain sets ranked by the share of perturbed plants they capture.

`rank(model, plants, ...)` runs every candidate (the paper's Sigma1 gains, the
documented defaults, the most robust cell of a robustness map, and laws of the
caller's own) against the same plants, the controller keeping the nominal model.
The command line is `python -m spong_mj.robustness` (spong_mj.cli.robustness).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from spong_mj.batch import BatchRunner, CellSpec, cell_values
from spong_mj.controllers import ControllerConfig
from spong_mj.errors import InputError
from spong_mj.metrics import SuccessRule

DURATIONS = {"pfl1": 20.0, "pfl2": 60.0, "energy": 20.0}
DEFAULT_VARY = (("m2", 10.0, 3), ("lc2", 10.0, 3), ("I2", 20.0, 3))  # the ranking's plant set: m2, lc2 ±10 %, I2 ±20 %


def candidates(map_path: str | None) -> list[tuple[str, str, dict]]:
    """(label, law, gains) to rank."""
    out = [("paper Sigma1 (16, 8)", "pfl1", {"kp": 16.0, "kd": 8.0}),
           ("paper Sigma1 (20, 8)", "pfl1", {"kp": 20.0, "kd": 8.0}),
           ("Sigma1 default", "pfl1", {}), ("Sigma2 default", "pfl2", {}), ("energy default", "energy", {})]
    if map_path:
        from spong_mj.analysis import gain_axis_names
        from spong_mj.results import open_map

        ds = open_map(map_path)
        if "robust_fraction" not in ds:
            raise InputError(f"{map_path} is not a robustness map (run the sweep with --vary or --obs-noise)")
        frac = ds["robust_fraction"].values
        idx = np.unravel_index(np.argmax(frac), frac.shape)
        gains = {n: float(ds[n].values[i]) for n, i in zip(gain_axis_names(ds), idx)}
        law = ds.attrs["config"]["controller"]
        label = f"most robust of {Path(map_path).name} ({', '.join(f'{k} {v:.3g}' for k, v in gains.items())})"
        out.append((label, law, {k: v for k, v in gains.items() if k != "rho"}))
    return out


def evaluate(model, law, gains: dict, plants: dict[str, np.ndarray], *, duration: float, feedback: str,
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


def plant_set_values(model, vary: Sequence[tuple[str, float, int]], plant_set: dict[str, float]) -> dict[str, np.ndarray]:
    """The plants of a ranking: the product of the variations (name, pct, n) around the model's
    parameters with plant_set applied; {name: one value per plant}."""
    base = model.params.replace(plant_set)
    factors = {name: 1.0 + np.linspace(-pct, pct, n) / 100.0 for name, pct, n in vary}
    n_plants = int(np.prod([len(f) for f in factors.values()])) if factors else 1
    grid = cell_values(factors, 0, n_plants) if factors else {}
    plants = {name: grid[name] * getattr(base, name) for name in grid}
    for name, value in plant_set.items():
        plants.setdefault(name, np.full(n_plants, value))
    return plants


def rank(model, plants: dict[str, np.ndarray], *, map_path: str | None = None, extra: Sequence[tuple] = (),
         feedback: str = "continuous", torque_limit: float = math.inf, obs_noise: float = 0.0, delay: int = 0,
         engine: str = "mjx", dtype: str = "float32", rule: SuccessRule = SuccessRule(), duration: float = 20.0,
         progress: Callable[[str, dict], None] | None = None) -> list[dict]:
    """The candidates (paper gains, documented defaults, the most robust cell of `map_path`, and `extra`:
    (label, law, gains) triples, a law being a name, 'module:NAME' or a `Law`) ranked by the share of
    `plants` they capture; each row: candidate, law, gains and `evaluate`'s figures.  duration [s]:
    per rollout for laws without a duration of their own in DURATIONS."""
    rows = []
    for label, law, gains in [*candidates(map_path), *extra]:
        name = law if isinstance(law, str) else law.name
        r = evaluate(model, law, gains, plants, duration=DURATIONS.get(name, duration), feedback=feedback,
                     torque_limit=torque_limit, obs_noise=obs_noise, delay=delay, engine=engine, dtype=dtype,
                     rule=rule)
        rows.append({"candidate": label, "law": name, "gains": gains, **r})
        if progress:
            progress(label, r)
    rows.sort(key=lambda r: -r["captured_fraction"])
    return rows

if __name__ == "__main__":
    from spong_mj.cli import run
    from spong_mj.cli.robustness import main

    raise SystemExit(run("spong_mj.robustness", main))
