"""The basin of attraction of the LQR balance controller, sampled (`python -m spong_mj.basin`).

Batch rollouts of the LQR alone (eq. 28) from initial states around upright:
(a) 2-D slices (e.g. q1 x q2 at zero rates, q1 x dq1) as heatmaps; (b) the basin's
volume inside a sampling box, with a 95 % confidence interval, from states drawn
uniformly in the box; (c) the largest sublevel set {x~'Sx~ < rho*} that holds no
failed sample, from states drawn in random directions at log-uniform levels of
x~'Sx~ (the box alone would leave most of a sublevel set unprobed), compared with
the capture level the supervisor uses; optionally (d) how the capture rate of a
Sigma1 gain map changes with that level (--rho-sweep).  A state is 'captured' by
the same rule as the sweeps (spong_mj.control.metrics.SuccessRule).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import ControllerConfig, compile_controller

STATE_NAMES = ("q1", "q2", "dq1", "dq2")  # deviations from upright: q1 - pi/2, q2, dq1, dq2
UPRIGHT = np.array([math.pi / 2, 0.0, 0.0, 0.0])
DEFAULT_BOX = {"q1": 0.3, "q2": 0.6, "dq1": 1.5, "dq2": 3.0}
DEFAULT_SLICES = ("q1,q2", "q1,dq1", "q2,dq2")
BYTES_PER_STATE = 200  # one sampled state: its deviation (and the copies made drawing it), verdict, saved copy


def check_sample_counts(*, grid: int = 0, n_slices: int = 0, **counts: int) -> None:
    """Refuse up front states that cannot fit in memory: the grid x grid points of n_slices slices,
    and counts by option name (samples=..., level_samples=..., check=...); the message names the limit."""
    from spong_mj.core.files import check_memory

    check_memory(f"--grid {grid:,} ({n_slices} slice(s) of {grid:,} x {grid:,} states)", n_slices * grid**2,
                 BYTES_PER_STATE, lambda m: f"at most --grid {math.isqrt(m // max(n_slices, 1))} here")
    for name, n in counts.items():
        flag = "--" + name.replace("_", "-")
        check_memory(f"{flag} {n:,}", n, BYTES_PER_STATE, lambda m: f"at most {flag} {m:,} here")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def ellipsoid_volume(S: np.ndarray, rho: float) -> float:
    """Volume of {e : e'Se < rho} in R^4: (pi^2 / 2) rho^2 / sqrt(det S)."""
    return (math.pi**2 / 2) * rho**2 / math.sqrt(np.linalg.det(S))


def largest_clean_level(levels: np.ndarray, captured: np.ndarray) -> float:
    """rho* = the smallest x~'Sx~ among failed samples: every sample below it was captured."""
    failed = levels[~captured]
    return float(failed.min()) if failed.size else float(levels.max())


@dataclasses.dataclass(frozen=True)
class BasinResult:
    slices: dict  # "a,b" -> {"a": values, "b": values, "captured": (na, nb) bool}
    samples: np.ndarray  # (n, 4) deviations from upright, uniform in the box
    captured: np.ndarray  # (n,)
    level_samples: np.ndarray  # (m, 4) deviations in random directions at log-uniform levels
    level_captured: np.ndarray  # (m,)
    levels: np.ndarray  # (m,) their x~'Sx~
    box: dict
    rho_star: float
    S: np.ndarray
    meta: dict
    capture_level: float = 30.0  # the supervisor's capture level compared with rho* (basin_of_attraction)
    check: dict | None = None  # {'n', 'captured_fraction'}: fresh states inside rho* re-checked
    rho_sweep: dict | None = None  # {'rho', 'capture_rate', 'map'}: Sigma1's capture rate per capture level
    files: tuple = ()  # what basin_of_attraction(out=...) wrote

    @property
    def box_volume(self) -> float:
        return float(np.prod([2 * self.box[n] for n in STATE_NAMES]))

    def volume_estimate(self) -> tuple[float, float, float]:
        """(volume, low, high) of the basin inside the box, 95 % Wilson interval."""
        k, n = int(self.captured.sum()), len(self.captured)
        lo, hi = wilson_interval(k, n)
        v = self.box_volume
        return v * k / n, v * lo, v * hi


def states_at_levels(S: np.ndarray, levels: np.ndarray, rng) -> np.ndarray:
    """Deviations e in uniformly random directions with e'Se = levels."""
    u = rng.normal(size=(len(levels), 4))
    L = np.linalg.cholesky(S)  # S = L L', so e = L'^-1 u has e'Se = |u|^2
    e = np.linalg.solve(L.T, (u / np.linalg.norm(u, axis=1, keepdims=True)).T).T
    return e * np.sqrt(levels)[:, None]


def compute_basin(model, *, box: dict, slices: Sequence[tuple[str, str]], grid: int, samples: int,
                  level_samples: int, level_range: tuple[float, float], seed: int, duration: float,
                  torque_limit: float, engine: str, dtype: str, rule: SuccessRule, chunk: int = 4096) -> BasinResult:
    from spong_mj.engines.batch import BatchRunner, CellSpec

    check_sample_counts(grid=grid, n_slices=len(slices), samples=samples, level_samples=level_samples)
    config = ControllerConfig.for_law("lqr", torque_limit=torque_limit)
    runner = BatchRunner(model, config, CellSpec(x0=True), duration=duration, engine=engine, dtype=dtype, rule=rule)
    _, _, nominal = compile_controller(config, model.params, model.torque_range)
    S = np.asarray(nominal.S)

    def run_states(deviations: np.ndarray) -> np.ndarray:
        out = []
        for lo in range(0, len(deviations), chunk):
            part = deviations[lo:lo + chunk]
            out.append(runner({"x0": UPRIGHT + part})["captured"])
        return np.concatenate(out).astype(bool)

    slice_results = {}
    for a, b in slices:
        va = np.linspace(-box[a], box[a], grid)
        vb = np.linspace(-box[b], box[b], grid)
        A, B = np.meshgrid(va, vb, indexing="ij")
        dev = np.zeros((A.size, 4))
        dev[:, STATE_NAMES.index(a)] = A.ravel()
        dev[:, STATE_NAMES.index(b)] = B.ravel()
        slice_results[f"{a},{b}"] = {a: va, b: vb, "captured": run_states(dev).reshape(A.shape)}
    rng = np.random.default_rng(seed)
    half = np.array([box[n] for n in STATE_NAMES])
    dev = rng.uniform(-1.0, 1.0, (samples, 4)) * half
    captured = run_states(dev)
    lo, hi = level_range
    levels = np.exp(rng.uniform(math.log(lo), math.log(hi), level_samples))
    level_dev = states_at_levels(S, levels, rng)
    level_captured = run_states(level_dev)
    rho_star = largest_clean_level(levels, level_captured)
    meta = {
        "controller": config.as_dict(), "duration": duration, "dt": 1e-3, "engine": engine, "dtype": dtype,
        "success_rule": dataclasses.asdict(rule), "box": box, "grid": grid, "samples": samples,
        "level_samples": level_samples, "level_range": list(level_range), "seed": seed,
        "params": model.params.as_dict(), "model_sha256": model.sha256, "K": np.asarray(nominal.K).tolist(),
    }
    return BasinResult(slice_results, dev, captured, level_dev, level_captured, levels, box, rho_star, S, meta)


def check_sublevel(model, result: BasinResult, n: int, *, duration: float, engine: str, dtype: str,
                   rule: SuccessRule, seed: int = 1) -> float:
    """Fraction captured of n fresh states drawn uniformly inside {x~'Sx~ < rho*} (an independent check)."""
    from spong_mj.engines.batch import BatchRunner, CellSpec

    check_sample_counts(check=n)
    rng = np.random.default_rng(seed)
    # uniform in the ellipsoid: |u| = r with r^4 uniform in the 4-ball, so e'Se = rho* r^2
    levels = result.rho_star * rng.uniform(size=n) ** 0.5
    dev = states_at_levels(result.S, levels, rng)
    config = ControllerConfig.for_law("lqr", torque_limit=result.meta["controller"]["torque_limit"])
    runner = BatchRunner(model, config, CellSpec(x0=True), duration=duration, engine=engine, dtype=dtype, rule=rule)
    return float(runner({"x0": UPRIGHT + dev})["captured"].mean())


def rho_sweep_rates(rhos: Sequence[float], engine: str, dtype: str, kp: Sequence[float], kd: Sequence[float],
                    duration: float, out: Path | None = None, log=None):
    """Capture rate of a Sigma1 (kp x kd) map for each capture level rho (one batch over kp x kd x rho);
    returns (rho, rate, map Dataset); the map is written to `out` if given."""
    from spong_mj.maps.gain_map import gain_map

    ds = gain_map("pfl1", kp=kp, kd=kd, rho=list(rhos), duration=duration, engine=engine, dtype=dtype, out=out,
                  log=log, compile_cache=False)  # the caller's cache setting stands
    rate = ds["captured"].values.reshape(-1, ds["rho"].size).mean(0)
    return ds["rho"].values, rate, ds


rho_sweep = rho_sweep_rates  # the command's name (spong_mj.cli.basin); basin_of_attraction takes rho_sweep= levels
