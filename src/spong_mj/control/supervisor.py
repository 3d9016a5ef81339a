"""The switching supervisor (Spong 1995) and the host-side configuration of a closed loop.

The laws themselves (Sigma1, Sigma2, energy shaping, the LQR and users' own) are
`spong_mj.control.laws.Law` objects.  The supervisor swings up with the law until the
state enters the capture region, then balances with the LQR (eqs. 24-28);
optionally it releases back to swing-up when the LQR's cost-to-go x~'Sx~ exceeds
a level.  A torque limit applies in every mode.

Host side, `ControllerConfig` holds and checks the settings; `compile_controller`
turns it into a static `Loop` (hashable, for jit), traced `Gains` and the
`Nominal` model data the controller knows.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from spong_mj.control.laws import Law, Nominal, check_values, law_spec, lqr_torque, lyapunov_value, resolve_law
from spong_mj.core.checks import real_number, real_or_same
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import namespace
from spong_mj.core.options import Option
from spong_mj.model.coords import upright_error
from spong_mj.model.params import AcrobotParams

CAPTURE_KINDS = ("lyapunov", "box")
FEEDBACK = ("continuous", "zoh")
# the supervisor's keywords, declared once for every capability that takes them (their defaults: each one's)
CAPTURE_OPTION = Option("capture region: RHO or lyapunov:RHO (x~'Sx~ < RHO) or box:ANGLE,RATE", kind="text")
RELEASE_OPTION = Option("switch back to swing-up when x~'Sx~ exceeds this", minimum=0, strict=True, finite=False,
                        default_text="never")
TORQUE_LIMIT_OPTION = Option("|tau| limit", unit="N m", minimum=0, strict=True, finite=False)
FEEDBACK_OPTION = Option("continuous: torque re-evaluated at each RK4 stage; zoh: held over each step", kind="choice",
                         choices=FEEDBACK)
SWING, BALANCE = 0, 1  # supervisor modes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Capture:
    """When the supervisor hands over to the LQR (and, optionally, back).

    kind 'lyapunov': capture when x~'Sx~ < level (S: the LQR's Riccati solution,
    x~ the wrapped deviation from upright).  kind 'box': capture when both wrapped
    angle errors are below `angle` [rad] and both rates below `rate` [rad/s].
    release: switch back to swing-up when x~'Sx~ > release (default: never).
    """

    kind: str = "lyapunov"
    level: float = 30.0
    angle: float = 0.3
    rate: float = 1.5
    release: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in CAPTURE_KINDS:
            raise InputError(f"capture kind {self.kind!r} unknown; allowed: {', '.join(CAPTURE_KINDS)}")
        for name in ("level", "angle", "rate", "release"):  # NumPy scalars become Python floats
            object.__setattr__(self, name, real_or_same(getattr(self, name)))
        for name in ("level", "angle", "rate"):
            _check_positive(f"capture {name}", getattr(self, name))
        if real_number(self.release) is None or math.isnan(self.release) or self.release <= 0:
            raise InputError(f"capture release must be > 0 (or inf for never), got {self.release}")

    @classmethod
    def parse(cls, text: str) -> "Capture":
        """'RHO', 'lyapunov:RHO' or 'box:ANGLE,RATE'."""
        kind, sep, rest = text.partition(":")
        if not sep:
            kind, rest = "lyapunov", text
        kind = kind.strip()
        try:
            values = [float(v) for v in rest.split(",")]
        except ValueError:
            raise InputError(f"capture {text!r}: expected RHO, lyapunov:RHO or box:ANGLE,RATE", options=("capture",)) from None
        if kind == "lyapunov" and len(values) == 1:
            return cls(kind=kind, level=values[0])
        if kind == "box" and len(values) == 2:
            return cls(kind=kind, angle=values[0], rate=values[1])
        raise InputError(f"capture {text!r}: expected RHO, lyapunov:RHO or box:ANGLE,RATE", options=("capture",))

    def describe(self) -> str:
        if self.kind == "lyapunov":
            region = f"x~'Sx~ < {self.level:g}"
        else:
            region = f"|angle errors| < {self.angle:g} rad and |rates| < {self.rate:g} rad/s"
        release = "never released" if math.isinf(self.release) else f"released when x~'Sx~ > {self.release:g}"
        return f"{self.kind}: capture when {region}; {release}"


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    number = real_number(value)  # NumPy scalars and 0-d arrays too
    if number is None or not math.isfinite(number):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    value = number
    if value < 0 or (value == 0 and not allow_zero):
        raise InputError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value}")


@dataclasses.dataclass(frozen=True, init=False)
class ControllerConfig:
    """One closed loop: the law with its gains, settings and options, the capture region and the torque path.

    ControllerConfig(law="pfl1", kp=40, kd=8, capture=Capture(level=30), torque_limit=50) -- law: a
    built-in name, an import path 'module:NAME' or a `Law`; other keywords: the law's gains, settings
    and options (defaults: the law's documented values; names the law does not have are refused).
    switch: hand over to the LQR on capture.  torque_limit: |tau| bound [N m] in every mode (inf:
    none).  feedback: 'continuous' re-evaluates the torque at every RK4 stage (the paper's
    continuous-time feedback); 'zoh' computes it once per step and holds it.
    """

    law: Law
    values: tuple[tuple[str, float], ...]
    options: tuple[tuple[str, str], ...]
    capture: Capture
    switch: bool
    torque_limit: float
    feedback: str
    spec: str

    def __init__(self, law: "str | Law" = "pfl1", *, capture: Capture | None = None, switch: bool = True,
                 torque_limit: float = math.inf, feedback: str = "continuous", **values: Any) -> None:
        resolved = resolve_law(law)
        numbers, options = check_values(resolved, values)
        if feedback not in FEEDBACK:
            raise InputError(f"feedback {feedback!r} unknown; allowed: {', '.join(FEEDBACK)}")
        limit = real_number(torque_limit)  # NumPy scalars and 0-d arrays too
        if limit is None or math.isnan(limit) or limit <= 0:
            raise InputError(f"torque limit must be > 0 (inf for none), got {torque_limit}")
        torque_limit = limit
        capture = Capture() if capture is None else capture
        if not isinstance(capture, Capture):
            raise InputError(f"capture must be a Capture, got {capture!r}")
        if resolved.balance_only and not switch:
            raise InputError(f"law {resolved.name!r} balances from the start and has no switch to turn off")
        if (resolved.balance_only or not switch) and math.isfinite(capture.release):
            why = f"law {resolved.name!r} never leaves balance mode" if resolved.balance_only else "the switch is off"
            raise InputError(f"release {capture.release:g} has no effect: {why}", options=("release",))
        for name, value in (("law", resolved), ("values", tuple(numbers.items())), ("options", tuple(options.items())),
                            ("capture", capture), ("switch", bool(switch)), ("torque_limit", float(torque_limit)),
                            ("feedback", feedback), ("spec", law_spec(resolved, law))):
            object.__setattr__(self, name, value)

    @classmethod
    def for_law(cls, law: "str | Law", **changes) -> "ControllerConfig":
        """The documented defaults of `law`, with changes applied."""
        return cls(law, **changes)

    def settings(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this config."""
        return {"capture": self.capture, "switch": self.switch, "torque_limit": self.torque_limit,
                "feedback": self.feedback, **dict(self.values), **dict(self.options)}

    def replace(self, **changes) -> "ControllerConfig":
        return ControllerConfig(changes.pop("law", self.law), **{**self.settings(), **changes})

    def __getattr__(self, name: str):
        """A gain, setting or option by name (config.kp)."""
        for pairs in ("values", "options"):
            for key, value in object.__getattribute__(self, pairs):
                if key == name:
                    return value
        raise AttributeError(f"{type(self).__name__} of {self.law.name!r} has no attribute {name!r}")

    def gain_names(self) -> tuple[str, ...]:
        """The gains that the law uses (the axes a sweep can map)."""
        return self.law.gain_names()

    def as_dict(self) -> dict:
        return {"law": self.spec, **dict(self.values), **dict(self.options), "capture": dataclasses.asdict(self.capture),
                "switch": self.switch, "torque_limit": self.torque_limit, "feedback": self.feedback}

    def describe(self) -> str:
        gains = ", ".join(f"{n} = {getattr(self, n):g}" for n in self.gain_names())
        name = self.law.title.format(**dict(self.options))
        limit = "no torque limit" if math.isinf(self.torque_limit) else f"|tau| <= {self.torque_limit:g} N m"
        switch = f"LQR on capture ({self.capture.describe()})" if self.switch and not self.law.balance_only \
            else "no switch"
        return f"{name}{': ' + gains if gains else ''}; {switch}; {limit}; {self.feedback} feedback"


class Loop(NamedTuple):
    """The static (hashable) part of a closed loop: what jit specializes on."""

    law: Law
    options: tuple[tuple[str, str], ...]
    capture_kind: str
    switch: bool
    feedback: str


class Gains(NamedTuple):
    """The numeric part of a controller: floats or arrays (batched under vmap).

    law: the law's gains and settings (its `values_type()`, one field per name)."""

    law: Any
    capture_level: object
    capture_angle: object
    capture_rate: object
    release_level: object
    torque_lo: object
    torque_hi: object


def with_values(gains: Gains, values: dict) -> Gains:
    """Gains with some of the law's numbers and/or 'rho' (the capture level) replaced."""
    values = dict(values)
    level = values.pop("rho", None)
    out = gains._replace(law=gains.law._replace(**values)) if values else gains
    return out if level is None else out._replace(capture_level=level)


def compile_controller(
    config: ControllerConfig, params: AcrobotParams, torque_range: tuple[float, float] | None = None,
    design=None,
) -> tuple[Loop, Gains, Nominal]:
    """Split a checked config into (static Loop, numeric Gains, Nominal model data).

    params: the controller's model (nominal plant).  torque_range: the model's own
    actuator range (ctrlrange x gear), intersected with config.torque_limit.
    design: an LQRDesign; default the LQR of eq. (27) for params with the law's weights (`Law.lqr`).
    Refuses a law for a plant it cannot control (Sigma1 without strong inertial coupling).
    """
    from spong_mj.control.lqr import balance_design

    config.law.check_plant(params)
    if design is None:
        weights = config.law.lqr
        design = balance_design(params, np.diag(weights.q), weights.r)
    lo, hi = -config.torque_limit, config.torque_limit
    if torque_range is not None:
        lo, hi = max(lo, torque_range[0]), min(hi, torque_range[1])
    cap = config.capture
    gains = Gains(
        law=config.law.values_type()(**dict(config.values)),
        capture_level=cap.level, capture_angle=cap.angle, capture_rate=cap.rate,
        release_level=cap.release, torque_lo=lo, torque_hi=hi,
    )
    loop = Loop(config.law, config.options, cap.kind, bool(config.switch), config.feedback)
    nominal = Nominal(K=np.asarray(design.K, dtype=float), S=np.asarray(design.S, dtype=float),
                      lumped=params.lumped())
    return loop, gains, nominal


# --- the supervisor -----------------------------------------------------------------


def initial_mode(loop: Loop) -> int:
    return BALANCE if loop.law.balance_only else SWING


def in_capture_region(x, loop: Loop, gains: Gains, nominal: Nominal):
    xp = namespace(x, gains)
    if loop.capture_kind == "lyapunov":
        return lyapunov_value(x, nominal.S) < gains.capture_level
    e = upright_error(x)
    return (
        (xp.abs(e[..., 0]) < gains.capture_angle) & (xp.abs(e[..., 1]) < gains.capture_angle)
        & (xp.abs(e[..., 2]) < gains.capture_rate) & (xp.abs(e[..., 3]) < gains.capture_rate)
    )


def next_mode(mode, x, loop: Loop, gains: Gains, nominal: Nominal):
    """The supervisor's mode for state x, given the mode it was in."""
    xp = namespace(x, gains, mode)
    if loop.law.balance_only or not loop.switch:
        return mode
    captured = (mode == SWING) & in_capture_region(x, loop, gains, nominal)
    released = (mode == BALANCE) & (lyapunov_value(x, nominal.S) > gains.release_level)
    return xp.where(captured, BALANCE, xp.where(released, SWING, mode))


def torque(M, b, x, mode, loop: Loop, gains: Gains, nominal: Nominal):
    """The supervised elbow torque: the law or the LQR by mode, then the torque limit."""
    xp = namespace(M, x, gains, mode)
    tau = loop.law.torque(M, b, x, gains.law, nominal, **dict(loop.options))
    if not loop.law.balance_only and loop.switch:
        tau = xp.where(mode == BALANCE, lqr_torque(x, nominal.K), tau)
    return xp.clip(tau, gains.torque_lo, gains.torque_hi)
