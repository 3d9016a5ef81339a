"""What counts as a number where the API takes one (gains, durations, limits, parameters)."""

from __future__ import annotations

import numbers

import numpy as np


def real_number(value) -> int | float | None:
    """value as a Python number where it is a real number, else None: int and float (and their
    subclasses, numpy.float64 among them) as they are; a float32 or float16 as the shortest decimal that is
    it (the number its user wrote); any other `numbers.Real` (NumPy's scalars,
    fractions.Fraction) and 0-d arrays of an integer or floating dtype (NumPy's, JAX's) as a float.
    Not bools (also NumPy's), strings, complex numbers or arrays of more than one value.  NaN and
    the infinities come back as they are: the caller says which values it allows."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, np.floating) and value.dtype.itemsize < 8:
        return float(str(value))  # the shortest decimal of a float32: np.float32(0.001) -> 0.001, not 0.0010000000475
    if isinstance(value, numbers.Real):
        return float(value)
    dtype = getattr(value, "dtype", None)
    if dtype is not None and getattr(value, "ndim", None) == 0:
        try:
            kind = np.dtype(dtype).kind
        except TypeError:
            return None
        if kind == "f" and np.dtype(dtype).itemsize < 8:
            return real_number(np.asarray(value)[()])
        return float(value) if kind in "iuf" else None
    return None


def real_or_same(value):
    """real_number(value) where value is a real number (so NumPy scalars become Python numbers:
    integers stay whole, `numbers.Integral` as int), else value itself, for the caller's check to
    refuse with its own message."""
    if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    number = real_number(value)
    return value if number is None else number
