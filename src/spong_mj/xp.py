"""Array namespace dispatch: the same pure function runs on NumPy and inside jax.jit.

A function written against `xp = namespace(*arrays)` uses numpy for NumPy/float
input (float64, no compilation) and jax.numpy as soon as one argument is a JAX
array or tracer, so it can be jitted, vmapped and scanned.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def namespace(*arrays):
    """jax.numpy if any argument (or pytree leaf) is a JAX array, else numpy."""
    for a in arrays:
        if isinstance(a, jax.Array):
            return jnp
        if isinstance(a, (tuple, list, dict)) and any(
            isinstance(leaf, jax.Array) for leaf in jax.tree_util.tree_leaves(a)
        ):
            return jnp
    return np
