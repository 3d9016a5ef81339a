"""Old names kept for one release: each call through one warns once (a DeprecationWarning naming the new one)."""

from __future__ import annotations

import functools
import warnings
from typing import Callable

_WARNED: set[str] = set()


def deprecated_alias(function: Callable, old: str, new: str) -> Callable:
    """`function` under its old name `old`: the first call warns that `new` replaces it."""

    @functools.wraps(function)
    def alias(*args, **kwargs):
        if old not in _WARNED:
            _WARNED.add(old)
            warnings.warn(f"{old} is deprecated: use {new} (the same function)", DeprecationWarning, stacklevel=2)
        return function(*args, **kwargs)

    alias.__doc__ = f"Deprecated name of `{new}` (kept for one release)."
    return alias


def keyword_only(*names: str) -> Callable[[Callable], Callable]:
    """A function whose leading parameters `names` are keyword-only now: a call that still gives them by
    position works for one release, with one DeprecationWarning naming the keywords to write."""

    def wrap(function: Callable) -> Callable:
        @functools.wraps(function)
        def call(*args, **kwargs):
            if args:
                from spong_mj.core.errors import InputError

                who = function.__name__
                if len(args) > len(names):
                    raise InputError(f"{who} takes keywords only (at most {len(names)} leading values by position, the"
                                     f" old order {', '.join(names)}), got {len(args)}")
                given = names[: len(args)]
                twice = [n for n in given if n in kwargs]
                if twice:
                    raise InputError(f"{who}: {twice[0]} given by position and as a keyword")
                if f"{who} by position" not in _WARNED:
                    _WARNED.add(f"{who} by position")
                    warnings.warn(f"{who}({', '.join(given)}) by position is deprecated: write"
                                  f" {', '.join(n + '=...' for n in given)}", DeprecationWarning, stacklevel=2)
                kwargs.update(zip(given, args))
            return function(**kwargs)

        return call

    return wrap
