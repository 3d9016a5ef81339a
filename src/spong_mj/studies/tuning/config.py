"""What a tuning run is: the search space of a law's gains (`search_space`, `Dim`) and `TuneConfig`
(every check in one place; `tune_config(...)` from keywords).  See `spong_mj.studies.tuning.search`."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any, Mapping

import numpy as np

from spong_mj.control.laws import Law, describe_parameters, law_spec, resolve_law
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import FEEDBACK, RELEASE_OPTION, Capture, ControllerConfig
from spong_mj.core.errors import InputError
from spong_mj.core.files import check_memory
from spong_mj.core.options import check_declared, declared, option, option_spec
from spong_mj.engines.simulation import check_law_for
from spong_mj.maps.config import DEFAULT_X0, DTYPES, sweep_config
from spong_mj.maps.gain_map import BYTES_PER_CELL
from spong_mj.studies.robustness import DEFAULT_VARY, DURATIONS
from spong_mj.studies.scores.scoring import Scorer

OBJECTIVES = {
    "capture_rate": "share of the plant set captured (maximised)",
    "time": "mean time to capture over the plant set, uncaptured = the run's duration (minimised)",
    "performance": "the leaderboard's performance score (spong_mj.studies.scores.scoring; maximised)",
    "robustness": "the leaderboard's robustness score (spong_mj.studies.scores.scoring; maximised)",
}
CONSTRAINTS, SIMULATION, OPTIMIZER = "objective and constraints", "simulation", "optimizer"  # --help's groups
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
            (lo, hi), nudged = _given_range(g, _pair(g.name, ranges[g.name])), False
        else:
            lo, hi, nudged = _default_range(g)
        # log-scaled where the Gain says so, or where the range spans a decade (not one made so by OPEN_BOUND)
        dims.append(Dim(g.name, lo, hi, lo > 0 and (g.log or (hi >= 10 * lo and not nudged))))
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
    if not math.isfinite(hi - lo) or (lo > 0 and not math.isfinite(hi / lo)):
        raise InputError(f"{text}: the range overflows a double (HI - LO and, for a log scale, HI / LO must be finite)")
    for v in (lo, hi):
        try:
            g.check(v)
        except InputError:
            raise InputError(f"{text}: {v:g} is outside the law's range for {g.name} ({g.allowed()})") from None
    return lo, hi


def _default_range(g) -> tuple[float, float, bool]:
    """(lo, hi, nudged): the declared range where finite, a decade either side of the default where a bound
    is infinite; nudged: lo is an open declared bound moved inside by OPEN_BOUND."""
    if math.isfinite(g.lo) and math.isfinite(g.hi):
        lo, hi = g.lo, g.hi
    elif g.default == 0:
        raise InputError(f"gain {g.name}: its declared range ({g.allowed()}) is unbounded and its default is 0:"
                         f" give --range {g.name}=LO:HI")
    else:
        lo, hi = sorted((g.default / 10, g.default * 10))
        lo, hi = max(lo, g.lo), min(hi, g.hi)
    nudged = lo == g.lo and not g.closed_lo
    return (lo + OPEN_BOUND * (hi - lo) if nudged else lo), hi, nudged


@dataclasses.dataclass(frozen=True, kw_only=True)
class TuneConfig:
    """What defines a tuning run (build it with `tune_config(...)`); see the module doc for the meaning.

    ranges: (name, lo, hi) search ranges given by the caller; fixed: (name, value) gains, settings and
    options of the law that are not tuned.  vary: (name, pct, n) plant variations (their product is
    the plant set), plant_set: (name, value) plant parameters.  duration: default the robustness
    ranking's for the law (spong_mj.studies.robustness.DURATIONS), else 20 s.  population: the first restart's;
    sigma0: initial step in the unit box; patience: generations without improvement that end a restart.
    """

    controller: Any = option("pfl1", kind="law", cli=False, help="pfl1, pfl2, energy or a law of your own MODULE:NAME")
    objective: str = option("capture_rate", kind="choice", choices=tuple(OBJECTIVES), group=CONSTRAINTS,
                            help="default capture_rate")
    ranges: tuple[tuple[str, float, float], ...] = ()
    fixed: tuple[tuple[str, Any], ...] = ()
    vary: tuple[tuple[str, float, int], ...] = option(
        DEFAULT_VARY, kind="variations", metavar="NAME=±PCT:N", group=CONSTRAINTS,
        help="the plant set (repeatable; the plants are the product; default m2=±10:3, lc2=±10:3, I2=±20:3)")
    plant_set: tuple[tuple[str, float], ...] = option(
        (), kind="assignments", metavar="NAME=VALUE", group=CONSTRAINTS,
        help="a plant parameter different from the controller's model (repeatable; the controller keeps the"
             " nominal model)")
    torque_limit: float = option(math.inf, minimum=0, strict=True, finite=False, unit="N m", group=CONSTRAINTS,
                                 help="|tau| limit [N m] (default none)")
    max_time: float = option(math.inf, minimum=0, strict=True, finite=False, unit="s", group=CONSTRAINTS,
                             help="a capture after this [s] does not count")
    min_capture_rate: float = option(0.0, minimum=0, group=CONSTRAINTS,
                                     help="the least share of the plant set the winner must capture (0..1, default 0)")
    duration: float | None = option(None, minimum=0, strict=True, unit="s", optional=True, group=SIMULATION,
                                    help="seconds per rollout (default: the robustness ranking's for the law, else 20)")
    dt: float = option(1e-3, minimum=0, strict=True, unit="s", group=SIMULATION, help="RK4 step [s] (default 0.001)")
    x0: tuple[float, float, float, float] = option(DEFAULT_X0, kind="state", group=SIMULATION,
                                                   help="initial state q1,q2,dq1,dq2, 'pi' allowed (default"
                                                        " -pi/2+0.1,0,0,0)")
    capture: str = option("30", kind="text", group=SIMULATION,
                          help="capture region: RHO, lyapunov:RHO or box:ANGLE,RATE (default 30)")
    release: float = option(math.inf, **{**dataclasses.asdict(RELEASE_OPTION), "group": SIMULATION})
    feedback: str = option("continuous", kind="choice", choices=FEEDBACK, group=SIMULATION,
                           help="continuous (default) or zoh")
    engine: str = option("analytic", kind="choice", choices=("analytic", "mjx"),
                         help="the tuning engine (default analytic; the winner is verified on MuJoCo C and MJX)")
    dtype: str = option("float32", kind="choice", choices=DTYPES, help="default float32")
    population: int = option(16, kind="whole", minimum=4, group=OPTIMIZER,
                             help="first population (default 16; IPOP doubles it)")
    sigma0: float = option(0.3, minimum=0, strict=True, group=OPTIMIZER,
                           help="initial step, a share of the search box (0.3)")
    patience: int = option(20, kind="whole", minimum=1, group=OPTIMIZER,
                           help="generations without improvement that end a restart (default 20)")
    seed: int = option(0, kind="whole", minimum=0, group=OPTIMIZER, help="seed of the optimizer and of the scores' noise and pulse draws (default 0)")
    # the scores' own declarations (Scorer's), shown with their defaults
    profile: str = option("spong", **{**dataclasses.asdict(option_spec(Scorer, "profile")), "group": CONSTRAINTS,
                                      "default_text": "spong"})
    criteria: tuple[str, ...] | None = option(None, **{**dataclasses.asdict(option_spec(Scorer, "criteria")),
                                                       "group": CONSTRAINTS})

    def __post_init__(self) -> None:
        law = resolve_law(self.controller)
        object.__setattr__(self, "_law", law)
        if law.balance_only or not law.gains:
            raise InputError(f"{law.name} has no gains to tune")
        # the winner is re-simulated on MuJoCo C too (the verification)
        check_law_for(law, (self.engine, "mujoco"), reserved=tuple(f.name for f in dataclasses.fields(self)))
        for name, spec, _ in declared(TuneConfig):
            if spec.kind != "names":  # the criteria: checked with the objective below
                object.__setattr__(self, name, check_declared(name, spec, getattr(self, name)))
        if self.duration is None:
            object.__setattr__(self, "duration", DURATIONS.get(law.name, 20.0))
        if self.sigma0 > 1:
            raise InputError(f"sigma0 must lie in (0, 1] (a share of the unit search box), got {self.sigma0!r}",
                             options=("sigma0",))
        if self.min_capture_rate > 1:
            raise InputError(f"min_capture_rate must lie in [0, 1] (a share of the plant set),"
                             f" got {self.min_capture_rate!r}", options=("min_capture_rate",))
        # the plant set, the run and the controller: checked (and vary, plant_set, x0 normalized) by the sweep's
        # one set of checks
        map_config = sweep_config(law, vary=self.vary, plant_set=self.plant_set, torque_limit=self.torque_limit,
                                  duration=self.duration, dt=self.dt, x0=self.x0, capture=self.capture,
                                  feedback=self.feedback, engine=self.engine, dtype=self.dtype)
        for name in ("vary", "plant_set", "x0"):
            object.__setattr__(self, name, getattr(map_config, name))
        n_plants = math.prod(n for _, _, n in self.vary)
        check_memory(f"a generation of {self.population} x {n_plants:,} plants", self.population * n_plants,
                     BYTES_PER_CELL, lambda m: f"use at most {m:,} rollouts (population x the plants of vary)")
        self.controller_config()
        object.__setattr__(self, "_space", search_space(law, {n: (lo, hi) for n, lo, hi in self.ranges},
                                                          dict(self.fixed)))
        object.__setattr__(self, "_rule", map_config.rule())
        if self.objective in ("performance", "robustness"):
            from spong_mj.studies.scores.scoring import check_criteria

            object.__setattr__(self, "criteria", check_criteria(self.criteria))
        elif self.criteria is not None:
            raise InputError(f"criteria chooses the robustness score's criteria; objective {self.objective!r}"
                             " runs the plant set", options=("criteria",))
        if math.isfinite(self.max_time) and self.max_time > self.duration:
            raise InputError(f"max_time {self.max_time:g} s is longer than the run (duration {self.duration:g} s):"
                             " no capture could come after it", options=("max_time", "duration"))
        if math.isfinite(self.max_time) and self.max_time < self.dt:
            raise InputError(f"max_time {self.max_time:g} s is shorter than one step (dt {self.dt:g} s)",
                             options=("max_time", "dt"))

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
        """The controller of tuned `gains` (the fixed gains may be among them, at their fixed values)."""
        fixed, gains = dict(self.fixed), dict(gains or {})
        clash = [k for k in gains if k in fixed and gains[k] != fixed[k]]
        if clash:
            raise InputError(f"{clash[0]} is fixed at {fixed[clash[0]]}, got {gains[clash[0]]!r}")
        capture = dataclasses.replace(Capture.parse(self.capture), release=self.release)
        return ControllerConfig(self.law, **{**fixed, **gains}, capture=capture, torque_limit=self.torque_limit,
                                feedback=self.feedback)

    def needs_capture(self) -> bool:
        """Whether evaluations run the plant set (the capture objectives or a capture constraint)."""
        return self.objective in ("capture_rate", "time") or math.isfinite(self.max_time) or self.min_capture_rate > 0

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if math.isinf(self.release):  # never released: the runs of versions before release=, whose checkpoints resume
            del d["release"]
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




