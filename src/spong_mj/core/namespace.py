"""Array namespace dispatch: the same pure function runs on NumPy, inside jax.jit, and in a kernel.

A function written against `xp = namespace(*arrays)` uses numpy for NumPy/float
input (float64, no compilation) and jax.numpy as soon as one argument is a JAX
array or tracer, so it can be jitted, vmapped and scanned.

A third layout serves fused kernels (`spong_mj.engines.fused`): a `Vec` holds a state
vector (or a 2x2 matrix, as a Vec of row Vecs) as a tuple of its components, each
an array over the cells of a block.  Indexing `x[..., i]`, slicing `x[..., 2:]`,
arithmetic, `xp.stack(..., -1)`, `xp.concatenate(..., -1)` and elementwise
functions act on the components, so the model, controller and metrics code runs
on it unchanged, with no array of shape (..., 4) ever built.

A fourth serves the MuJoCo C loop: traced numbers (`spong_mj.engines._compile.tracer`), for which
`namespace` returns the tracing namespace TRACE.

Whichever it picks, `namespace` returns a `Namespace`: the names of `SUPPORTED`, the
same on all four, so that a law that runs on one engine runs on every engine; any
other name is refused with an `InputError` (`spong_mj.core.errors.UnsupportedName`) that
lists them.

JAX is imported only when a JAX array, a Vec or jax.numpy is asked for: NumPy input needs no JAX (so the laws,
the model and the map analysis import none, nor does the explorer's page), and no JAX array can exist before
JAX is imported.
"""

from __future__ import annotations

import functools
import math
import operator
import sys
import threading

import numpy as np

from spong_mj.core.errors import UnsupportedName

# The names of a law's namespace (`namespace(...)`), on NumPy, jax.numpy, a fused kernel's components
# and the MuJoCo C loop's traced numbers alike; elementwise, with NumPy's meanings.
CONSTANTS = ("pi", "inf")
FUNCTIONS = (
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh",
    "exp", "log", "sqrt", "abs", "sign", "minimum", "maximum", "clip", "where", "isfinite",
)
ARRAYS = ("asarray", "stack", "concatenate", "int32")  # stack / concatenate on the last axis; int32: a dtype
SUPPORTED = CONSTANTS + FUNCTIONS + ARRAYS


def import_jax():
    """JAX, with Vec registered as a pytree (once, under a lock: batches are traced on several threads)."""
    import jax

    global _vec_registered
    if not _vec_registered:
        with _REGISTERING:
            if not _vec_registered:
                jax.tree_util.register_pytree_node(Vec, lambda v: (tuple(v), None), lambda _, children: Vec(children))
                _vec_registered = True
    return jax


def _jnp():
    return import_jax().numpy


def is_jax_array(a) -> bool:
    """a is a JAX array (without importing JAX: where it is not imported, no JAX array exists)."""
    jax = sys.modules.get("jax")  # not imported: no JAX array exists
    return jax is not None and isinstance(a, jax.Array)


_vec_registered = False  # Vec is a registered pytree
_REGISTERING = threading.Lock()


class Vec(tuple):
    """A short vector as a tuple of same-shaped component arrays; index it as v[..., i]."""

    __slots__ = ()

    def __new__(cls, components=()):
        if not _vec_registered and "jax" in sys.modules:  # a Vec JAX may meet: a pytree before JAX sees it
            import_jax()
        return tuple.__new__(cls, components)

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
        if (isinstance(other, (tuple, list, np.ndarray)) or is_jax_array(other)) and np.ndim(other) > 0:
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
        jnp = _jnp()
        return Vec(jnp.asarray(a).astype(dtype) for a in self)

    @property
    def dtype(self):
        if isinstance(_first_leaf(self), Traced):
            return np.dtype(np.float64)  # a scalar program computes in Python floats
        return _jnp().result_type(*iter(self))

    def stacked(self):
        """The components stacked on a last axis: an ordinary (..., n) JAX array."""
        jnp = _jnp()
        return jnp.stack([c.stacked() if isinstance(c, Vec) else jnp.asarray(c) for c in self], -1)


def as_vec(x) -> Vec:
    """x (..., n) split into its components on the last axis (a Vec stays as it is)."""
    if isinstance(x, Vec):
        return x
    x = _jnp().asarray(x)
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
    inf = math.inf

    @property
    def int32(self):
        return _jnp().int32

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        f = getattr(_jnp(), name)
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
        jnp = _jnp()
        return _componentwise(lambda v: jnp.asarray(v, dtype=dtype), a)


VEC = _VecNamespace()


class Traced:
    """Base of traced numbers (`spong_mj.engines._compile.tracer.Sym`): a subclass names the namespace of
    functions on them as its class attribute `backend`, which `namespace` returns for them."""

    __slots__ = ()
    backend: object = None


class Namespace:
    """The array namespace a law is written with: the names of `SUPPORTED` (NumPy's functions and
    constants of those names) from one backend, `backend` (numpy, jax.numpy, the Vec namespace or
    the scalar programs' TRACE); any other name raises `UnsupportedName`, an InputError that lists
    the supported ones."""

    def __init__(self, label: str, backend):
        self.label, self.backend = label, backend
        for name in SUPPORTED:
            setattr(self, name, getattr(backend, name))

    def __getattr__(self, name):  # only names that are not set: those outside SUPPORTED
        if name.startswith("__"):  # Python's protocols (copy, pickle) probe dunder names
            raise AttributeError(name)
        raise unsupported(name)

    def __repr__(self) -> str:
        return f"<spong_mj array namespace on {self.label}>"


def unsupported(name: str) -> UnsupportedName:
    """The error for a name outside SUPPORTED (one line, naming it and listing the supported ones)."""
    return UnsupportedName(f"xp.{name} is not in the array namespace of a law (spong_mj.namespace, the same on every"
                           f" engine); supported: {', '.join(SUPPORTED)}")


NUMPY = Namespace("numpy", np)
_TRACE_NAMESPACES: dict[int, Namespace] = {}  # one per traced kind's backend, made on first use


@functools.cache
def _jax_namespace() -> Namespace:
    return Namespace("jax.numpy", _jnp())


@functools.cache
def _vec_namespace() -> Namespace:
    return Namespace("a fused kernel's components (Vec)", VEC)


def __getattr__(name: str):
    """JAX_NUMPY and VEC_NAMESPACE, made on first use (they import JAX)."""
    if name == "JAX_NUMPY":
        return _jax_namespace()
    if name == "VEC_NAMESPACE":
        return _vec_namespace()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def namespace(*arrays) -> Namespace:
    """The `Namespace` (the names of `SUPPORTED`) of the arrays' kind: that of the scalar programs'
    TRACE if any argument is a traced number or a Vec of them, of the Vec namespace if any argument
    is a Vec (or holds one as a direct member, as a Tally does), of jax.numpy if any argument or
    pytree leaf is a JAX array, else of numpy."""
    return _namespace_of(arrays, NUMPY, _jax_namespace, _vec_namespace, _trace_namespace)


def array_namespace(*arrays):
    """namespace's choice as the module or object itself (numpy, jax.numpy, VEC or TRACE), every
    name of it: for the package's own code that needs more than a law's names (integer hashing)."""
    return _namespace_of(arrays, np, _jnp, _vec_backend, _trace_backend)


def _vec_backend():
    return VEC


def _trace_backend(leaf: Traced):
    return type(leaf).backend


def _trace_namespace(leaf: Traced) -> Namespace:
    backend = type(leaf).backend
    if id(backend) not in _TRACE_NAMESPACES:
        _TRACE_NAMESPACES[id(backend)] = Namespace("traced numbers (the MuJoCo C loop's scalar programs)", backend)
    return _TRACE_NAMESPACES[id(backend)]


def _namespace_of(arrays, numpy_ns, jax_ns, vec_ns, trace_ns):
    """numpy_ns, or what jax_ns(), vec_ns() or trace_ns(leaf) make (JAX only where its arrays are given)."""
    jax = sys.modules.get("jax")  # not imported: no argument is a JAX array
    found_jax = False
    for a in arrays:
        if isinstance(a, (Vec, Traced)):
            return _vec_or_traced(a, vec_ns, trace_ns)
        if jax is not None and isinstance(a, jax.Array):
            found_jax = True
        elif isinstance(a, (tuple, list, dict)):
            for v in a.values() if isinstance(a, dict) else a:
                if isinstance(v, (Vec, Traced)):
                    return _vec_or_traced(v, vec_ns, trace_ns)
            found_jax = found_jax or (jax is not None and any(isinstance(leaf, jax.Array)
                                                              for leaf in jax.tree_util.tree_leaves(a)))
    return jax_ns() if found_jax else numpy_ns


def _vec_or_traced(v, vec_ns, trace_ns):
    leaf = _first_leaf(v)
    return trace_ns(leaf) if isinstance(leaf, Traced) else vec_ns()


def _first_leaf(v):
    """The first component of a Vec (of Vecs), or v itself."""
    while type(v) is Vec and v:
        v = tuple.__getitem__(v, 0)
    return v
