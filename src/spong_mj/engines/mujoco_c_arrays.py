"""The MuJoCo C loop's conversions: its traced inputs as arrays or numbers, the samples it returns as
arrays, NaN in NumPy's form, and MuJoCo's Python callbacks (which keep the loop off its compiled path)."""

from __future__ import annotations

import mujoco
import numpy as np

from spong_mj.control.supervisor import Nominal
from spong_mj.core.namespace import Vec


def as_arrays(nominal: Nominal) -> Nominal:
    """A traced nominal model with K and S as arrays of traced numbers, indexed as the laws index them."""
    return nominal._replace(K=np.array(list(nominal.K), dtype=object),
                            S=np.array([list(row) for row in nominal.S], dtype=object))


def as_numbers(tree):
    """Every leaf of the loop's inputs (named tuples, tuples, lists and Vecs of numbers and arrays; None kept) as
    Python numbers (an array as nested lists), as jax.tree_util.tree_map would give them, without importing JAX."""
    if tree is None:
        return None
    if isinstance(tree, tuple) and hasattr(tree, "_fields"):
        return type(tree)(*map(as_numbers, tree))
    if type(tree) in (tuple, list, Vec):
        return type(tree)(map(as_numbers, tree))
    return np.asarray(tree).tolist()


_CALLBACK_GETTERS = tuple(name for name in dir(mujoco) if name.startswith("get_mjcb_"))


def python_callbacks() -> list[str]:
    """The MuJoCo callbacks (mjcb_*) that are set, by name."""
    return [name[4:] for name in _CALLBACK_GETTERS if getattr(mujoco, name)() is not None]


def canonical_nan(a: np.ndarray) -> np.ndarray:
    """a with each NaN as NumPy's own NaN: which NaN an operation on NaNs gives depends on the
    order of its operands, which a C compiler may swap (the values are the same either way)."""
    return np.where(np.isnan(a), np.nan, a) if a.dtype.kind == "f" else a


def sampled_arrays(samples: list, n: int):
    """x (n, 4), tau, mode, energy (n,) from a loop's samples (x, tau, mode, energy of each, one
    after another); those missing after a divergence are NaN, in the last mode."""
    rows = np.full((n, 7), np.nan)
    got = np.reshape(samples, (-1, 7))
    rows[:len(got)] = canonical_nan(got)
    rows[len(got):, 5] = got[-1, 5]
    return (np.ascontiguousarray(rows[:, :4]), rows[:, 4].copy(), rows[:, 5].astype(np.int32), rows[:, 6].copy())
