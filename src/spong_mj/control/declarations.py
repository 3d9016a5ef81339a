"""What a law declares besides its torque function: its numbers (`Gain`: gains and settings, with defaults and
allowed ranges), its static choices (`Option`) and the weights of the balancing LQR its controller designs
(`LQRWeights`, eq. 27).  `spong_mj.control.laws` builds laws of them."""

from __future__ import annotations

import dataclasses
import math

from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError


@dataclasses.dataclass(frozen=True)
class Gain:
    """A numeric parameter of a law: its default and the allowed range.

    Allowed: finite values v with lo < v <= hi (lo <= v when `closed_lo`).
    log: the range spans decades (searched log-scaled by tuners).
    """

    name: str
    default: float
    doc: str = ""
    lo: float = 0.0
    hi: float = math.inf
    closed_lo: bool = False
    log: bool = False

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise InputError(f"gain name {self.name!r} must be a Python identifier")
        self.check(self.default)

    def check(self, value) -> float:
        """The value as a float, or an InputError naming the gain and what is allowed."""
        number = real_number(value)  # NumPy scalars and 0-d arrays too
        if number is None or not math.isfinite(number):
            raise InputError(f"{self.name} must be a finite number, got {value!r}")
        if number < self.lo or (number == self.lo and not self.closed_lo) or number > self.hi:
            raise InputError(f"{self.name} must be {self.allowed()}, got {number}")
        return float(number)

    def allowed(self) -> str:
        if math.isinf(self.lo) and math.isinf(self.hi):
            return "finite"
        low = f"{'>=' if self.closed_lo else '>'} {self.lo:g}" if not math.isinf(self.lo) else ""
        if math.isinf(self.hi):
            return low
        return f"in {'[' if self.closed_lo else '('}{self.lo:g}, {self.hi:g}]" if low else f"<= {self.hi:g}"


@dataclasses.dataclass(frozen=True)
class Option:
    """A static choice of a law (a string; jit specializes on it)."""

    name: str
    default: str
    choices: tuple[str, ...]
    doc: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise InputError(f"option name {self.name!r} must be a Python identifier")
        if isinstance(self.choices, str) or not self.choices or not all(isinstance(c, str) for c in self.choices):
            raise InputError(f"option {self.name}: choices must be a non-empty tuple of strings, got {self.choices!r}")
        object.__setattr__(self, "choices", tuple(self.choices))
        if len(set(self.choices)) != len(self.choices):
            raise InputError(f"option {self.name}: choices {self.choices!r} name a choice twice")
        if self.default not in self.choices:
            raise InputError(f"option {self.name}: default {self.default!r} is not one of its choices"
                             f" ({', '.join(self.choices)})")

    def check(self, value) -> str:
        if value not in self.choices:
            raise InputError(f"{self.name} {value!r} unknown; allowed: {', '.join(self.choices)}")
        return str(value)


@dataclasses.dataclass(frozen=True)
class LQRWeights:
    """The weights of the balancing LQR a law's controller carries (eq. 27): Q = diag(q) on
    x~ = (q1 - pi/2, q2, dq1, dq2), R = r on the elbow torque.  Default: Q = I, R = 1, the package's LQR."""

    q: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    r: float = 1.0

    def __post_init__(self) -> None:
        try:
            q = tuple(real_number(v) for v in self.q) if not isinstance(self.q, str) else ()
        except TypeError:  # not a sequence
            q = ()
        if len(q) != 4 or any(v is None or not math.isfinite(v) or v < 0 for v in q):
            raise InputError(f"LQR weights: q must be four finite numbers >= 0 (the diagonal of Q), got {self.q!r}")
        r = real_number(self.r)
        if r is None or not math.isfinite(r) or r <= 0:
            raise InputError(f"LQR weights: r must be a finite number > 0, got {self.r!r}")
        object.__setattr__(self, "q", tuple(float(v) for v in q))
        object.__setattr__(self, "r", float(r))
