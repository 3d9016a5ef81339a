"""Gain tuning: CMA-ES over all of a law's gains, each generation evaluated as one batch.

`tune(controller, objective=..., ...)` searches the law's gains (`Law.gains`) inside their
declared ranges, or ranges the caller narrows (`ranges={"kp": (5, 60)}`), in a unit box
mapped to each gain linearly or log-scaled (where the Gain says `log` or the range spans a
decade or more).  A gain given a value (`fixed={"kd": 6}`) is not tuned.  A gain whose
declared range is unbounded is searched a decade either side of its default.

Objectives (`OBJECTIVES`): 'capture_rate', the share of a plant set captured (default plant
set: the robustness ranking's, m2 +-10 %, lc2 +-10 %, I2 +-20 %, 3 values each, 27 plants;
ties broken by the mean time to capture, which can never outweigh one plant); 'time', the mean
time to capture over the plant set, a plant not captured counting as the run's duration
(minimised); 'performance' and 'robustness', the leaderboard scores of `spong_mj.scoring`
(run by its own settings: the profile's duration, start, torque limit unless `torque_limit` is
given, zoh feedback and disturbances; `criteria` picks the robustness criteria).

Constraints: `torque_limit` [N m] is a hard limit of the physics (the supervisor clips the
torque in every mode); `max_time` [s] is a hard limit per rollout (a capture after it does not
count); `min_capture_rate` is a hard limit enforced by ranking: a candidate capturing a smaller
share of the plant set ranks below every candidate that meets it (loss PENALTY + shortfall), so
the winner meets it whenever any evaluated candidate did (`TuneResult.feasible`).

The optimizer: `cmaes` 0.13 (CyberAgent's CMA-ES, NumPy only, a few hundred lines, ask/tell);
evosax 0.3 runs CMA-ES inside JAX but pulls flax and optax for an optimizer whose own cost is
negligible here: every generation's cost is its rollouts, one `BatchRunner` batch of
population x plants cells.  Restarts are IPOP: when a run stops (cmaes' own criteria, or
`patience` generations without improvement) the next starts from a random mean with twice
the population, until the evaluation budget is spent.  Every random draw comes from
`seed` (a generation reseeds the sampler from (seed, restart, generation)), and the optimizer
continues each generation from its serialized state, so a run resumed from its checkpoint
(`out`, written atomically after every generation) is the same computation as an
uninterrupted one.  A checkpoint of a different configuration is refused unless `force`.
The command line is `python -m spong_mj.tune` (spong_mj.cli.tune).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import pickle
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from spong_mj.controllers import Capture, ControllerConfig
from spong_mj.errors import InputError
from spong_mj.laws import Law, describe_parameters, law_spec, resolve_law
from spong_mj.mapconfig import DEFAULT_X0, DTYPES, ENGINES, sweep_config
from spong_mj.metrics import SuccessRule
from spong_mj.robustness import DURATIONS, plant_set_values

OBJECTIVES = {
    "capture_rate": "share of the plant set captured (maximised)",
    "time": "mean time to capture over the plant set, uncaptured = the run's duration (minimised)",
    "performance": "the leaderboard's performance score (spong_mj.scoring; maximised)",
    "robustness": "the leaderboard's robustness score (spong_mj.scoring; maximised)",
}
DEFAULT_VARY = (("m2", 10.0, 3), ("lc2", 10.0, 3), ("I2", 20.0, 3))  # the robustness ranking's plant set
PENALTY = 1e6  # loss of a candidate that misses min_capture_rate, plus its shortfall
OPEN_BOUND = 1e-3  # an open declared bound used as a search bound is approached to this share of the range


@dataclasses.dataclass(frozen=True)
class Dim:
    """One tuned gain: its search range [lo, hi] and scale; u in [0, 1] is the optimizer's coordinate."""

    name: str
    lo: float
    hi: float
    log: bool

    def value(self, u):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        v = self.lo * (self.hi / self.lo) ** u if self.log else self.lo + u * (self.hi - self.lo)
        return np.clip(v, self.lo, self.hi)

    def unit(self, v):
        v = np.asarray(v, float)
        u = np.log(v / self.lo) / math.log(self.hi / self.lo) if self.log else (v - self.lo) / (self.hi - self.lo)
        return np.clip(u, 0.0, 1.0)


def search_space(law: Law, ranges: Mapping[str, tuple[float, float]] | None = None,
                 fixed: Mapping[str, Any] | None = None) -> tuple[Dim, ...]:
    """The tuned gains of `law` (those not in `fixed`) with their search ranges, checked."""
    ranges, fixed = dict(ranges or {}), dict(fixed or {})
    gains = {g.name: g for g in law.gains}
    for name in ranges:
        if name not in gains:
            raise InputError(f"--range {name}: not a gain of {law.name} ({describe_parameters(law)})")
        if name in fixed:
            raise InputError(f"--range {name}: {name} is fixed at {fixed[name]} (only gains without a value are tuned)")
    dims = []
    for g in law.gains:
        if g.name in fixed:
            continue
        if g.name in ranges:
            lo, hi = _given_range(g, _pair(g.name, ranges[g.name]))
        else:
            lo, hi = _default_range(g)
        dims.append(Dim(g.name, lo, hi, lo > 0 and (g.log or hi >= 10 * lo)))
    if not dims:
        raise InputError(f"nothing to tune: every gain of {law.name} has a value ({', '.join(gains)})")
    return tuple(dims)


def _given_range(g, pair) -> tuple[float, float]:
    lo, hi = pair
    text = f"--range {g.name}={lo:g}:{hi:g}"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"{text}: LO and HI must be finite")
    if lo >= hi:
        raise InputError(f"{text}: LO must be below HI")
    for v in (lo, hi):
        try:
            g.check(v)
        except InputError:
            raise InputError(f"{text}: {v:g} is outside the law's range for {g.name} ({g.allowed()})") from None
    return lo, hi


def _default_range(g) -> tuple[float, float]:
    """The declared range where finite; a decade either side of the default where a bound is infinite."""
    if math.isfinite(g.lo) and math.isfinite(g.hi):
        lo, hi = g.lo, g.hi
    elif g.default == 0:
        raise InputError(f"gain {g.name}: its declared range ({g.allowed()}) is unbounded and its default is 0:"
                         f" give --range {g.name}=LO:HI")
    else:
        lo, hi = sorted((g.default / 10, g.default * 10))
        lo, hi = max(lo, g.lo), min(hi, g.hi)
    if lo == g.lo and not g.closed_lo:
        lo += OPEN_BOUND * (hi - lo)
    return lo, hi


@dataclasses.dataclass(frozen=True, kw_only=True)
class TuneConfig:
    """What defines a tuning run (build it with `tune_config(...)`); see the module doc for the meaning.

    ranges: (name, lo, hi) search ranges given by the caller; fixed: (name, value) gains, settings and
    options of the law that are not tuned.  vary: (name, pct, n) plant variations (their product is
    the plant set), plant_set: (name, value) plant parameters.  duration: default the robustness
    ranking's for the law (spong_mj.robustness.DURATIONS), else 20 s.  population: the first restart's;
    sigma0: initial step in the unit box; patience: generations without improvement that end a restart.
    """

    controller: Any = "pfl1"
    objective: str = "capture_rate"
    ranges: tuple[tuple[str, float, float], ...] = ()
    fixed: tuple[tuple[str, Any], ...] = ()
    vary: tuple[tuple[str, float, int], ...] = DEFAULT_VARY
    plant_set: tuple[tuple[str, float], ...] = ()
    torque_limit: float = math.inf
    max_time: float = math.inf
    min_capture_rate: float = 0.0
    duration: float | None = None
    dt: float = 1e-3
    x0: tuple[float, float, float, float] = DEFAULT_X0
    capture: str = "30"
    feedback: str = "continuous"
    engine: str = "analytic"
    dtype: str = "float32"
    population: int = 16
    sigma0: float = 0.3
    patience: int = 20
    seed: int = 0
    profile: str = "spong"
    criteria: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        law = resolve_law(self.controller)
        object.__setattr__(self, "_law", law)
        if law.balance_only or not law.gains:
            raise InputError(f"{law.name} has no gains to tune")
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective {self.objective!r} unknown; allowed: {', '.join(OBJECTIVES)}")
        if self.duration is None:
            object.__setattr__(self, "duration", DURATIONS.get(law.name, 20.0))
        for name, allowed in (("engine", ENGINES), ("dtype", DTYPES)):
            if getattr(self, name) not in allowed:
                raise InputError(f"--{name} {getattr(self, name)!r}: allowed {', '.join(allowed)}")
        for name, low in (("population", 4), ("patience", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise InputError(f"--{name} must be a whole number >= {low}, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"--seed must be a whole number >= 0, got {self.seed!r}")
        if not (isinstance(self.sigma0, (int, float)) and 0 < self.sigma0 <= 1):
            raise InputError(f"--sigma0 must lie in (0, 1] (a share of the unit search box), got {self.sigma0!r}")
        if not (isinstance(self.max_time, (int, float)) and self.max_time > 0):  # nan fails too
            raise InputError(f"--max-time must be > 0 s (a capture takes time), got {self.max_time!r}")
        if not (isinstance(self.min_capture_rate, (int, float)) and 0 <= self.min_capture_rate <= 1):
            raise InputError(f"--min-capture-rate must lie in [0, 1] (a share of the plant set),"
                             f" got {self.min_capture_rate!r}")
        # the plant set, the run and the controller: checked (and vary, plant_set, x0 normalized) by the sweep's
        # one set of checks
        map_config = sweep_config(law, vary=self.vary, plant_set=self.plant_set, torque_limit=self.torque_limit,
                                  duration=self.duration, dt=self.dt, x0=self.x0, capture=self.capture,
                                  feedback=self.feedback, engine=self.engine, dtype=self.dtype)
        for name in ("vary", "plant_set", "x0"):
            object.__setattr__(self, name, getattr(map_config, name))
        self.controller_config()
        object.__setattr__(self, "_space", search_space(law, {n: (lo, hi) for n, lo, hi in self.ranges},
                                                          dict(self.fixed)))
        object.__setattr__(self, "_rule", map_config.rule())
        if self.objective in ("performance", "robustness"):
            from spong_mj.scoring import check_criteria

            object.__setattr__(self, "criteria", check_criteria(self.criteria))
        elif self.criteria is not None:
            raise InputError(f"--criteria chooses the robustness score's criteria; objective {self.objective!r}"
                             " runs the plant set")
        if math.isfinite(self.max_time) and self.max_time < self.dt:
            raise InputError(f"--max-time {self.max_time:g} s is shorter than one step (dt {self.dt:g} s)")

    @property
    def law(self) -> Law:
        return self._law

    @property
    def space(self) -> tuple[Dim, ...]:
        return self._space

    @property
    def rule(self) -> SuccessRule:
        return self._rule

    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.space)

    def controller_config(self, gains: Mapping[str, float] | None = None) -> ControllerConfig:
        return ControllerConfig(self.law, **dict(self.fixed), **dict(gains or {}), capture=Capture.parse(self.capture),
                                torque_limit=self.torque_limit, feedback=self.feedback)

    def needs_capture(self) -> bool:
        """Whether evaluations run the plant set (the capture objectives or a capture constraint)."""
        return self.objective in ("capture_rate", "time") or math.isfinite(self.max_time) or self.min_capture_rate > 0

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["controller"] = law_spec(self.law, self.controller)
        d["search"] = [dataclasses.asdict(dim) for dim in self.space]
        return json.loads(json.dumps(d, default=str))

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()


def _pair(name, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"--range {name}: expected LO:HI (two numbers), got {value!r}") from None
    return lo, hi


def tune_config(controller: "str | Law" = "pfl1", **options) -> TuneConfig:
    """A checked TuneConfig from keywords (those of `TuneConfig`; ranges NAME -> (LO, HI), fixed NAME ->
    value, vary NAME -> (PCT, N) or (NAME, PCT, N) triples, plant_set NAME -> value, x0 a sequence).
    None means the default."""
    options = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(set(options) - {f.name for f in dataclasses.fields(TuneConfig)})
    if unknown:
        raise InputError(f"unknown option {unknown[0]!r}; allowed: {', '.join(f.name for f in dataclasses.fields(TuneConfig))}")
    if "ranges" in options:
        if not isinstance(options["ranges"], Mapping):
            raise InputError(f"ranges: expected a mapping NAME -> (LO, HI), got {options['ranges']!r}")
        options["ranges"] = tuple((str(k), *_pair(k, v)) for k, v in options["ranges"].items())
    if "fixed" in options:
        if not isinstance(options["fixed"], Mapping):
            raise InputError(f"fixed: expected a mapping NAME -> value, got {options['fixed']!r}")
        options["fixed"] = tuple((str(k), v if isinstance(v, str) else float(v)) for k, v in options["fixed"].items())
    return TuneConfig(controller=controller, **options)


_RUNNERS: dict = {}  # the last few batch runners built, so repeated runs in a process compile once
_KEEP_RUNNERS = 4


def batch_runner(model, controller: ControllerConfig, names: tuple[str, ...], plants: tuple[str, ...], *,
                 duration: float, dt: float, x0, engine: str, dtype: str, rule: SuccessRule):
    """A BatchRunner over (gains `names`, plant parameters `plants`) cells, the controller keeping the model's
    parameters; the same arguments with a model of the same physics again give the same runner, whose
    compiled programs are reused (tune, its restarts at each population size, a resumed run, random_search)."""
    import jax

    from spong_mj.batch import BatchRunner, CellSpec

    key = (model.physics_sha256, model.params, model.torque_range, controller, names, plants, duration, dt,
           tuple(x0), engine, dtype, rule, jax.config.jax_enable_x64)
    if key not in _RUNNERS:
        while len(_RUNNERS) >= _KEEP_RUNNERS:
            _RUNNERS.pop(next(iter(_RUNNERS)))
        _RUNNERS[key] = BatchRunner(model, controller, CellSpec(gains=names, plant=plants), duration=duration, dt=dt,
                                    x0=x0, engine=engine, dtype=dtype, rule=rule, controller_params=model.params)
    return _RUNNERS[key]


class Evaluator:
    """The objective of a population (P, d) of gain settings: one batch of P x n_plants rollouts (and,
    for the scores, the batch of P score cards of `spong_mj.scoring.Scorer`)."""

    def __init__(self, config: TuneConfig, model):
        self.config, self.model = config, model
        self.plants = plant_set_values(model, config.vary, dict(config.plant_set))
        self.n_plants = len(next(iter(self.plants.values()))) if self.plants else 1
        self.runner = self.scorer = None
        if config.objective in ("performance", "robustness"):
            from spong_mj.scoring import Scorer

            self.scorer = Scorer(config.controller_config(), config.names(), profile=config.profile,
                                 criteria=config.criteria, engine=config.engine, model=model, seed=config.seed,
                                 dtype=config.dtype,
                                 torque_limit=config.torque_limit if math.isfinite(config.torque_limit) else None)
        if config.needs_capture():
            self.runner = batch_runner(model, config.controller_config(), config.names(), tuple(self.plants),
                                       duration=config.duration, dt=config.dt, x0=config.x0, engine=config.engine,
                                       dtype=config.dtype, rule=config.rule)

    def __call__(self, gains: np.ndarray) -> dict[str, np.ndarray]:
        """gains (P, d) in the order of config.names() -> value, loss (what the optimizer ranks, minimised),
        violation (shortfall of min_capture_rate, 0 when met), capture_rate, mean_time [s], peak_torque
        (median over the captured plants) [N m], each (P,) (NaN where the plant set did not run), and
        captured (P, n_plants) where it ran."""
        c, P, n = self.config, len(gains), self.n_plants
        out = {k: np.full(P, np.nan) for k in ("capture_rate", "mean_time", "peak_torque")}
        if self.runner is not None:
            inputs = {name: np.repeat(gains[:, i], n) for i, name in enumerate(c.names())}
            inputs.update({k: np.tile(v, P) for k, v in self.plants.items()})
            v = {k: a.reshape(P, n) for k, a in self.runner(inputs).items()}
            cap = v["captured"].astype(bool) & (v["t_capture"] <= c.max_time)
            t = np.where(cap, v["t_capture"], c.duration)
            out.update(captured=cap, capture_rate=cap.mean(1), mean_time=t.mean(1),
                       peak_torque=np.array([np.median(p[k]) if k.any() else np.nan
                                             for p, k in zip(v["peak_torque"], cap)]))
        if c.objective == "capture_rate":
            out["value"] = out["capture_rate"]
            loss = -out["capture_rate"] + out["mean_time"] / c.duration / n  # ties: faster first
        elif c.objective == "time":
            out["value"] = loss = out["mean_time"]
        else:
            scores = self.scorer({k: gains[:, i] for i, k in enumerate(c.names())})
            out["value"] = np.asarray(scores[c.objective], float)
            loss = -out["value"]
        out["violation"] = np.maximum(c.min_capture_rate - np.nan_to_num(out["capture_rate"], nan=1.0), 0.0) \
            if c.min_capture_rate > 0 else np.zeros(P)
        out["loss"] = np.where(out["violation"] > 0, PENALTY + out["violation"], loss)
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class TuneResult:
    """A tuning (or random search) run: the best gains (tuned and fixed) and their figures, the history.

    value: the objective's value of the best candidate (capture_rate a share, time [s], scores in
    [0, 1]); feasible: it meets min_capture_rate.  history: one record per generation (batch):
    restart, population size, evaluations so far, the candidates' gains, values and losses, best /
    median of the generation and best so far.  runs: CMA-ES runs (the first and its restarts).
    stop: why the run ended ('budget', 'restarts', 'generations').  verification: the winner re-run on MuJoCo C and MJX over the plant set.
    files: what was written (name -> path).
    """

    method: str
    config: TuneConfig
    gains: dict[str, float]
    value: float
    feasible: bool
    capture_rate: float
    mean_time: float
    peak_torque: float
    evaluations: int
    generations: int
    runs: int
    stop: str
    wall_s: float
    history: list[dict]
    verification: dict | None = None
    files: dict[str, str] = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("config", "history")}
        return _plain({**d, "config": self.config.as_dict(), "objective": self.config.objective})


def _plain(obj):
    """JSON-ready: NumPy to Python, NaN and inf to None."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.generic, float)):
        v = obj.item() if isinstance(obj, np.generic) else obj
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return obj


def _seed(config: TuneConfig, *keys: int) -> int:
    return int(np.random.SeedSequence([config.seed, *keys]).generate_state(1)[0])


def _optimizer(config: TuneConfig, restart: int):
    """The CMA-ES of a restart in the unit box: restart 0 from the law's defaults (where inside the box),
    later ones from a random mean with twice the previous population (IPOP)."""
    from cmaes import CMA

    d = len(config.space)
    if restart == 0:
        defaults = {g.name: g.default for g in config.law.gains}
        mean = np.array([float(dim.unit(defaults[dim.name])) if dim.lo <= defaults[dim.name] <= dim.hi else 0.5
                         for dim in config.space])
    else:
        mean = np.random.default_rng(_seed(config, restart)).uniform(0.0, 1.0, d)
    return CMA(mean=mean, sigma=config.sigma0, bounds=np.tile([0.0, 1.0], (d, 1)), seed=_seed(config, restart, 0),
               population_size=config.population * 2**restart)


def _record(config: TuneConfig, state: dict, units: np.ndarray, ev: dict, restart: int, gen: int) -> dict:
    gains = np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1)
    i = int(np.argmin(ev["loss"]))
    best = state.get("best")
    if best is None or ev["loss"][i] < best["loss"]:
        state["best"] = best = {"gains": dict(zip(config.names(), gains[i].tolist())), "loss": float(ev["loss"][i]),
                                **{k: float(ev[k][i]) for k in ("value", "violation", "capture_rate", "mean_time",
                                                               "peak_torque")},
                                "captured": ev["captured"][i].tolist() if "captured" in ev else None}
    return _plain({"restart": restart, "restart_generation": gen, "population": len(units),
                   "evaluations": state["evaluations"], "gains": gains.tolist(), "value": ev["value"].tolist(),
                   "loss": ev["loss"].tolist(), "best": float(ev["value"][i]),
                   "median": float(np.nanmedian(ev["value"])), "best_so_far": best["value"]})


def _manifest(config: TuneConfig, model) -> dict:
    import jax

    # a device's batch size can change float32 results in the last bits: resume on the same layout
    return {"fingerprint": config.fingerprint(), "physics_sha256": model.physics_sha256,
            "devices": len(jax.local_devices())}


def _load_checkpoint(path: Path, manifest: dict, force: bool) -> dict | None:
    if not path.exists():
        return None
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
        same = state.get("manifest") == manifest
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError, TypeError):
        state, same = None, False
    if same:
        return state
    if force:
        return None
    raise InputError(f"{path.parent} holds a tuning run of a different configuration (or model, or number of"
                     " devices), or an unreadable checkpoint; give --force to start over there, or another --out")


def _save_checkpoint(path: Path, state: dict) -> None:
    from spong_mj.results import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(state))


def _model(model):
    from spong_mj.model import AcrobotModel, load_model

    return model if isinstance(model, AcrobotModel) else load_model(model)


@contextlib.contextmanager
def _precision(dtype: str):
    """float64 under jax.enable_x64 (the global flag unchanged) and matrix products at full precision,
    as `gain_map` runs (MJX in float32 on GPUs: no TF32)."""
    import jax

    with jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext(), \
            jax.default_matmul_precision("highest"):
        yield


def _generation(config: TuneConfig, state: dict, opt, evaluator: Evaluator) -> dict:
    """One generation: ask (sampler reseeded from (seed, restart, generation)), evaluate as one batch, tell;
    a restart when cmaes stops or `patience` generations bring no improvement.  Updates `state` (the
    next optimizer serialized in it) and returns the generation's record."""
    opt.reseed_rng(_seed(config, state["restart"], opt.generation + 1))
    units = np.array([opt.ask() for _ in range(opt.population_size)])
    ev = evaluator(np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1))
    opt.tell(list(zip(units, ev["loss"].tolist())))
    state["evaluations"] += len(units)
    record = _record(config, state, units, ev, state["restart"], opt.generation)
    state["history"].append(record)
    if min(record["loss"]) < state["restart_best"] - 1e-12:
        state["restart_best"], state["stall"] = min(record["loss"]), 0
    else:
        state["stall"] += 1
    if opt.should_stop() or state["stall"] >= config.patience:
        state["restart"] += 1
        opt = _optimizer(config, state["restart"])
        state.update(stall=0, restart_best=math.inf)
    state["optimizer"] = pickle.dumps(opt)
    return record


def tune(controller: "str | Law | TuneConfig" = "pfl1", *, model=None, max_evaluations: int = 2000,
         max_generations: int | None = None, max_restarts: int = 8, out: str | Path | None = None,
         force: bool = False, verify: bool = True, map_path: str | Path | None = None,
         progress: Callable[[dict], None] | None = None, **options) -> TuneResult:
    """Tune a law's gains by CMA-ES with IPOP restarts (see the module doc); returns a `TuneResult`.

    controller: a law (name, 'module:NAME', `Law`) with the options of `tune_config` as keywords
    (objective, ranges, fixed, vary, plant_set, torque_limit, max_time, min_capture_rate, duration,
    engine, dtype, population, seed, ...), or a TuneConfig.  model: an AcrobotModel or an MJCF path
    (default: the packaged model).  The run stops before a generation that would exceed
    max_evaluations (gain settings evaluated; each runs the whole plant set), after max_generations
    generations in all (None: no limit) or when restart max_restarts has ended; none of these is part
    of the configuration, so a larger budget continues a finished run.  out: a folder for the
    checkpoint (after every generation), history.json, result.json, convergence.png and, with two
    tuned gains, population.png (over the gain map `map_path`, if given).  verify: re-run the winner
    on MuJoCo C and MJX over the plant set.  progress(record): after every generation.
    """
    config = controller if isinstance(controller, TuneConfig) else tune_config(controller, **options)
    if isinstance(controller, TuneConfig) and options:
        raise InputError(f"tune: give a TuneConfig or options, not both ({', '.join(options)})")
    checks = {"max_evaluations": (max_evaluations, config.population), "max_restarts": (max_restarts, 0)}
    if max_generations is not None:
        checks["max_generations"] = (max_generations, 1)
    for name, (v, low) in checks.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            why = " (one generation of the first population)" if name == "max_evaluations" else ""
            raise InputError(f"--{name.replace('_', '-')} must be a whole number >= {low}{why}, got {v!r}")
    model = _model(model)
    gain_map = _open_gain_map(map_path, config) if map_path is not None else None
    folder = Path(out) if out is not None else None
    if folder is not None and folder.exists() and not folder.is_dir():
        raise InputError(f"--out {folder} exists and is not a folder")
    manifest = _manifest(config, model)
    state = _load_checkpoint(folder / "checkpoint.pkl", manifest, force) if folder is not None else None
    state = state or {"manifest": manifest, "history": [], "restart": 0, "optimizer": pickle.dumps(_optimizer(config, 0)),
                      "evaluations": 0, "stall": 0, "restart_best": math.inf, "wall_s": 0.0}
    evaluator, stop = None, "budget"  # wall_s: time in generations (compile included), over all sessions
    with _precision(config.dtype):
        while True:
            opt = pickle.loads(state["optimizer"])  # each generation continues from the serialized state
            if max_generations is not None and len(state["history"]) >= max_generations:
                stop = "generations"
                break
            if state["restart"] > max_restarts:
                stop = "restarts"
                break
            if state["evaluations"] + opt.population_size > max_evaluations:
                break
            t_gen = time.perf_counter()
            evaluator = evaluator or Evaluator(config, model)
            record = _generation(config, state, opt, evaluator)
            state["wall_s"] += time.perf_counter() - t_gen
            if folder is not None:
                _save_checkpoint(folder / "checkpoint.pkl", state)
            if progress:
                progress({**record, "wall_s": state["wall_s"]})
        best = state["best"]  # max_evaluations >= the first population: a generation ran
        winner = _winner(config, best)
        verification = None
        if verify:
            cached = state.get("verification")
            verification = cached if cached and cached["gains"] == winner else verify_winner(config, model, winner,
                                                                                           best["captured"])
            state["verification"] = verification
            if folder is not None:
                _save_checkpoint(folder / "checkpoint.pkl", state)
    result = TuneResult(method="cma-es", config=config, gains=winner, value=best["value"],
                        feasible=best["violation"] == 0, capture_rate=best["capture_rate"], mean_time=best["mean_time"],
                        peak_torque=best["peak_torque"], evaluations=state["evaluations"],
                        generations=len(state["history"]), runs=state["history"][-1]["restart"] + 1, stop=stop,
                        wall_s=state["wall_s"],
                        history=state["history"], verification=verification)
    return write_outputs(result, folder, gain_map) if folder is not None else result


def _winner(config: TuneConfig, best: dict) -> dict[str, float]:
    """The best candidate's tuned gains with the fixed ones (numbers only), in the law's order."""
    values = {**{k: float(v) for k, v in config.fixed if k in config.law.number_names()}, **best["gains"]}
    return {k: values[k] for k in config.law.number_names() if k in values}


def random_search(controller: "str | Law | TuneConfig" = "pfl1", *, evaluations: int, model=None,
                  **options) -> TuneResult:
    """The baseline: `evaluations` gain settings drawn uniformly in the same (scaled) search box, seeded,
    in batches of the configuration's population, with the same objective and constraints as `tune`."""
    config = controller if isinstance(controller, TuneConfig) else tune_config(controller, **options)
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or evaluations < 1:
        raise InputError(f"evaluations must be a whole number >= 1, got {evaluations!r}")
    model = _model(model)
    rng = np.random.default_rng(_seed(config, 2**31))  # a stream of its own, apart from tune's restarts
    t0 = time.perf_counter()
    state = {"evaluations": 0, "history": []}
    with _precision(config.dtype):
        evaluator = Evaluator(config, model)
        for k in range(0, evaluations, config.population):
            units = rng.uniform(0.0, 1.0, (min(config.population, evaluations - k), len(config.space)))
            ev = evaluator(np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1))
            state["evaluations"] += len(units)
            state["history"].append(_record(config, state, units, ev, 0, len(state["history"]) + 1))
    best = state["best"]
    return TuneResult(method="random", config=config, gains=_winner(config, best),
                      value=best["value"], feasible=best["violation"] == 0, capture_rate=best["capture_rate"],
                      mean_time=best["mean_time"], peak_torque=best["peak_torque"], evaluations=state["evaluations"],
                      generations=len(state["history"]), runs=1, stop="budget", wall_s=time.perf_counter() - t0,
                      history=state["history"])


def verify_winner(config: TuneConfig, model, gains: Mapping[str, float], tuned: list | None = None) -> dict:
    """The winner over the plant set on MJX (one batch) and on MuJoCo C (one rollout per plant), both float64:
    per engine the share captured and the per-plant verdicts (a capture after max_time does not count),
    and how many plants agree with the tuning engine's verdicts `tuned` (where the plant set ran).

    MJX runs what the tuner ran, the controller keeping the nominal model on every plant.  spong_mj's
    MuJoCo C loop computes the PFL torque from the simulated plant's own mass matrix and bias forces
    (only K, S and the energy come from the nominal model), so it is the same controller on the nominal
    plant and a controller that knows the plant on the others: out['mujoco']['nominal_plant'] marks
    which plants are the nominal one."""
    from spong_mj.batch import BatchRunner, CellSpec
    from spong_mj.model import load_model
    from spong_mj.rollout import simulate

    controller = config.controller_config({k: v for k, v in gains.items() if k not in dict(config.fixed)})
    plants = plant_set_values(model, config.vary, dict(config.plant_set))
    n = len(next(iter(plants.values()))) if plants else 1
    out = {"gains": dict(gains), "n_plants": n, "tuning_engine": config.engine}
    t0 = time.perf_counter()
    c_verdicts = []
    for i in range(n):
        plant = load_model(model.source, {**model.params.as_dict(), **{k: float(v[i]) for k, v in plants.items()}})
        v = simulate(plant, controller, np.asarray(config.x0), config.duration, config.dt, engine="mujoco",
                     rule=config.rule, controller_params=model.params).verdict
        c_verdicts.append(bool(v.captured) and float(v.t_capture) <= config.max_time)
    nominal = [all(math.isclose(float(v[i]), getattr(model.params, k)) for k, v in plants.items()) for i in range(n)]
    out["mujoco"] = {"captured": c_verdicts, "nominal_plant": nominal, "wall_s": time.perf_counter() - t0,
                     "torque_from": "the simulated plant's own M and bias (K, S, energy: nominal model)"}
    t0 = time.perf_counter()
    with _precision("float64"):
        runner = BatchRunner(model, controller, CellSpec(gains=config.names(), plant=tuple(plants)),
                             duration=config.duration, dt=config.dt, x0=config.x0, engine="mjx", dtype="float64",
                             rule=config.rule, controller_params=model.params)
        v = runner({**{k: np.full(n, gains[k]) for k in config.names()}, **plants})
    out["mjx"] = {"captured": (v["captured"].astype(bool) & (v["t_capture"] <= config.max_time)).tolist(),
                  "wall_s": time.perf_counter() - t0}
    for engine in ("mujoco", "mjx"):
        cap = out[engine]["captured"]
        out[engine]["capture_rate"] = float(np.mean(cap))
        if tuned is not None:
            out[engine]["agree_with_tuning"] = int(sum(a == b for a, b in zip(cap, tuned)))
    return out


def _open_gain_map(path, config: TuneConfig):
    """A gain map over exactly the two tuned gains (other axes of one value): (x axis, y axis, value, label)."""
    from spong_mj.analysis import gain_axis_names
    from spong_mj.results import open_map

    if len(config.space) != 2:
        raise InputError(f"--map draws the population over a map of two gains; {len(config.space)} are tuned"
                         f" ({', '.join(config.names())})")
    ds = open_map(path)
    names = [n for n in gain_axis_names(ds) if ds[n].size > 1]
    law = resolve_law(ds.attrs.get("config", {}).get("controller", "pfl1")).name
    if law != config.law.name or names != list(config.names()):
        raise InputError(f"--map {path} maps {law} over {' x '.join(names) or 'no gain'}; the tuner varies"
                         f" {config.law.name} over {' x '.join(config.names())}")
    robust = "robust_fraction" in ds
    value = ds["robust_fraction"].values if robust else np.where(ds["captured"].values, ds["t_capture"].values, np.nan)
    value = value.reshape([ds[n].size for n in names] + [-1])[..., 0]
    return (ds[config.names()[1]].values, ds[config.names()[0]].values, value,
            "fraction of plants captured (map)" if robust else "time to capture [s] (map)")


def write_outputs(result: TuneResult, folder: Path, gain_map=None) -> TuneResult:
    """history.json, result.json, convergence.png and (two tuned gains) population.png in `folder`."""
    from spong_mj.results import atomic_path

    files = {"checkpoint": folder / "checkpoint.pkl", "history": folder / "history.json",
             "result": folder / "result.json", "convergence": plot_convergence(result, folder / "convergence.png")}
    if len(result.config.space) == 2:
        files["population"] = plot_population(result, folder / "population.png", gain_map)
    result = dataclasses.replace(result, files={k: str(v) for k, v in files.items()})
    for key, payload in (("history", {"config": result.config.as_dict(), "history": result.history}),
                         ("result", result.as_dict())):
        with atomic_path(files[key]) as tmp:
            tmp.write_text(json.dumps(_plain(payload), indent=1))
    return result


def _objective_label(config: TuneConfig) -> tuple[str, float]:
    return {"capture_rate": ("plants captured [%]", 100.0), "time": ("mean time to capture [s]", 1.0)}.get(
        config.objective, (f"{config.objective} score", 1.0))


def plot_convergence(result: TuneResult, path: Path) -> Path:
    """Best and median objective of each generation and the best so far, against evaluations."""
    from spong_mj.plots import Figure, pretty, save

    label, scale = _objective_label(result.config)
    h = result.history
    evals = [r["evaluations"] for r in h]
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.subplots()
    num = lambda key: [scale * (np.nan if r[key] is None else r[key]) for r in h]  # noqa: E731
    ax.plot(evals, num("median"), "-", color="0.6", label="median of the generation")
    ax.plot(evals, num("best"), "o", ms=3, color="#1f5fb4", label="best of the generation")
    ax.step(evals, num("best_so_far"), where="post", color="#c0392b", label="best so far")
    for a, b in zip(h, h[1:]):
        if b["restart"] != a["restart"]:
            ax.axvline(a["evaluations"], color="0.3", ls=":", lw=1)
    ax.set_xlabel("gain settings evaluated (dotted: restarts, population doubled)")
    ax.set_ylabel(label)
    ax.legend(fontsize=8)
    c = result.config
    limit = "no torque limit" if math.isinf(c.torque_limit) else f"|τ| ≤ {c.torque_limit:g} N m"
    ax.set_title(pretty(f"{c.law.title.format(**{**c.law.defaults(), **dict(c.fixed)})}: {c.objective}, {limit}; best "
                        + ", ".join(f"{k} {v:.4g}" for k, v in result.gains.items())), fontsize=9)
    return save(fig, path)


def plot_population(result: TuneResult, path: Path, gain_map=None) -> Path:
    """Every evaluated setting (grey), the final generation (coloured by value) and the best (star) in the
    plane of the two tuned gains, over the gain map where one is given."""
    from spong_mj.plots import Figure, colormap, edges, pretty, save

    c = result.config
    (ydim, xdim), h = c.space, result.history
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    if gain_map is not None:
        x, y, value, label = gain_map
        im = ax.pcolormesh(edges(x), edges(y), np.ma.masked_invalid(value), shading="flat",
                           cmap=colormap("viridis" if "fraction" in label else "viridis_r").with_extremes(bad="#d9d9d9"))
        fig.colorbar(im, ax=ax, label=label, shrink=0.85)
    every = np.array([g for r in h for g in r["gains"]])
    ax.plot(every[:, 1], every[:, 0], ".", ms=2, color="0.45", alpha=0.5, label="evaluated")
    last = np.array(h[-1]["gains"])
    if gain_map is None:  # the final generation coloured by its values; over a map, the map's colours say them
        label, scale = _objective_label(c)
        sc = ax.scatter(last[:, 1], last[:, 0], c=scale * np.asarray(h[-1]["value"], float), cmap="viridis", s=28,
                        edgecolors="k", linewidths=0.6, label="final generation", zorder=3)
        fig.colorbar(sc, ax=ax, label=label, shrink=0.85)
    else:
        ax.plot(last[:, 1], last[:, 0], "o", ms=5, mfc="white", mec="k", mew=0.7, label="final generation", zorder=3)
    ax.plot(result.gains[xdim.name], result.gains[ydim.name], "*", ms=16, mfc="#ffd84d", mec="k", label="best", zorder=4)
    for dim, axis in ((xdim, "x"), (ydim, "y")):
        getattr(ax, f"set_{axis}lim")(dim.lo, dim.hi)
        getattr(ax, f"set_{axis}label")(dim.name + (" (log scale)" if dim.log else ""))
        if dim.log:
            getattr(ax, f"set_{axis}scale")("log")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, frameon=False)
    ax.set_title(pretty(f"{c.law.name}: {c.objective}, {result.evaluations} settings evaluated"), fontsize=9)
    return save(fig, path)


if __name__ == "__main__":
    from spong_mj.cli import run
    from spong_mj.cli.tune import main

    raise SystemExit(run("spong_mj.tune", main))
