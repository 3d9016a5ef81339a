"""Command-line flags from the library's option schema (`spong_mj.core.options`): each declared option
becomes a flag with its help, its choices and its number type, and text (a flag's or a TOML value) is
parsed by its kind."""

from __future__ import annotations

import math
from typing import Any

from spong_mj.cli.parsing import (
    bounded_int,
    check_model_file,
    model_file,
    nonnegative_float,
    parse_assignment,
    parse_axis,
    parse_names,
    parse_state,
    parse_vary,
    positive_float,
    positive_int,
    positive_or_inf,
    whole_at_least,
)
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, declared, describe_default, flag


def number_type(spec: Option):
    """The argparse type of a number option: its range's check where a standard one fits (None: text)."""
    if spec.kind == "whole":
        low = None if spec.minimum is None else int(spec.minimum) + int(spec.strict)
        if low is not None and spec.maximum is not None:
            return bounded_int(low, int(spec.maximum))
        return int if low is None else positive_int if low == 1 else whole_at_least(low)
    if spec.minimum == 0 and spec.strict and not spec.finite:
        return positive_or_inf
    if spec.minimum == 0:
        return positive_float if spec.strict else nonnegative_float
    return None


def add_declared(parser, source, *, skip: tuple[str, ...] = (), group: str | None = None,
                 only: tuple[str, ...] | None = None, defaults: bool = False) -> None:
    """One flag per option `source` (a dataclass or a function, see core.options.declared) declares for the
    command line (except `skip`; with `group`, only that group's; with `only`, only those), in its order
    (`add_option`)."""
    for name, spec, default in declared(source):
        if spec.cli and name not in skip and (group is None or spec.group == group) and (only is None or name in only):
            add_option(parser, name, spec, default, defaults=defaults)


def add_option(parser, name: str, spec: Option, default: Any = None, *, defaults: bool = False) -> None:
    """The flag of one declared option: its help, choices, number type or repetition.  It defaults to None
    (not given), so that a TOML file or a preset can fill it; with `defaults`, to `default`, which its help
    then shows after the unit (a repeated flag: a list of `default`'s items)."""
    text = describe_default(spec, default) if defaults and spec.kind != "switch" else spec.default_text or ""
    unit = f" [{spec.unit}]" if defaults and spec.unit else ""
    kwargs: dict[str, Any] = {"default": default if defaults else None,
                              "help": spec.help + unit + (f" (default {text})" if text else "")}
    if spec.metavar:
        kwargs["metavar"] = spec.metavar
    if spec.dest:
        kwargs["dest"] = spec.dest
    if spec.kind == "switch":
        kwargs["action"] = "store_true"
    elif spec.kind == "choice":
        kwargs["choices"] = spec.choices
    elif spec.kind in ("assignments", "variations") or spec.repeat:
        kwargs["action"] = "append"
        if defaults and default is not None:
            kwargs["default"] = list(default)
    elif spec.kind == "file":
        kwargs["type"] = model_file
    elif spec.kind in ("number", "whole") and number_type(spec) is not None:
        kwargs["type"] = number_type(spec)
    parser.add_argument(flag(name), **kwargs)


def parse_declared(name: str, spec: Option, value: Any, source: str) -> Any:
    """A flag's text or a TOML value as the keyword's value, by its kind (ranges are the library's to check)."""
    items = [value] if isinstance(value, str) else list(value) if isinstance(value, (list, tuple)) else [value]
    if spec.kind == "state":
        text = value if isinstance(value, str) else ",".join(map(str, value))
        return tuple(float(a) for a in parse_state(text))
    if spec.kind == "assignments":
        return tuple(parse_assignment(str(s), flag(name)) for s in items)
    if spec.kind == "variations":
        return tuple(parse_vary(s) for s in items)
    if spec.kind == "file":
        return check_model_file(str(value))
    if spec.kind == "names":
        return parse_names(str(value), flag(name), spec.choices, spec.noun)
    if spec.kind == "number" and not spec.finite:  # inf: none
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if math.isnan(number):
            raise InputError(f"{flag(name)}: {value!r} is not a number")
        return number
    if spec.kind == "number":
        number = parse_axis(value, flag(name))
        if len(number) != 1:
            raise InputError(f"{flag(name)}: expected one number, got {value!r}")
        return number[0]
    if spec.kind == "whole":
        if isinstance(value, bool) or not isinstance(value, (int, str)) or not str(value).lstrip("-").isdigit():
            raise InputError(f"{source}: {name} must be a whole number, got {value!r}")
        return int(value)
    return str(value)
