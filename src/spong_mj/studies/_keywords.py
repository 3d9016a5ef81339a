"""Keywords of the API's study functions (`basin_of_attraction`, `rank_robustness`, `validation_report`):
the commands' long options with '_' for '-', the names of earlier versions as deprecated aliases, and
the model from `model` and `set` as the commands' --model and --set give it."""

from __future__ import annotations

import math
import numbers
import os
import warnings
from typing import Any, Mapping

from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option

# the keywords the batched studies share, declared once (their defaults are each function's; the model's and the
# supervisor's: spong_mj.model.params, spong_mj.control.supervisor)
ENGINE = Option("the batch's engine: mjx (MJX) or analytic (JAX eqs. 1-2)", kind="choice", choices=("mjx", "analytic"))
DTYPE = Option("the batch's precision", kind="choice", choices=("float32", "float64"))
FORCE = Option("overwrite an existing --out", kind="switch")


def keyword_names(fn) -> list[str]:
    """The keywords of a function by name (its **old catch-all left out)."""
    import inspect

    return [n for n, p in inspect.signature(fn).parameters.items() if p.kind is not p.VAR_KEYWORD]


def renamed(function: str, given: dict[str, Any], old: Mapping[str, Any], aliases: Mapping[str, str],
            allowed: list[str]) -> dict[str, Any]:
    """given (the keywords by their commands' names, None: not given) with the values of `old`, the
    keywords of earlier versions (aliases: old name -> command name), moved to their new names, each
    with a DeprecationWarning; a keyword that is neither is refused (allowed: the function's keywords,
    listed), and so is a value given under both names."""
    unknown = [k for k in old if k not in aliases]
    if unknown:
        raise InputError(f"{function}: unknown keyword {unknown[0]!r}; allowed: {', '.join(allowed)}"
                         f" (the command's long options with _ for -)")
    out = dict(given)
    for name, value in old.items():
        new = aliases[name]
        warnings.warn(f"{function}({name}=...) is deprecated: write {new}=... (the command's"
                      f" --{new.replace('_', '-')})", DeprecationWarning, stacklevel=3)
        if out.get(new) is not None:
            raise InputError(f"{function}: give {new}= or its old name {name}=, not both")
        out[new] = value
    return out


def study_model(function: str, model, set: Mapping[str, float] | None):
    """The model of a study: an AcrobotModel as it is, or the MJCF at path `model` (None: the packaged one)
    with the parameters of `set` (NAME -> value), as --model and --set give it."""
    from spong_mj.model.mjcf import AcrobotModel, load_model

    if isinstance(model, AcrobotModel):
        if set:
            raise InputError(f"{function}: give `set` with a model path (or None), not with a loaded AcrobotModel")
        return model
    if model is not None and not isinstance(model, (str, os.PathLike)):
        raise InputError(f"{function}: model must be an AcrobotModel, an MJCF path or None, got {type(model).__name__}")
    if set is not None and not isinstance(set, Mapping):
        raise InputError(f"{function}: set must be a mapping NAME -> value, got {set!r}")
    return load_model(model, dict(set or {}))


def whole(function: str, name: str, value, low: int) -> int:
    """A whole number >= low (NumPy's integers too), or an InputError naming the option."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise InputError(f"{name} must be a whole number >= {low}, got {value!r}", options=(name,), context=function)
    return int(value)


def number(function: str, name: str, value, *, low: float = 0.0, closed: bool = False, finite: bool = True) -> float:
    """A real number above low (>= low where closed; inf allowed unless finite), or an InputError."""
    v = real_number(value)
    if v is None or math.isnan(v) or (finite and math.isinf(v)) or v < low or (v == low and not closed):
        what = f"{'>=' if closed else '>'} {low:g}" + ("" if finite else " (inf for none)")
        raise InputError(f"{name} must be a {'finite ' if finite else ''}number {what}, got {value!r}", options=(name,),
                         context=function)
    return float(v)


def choice(function: str, name: str, value, allowed) -> str:
    if value not in allowed:
        raise InputError(f"{name} {value!r} unknown; allowed: {', '.join(allowed)}", options=(name,), context=function)
    return value
