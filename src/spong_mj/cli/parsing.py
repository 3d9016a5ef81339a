"""Text to values: what the command lines and TOML files accept, parsed into the library's arguments.

'LO:HI:N' axes, 'NAME=VALUE' parameter assignments, 'NAME=±PCT:N' plant variations,
'q1,q2,dq1,dq2' states and numbers written as arithmetic of literals and pi; and argparse's number types
(finite, positive and non-negative floats, positive whole numbers).
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.model.params import PARAM_DOCS, PLANT_AXES


def defaults_of(function) -> dict[str, Any]:
    """A capability's keyword defaults, from its signature (the one definition the command's flags show)."""
    import inspect

    return {n: p.default for n, p in inspect.signature(function).parameters.items() if p.default is not p.empty}


def parse_names(text: str, flag: str, allowed, noun: str = "name") -> tuple[str, ...]:
    """'A,B,...' -> (A, B, ...): at least one name, each of `allowed`, none empty or given twice."""
    names = tuple(n.strip() for n in text.split(","))
    choices = ", ".join(allowed)
    if not any(names):
        raise InputError(f"{flag} {text!r} names no {noun}; allowed: {choices}")
    for i, name in enumerate(names):
        if not name:
            raise InputError(f"{flag} {text!r} has an empty item; allowed: {choices}")
        if name not in allowed:
            raise InputError(f"{flag}: unknown {noun} {name!r}; allowed: {choices}")
        if name in names[:i]:
            raise InputError(f"{flag} {text!r} names {name} twice; allowed (each once): {choices}")
    return names


def parse_assignment(text: str, flag: str = "--set") -> tuple[str, float]:
    """Parse 'NAME=VALUE' (as given to --set or --plant-set, `flag`) into (name, value)."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise InputError(f"{flag} expects NAME=VALUE, got {text!r}")
    if name not in PARAM_DOCS:
        raise InputError(f"unknown parameter {name!r} in {flag}; allowed: {', '.join(PARAM_DOCS)}")
    try:
        number = float(value)
    except ValueError:
        raise InputError(f"{flag} {name}: {value!r} is not a number") from None
    return name, number


def parse_joint_pair(text: str, flag: str) -> tuple[float, float]:
    """Parse 'A,B' (shoulder, elbow) of finite numbers >= 0."""
    parts = text.split(",")
    try:
        values = tuple(float(a) for a in parts)
    except ValueError:
        values = ()
    if len(values) != 2 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise InputError(f"{flag} expects two finite numbers >= 0 (shoulder,elbow), got {text!r}")
    return values


def parse_state(text: str, name: str = "--x0") -> np.ndarray:
    """Parse 'q1,q2,dq1,dq2' (paper coordinates, rad and rad/s); 'pi' is understood."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise InputError(f"{name} expects 4 comma-separated numbers q1,q2,dq1,dq2, got {text!r}")
    values = []
    for part in parts:
        try:
            values.append(float(eval_number(part)))
        except ValueError:
            raise InputError(f"{name}: {part!r} is not a number (q1,q2,dq1,dq2)") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{name} must be finite, got {text!r}")
    return np.asarray(values)


def eval_number(text: str) -> float:
    """A number written as arithmetic of literals and pi: '1.5', '-pi/2', '-pi/2+0.1', '0.5*pi'."""
    try:
        return float(text)
    except ValueError:
        pass
    import ast
    import operator

    ops = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.USub: operator.neg, ast.UAdd: operator.pos}

    def ev(node):
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.BinOp) and type(node.op) in ops:
            return ops[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in ops:
            return ops[type(node.op)](ev(node.operand))
        raise ValueError(text)

    try:
        return ev(ast.parse(text.strip().lower(), mode="eval").body)
    except (SyntaxError, ZeroDivisionError, RecursionError):
        raise ValueError(text) from None


def parse_axis(value: Any, name: str) -> tuple[float, ...]:
    """An axis: 'LO:HI:N' (inclusive, like numpy.linspace), a single number, or a list ('A,B,C' or a TOML list)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        values = [_number(v, name) for v in np.asarray(value, dtype=object).ravel()]
        if not values:
            raise InputError(f"--{name}: an empty list of values")
        return tuple(values)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (_number(value, name),)
    if not isinstance(value, str):
        raise InputError(f"--{name}: expected LO:HI:N or a number, got {value!r}")
    if "," in value:
        return parse_axis([v.strip() for v in value.split(",")], name)
    parts = value.split(":")
    if len(parts) == 1:
        return (_number(parts[0], name),)
    if len(parts) != 3:
        raise InputError(f"--{name} {value!r}: expected LO:HI:N (inclusive) or a single number")
    lo, hi = _number(parts[0], name), _number(parts[1], name)
    try:
        n = int(parts[2])
    except ValueError:
        raise InputError(f"--{name} {value!r}: N must be a whole number, got {parts[2]!r}") from None
    if n <= 0:
        raise InputError(f"--{name} {value!r}: N must be >= 1, got {n}")
    if lo > hi:
        raise InputError(f"--{name} {value!r}: LO must not exceed HI ({lo:g} > {hi:g})")
    if n == 1 and lo != hi:
        raise InputError(f"--{name} {value!r}: N = 1 needs LO = HI (or give a single number)")
    from spong_mj.maps.gain_map import check_axis_length

    check_axis_length(name, n)
    return tuple(float(v) for v in np.linspace(lo, hi, n))


def _number(v: Any, name: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        try:
            x = float(eval_number(v)) if isinstance(v, str) else math.nan
        except ValueError:
            raise InputError(f"--{name}: {v!r} is not a number") from None
        if not isinstance(v, str):
            raise InputError(f"--{name}: {v!r} is not a number") from None
    if not math.isfinite(x):
        raise InputError(f"--{name}: {v!r} is not finite")
    return x


def parse_vary(text: str) -> tuple[str, float, int]:
    """'NAME=±PCT:N' (also '+-PCT:N' or 'PCT:N'): N plants with NAME scaled by 1 + linspace(-PCT, PCT, N) %."""
    name, sep, rest = str(text).partition("=")
    name = name.strip()
    if not sep or name not in PLANT_AXES:
        raise InputError(f"--vary {text!r}: expected NAME=±PCT:N with NAME in {', '.join(PLANT_AXES)}")
    rest = rest.strip().lstrip("±").removeprefix("+-").removeprefix("+/-")
    pct, sep, n = rest.partition(":")
    try:
        pct_v, n_v = float(pct.rstrip("%")), int(n)
    except ValueError:
        raise InputError(f"--vary {text!r}: expected NAME=±PCT:N, e.g. m2=±10:5") from None
    if not (math.isfinite(pct_v) and 0 <= pct_v < 100) or n_v < 1:
        raise InputError(f"--vary {text!r}: PCT must lie in [0, 100) and N >= 1")
    return name, pct_v, n_v


# argparse types: a number that argparse refuses in one line, naming the text and what is allowed
def _float_type(kind: str, check: Callable[[float], bool], infinite: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if math.isnan(value) or (math.isinf(value) and not infinite) or not check(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be {kind}")
        return value

    parse.__name__ = kind
    return parse


finite_float = _float_type("a finite number", lambda v: True)
positive_float = _float_type("a finite number > 0", lambda v: v > 0)
nonnegative_float = _float_type("a finite number >= 0", lambda v: v >= 0)
positive_or_inf = _float_type("a number > 0 (inf for none)", lambda v: v > 0, infinite=True)


def bounded_int(low: int, high: int):
    """An argparse type: a whole number in low..high."""
    def parse(text: str) -> int:
        value = _whole(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text!r} must be a whole number in {low}..{high}")
        return value

    parse.__name__ = f"whole number in {low}..{high}"
    return parse


def whole_at_least(low: int):
    """An argparse type: a whole number >= low."""
    def parse(text: str) -> int:
        value = _whole(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"{text!r} must be a whole number >= {low}")
        return value

    parse.__name__ = f"whole number >= {low}"
    return parse


def _whole(text: str) -> int:
    """A whole number, also written with an exponent (1e6)."""
    try:
        return int(text)
    except ValueError:
        try:
            number = float(text)
        except ValueError:
            number = math.nan
        if not (math.isfinite(number) and number == int(number)):
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        return int(number)


def positive_int(text: str) -> int:
    """A whole number > 0, also written with an exponent (1e6)."""
    value = _whole(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number > 0")
    return value


def check_model_file(text: str) -> str:
    """An MJCF path that names an existing file (a folder or a missing path is refused)."""
    from spong_mj.core.files import existing_file

    existing_file(text, "model file")
    return text


def model_file(text: str) -> str:
    """check_model_file as an argparse type."""
    try:
        return check_model_file(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
