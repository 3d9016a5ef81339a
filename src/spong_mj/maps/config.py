"""What defines a gain map: `SweepConfig` (every check in one place), `sweep_config(...)` from keywords,
the embedded presets, and the configuration of an existing map read back from its metadata."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any, Mapping

import numpy as np

from spong_mj.control.disturbances import (
    Disturbances,
    check_delay,
    check_sampled,
    delay_steps,
    observation_disturbances,
)
from spong_mj.control.laws import Law, builtin_numbers, describe_parameters, law_spec, resolve_law
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import FEEDBACK, Capture, ControllerConfig
from spong_mj.core.checks import real_number, real_or_same
from spong_mj.core.errors import InputError
from spong_mj.core.options import check_declared, declared, option
from spong_mj.core.steps import steps_for
from spong_mj.engines.simulation import DEFAULT_X0, KERNELS, check_law_for
from spong_mj.model.params import PARAM_DOCS, PLANT_AXES

ENGINES = ("mjx", "analytic")
DTYPES = ("float32", "float64")
MAX_UNROLL = 64  # --unroll 2 compiled the large MJX map 1.8x longer than 1 (bench/README.md)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """Everything that defines a gain map (build it with `sweep_config(...)`, which takes keywords).

    controller: a built-in law name, an import path 'module:NAME' or a `Law`.  gains: the mapped
    axes as (name, values) pairs (the law's gains, in its order; a gain not given is an axis of one
    value, its default).  rho: an axis of capture levels of a 'lyapunov' capture region.  options:
    the law's static options.  vary: plant parameters as (name, pct, n): n plants with the parameter
    scaled by 1 + linspace(-pct, pct, n) / 100.  set: model parameters (plant and controller);
    plant_set: the simulated plant's only (the controller keeps the nominal model).
    """

    controller: Any = option("pfl1", kind="law", cli=False, help="the law: pfl1, pfl2, energy or MODULE:NAME")
    gains: tuple[tuple[str, tuple[float, ...]], ...] = ()
    rho: tuple[float, ...] | None = None
    options: tuple[tuple[str, str], ...] = ()
    capture: str = option("30", kind="text", help="RHO, lyapunov:RHO or box:ANGLE,RATE (default 30)")
    release: float = option(math.inf, minimum=0, strict=True, finite=False, unit="",
                            help="release back to swing-up above x~'Sx~")
    torque_limit: float = option(math.inf, minimum=0, strict=True, finite=False, unit="N m",
                                 help="|tau| limit [N m] (default none)")
    feedback: str = option("continuous", kind="choice", choices=FEEDBACK, help="continuous (default) or zoh")
    duration: float = option(20.0, minimum=0, strict=True, unit="s", help="simulated time per cell [s] (default 20)")
    dt: float = option(1e-3, minimum=0, strict=True, unit="s", help="RK4 step [s] (default 0.001)")
    x0: tuple[float, float, float, float] = option(DEFAULT_X0, kind="state",
                                                   help="initial state q1,q2,dq1,dq2 (default -pi/2+0.1,0,0,0)")
    window: float = option(2.0, minimum=0, strict=True, unit="s", help="success: final window [s] (default 2)")
    tol: float = option(0.05, minimum=0, strict=True, unit="rad", help="success: angle tolerance [rad] (default 0.05)")
    hold_tol: float = option(math.pi / 2, minimum=0, strict=True, unit="rad",
                             help="success: max error after capture (default pi/2)")
    engine: str = option("mjx", kind="choice", choices=ENGINES, help="mjx (default) or analytic (pure JAX eqs. 1-2)")
    kernel: str = option("auto", kind="choice", choices=KERNELS,
                         help="xla (jit of vmap) or pallas (one fused GPU kernel, either engine); auto (default):"
                              " pallas on a GPU where it applies (no --obs-noise), else xla")
    dtype: str = option("float32", kind="choice", choices=DTYPES, help="default float32")
    chunk: int | None = option(None, kind="whole", minimum=0, strict=True, optional=True,
                               help="cells per batch (default: 256 per CPU; per GPU 65536, 4194304 in the pallas kernel)")
    unroll: int = option(1, kind="whole", minimum=0, strict=True, maximum=MAX_UNROLL,
                         help=f"RK4 steps fused per scan iteration (default 1; at most {MAX_UNROLL}: the compiled"
                              " program grows with it)")
    model: str | None = option(None, kind="file", optional=True, metavar="PATH",
                               help="MJCF (default models/acrobot.xml)")
    set: tuple[tuple[str, float], ...] = option((), kind="assignments", metavar="NAME=VALUE",
                                               help="model parameter (plant and controller)")
    plant_set: tuple[tuple[str, float], ...] = option(
        (), kind="assignments", metavar="NAME=VALUE",
        help="simulated plant's parameter only; the controller keeps the nominal model")
    vary: tuple[tuple[str, float, int], ...] = option(
        (), kind="variations", metavar="NAME=±PCT:N",
        help=f"plant parameter axis: N plants with NAME x (1 + linspace(-PCT, PCT, N)/100); names {', '.join(PLANT_AXES)}")
    obs_noise: float = option(0.0, minimum=0, unit="rad", help="std of Gaussian noise on the measured state")
    delay: float = option(0.0, minimum=0, unit="s",
                          help="controller sees the state this many seconds late, a whole number of steps (zoh)")
    noise_samples: int = option(1, kind="whole", minimum=0, strict=True, help="noise realizations per gain cell")

    def __post_init__(self) -> None:
        law = resolve_law(self.controller)
        object.__setattr__(self, "_law", law)
        if law.balance_only:
            raise InputError(f"controller {law_spec(law, self.controller)!r}: allowed {', '.join(SWEEP_LAWS)}"
                             " or MODULE:NAME (a law with gains)", options=("controller",))
        for name, spec, _ in declared(SweepConfig):
            object.__setattr__(self, name, check_declared(name, spec, getattr(self, name)))
        check_law_for(law, (self.engine, "fused") if self.kernel == "pallas" else (self.engine,),
                      reserved=FIELD_NAMES, options=dict(self.options))
        for name, values in self.gains:
            if name not in law.number_names():
                raise InputError(f"{name} is not a gain of {law.name} ({describe_parameters(law)})", options=(name,))
        if self.rho is not None and Capture.parse(self.capture).kind != "lyapunov":
            raise InputError("rho maps the level of a lyapunov region (x~'Sx~ < level); capture is a box",
                             options=("rho", "capture"))
        if self.noise_samples > 1 and self.obs_noise == 0:
            raise InputError("noise_samples > 1 needs obs_noise > 0", options=("noise_samples", "obs_noise"))
        names = [v[0] for v in self.vary] + [s[0] for s in self.plant_set]
        if len(set(names)) != len(names):
            raise InputError("a plant parameter is given twice in vary / plant_set", options=("vary", "plant_set"))
        for name, pct, n in self.vary:
            if name not in PLANT_AXES:
                raise InputError(f"vary {name}: allowed {', '.join(PLANT_AXES)}", options=("vary",))
            if not (math.isfinite(pct) and 0 <= pct < 100) or not isinstance(n, int) or n < 1:
                raise InputError(f"vary {name}=±{pct:g}:{n}: PCT must lie in [0, 100) and N >= 1", options=("vary",))
        for key in ("set", "plant_set"):
            for name, _ in getattr(self, key):
                if name not in PARAM_DOCS:
                    raise InputError(f"unknown parameter {name!r} in {key}; allowed: {', '.join(PARAM_DOCS)}", options=(key,))
        # check every gain value once, by building the controller at the axes' extremes
        for pick in (min, max):
            self.controller_config({n: pick(v) for n, v in self.gain_axes().items()})
        self.rule()
        steps_for(self.duration, self.dt)  # whole steps of dt, at most MAX_STEPS
        if self.window > self.duration:
            raise InputError(f"window {self.window:g} s is longer than the run (duration {self.duration:g} s):"
                             " no cell could be captured", options=("window", "duration"))
        object.__setattr__(self, "delay", float(self.delay))  # one spelling in the config's JSON
        check_delay(self.delay, self.dt, self.duration)
        check_sampled(self.obs_noise, self.delay, self.feedback)

    @property
    def law(self) -> Law:
        return self._law

    def gain_axes(self) -> dict[str, tuple[float, ...]]:
        """The law's gains (each an axis, default: its documented value), mapped settings, and rho if given."""
        given = dict(self.gains)
        axes = {g.name: given.get(g.name, (g.default,)) for g in self.law.gains}
        axes.update({name: given[name] for name in self.law.number_names() if name in given and name not in axes})
        if self.rho is not None:
            axes["rho"] = self.rho
        return axes

    def plant_axes(self) -> dict[str, tuple[float, ...]]:
        return {name: tuple(float(v) for v in 1.0 + np.linspace(-pct, pct, n) / 100.0) for name, pct, n in self.vary}

    def axes(self) -> dict[str, tuple[float, ...]]:
        """All axes of the result, in order: gains, varied plant parameters (as factors), noise seed."""
        axes = {**self.gain_axes(), **self.plant_axes()}
        if self.noise_samples > 1:
            axes["seed"] = tuple(float(i) for i in range(self.noise_samples))
        return axes

    def controller_config(self, gains: Mapping[str, float] | None = None) -> ControllerConfig:
        gains = dict(gains or {})
        level = gains.pop("rho", None)
        capture = dataclasses.replace(Capture.parse(self.capture), release=self.release)
        if level is not None:
            capture = dataclasses.replace(capture, level=level)
        return ControllerConfig(self.law, **gains, **dict(self.options), capture=capture,
                                torque_limit=self.torque_limit, feedback=self.feedback)

    def describe(self) -> str:
        """The controller with its axes in place of the mapped gains."""
        base = self.controller_config().describe()
        head, _, rest = base.partition("; ")
        name = head.split(":")[0]
        axes = " x ".join(f"{k} {v[0]:g}..{v[-1]:g} ({len(v)})" if len(v) > 1 else f"{k} = {v[0]:g}"
                          for k, v in self.axes().items())
        if self.rho is not None:  # the capture level is an axis: the region's fixed level does not apply
            rest = rest.replace(f"x~'Sx~ < {Capture.parse(self.capture).level:g}", "x~'Sx~ < rho")
        return f"{name} over {axes}; {rest}"

    def delay_steps(self) -> int:
        """The delay as the whole number of steps it must be."""
        return delay_steps(self.delay, self.dt)

    def disturbances(self) -> Disturbances:
        """The map's observation noise and delay as the rollout's Disturbances."""
        return observation_disturbances(self.obs_noise, self.delay)

    def rule(self) -> SuccessRule:
        return SuccessRule(window=self.window, tol=self.tol, hold_tol=self.hold_tol)

    def as_dict(self) -> dict:
        """JSON-ready: the keyword arguments of `sweep_config` (gains and options flattened)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("gains", "options")}
        d["controller"] = law_spec(self.law, self.controller)
        d.update({name: list(values) for name, values in self.gains})
        d.update(dict(self.options))
        return json.loads(json.dumps(d, default=str))

    def fingerprint(self) -> str:
        """Hash of everything that changes the result (not the chunk size or unroll)."""
        d = self.as_dict()
        d.pop("chunk")
        d.pop("unroll")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


SWEEP_LAWS = ("pfl1", "pfl2", "energy")
FIELD_NAMES = tuple(f.name for f in dataclasses.fields(SweepConfig) if f.name not in ("gains", "options"))


def axis_values(value, name: str, *, axis: bool = True) -> tuple[float, ...]:
    """An axis from a number or a sequence / array of numbers (finite)."""
    if isinstance(value, str):
        raise InputError(f"{name}: give a number or a sequence of numbers, not the string {value!r}"
                         " (LO:HI:N is command-line syntax; use numpy.linspace)")
    values = np.atleast_1d(np.asarray(value, dtype=object))
    if values.ndim != 1 or values.size == 0:
        raise InputError(f"{name}: expected a number or a non-empty 1-D sequence, got {value!r}")
    out = []
    for v in values:
        number = real_number(v)  # NumPy scalars and 0-d arrays too
        if number is None or not math.isfinite(number):
            raise InputError(f"{name}: {v!r} is not a finite number")
        out.append(float(number))
    if axis and len(set(out)) < len(out):
        seen: set[float] = set()
        repeated = next(v for v in out if v in seen or seen.add(v))
        raise InputError(f"{name}: the value {repeated:g} is given twice (an axis holds each value once)",
                         options=(name,))
    return tuple(out)


def _pairs(value, name: str) -> tuple[tuple[str, float], ...]:
    items = value.items() if isinstance(value, Mapping) else value
    try:
        return tuple((str(k), float(v)) for k, v in items)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a mapping NAME -> number, got {value!r}") from None


def _variations(value) -> tuple[tuple[str, float, int], ...]:
    items = [(k, *v) for k, v in value.items()] if isinstance(value, Mapping) else list(value)
    try:
        return tuple((str(name), float(pct), int(n)) for name, pct, n in items)
    except (TypeError, ValueError):
        raise InputError(f"vary: expected (NAME, PCT, N) triples or NAME -> (PCT, N), got {value!r}") from None


def sweep_config(controller: "str | Law" = "pfl1", *, preset: str | None = None, **options) -> SweepConfig:
    """A checked SweepConfig from keywords: the long options of `python -m spong_mj.sweep` with '_'
    for '-' (duration, dt, x0, capture, torque_limit, engine, dtype, ...), the law's gains and
    settings as axes (a number or a sequence), its options (reference='sat'), rho (capture levels),
    set / plant_set (NAME -> value), vary (NAME -> (PCT, N)).  None means the default.  preset:
    'default' or 'large', the axes (and duration) of `sweep --preset` for a built-in law, which the
    other keywords override."""
    law = resolve_law(controller)
    options = {k: v for k, v in options.items() if v is not None}
    if preset is not None:
        if preset not in PRESETS:
            raise InputError(f"preset {preset!r}: allowed {', '.join(PRESETS)}", options=("preset",))
        if law.name not in PRESETS[preset] or not isinstance(controller, str) or ":" in controller:
            raise InputError(f"preset {preset}: presets exist for the built-in laws ({', '.join(SWEEP_LAWS)}) only",
                             options=("preset",))
        options = {**PRESETS[preset][law.name], **options}
    numbers, opts, kw = {}, {}, {"controller": controller}
    option_names = {o.name for o in law.options}
    for key, v in options.items():
        if key in law.number_names():
            numbers[key] = axis_values(v, key)
        elif key in option_names:
            opts[key] = v
        elif key == "rho":
            kw["rho"] = axis_values(v, "rho")
        elif key == "x0":
            kw["x0"] = axis_values(v, "x0", axis=False)  # a state, not an axis: values may repeat
            if len(kw["x0"]) != 4:
                raise InputError(f"x0 must be 4 finite numbers (q1, q2, dq1, dq2), got {list(kw['x0'])}")
        elif key in ("set", "plant_set"):
            kw[key] = _pairs(v, key)
        elif key == "vary":
            kw[key] = _variations(v)
        elif key in FIELD_NAMES and key != "controller":
            kw[key] = real_or_same(v)  # a NumPy scalar as a Python number (the config's JSON, its fingerprint)
        elif key in builtin_numbers() or key in ("reference",):
            raise InputError(f"{key} is not a gain of {law.name} ({describe_parameters(law)})", options=(key,))
        else:
            raise InputError(f"unknown option {key!r}; allowed: {', '.join(FIELD_NAMES)} and the law's gains")
    law_order = {name: i for i, name in enumerate(law.number_names())}
    kw["gains"] = tuple(sorted(numbers.items(), key=lambda item: law_order[item[0]]))
    law_options = [o.name for o in law.options]
    kw["options"] = tuple(sorted(opts.items(), key=lambda item: law_options.index(item[0])))
    return SweepConfig(**kw)


def config_from_meta(meta: dict) -> SweepConfig:
    """The SweepConfig that produced a map, from its meta['config'] (SweepConfig.as_dict()).

    Maps written before the law protocol list every built-in law's gains and 'reference'
    (None where unused): what the law does not have is dropped.  Maps written before the delay was in
    seconds hold it as a whole number of steps (an int in their JSON): taken as steps of their dt."""
    d = {k: v for k, v in meta["config"].items() if v is not None}
    if isinstance(d.get("delay"), int):  # maps written before the delay was in seconds: a number of steps
        d["delay"] = d["delay"] * d.get("dt", SweepConfig.dt)
    law = resolve_law(d.get("controller", "pfl1"))
    own = set(law.number_names()) | {o.name for o in law.options}
    legacy = (set(builtin_numbers()) | {"reference"}) - own
    return sweep_config(**{k: v for k, v in d.items() if k not in legacy})


PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # sized for a 2-core CPU in a few minutes (the main job: Sigma1 around the paper's (16, 8), (20, 8))
    "default": {
        "pfl1": {"kp": np.linspace(4, 48, 23), "kd": np.linspace(1, 15, 29)},  # 667 cells x 20 s
        "pfl2": {"kp": np.linspace(40, 140, 11), "alpha": np.linspace(0.3, 0.8, 11), "duration": 60.0},
        "energy": {"k1": np.linspace(0.5, 8, 16), "k3": np.linspace(5, 50, 19)},  # 304 cells x 20 s
    },
    # sized for a GPU
    "large": {
        "pfl1": {"kp": np.linspace(4, 48, 256), "kd": np.linspace(1, 15, 256)},  # 65,536 cells x 20 s = 1.3e9 steps
        "pfl2": {"kp": np.linspace(20, 200, 64), "kd": np.linspace(1, 16, 16), "alpha": np.linspace(0.2, 1.0, 17),
                 "duration": 60.0},
        "energy": {"k1": np.linspace(0.25, 10, 128), "k3": np.linspace(1, 60, 128)},
    },
}
