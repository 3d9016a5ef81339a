"""Control laws as a small protocol: the four built-in laws and the ones users add.

A `Law` is a named object that declares its gains (`Gain`: name, default,
allowed range), numeric settings that are not mapped by default, static options
(`Option`: a string out of a few choices), and a pure torque function

    torque(M, b, x, gains, nominal, **options) -> tau

of the mass matrix M (2x2), the bias forces b = h + phi (2,), the state
x = (q1, q2, dq1, dq2) in paper coordinates, the law's gains and settings (a
NamedTuple with one field per name: floats, or arrays under vmap) and what the
controller knows of the plant (`Nominal`: LQR gain K, Riccati solution S, the
lumped constants of its model).  Written against `spong_mj.core.namespace.namespace`, one
function runs with MuJoCo C's terms (NumPy), inside jax.jit / vmap / lax.scan
(MJX, analytic) and in the fused kernel (`Vec` components); `paths` says which
of these a law supports.  The supervisor (LQR switch, capture region, torque
limit, feedback modes) and the metrics apply to every law unchanged.

Built in:
- Sigma1, non-collocated PFL (eqs. 7-13): q1'' = v1, v1 = kp (q1d - q1) - kd dq1.
- Sigma2, collocated PFL (eqs. 29-35): q2'' = v2, v2 = kp (q2d - q2) - kd dq2,
  q2d = alpha * arctan(dq1) (eq. 34), or alpha * sat(dq1), alpha * sgn(dq1).
- Energy shaping (Spong's later law; Underactuated Robotics, acrobot chapter):
  collocated PFL with q2'' = -k1 q2 - k2 dq2 + k3 sat(dq1 (E - E_top)).
- LQR balance (eqs. 24-28): tau = -K x~, x~ = (q1 - pi/2, q2, dq1, dq2), angles wrapped.

A user's law defined in a file of their own is used from Python by passing the
object, and from every command line as `--controller package.module:NAME`.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import importlib
import math
import os
import traceback
from typing import Any, Callable, Mapping, NamedTuple

from spong_mj.control.declarations import Gain, LQRWeights, Option
from spong_mj.control.dfki import dfki_energy_torque, dfki_pfl_torque
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import namespace
from spong_mj.model import analytic
from spong_mj.model.coords import upright_error
from spong_mj.model.params import PLANT_AXES, AcrobotParams, Lumped

PATHS = ("numpy", "jax", "fused")  # MuJoCo C loop, jax.numpy under jit/vmap, Vec components in the fused kernel


class Nominal(NamedTuple):
    """What the controller knows of the plant: LQR gain K (4,), Riccati S (4, 4), model constants."""

    K: object
    S: object
    lumped: Lumped


@dataclasses.dataclass(frozen=True, kw_only=True)
class Law:
    """A control law: name, gains, settings, options and its torque function (see the module doc).

    title: what summaries print, formatted with the options ('Sigma2 (collocated PFL, {reference} reference)').
    gains: the numbers a map or a tuner varies; settings: numbers with a default that are not mapped
    unless asked.  balance_only: the law balances by itself (the LQR): it starts in balance mode and
    the supervisor never switches.  requires: params -> None, or the reason the law cannot control
    that plant (checked before any run).  paths: where the torque function runs (PATHS).  lqr: the
    weights of the balancing LQR its controller designs (default Q = I, R = 1).
    """

    name: str
    torque: Callable[..., Any]
    title: str = ""
    gains: tuple[Gain, ...] = ()
    settings: tuple[Gain, ...] = ()
    options: tuple[Option, ...] = ()
    balance_only: bool = False
    requires: Callable[[AcrobotParams], str | None] | None = None
    paths: tuple[str, ...] = PATHS
    lqr: LQRWeights = LQRWeights()
    doc: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"a law needs a name, got {self.name!r}")
        if not callable(self.torque):
            raise InputError(f"law {self.name!r}: torque must be a function, got {self.torque!r}")
        names = [g.name for g in self.numbers()] + [o.name for o in self.options]
        if len(set(names)) != len(names):
            raise InputError(f"law {self.name!r}: a gain, setting or option name is given twice ({', '.join(names)})")
        taken = [n for n in names if n in PLANT_AXES or n in ("rho", "seed")]
        if taken:
            raise InputError(f"law {self.name!r}: {taken[0]!r} names a map axis of its own (plant parameters, rho, seed)")
        if not isinstance(self.lqr, LQRWeights):
            raise InputError(f"law {self.name!r}: lqr must be an LQRWeights, got {self.lqr!r}")
        bad = [p for p in self.paths if p not in PATHS]
        if bad:
            raise InputError(f"law {self.name!r}: unknown path {bad[0]!r}; allowed: {', '.join(PATHS)}")
        object.__setattr__(self, "title", self.title or self.name)

    def numbers(self) -> tuple[Gain, ...]:
        """Gains, then settings: the traced numbers the torque function receives."""
        return self.gains + self.settings

    def gain_names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.gains)

    def number_names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.numbers())

    def values_type(self) -> type:
        """The NamedTuple type of the numbers passed to `torque` (one field per gain and setting)."""
        return _values_type(self.name, self.number_names())

    def defaults(self) -> dict[str, Any]:
        return {**{g.name: g.default for g in self.numbers()}, **{o.name: o.default for o in self.options}}

    def check_plant(self, params: AcrobotParams) -> None:
        reason = self.requires(params) if self.requires else None
        if reason:
            raise InputError(reason)

    def supports(self, path: str) -> bool:
        return path in self.paths


@functools.lru_cache(maxsize=None)
def _values_type(law: str, names: tuple[str, ...]) -> type:
    return collections.namedtuple(f"{law.title().replace('_', '')}Gains".replace(" ", ""), names)


# --- the built-in laws --------------------------------------------------------------


def pfl1_torque(M, b, x, kp, kd, q1_des):
    """Sigma1 (eqs. 9-10, 13): tau = d1_bar v1 + h1_bar + phi1_bar, making q1'' = v1.

    d1_bar = d21 - d22 d11 / d12, h1_bar + phi1_bar = b2 - d22 b1 / d12 (b = h + phi);
    q1d constant, so q1d' = q1d'' = 0 in eq. (13).
    """
    d11, d12, d21, d22 = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    v1 = kp * (q1_des - x[..., 0]) - kd * x[..., 2]
    return (d21 - d22 * d11 / d12) * v1 + b[..., 1] - d22 * b[..., 0] / d12


def collocated_torque(M, b, v2):
    """Sigma2 (eqs. 30-31): tau = d2_bar v2 + h2_bar + phi2_bar, making q2'' = v2.

    d2_bar = d22 - d21 d12 / d11, h2_bar + phi2_bar = b2 - d21 b1 / d11.
    """
    d11, d12, d21, d22 = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    return (d22 - d21 * d12 / d11) * v2 + b[..., 1] - d21 * b[..., 0] / d11


REFERENCES = ("atan", "sat", "sgn")


def q2_reference(dq1, alpha, shape: str):
    """q2d as a first-and-third-quadrant function of dq1: eq. (34) and the paper's alternatives."""
    xp = namespace(dq1, alpha)
    if shape == "atan":
        return alpha * xp.arctan(dq1)
    if shape == "sat":
        return alpha * xp.clip(dq1, -1.0, 1.0)
    if shape == "sgn":
        return alpha * xp.sign(dq1)
    raise ValueError(f"unknown reference shape {shape!r}; allowed: {', '.join(REFERENCES)}")


def pfl2_torque(M, b, x, kp, kd, alpha, shape: str = "atan"):
    """Sigma2 swing-up (eqs. 31, 34-35): v2 = kp (q2d - q2) - kd dq2, q2d = alpha f(dq1)."""
    v2 = kp * (q2_reference(x[..., 2], alpha, shape) - x[..., 1]) - kd * x[..., 3]
    return collocated_torque(M, b, v2)


def energy_torque(M, b, x, k1, k2, k3, c: Lumped):
    """Energy shaping through Sigma2: v2 = -k1 q2 - k2 dq2 + k3 sat(dq1 (E - E_top)).

    E is the total energy of the controller's model c; E_top that of the upright rest.
    """
    xp = namespace(x, M)
    e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
    v2 = -k1 * x[..., 1] - k2 * x[..., 3] + k3 * xp.clip(x[..., 2] * e_err, -1.0, 1.0)
    return collocated_torque(M, b, v2)


def lqr_torque(x, K):
    """Eq. (28) u = -K x~ with x~ = upright_error(x) (angles wrapped to [-pi, pi)).

    Sums and products are written out over the four components (here and in
    lyapunov_value) so that inside a vmapped scan XLA fuses them with the rest of
    the step instead of launching a reduction or a matrix product per step.
    """
    e = upright_error(x)
    return -sum(K[i] * e[..., i] for i in range(4))


def lyapunov_value(x, S):
    """x~' S x~: the LQR's cost-to-go at the wrapped deviation from upright."""
    e = upright_error(x)
    return sum(S[i][j] * e[..., i] * e[..., j] for i in range(4) for j in range(4))


def _sigma1_requires(params: AcrobotParams) -> str | None:
    if params.strong_inertial_coupling:
        return None
    return ("Sigma1 (pfl1) needs strong inertial coupling, I2 > m2 lc2 (l1 - lc2), so that d12 != 0 for all q2;"
            f" these parameters give I2 - m2 lc2 (l1 - lc2) = {params.coupling_margin:.4g}")


# Documented defaults: each swings up from x0 = (-pi/2 + 0.1, 0, 0, 0) and balances with the default
# capture region x~'Sx~ < 30 (tests/control/test_controllers.py, docs/controllers.md); DFKI's laws' defaults are
# DFKI's (dfki_energy's is not captured so: docs/controllers.md).
PFL1 = Law(
    name="pfl1", title="Sigma1 (non-collocated PFL)",
    torque=lambda M, b, x, g, nominal: pfl1_torque(M, b, x, g.kp, g.kd, g.q1_des),
    gains=(Gain("kp", 40.0, "proportional gain of Sigma1 [1/s^2]"), Gain("kd", 8.0, "derivative gain of Sigma1 [1/s]")),
    settings=(Gain("q1_des", math.pi / 2, "Sigma1 target q1 [rad]", lo=-math.inf),),
    requires=_sigma1_requires, doc="non-collocated partial feedback linearization, eqs. (7)-(13)",
)
PFL2 = Law(
    name="pfl2", title="Sigma2 (collocated PFL, {reference} reference)",
    torque=lambda M, b, x, g, nominal, reference: pfl2_torque(M, b, x, g.kp, g.kd, g.alpha, reference),
    gains=(Gain("kp", 100.0, "proportional gain of Sigma2 [1/s^2]"), Gain("kd", 6.0, "derivative gain of Sigma2 [1/s]"),
           Gain("alpha", 0.52, "Sigma2 reference amplitude [rad]")),
    options=(Option("reference", "atan", REFERENCES, "Sigma2 reference shape q2d = alpha f(dq1): atan (eq. 34), sat or sgn"),),
    doc="collocated partial feedback linearization, eqs. (29)-(35)",
)
ENERGY = Law(
    name="energy", title="energy shaping (collocated PFL)",
    torque=lambda M, b, x, g, nominal: energy_torque(M, b, x, g.k1, g.k2, g.k3, nominal.lumped),
    gains=(Gain("k1", 2.0, "energy law: q2 gain [1/s^2]"), Gain("k2", 2.0, "energy law: dq2 gain [1/s]"),
           Gain("k3", 30.0, "energy law: energy-pumping gain", closed_lo=True)),
    doc="q2'' = -k1 q2 - k2 dq2 + k3 sat(dq1 (E - E_top)) through collocated PFL",
)
LQR = Law(
    name="lqr", title="LQR balance only", torque=lambda M, b, x, g, nominal: lqr_torque(x, nominal.K),
    balance_only=True, doc="tau = -K x~ (eq. 28), K of eq. (27)",
)
# DFKI's LQRController's default weights (controller/lqr/lqr_controller.py, set_cost_parameters: Q = I,
# R = 0.01 I on both torques; the shoulder's column of B is zero on the acrobot, so R = 0.01 on the elbow)
DFKI_LQR = LQRWeights(q=(1.0, 1.0, 1.0, 1.0), r=0.01)
DFKI_PFL = Law(
    name="dfki_pfl", title="DFKI's non-collocated PFL",
    torque=lambda M, b, x, g, nominal: dfki_pfl_torque(M, b, x, g.k1, g.k2, g.k3, g.kick, nominal.lumped),
    gains=(Gain("k1", 44.0, "DFKI PFL: q1 gain (kpos) [1/s^2]"), Gain("k2", 9.0, "DFKI PFL: dq1 gain (kvel) [1/s]"),
           Gain("k3", 0.0, "DFKI PFL: energy gain (ken)", closed_lo=True)),
    settings=(Gain("kick", 500.0, "DFKI PFL: the torque at rest near hanging (its torque limit) [N m]"),),
    requires=_sigma1_requires, lqr=DFKI_LQR,
    doc="DFKI's non-collocated PFL (spong_mj.control.dfki): q1 wrapped, the kick at rest",
)
DFKI_ENERGY = Law(
    name="dfki_energy", title="Xin's energy controller (DFKI's)",
    torque=lambda M, b, x, g, nominal: dfki_energy_torque(M, b, x, g.kp, g.kd, g.kv, nominal.lumped),
    gains=(Gain("kp", 61.2, "Xin: q2 gain [1/s^2]"), Gain("kd", 35.8, "Xin: energy-term gain"),
           Gain("kv", 66.3, "Xin: dq2 gain [1/s]")),
    lqr=DFKI_LQR, doc="Xin's energy controller as DFKI's EnergyController (spong_mj.control.dfki)",
)
BUILTIN_LAWS: dict[str, Law] = {law.name: law for law in (PFL1, PFL2, ENERGY, LQR, DFKI_PFL, DFKI_ENERGY)}
LAWS = tuple(BUILTIN_LAWS)


def builtin_numbers() -> dict[str, Gain]:
    """Every gain and setting name of the built-in laws (the command lines' gain options), first declaration."""
    out: dict[str, Gain] = {}
    for law in BUILTIN_LAWS.values():
        for g in law.numbers():
            out.setdefault(g.name, g)
    return out


def resolve_law(spec: "str | Law") -> Law:
    """A Law from a built-in name ('pfl1', 'pfl2', 'energy', 'lqr'), an import path 'package.module:NAME'
    or a Law object (returned as it is)."""
    if isinstance(spec, Law):
        return spec
    if not isinstance(spec, str):
        raise InputError(f"controller must be a law name, MODULE:NAME or a spong_mj Law, got {spec!r}")
    if spec in BUILTIN_LAWS:
        return BUILTIN_LAWS[spec]
    module_name, sep, attr = spec.partition(":")
    if not sep:
        raise InputError(f"controller {spec!r} unknown; allowed: {', '.join(LAWS)} or an import path MODULE:NAME")
    if not module_name or not attr:
        raise InputError(f"controller {spec!r}: expected an import path MODULE:NAME, e.g. mylaws:BANG_BANG")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise InputError(f"controller {spec!r}: cannot import module {module_name!r} ({exc})") from None
    except Exception as exc:  # noqa: BLE001  whatever the module raises as it is imported, in one line
        raise InputError(f"controller {spec!r}: cannot import module {module_name!r} ({_import_error(exc)})") from None
    except SystemExit as exc:  # sys.exit() at import: not the run's exit status
        raise InputError(f"controller {spec!r}: module {module_name!r} called sys.exit({exc.code!r}) as it was"
                         f" imported ({_import_error(exc)}): a law module must only define laws") from None
    obj = getattr(module, attr, None)
    if obj is None:
        raise InputError(f"controller {spec!r}: module {module_name!r} has no attribute {attr!r}")
    if not isinstance(obj, Law):
        raise InputError(f"controller {spec!r} is a {type(obj).__name__}, not a spong_mj.Law")
    return obj


def _import_error(exc: BaseException) -> str:
    """'ZeroDivisionError: division by zero at mylaws.py:3': the error and where in the module's code it arose."""
    if isinstance(exc, SyntaxError):
        return f"SyntaxError: {exc.msg} at {os.path.basename(exc.filename or '?')}:{exc.lineno}"
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")]
    where = f" at {os.path.basename(frames[-1].filename)}:{frames[-1].lineno}" if frames else ""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}{where}"


def law_spec(law: Law, given: "str | Law") -> str:
    """How a result records the law: the name or import path it was given by, else the law's name."""
    return given if isinstance(given, str) else law.name


def describe_parameters(law: Law) -> str:
    """'its gains: kp, kd; settings: q1_des' (what error messages list)."""
    parts = [f"its gains: {', '.join(law.gain_names()) or 'none'}"]
    if law.settings:
        parts.append(f"settings: {', '.join(g.name for g in law.settings)}")
    if law.options:
        parts.append(f"options: {', '.join(o.name for o in law.options)}")
    return "; ".join(parts)


def check_values(law: Law, values: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, str]]:
    """Split and check gain/setting/option values for `law`: (numbers, options), defaults filled in.

    Names the law does not have are refused, naming its gains."""
    numbers = {g.name: g for g in law.numbers()}
    options = {o.name: o for o in law.options}
    unknown = [k for k in values if k not in numbers and k not in options]
    if unknown:
        raise InputError(f"{unknown[0]} is not a gain of {law.name} ({describe_parameters(law)})")
    nums = {name: g.check(values.get(name, g.default)) for name, g in numbers.items()}
    opts = {name: o.check(values.get(name, o.default)) for name, o in options.items()}
    return nums, opts
