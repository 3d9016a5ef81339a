"""The option schema: each option of the library declared once, as a dataclass field or beside a function.

`option(default, help=..., unit=..., ...)` is a `dataclasses.field` whose metadata holds an `Option`:
the keyword's help, unit, allowed values and range; `@declare(name=Option(...), ...)` declares a
function's keywords the same way (their defaults stay in its signature).  The library checks values against it
(`check_declared`, errors naming the keyword), and the command line derives its flags, their help and
their parsing from the same declarations (`spong_mj.cli.options`).  A TOML file's keys are the keywords.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, Iterator

import numpy as np

from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError

# what a value is; the command line parses each kind from text (spong_mj.cli.options)
KINDS = ("number", "whole", "choice", "text", "state", "pair", "assignments", "variations", "file", "law", "pulses", "names",
         "switch")


@dataclasses.dataclass(frozen=True)
class Option:
    """One option: what it means (help), its unit, its kind (KINDS), allowed values (choices: of a
    'choice', or the names a 'names' list may hold) or range (minimum, strict: > instead of >=; finite:
    inf refused), the command line's metavar and group, and whether the command line has it as a flag
    of its own (cli=False: given another way, e.g. gains as axes)."""

    help: str
    kind: str = "number"
    unit: str = ""
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    strict: bool = False
    maximum: float | None = None  # inclusive
    finite: bool = True
    metavar: str | None = None
    cli: bool = True
    optional: bool = False  # None allowed (a default chosen at run time)
    group: str = ""  # the command line's group of flags in --help ("": the command's own)
    noun: str = "name"  # what one item of a 'names' list is, in messages
    repeat: bool = False  # the command line takes the flag more than once (a list of its values)
    dest: str | None = None  # the command line's name of the value where it differs (e.g. "overrides")
    default_text: str | None = None  # how --help writes the default where its value does not say it well


def option(default: Any, **spec) -> Any:
    """A dataclass field declaring an option (see `Option` for the keywords)."""
    return dataclasses.field(default=default, metadata={"option": Option(**spec)})


def declare(**options: Option):
    """Declare a function's keywords (`Option`s by keyword; each must be one of its keywords): kept on the
    function as `__options__`, read by `declared` (with the signature's defaults) and `check_keywords`."""

    def attach(function):
        keywords = inspect.signature(function).parameters
        unknown = [name for name in options if name not in keywords]
        if unknown:
            raise TypeError(f"{function.__qualname__} has no keyword {unknown[0]!r} to declare")
        function.__options__ = dict(options)
        return function

    return attach


def declared(source) -> Iterator[tuple[str, Option, Any]]:
    """(keyword, Option, default) of each option a dataclass declares, in its order, or of each keyword a
    function declares (`declare`), in its signature's order."""
    if dataclasses.is_dataclass(source):
        for f in dataclasses.fields(source):
            if "option" in f.metadata:
                yield f.name, f.metadata["option"], f.default
        return
    options = source.__options__
    for name, parameter in inspect.signature(source).parameters.items():
        if name in options:
            default = None if parameter.default is inspect.Parameter.empty else parameter.default
            yield name, options[name], default


def check_keywords(function, context: str, **values) -> dict[str, Any]:
    """The values of a function's declared keywords, each checked against its declaration (`check_declared`;
    an error starts with `context`, the function's name)."""
    options = function.__options__
    try:
        return {name: check_declared(name, options[name], value) for name, value in values.items()}
    except InputError as error:
        raise InputError(error.message, options=error.options, context=context) from None


def flag(name: str) -> str:
    """A keyword's command-line flag: duration -> --duration, torque_limit -> --torque-limit."""
    return "--" + name.replace("_", "-")


def describe_default(spec: Option, default: Any) -> str:
    """A default as --help writes it: 'none' for inf, numbers with :g, a list joined by commas ('' for None:
    the library picks; say what in the help)."""
    if spec.default_text is not None:
        return spec.default_text
    if default is None or default == ():
        return ""
    if isinstance(default, bool):
        return "on" if default else "off"
    if isinstance(default, float) and math.isinf(default):
        return "none"
    if isinstance(default, (int, float)):
        return f"{default:g}"
    if isinstance(default, (tuple, list)):
        return ",".join(describe_default(spec, v) for v in default)
    return str(default)


def describe_range(spec: Option) -> str:
    """'> 0', '>= 0', 'in 1..64', 'one of a, b' or '' (help texts and errors)."""
    if spec.choices:
        return "one of " + ", ".join(spec.choices)
    if spec.maximum is not None:
        low = spec.minimum + 1 if spec.kind == "whole" and spec.strict else spec.minimum
        return f"in {low:g}..{spec.maximum:g}"
    if spec.minimum is None:
        return ""
    return f"{'>' if spec.strict else '>='} {spec.minimum:g}"


def check_declared(name: str, spec: Option, value: Any) -> Any:
    """Refuse a value outside its declaration, in one line naming the keyword (InputError.options); returns
    the value, a number as a Python int or float (NumPy's scalars too: np.int64(8) -> 8)."""
    if value is None and spec.optional:
        return value
    if spec.kind == "choice":
        if value not in spec.choices:
            raise InputError(f"{name} {value!r}: allowed {', '.join(spec.choices)}", options=(name,))
        return value
    if spec.kind not in ("number", "whole"):
        return value
    number = real_number(value)
    whole = spec.kind == "whole"
    if whole:
        integral = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        number = int(value) if integral else None
    bad = number is None or math.isnan(number) or (spec.finite and not math.isfinite(number))
    if not bad and spec.minimum is not None:
        bad = number <= spec.minimum if spec.strict else number < spec.minimum
    if not bad and spec.maximum is not None:
        bad = number > spec.maximum
    if bad:
        what = "a whole number " if whole else ("a finite number " if spec.finite else "")
        none = " (inf for none)" if not spec.finite and not whole else ""
        raise InputError(f"{name} must be {what}{describe_range(spec)}{none}, got {value!r}", options=(name,))
    return number


def option_spec(source, name: str) -> Option:
    """The `Option` that `source` (a dataclass or a declared function) declares for `name`."""
    for keyword, spec, _ in declared(source):
        if keyword == name:
            return spec
    raise TypeError(f"{getattr(source, '__qualname__', source)} declares no option {name!r}")
