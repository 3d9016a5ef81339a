"""Robustness ranking: gain sets ranked by the share of perturbed plants they capture.

`rank(model, plants, ...)` runs every candidate (the paper's Sigma1 gains, the
documented defaults, the most robust cell of a robustness map, and laws of the
caller's own) against the same plants, the controller keeping the nominal model.
The command line is `python -m spong_mj.robustness` (spong_mj.cli.robustness).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from spong_mj.control.disturbances import check_sampled, delay_steps, observation_disturbances
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import FEEDBACK, TORQUE_LIMIT_OPTION, ControllerConfig
from spong_mj.core.checks import real_or_same
from spong_mj.core.deprecation import keyword_only
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, check_keywords, declare
from spong_mj.core.records import Record
from spong_mj.engines.batch import BatchRunner, CellSpec, cell_values
from spong_mj.engines.simulation import check_law_for
from spong_mj.model.params import MODEL_OPTION, PLANT_SET_OPTION, SET_OPTION
from spong_mj.studies._keywords import DTYPE, ENGINE, FORCE

DURATIONS = {"pfl1": 20.0, "pfl2": 60.0, "energy": 20.0}
DT = 1e-3  # the rankings' RK4 step [s]
CONTROLLER_DURATION = 20.0  # [s] per rollout of a candidate given as controller=
DEFAULT_VARY = (("m2", 10.0, 3), ("lc2", 10.0, 3), ("I2", 20.0, 3))  # the ranking's plant set: m2, lc2 ±10 %, I2 ±20 %


def candidates(map_path: str | None) -> list[tuple[str, str, dict]]:
    """(label, law, gains) to rank."""
    out = [("paper Sigma1 (16, 8)", "pfl1", {"kp": 16.0, "kd": 8.0}),
           ("paper Sigma1 (20, 8)", "pfl1", {"kp": 20.0, "kd": 8.0}),
           ("Sigma1 default", "pfl1", {}), ("Sigma2 default", "pfl2", {}), ("energy default", "energy", {})]
    if map_path:
        from spong_mj.maps.analysis import gain_axis_names
        from spong_mj.maps.files import open_map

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


def plants_captured(model, law, gains: dict, plants: dict[str, np.ndarray], *, duration: float, feedback: str,
             torque_limit: float, obs_noise: float, delay: float, engine: str, dtype: str, rule: SuccessRule) -> dict:
    """Verdicts of one gain set over all plants (plants[name]: that parameter's value for each plant); delay [s]."""
    if not plants:
        raise InputError("plant_set and vary are both empty: no plant parameters to vary", options=("plant_set", "vary"))
    config = ControllerConfig.for_law(law, **gains, feedback=feedback, torque_limit=torque_limit)
    n = len(next(iter(plants.values())))
    cells = CellSpec(plant=tuple(plants), seed=obs_noise > 0)
    runner = BatchRunner(model, config, cells, duration=duration, dt=DT, x0=(-math.pi / 2 + 0.1, 0.0, 0.0, 0.0),
                         engine=engine, dtype=dtype, rule=rule, disturbances=observation_disturbances(obs_noise, delay),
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
         feedback: str = "continuous", torque_limit: float = math.inf, obs_noise: float = 0.0, delay: float = 0.0,
         engine: str = "mjx", dtype: str = "float32", rule: SuccessRule = SuccessRule(), duration: float = 20.0,
         progress: Callable[[str, dict], None] | None = None) -> list[dict]:
    """The candidates (paper gains, documented defaults, the most robust cell of `map_path`, and `extra`:
    (label, law, gains) triples, a law being a name, 'module:NAME' or a `Law`) ranked by the share of
    `plants` they capture; each row: candidate, law, gains and `plants_captured`'s figures.  duration [s]:
    per rollout for laws without a duration of their own in DURATIONS."""
    rows = []
    for label, law, gains in [*candidates(map_path), *extra]:
        name = law if isinstance(law, str) else law.name
        r = plants_captured(model, law, gains, plants, duration=DURATIONS.get(name, duration), feedback=feedback,
                     torque_limit=torque_limit, obs_noise=obs_noise, delay=delay, engine=engine, dtype=dtype,
                     rule=rule)
        rows.append(RankedCandidate(candidate=label, law=name, gains=gains, **r))
        if progress:
            progress(label, r)
    rows.sort(key=lambda r: -r.captured_fraction)
    return rows


@dataclasses.dataclass(frozen=True)
class RankedCandidate(Record):
    """One candidate of a ranking: its label, law and gains; the share of the plants it captured (of
    n_plants), the medians over the captured plants of t_capture [s] and peak |tau| [N m] (None: none
    captured), and its controller described."""

    candidate: str
    law: str
    gains: dict
    captured_fraction: float
    n_plants: int
    median_t_capture: float | None
    median_peak_torque: float | None
    description: str


ROBUSTNESS_ALIASES = {"map_path": "map"}  # the names of earlier versions (rank's)


def _plants(who: str, plants: Mapping) -> dict[str, np.ndarray]:
    """The plants given directly, checked: plant parameters, each one finite value > 0 per plant, as many for
    every parameter."""
    from spong_mj.model.params import PLANT_AXES

    out = {}
    for name, values in plants.items():
        if name not in PLANT_AXES:
            raise InputError(f"{who}: plants {name!r} is not a plant parameter; allowed: {', '.join(PLANT_AXES)}")
        try:
            array = np.asarray(values, float)
        except (TypeError, ValueError):
            raise InputError(f"{who}: plants {name}: expected numbers, one per plant, got {values!r}") from None
        if array.ndim != 1 or array.size == 0 or not (np.isfinite(array).all() and (array > 0).all()):
            raise InputError(f"{who}: plants {name}: expected a non-empty 1-D sequence of finite values > 0,"
                             f" got {values!r}")
        out[name] = array
    sizes = {len(v) for v in out.values()}
    if len(sizes) > 1:
        raise InputError(f"{who}: plants: every parameter needs one value per plant, got lengths"
                         f" {', '.join(f'{k} {len(v)}' for k, v in out.items())}")
    return out


@keyword_only("model", "plants")
@declare(
    model=MODEL_OPTION, set=SET_OPTION,
    vary=Option("plant parameter values (repeatable; the plants are their product)", kind="variations",
                metavar="NAME=±PCT:N", default_text=", ".join(f"{n}=±{p:g}:{k}" for n, p, k in DEFAULT_VARY)),
    plant_set=PLANT_SET_OPTION,
    obs_noise=Option("std of state measurement noise", unit="rad, rad/s", minimum=0),
    delay=Option("measurement delay, a whole number of 1 ms steps", unit="s", minimum=0),
    torque_limit=TORQUE_LIMIT_OPTION,
    feedback=Option("continuous or zoh", kind="choice", choices=FEEDBACK, optional=True,
                    default_text="continuous, zoh with noise or delay"),
    map=Option("add the most robust cell of this robustness map", kind="text"),
    controller=Option("add a candidate: a law (built-in name or MODULE:NAME, a law of your own) with --gain values",
                      kind="text", metavar="LAW"),
    gain=Option("a gain of --controller's law (repeatable)", kind="text", repeat=True, metavar="NAME=VALUE",
                default_text="the law's documented values"),
    duration=Option("per rollout of --controller's candidate", unit="s", minimum=0, strict=True, optional=True,
                    default_text=f"{CONTROLLER_DURATION:g}"),
    out=Option("JSON report", kind="text"),
    force=FORCE,
    engine=ENGINE, dtype=DTYPE,
)
def rank_robustness(*, model=None, plants: Mapping[str, Sequence[float]] | None = None, vary=None,
                    plant_set: Mapping[str, float] | None = None, obs_noise: float = 0.0, delay: float = 0.0,
                    torque_limit: float = math.inf, feedback: str | None = None, map: str | Path | None = None,
                    controller=None, gain: Mapping[str, Any] | None = None, duration: float | None = None,
                    out: str | Path | None = None, force: bool = False, engine: str = "mjx", dtype: str = "float32",
                    set: Mapping[str, float] | None = None, extra: Sequence[tuple] = (),
                    rule: SuccessRule = SuccessRule(), progress: Callable[[str, dict], None] | None = None,
                    log: Callable[[str], None] | None = None, **old) -> list["RankedCandidate"]:
    """Gain sets ranked by the share of perturbed plants they capture, as `python -m spong_mj.robustness`
    ranks them; keywords: its long options with '_' for '-', and its defaults.

    model: an AcrobotModel, an MJCF path or None (the packaged model), with `set` (NAME -> value).
    vary: the plants, the product of variations of the simulated plant's parameters around the model's:
    (NAME, PCT, N) triples or NAME -> (PCT, N), N values of 1 + linspace(-PCT, PCT, N) / 100 (default
    DEFAULT_VARY: m2, lc2 +-10 %, I2 +-20 %, 3 values each); plant_set: plant parameters NAME -> value
    that differ from the controller's model in every plant; plants: the plants directly instead, NAME ->
    one value per plant.  obs_noise: std of the state measurement noise; delay [s] (whole 1 ms steps); torque_limit
    [N m]; feedback 'continuous' or 'zoh' (default continuous, zoh with noise or delay).  map: a
    robustness map whose most robust cell is a candidate.  controller: a law (name, 'module:NAME' or
    `Law`) added as a candidate with `gain` (NAME -> value; default its documented gains), run for
    `duration` [s] (default CONTROLLER_DURATION, 20 s; the built-in candidates: DURATIONS); extra: more (label, law, gains) candidates.  out:
    also write the command's JSON report (an existing one refused before any work unless force).  engine
    'mjx' or 'analytic', dtype 'float32' or 'float64' (float64 under jax.enable_x64, the global flag
    unchanged).  progress(label, row): after each candidate; log(text): a line before the work.

    Returns the candidates as `RankedCandidate`s, best first (the JSON report's rows: their as_dict()).  rank_robustness(model, plants, map_path=...) of earlier versions
    still works (the positional model, plants and map_path= each with a DeprecationWarning)."""
    import contextlib

    import jax

    from spong_mj.core.files import check_writable
    from spong_mj.studies._keywords import keyword_names, renamed, study_model

    who = "rank_robustness"
    given = renamed(who, {"map": map}, old, ROBUSTNESS_ALIASES, keyword_names(rank_robustness))
    map_path = given["map"]
    if duration is not None and controller is None:
        raise InputError("duration is the run of controller's candidate: give controller too",
                         options=("duration", "controller"), context=who)
    checked = check_keywords(rank_robustness, who, obs_noise=obs_noise, delay=delay, torque_limit=torque_limit,
                             duration=CONTROLLER_DURATION if duration is None else duration, engine=engine,
                             dtype=dtype, feedback=feedback)
    obs_noise, delay, torque_limit, duration = (float(checked[k]) for k in ("obs_noise", "delay", "torque_limit",
                                                                           "duration"))
    feedback = checked["feedback"]
    delay_steps(delay, DT)  # refused here unless whole steps
    feedback = feedback if feedback is not None else ("zoh" if (obs_noise or delay) else "continuous")
    check_sampled(obs_noise, delay, feedback)
    if not isinstance(rule, SuccessRule):
        raise InputError(f"{who}: rule must be a SuccessRule, got {rule!r}")
    candidates_extra = list(extra)
    if controller is not None:
        from spong_mj.control.laws import resolve_law

        law = resolve_law(controller)
        check_law_for(law, (engine,))
        if gain is not None and not isinstance(gain, Mapping):
            raise InputError(f"{who}: gain must be a mapping NAME -> value (the gains of controller), got {gain!r}")
        gains = {k: (v if isinstance(v, str) else real_or_same(v)) for k, v in (gain or {}).items()}
        ControllerConfig(law, **gains)  # a gain the law does not have, or out of range: refused here
        shown = ", ".join(f"{k} {v}" if isinstance(v, str) else f"{k} {v:g}" for k, v in gains.items())
        label = f"{law.name} ({shown or 'documented gains'})"
        candidates_extra.append((label, law, gains))
    elif gain:
        raise InputError(f"{who}: gain gives the gains of controller's candidate: give controller too")
    out = check_writable(out, (".json",)) if out is not None else None
    if out is not None and out.exists() and not force:
        raise InputError(f"out {out} exists: choose another out, or give force=True to overwrite it",
                         options=("out", "out", "force"), context=who)
    nominal = study_model(who, model, set)
    if plants is not None:
        if vary is not None or plant_set:
            raise InputError(f"{who}: give the plants or vary / plant_set, not both")
        if not isinstance(plants, Mapping):
            raise InputError(f"{who}: plants must be a mapping NAME -> one value per plant, got {plants!r}")
        plants = _plants(who, plants)
        varies = None
    else:
        from spong_mj.maps.config import _variations

        varies = list(DEFAULT_VARY) if vary is None else list(_variations(vary))
        if plant_set is not None and not isinstance(plant_set, Mapping):
            raise InputError(f"{who}: plant_set must be a mapping NAME -> value, got {plant_set!r}")
        plants = plant_set_values(nominal, varies, {k: float(real_or_same(v)) for k, v in (plant_set or {}).items()})
    if map_path is not None:
        candidates(str(map_path))  # a map that cannot be read, or is no robustness map, refused before the work
    if log:
        n_plants = len(next(iter(plants.values()))) if plants else 1
        log(f"ranking the candidates over {n_plants} plant(s), one compiled batch each (seconds each) ...")
    x64 = jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext()
    with x64:
        rows = rank(nominal, plants, map_path=None if map_path is None else str(map_path), extra=candidates_extra,
                    feedback=feedback, torque_limit=torque_limit, obs_noise=obs_noise, delay=delay, engine=engine,
                    dtype=dtype, rule=rule, duration=duration, progress=progress)
    if out is not None:
        import json

        from spong_mj.core.files import atomic_path
        from spong_mj.maps.files import provenance

        report = {"vary": None if varies is None else [list(v) for v in varies],
                  "plant_set": [f"{k}={v:g}" for k, v in (plant_set or {}).items()], "obs_noise": obs_noise,
                  "delay": delay, "torque_limit": torque_limit, "feedback": feedback, "engine": engine, "dtype": dtype,
                  "durations": DURATIONS, "rows": [r.as_dict() for r in rows], **provenance()}
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(report, indent=1, default=str))
    return rows
