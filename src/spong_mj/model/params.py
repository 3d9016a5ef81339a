"""Physical parameters of the Acrobot (Spong 1995, Table 1) and their checks.

The parameters a simulation uses are read back from the compiled MuJoCo model
(`spong_mj.model.mjcf.params_from_model`): the MJCF file is the one source of truth.
`PAPER_TABLE1` is the paper's table, kept to check that the shipped model
reproduces it and to print beside what a model gives.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, NamedTuple

from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option

# Names, units and meaning, in the paper's notation.
PARAM_DOCS: dict[str, str] = {
    "m1": "mass of link 1 [kg]",
    "m2": "mass of link 2 [kg]",
    "l1": "length of link 1 (shoulder to elbow) [m]",
    "l2": "length of link 2 (elbow to tip) [m]",
    "lc1": "distance shoulder -> centre of mass of link 1 [m]",
    "lc2": "distance elbow -> centre of mass of link 2 [m]",
    "I1": "moment of inertia of link 1 about its centre of mass [kg m^2]",
    "I2": "moment of inertia of link 2 about its centre of mass [kg m^2]",
    "g": "gravitational acceleration [m/s^2]",
}

# the keywords that choose a model, declared once for every capability that takes them (their defaults: each one's)
MODEL_OPTION = Option("MJCF file", kind="file", metavar="PATH", optional=True, default_text="models/acrobot.xml")
SET_OPTION = Option(f"override a model parameter, repeatable ({', '.join(PARAM_DOCS)})", kind="assignments",
                    metavar="NAME=VALUE", dest="overrides")
PLANT_SET_OPTION = Option("a plant parameter different from the controller's model (repeatable; the controller keeps"
                          " the nominal model)", kind="assignments", metavar="NAME=VALUE")

# The parameters a simulated plant can vary (l2 does not enter eqs. (1)-(2)).
PARAM_RANGE = (1e-9, 1e9)  # SI units: m1 = 1e308 overflowed the LQR design, g = 1e-300 left it singular
PLANT_AXES = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g")


class Lumped(NamedTuple):
    """The five inertial constants that eqs. (1)-(2) depend on, and g.

    theta1 = m1 lc1^2 + m2 l1^2 + I1, theta2 = m2 lc2^2 + I2, theta3 = m2 l1 lc2,
    theta4 = m1 lc1 + m2 l1, theta5 = m2 lc2.  Fields may be floats or (traced)
    arrays, so a batch of plants is a `Lumped` of arrays.
    """

    theta1: Any
    theta2: Any
    theta3: Any
    theta4: Any
    theta5: Any
    g: Any


def lumped_constants(m1, m2, l1, lc1, lc2, I1, I2, g) -> Lumped:
    """Lumped constants from physical parameters (floats or arrays)."""
    return Lumped(
        theta1=m1 * lc1**2 + m2 * l1**2 + I1,
        theta2=m2 * lc2**2 + I2,
        theta3=m2 * l1 * lc2,
        theta4=m1 * lc1 + m2 * l1,
        theta5=m2 * lc2,
        g=g,
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class AcrobotParams:
    """Acrobot parameters in SI units, checked on construction (see PARAM_DOCS)."""

    m1: float
    m2: float
    l1: float
    l2: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    g: float

    def __post_init__(self) -> None:
        for name in PARAM_DOCS:
            value = getattr(self, name)
            if real_number(value) is None:  # NumPy scalars and 0-d arrays are numbers too
                raise InputError(f"parameter {name} must be a number, got {value!r}")
            value = float(real_number(value))
            object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise InputError(f"parameter {name} must be finite, got {value}")
            if value <= 0.0:
                raise InputError(
                    f"parameter {name} must be > 0 ({PARAM_DOCS[name]}), got {value}"
                )
            if not PARAM_RANGE[0] <= value <= PARAM_RANGE[1]:
                raise InputError(
                    f"parameter {name} must lie in [{PARAM_RANGE[0]:g}, {PARAM_RANGE[1]:g}] ({PARAM_DOCS[name]};"
                    f" beyond, eqs. (1)-(2) overflow or vanish in floating point), got {value:g}"
                )
        for lc, l in (("lc1", "l1"), ("lc2", "l2")):
            if not getattr(self, lc) <= getattr(self, l):
                raise InputError(
                    f"parameter {lc}={getattr(self, lc)} must lie in (0, {l}={getattr(self, l)}]"
                    " (the centre of mass lies on the link)"
                )

    def replace(self, overrides: Mapping[str, float]) -> "AcrobotParams":
        """A copy with some parameters changed; unknown names are refused."""
        unknown = sorted(set(overrides) - set(PARAM_DOCS))
        if unknown:
            raise InputError(
                f"unknown parameter {unknown[0]!r}; allowed: {', '.join(PARAM_DOCS)}"
            )
        return dataclasses.replace(self, **dict(overrides))

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    def lumped(self) -> Lumped:
        """The constants theta1..theta5 and g of eqs. (1)-(2)."""
        return lumped_constants(
            self.m1, self.m2, self.l1, self.lc1, self.lc2, self.I1, self.I2, self.g
        )

    @property
    def coupling_margin(self) -> float:
        """I2 - m2 lc2 (l1 - lc2): positive iff strong inertial coupling holds.

        d12 = m2 (lc2^2 + l1 lc2 cos q2) + I2 is smallest at q2 = pi, where it
        equals this margin; Sigma1 (eq. 8) divides by d12.
        """
        return self.I2 - self.m2 * self.lc2 * (self.l1 - self.lc2)

    @property
    def strong_inertial_coupling(self) -> bool:
        """Whether d12 != 0 for all q2 (needed by the non-collocated PFL, Sigma1)."""
        return self.coupling_margin > 0.0


# Table 1 of the paper, as printed.  (Its inertias are m l^2 / 12 rounded:
# 1/12 = 0.0833 and 4/12 = 0.333.)
PAPER_TABLE1 = AcrobotParams(
    m1=1.0, m2=1.0, l1=1.0, l2=2.0, lc1=0.5, lc2=1.0, I1=0.083, I2=0.33, g=9.8
)
