"""Array namespace dispatch: the same pure function runs on NumPy, inside jax.jit, and in a kernel.

A function written against `xp = namespace(*arrays)` uses numpy for NumPy/float
input (float64, no compilation) and jax.numpy as soon as one argument is a JAX
array or tracer, so it can be jitted, vmapped and scanned.

A third layout serves fused kernels (`spong_mj.fused`): a `Vec` holds a state
vector (or a 2x2 matrix, as a Vec of row Vecs) as a tuple of its components, each
an array over the cells of a block.  Indexing `x[..., i]`, slicing `x[..., 2:]`,
arithmetic, `xp.stack(..., -1)`, `xp.concatenate(..., -1)` and elementwise
functions act on the components, so the model, controller and metrics code runs
on it unchanged, with no array of shape (..., 4) ever built.

A fourth serves the MuJoCo C loop: traced numbers (`spong_mj.scalar`), for which
`namespace` returns the tracing namespace TRACE.
"""

from __future__ import annotations

import math
import operator

import jax
import jax.numpy as jnp
import numpy as np


class Vec(tuple):
    """A short vector as a tuple of same-shaped component arrays; index it as v[..., i]."""

    __slots__ = ()

    def __getitem__(self, index):
        if not (isinstance(index, tuple) and len(index) >= 2 and index[0] is Ellipsis):
            raise TypeError(f"index a Vec as v[..., i] or v[..., i, j], got {index!r}")
        part = tuple.__getitem__(self, index[1])
        if isinstance(index[1], slice):
            part = Vec(part)
        return part[(Ellipsis, *index[2:])] if len(index) > 2 else part

    def _apply(self, other, op):
        if isinstance(other, Vec):
            if len(other) != len(self):
                raise ValueError(f"Vec lengths differ: {len(self)} and {len(other)}")
            return Vec(op(a, b) for a, b in zip(self, other))
        if isinstance(other, (tuple, list, np.ndarray, jax.Array)) and np.ndim(other) > 0:
            raise TypeError("combine a Vec with scalars, component-shaped arrays or Vecs only")
        return Vec(op(a, other) for a in self)

    def __add__(self, other):
        return self._apply(other, operator.add)

    def __radd__(self, other):
        return self._apply(other, lambda a, b: b + a)

    def __sub__(self, other):
        return self._apply(other, operator.sub)

    def __rsub__(self, other):
        return self._apply(other, lambda a, b: b - a)

    def __mul__(self, other):
        return self._apply(other, operator.mul)

    def __rmul__(self, other):
        return self._apply(other, lambda a, b: b * a)

    def __truediv__(self, other):
        return self._apply(other, operator.truediv)

    def __neg__(self):
        return Vec(-a for a in self)

    def astype(self, dtype):
        return Vec(jnp.asarray(a).astype(dtype) for a in self)

    @property
    def dtype(self):
        if isinstance(_first_leaf(self), Traced):
            return np.dtype(np.float64)  # a scalar program computes in Python floats
        return jnp.result_type(*iter(self))

    def stacked(self) -> jax.Array:
        """The components stacked on a last axis: an ordinary (..., n) array."""
        return jnp.stack([c.stacked() if isinstance(c, Vec) else jnp.asarray(c) for c in self], -1)


jax.tree_util.register_pytree_node(Vec, lambda v: (tuple(v), None), lambda _, children: Vec(children))


def as_vec(x) -> Vec:
    """x (..., n) split into its components on the last axis (a Vec stays as it is)."""
    if isinstance(x, Vec):
        return x
    x = jnp.asarray(x)
    return Vec(x[..., i] for i in range(x.shape[-1]))


def _componentwise(f, *args, **kwargs):
    vecs = [a for a in args if isinstance(a, Vec)]
    if not vecs:
        return f(*args, **kwargs)
    n = len(vecs[0])
    return Vec(
        _componentwise(f, *(tuple.__getitem__(a, i) if isinstance(a, Vec) else a for a in args), **kwargs)
        for i in range(n)
    )


class _VecNamespace:
    """jax.numpy acting on the components of Vec arguments (elementwise functions only)."""

    pi = math.pi
    int32 = jnp.int32

    def __getattr__(self, name):
        f = getattr(jnp, name)
        return lambda *args, **kwargs: _componentwise(f, *args, **kwargs)

    @staticmethod
    def stack(arrays, axis=0):
        if axis not in (-1, -2):
            raise ValueError(f"a Vec stacks on its last axes (-1, -2), got axis {axis}")
        return Vec(arrays)

    @staticmethod
    def concatenate(arrays, axis=0):
        if axis != -1:
            raise ValueError(f"Vecs concatenate on their last axis (-1), got axis {axis}")
        return Vec(c for v in arrays for c in v)

    @staticmethod
    def asarray(a, dtype=None):
        return _componentwise(lambda v: jnp.asarray(v, dtype=dtype), a)


VEC = _VecNamespace()


class Traced:
    """Base of traced numbers (`spong_mj.scalar.Sym`): what `namespace` dispatches to TRACE."""

    __slots__ = ()


def namespace(*arrays):
    """TRACE if any argument is a traced number or a Vec of them, the Vec namespace if any
    argument is a Vec (or holds one as a direct member, as a Tally does), jax.numpy if any
    argument or pytree leaf is a JAX array, else numpy."""
    found_jax = False
    for a in arrays:
        if isinstance(a, (Vec, Traced)):
            return _vec_namespace(a)
        if isinstance(a, jax.Array):
            found_jax = True
        elif isinstance(a, (tuple, list, dict)):
            for v in a.values() if isinstance(a, dict) else a:
                if isinstance(v, (Vec, Traced)):
                    return _vec_namespace(v)
            found_jax = found_jax or any(isinstance(leaf, jax.Array) for leaf in jax.tree_util.tree_leaves(a))
    return jnp if found_jax else np


def _vec_namespace(v):
    """TRACE for a traced number or a Vec of them, else VEC."""
    if isinstance(_first_leaf(v), Traced):
        from spong_mj.scalar import TRACE

        return TRACE
    return VEC


def _first_leaf(v):
    """The first component of a Vec (of Vecs), or v itself."""
    while type(v) is Vec and v:
        v = tuple.__getitem__(v, 0)
    return v
