"""Flat programs: a JAX function of a few small arrays, traced once, as straight-line operations on components.

MJX computes the Acrobot's mass matrix and bias forces with arrays of 3 x 3 rotations, 6-vectors and
gathers over its body tree; vmapped over a batch, XLA runs that as some fifty kernels an RK4 stage, each
passing its intermediates through memory.  `flatten` traces such a function once (its jaxpr) and
evaluates that jaxpr on components: every array becomes a NumPy object array of its elements, each
element either a constant (NumPy scalar) or a `Node` of the program.  Data movement (slices,
reshapes, broadcasts, gathers and scatters with constant indices) only rearranges components;
arithmetic on constants is folded; each remaining elementwise operation becomes one line of the
program, the same JAX primitive with the same parameters.  A dot product or a sum becomes its
products and sums in index order.  The program then runs (`FlatProgram.__call__`) on any arrays of
one shape, one per input component: a cell's scalars under vmap, or a block's vectors in a fused
kernel, where the whole evaluation is one elementwise expression that XLA fuses with the rest of the
step.

Constants are folded with NumPy where it performs the same IEEE operation (arithmetic, comparisons,
data movement, XLA's integer division), and by JAX on the CPU otherwise (transcendental functions,
powers, float-to-integer conversions: XLA's CPU results, which a GPU's can differ from in the last bit);
sums and dot products of constants are taken in index order.  The identities keep each value exactly,
with two exceptions that no finite, non-zero result can show: x * 0 is a zero of the constant's sign
(the product is nan where x is not finite, and its zero's sign is that of the product), and x + 0 is x
(+0 where x is -0).  Loops, conditionals and reductions with a body of their own are evaluated where
their operands are constant and refused otherwise.  `spong_mj.mjxmodel.mjx_flat_terms` checks the terms
against MJX's own (tests/test_flat.py).
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Callable, NamedTuple, Sequence

import numpy as np


class Node:
    """A computed component of a flat program: the result of operation `index` (inputs first)."""

    __slots__ = ("index",)

    def __init__(self, index: int):
        self.index = index


class Operation(NamedTuple):
    primitive: object  # a jax.extend.core.Primitive
    params: dict
    args: tuple  # Nodes and NumPy scalar constants


class FlatProgram:
    """A straight-line program: `n_inputs` input components, `operations`, and the output arrays (object
    arrays of Nodes and constants, one per output of the traced function)."""

    def __init__(self, n_inputs: int, operations: list[Operation], outputs: list[np.ndarray]):
        self.n_inputs, self.operations, self.outputs = n_inputs, operations, outputs

    def __call__(self, *components) -> list[np.ndarray]:
        """The outputs on the given input components (arrays of one shape, or traced scalars): object
        arrays whose elements are the computed arrays, or NumPy scalars where an output is constant."""
        if len(components) != self.n_inputs:
            raise ValueError(f"this flat program takes {self.n_inputs} components, got {len(components)}")
        values = list(components)
        for op in self.operations:
            values.append(op.primitive.bind(*[values[a.index] if isinstance(a, Node) else a for a in op.args],
                                            **op.params))
        return [_map(lambda c: values[c.index] if isinstance(c, Node) else c, out) for out in self.outputs]


def flatten(fn: Callable, *examples) -> FlatProgram:
    """The flat program of fn(*arrays) -> array or tuple of arrays, for arguments shaped like `examples`
    (arrays; their components are the program's inputs in order, each argument's in C order)."""
    import jax

    closed = jax.make_jaxpr(fn)(*examples)
    builder = _Builder()
    args = []
    for example in examples:
        shape = np.shape(example)
        args.append(_object_array([builder.input() for _ in range(math.prod(shape))], shape))
    outputs = builder.evaluate(closed.jaxpr, closed.consts, args)
    return FlatProgram(builder.n_inputs, builder.operations, [_objects(o) for o in outputs])


# --- evaluation of a jaxpr on components -------------------------------------------------------------------

_NUMPY = {  # elementwise primitives on constants: NumPy's function of the same IEEE operation
    "add": np.add, "sub": np.subtract, "mul": np.multiply, "neg": np.negative, "max": np.maximum,
    "min": np.minimum, "abs": np.abs, "sign": lambda x: np.where(x == 0, x, np.sign(x)), "sqrt": np.sqrt,
    "floor": np.floor, "ceil": np.ceil,
    "lt": np.less, "le": np.less_equal, "gt": np.greater, "ge": np.greater_equal, "eq": np.equal,
    "ne": np.not_equal, "and": np.bitwise_and, "or": np.bitwise_or, "xor": np.bitwise_xor,
    "not": np.invert, "is_finite": np.isfinite, "square": np.square, "copy": np.positive,
}
_ELEMENTWISE = {*_NUMPY, "div", "rem", "select_n", "convert_element_type", "integer_pow", "clamp", "rsqrt", "tan",
                "sin", "cos", "exp", "log", "tanh", "atan2", "pow",
                "asin", "acos", "atan", "sinh", "cosh", "log1p", "expm1", "logistic", "erf", "cbrt", "exp2",
                "round", "nextafter"}
# primitives that call a jaxpr once, and the parameter holding it: evaluated inline (loops, conditionals and
# reductions with a body of their own are not calls: on constants JAX evaluates them, on computed values
# flatten refuses them)
_CALLS = {"jit": "jaxpr", "pjit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr", "custom_vjp_call_jaxpr": "fun_jaxpr",
          "checkpoint": "jaxpr", "remat": "jaxpr"}


def _object_array(items, shape) -> np.ndarray:
    out = np.empty(len(items), object)
    for i, item in enumerate(items):  # element by element: NumPy would try to convert traced items
        out[i] = item
    return out.reshape(shape)


def _objects(v) -> np.ndarray:
    """v as an object array of components (NumPy scalars and Nodes)."""
    v = v if isinstance(v, np.ndarray) else np.asarray(v)
    return v if v.dtype == object else _object_array(list(v.reshape(-1)), v.shape) if v.ndim else _object_array(
        [v[()]], ())


def _settled(v: np.ndarray, dtype) -> np.ndarray:
    """An object array without Nodes as a numeric array of dtype; other arrays unchanged."""
    if v.dtype == object and not any(isinstance(c, Node) for c in v.reshape(-1)):
        return np.asarray(v.tolist(), dtype).reshape(v.shape)
    return v


def _map(f, v: np.ndarray) -> np.ndarray:
    return _object_array([f(c) for c in v.reshape(-1)], v.shape)


def _constant(v) -> bool:
    return not (isinstance(v, np.ndarray) and v.dtype == object)


def _is(c, value) -> bool:
    """Whether component c is the constant `value` (a zero of either sign for 0)."""
    return not isinstance(c, Node) and np.ndim(c) == 0 and bool(c == value)


class _Builder:
    def __init__(self):
        self.n_inputs, self.operations, self._seen = 0, [], {}

    def input(self) -> Node:
        if self.operations:
            raise RuntimeError("inputs come before operations")
        self.n_inputs += 1
        return Node(self.n_inputs - 1)

    # -- one scalar operation
    def scalar(self, primitive, args: Sequence, params: dict, dtype):
        """primitive on components: folded where every argument is constant or an identity applies, shared
        where the same operation was recorded before, else a new Node."""
        name = primitive.name
        if not any(isinstance(a, Node) for a in args):
            return self._fold(primitive, args, params, dtype)
        simple = _simplified(name, args, params, dtype)
        if simple is not None:
            return simple
        key = (name, tuple(a.index if isinstance(a, Node) else (a.dtype.str, a.tobytes()) for a in args),
               _frozen(params))
        if key[2] is not None and key in self._seen:
            return self._seen[key]
        node = Node(self.n_inputs + len(self.operations))
        self.operations.append(Operation(primitive, params, tuple(args)))
        if key[2] is not None:
            self._seen[key] = node
        return node

    def _fold(self, primitive, args, params, dtype):
        return np.asarray(_eval_constant(primitive, [np.asarray(a) for a in args], params)[0], dtype)[()]

    # -- a jaxpr
    def evaluate(self, jaxpr, consts, args) -> list:
        from jax.extend import core

        env = {}

        def read(atom):
            return np.asarray(atom.val, atom.aval.dtype) if isinstance(atom, core.Literal) else env[atom]

        env.update(zip(jaxpr.constvars, (np.asarray(c) for c in consts)))
        env.update(zip(jaxpr.invars, args))
        for eqn in jaxpr.eqns:
            outs = self.equation(eqn, [read(a) for a in eqn.invars])
            for var, out in zip(eqn.outvars, outs):
                if not isinstance(var, core.DropVar):
                    env[var] = _settled(out, var.aval.dtype) if isinstance(out, np.ndarray) else out
        return [read(v) for v in jaxpr.outvars]

    def equation(self, eqn, ins: list) -> list:
        from jax.extend import core

        name, params = eqn.primitive.name, eqn.params
        called = params.get(_CALLS.get(name, ""))
        if called is not None:  # jit, custom_jvp_call, ...: its jaxpr, inline
            if isinstance(called, core.ClosedJaxpr):
                return self.evaluate(called.jaxpr, called.consts, ins)
            return self.evaluate(called, [], ins)
        out_dtypes = [v.aval.dtype for v in eqn.outvars]
        if all(map(_constant, ins)) and name not in ("dot_general", "reduce_sum"):
            return [np.asarray(o, d) for o, d in zip(_eval_constant(eqn.primitive, ins, params), out_dtypes)]
        if name in _ELEMENTWISE:
            shape = eqn.outvars[0].aval.shape
            comps = [np.broadcast_to(_objects(x), shape) for x in ins]
            in_dtypes = [v.aval.dtype for v in eqn.invars]
            items = [self.scalar(eqn.primitive, [_typed(c[i], d) for c, d in zip(comps, in_dtypes)], params,
                                 out_dtypes[0]) for i in np.ndindex(shape)]
            return [_object_array(items, shape)]
        if name in _STRUCTURE:
            data = _data_operands(name, len(ins))
            if not all(_constant(x) for i, x in enumerate(ins) if i not in data):
                raise NotImplementedError(f"flatten: {name} with computed indices is not supported")
            outs = _STRUCTURE[name]([_objects(x) if i in data else x for i, x in enumerate(ins)], params)
            outs = outs if eqn.primitive.multiple_results else [outs]
            return [_map(lambda c, d=d: _typed(c, d), o) if o.dtype == object else o for o, d in zip(outs, out_dtypes)]
        if any(v.aval.dtype != out_dtypes[0] for v in eqn.invars[:2]) and name in ("dot_general", "reduce_sum"):
            raise NotImplementedError(f"flatten: {name} into another dtype is not supported")
        if name == "dot_general":
            return [self.dot_general(ins, params, out_dtypes[0])]
        if name == "reduce_sum":
            return [self.reduce_sum(_objects(ins[0]), params["axes"], out_dtypes[0])]
        if name == "scatter-add":
            return [self.scatter_add(ins, params, out_dtypes[0])]
        raise NotImplementedError(f"flatten: primitive {name!r} on computed values is not supported")

    def add(self, a, b, dtype):
        return self._binary("add", a, b, dtype)

    def mul(self, a, b, dtype):
        return self._binary("mul", a, b, dtype)

    def _binary(self, name, a, b, dtype):
        primitive, params = _lax_equation(name)
        return self.scalar(primitive, [_typed(a, dtype), _typed(b, dtype)], params, dtype)

    def total(self, terms, dtype):
        """terms summed in order, from the first (no added zero)."""
        acc = terms[0]
        for t in terms[1:]:
            acc = self.add(acc, t, dtype)
        return _typed(acc, dtype)

    def dot_general(self, ins, params, dtype) -> np.ndarray:
        (lhs_c, rhs_c), (lhs_b, rhs_b) = params["dimension_numbers"]
        a, b = _objects(ins[0]), _objects(ins[1])
        lhs_f = [d for d in range(a.ndim) if d not in lhs_c and d not in lhs_b]
        rhs_f = [d for d in range(b.ndim) if d not in rhs_c and d not in rhs_b]
        a = a.transpose([*lhs_b, *lhs_f, *lhs_c])
        b = b.transpose([*rhs_b, *rhs_f, *rhs_c])
        nb = len(lhs_b)
        batch, free_a, free_b = a.shape[:nb], a.shape[nb:nb + len(lhs_f)], b.shape[nb:nb + len(rhs_f)]
        a = a.reshape(batch + free_a + (-1,))
        b = b.reshape(batch + free_b + (-1,))
        shape = batch + free_a + free_b
        items = []
        for bi, i, j in itertools.product(np.ndindex(batch), np.ndindex(free_a), np.ndindex(free_b)):
            u, v = a[bi + i], b[bi + j]
            items.append(self.total([self.mul(x, y, dtype) for x, y in zip(u, v)], dtype) if len(u)
                         else np.zeros((), dtype)[()])
        return _object_array(items, shape)

    def reduce_sum(self, x: np.ndarray, axes, dtype) -> np.ndarray:
        keep = [d for d in range(x.ndim) if d not in axes]
        x = x.transpose([*keep, *axes])
        shape = x.shape[:len(keep)]
        x = x.reshape(shape + (-1,))
        return _object_array([self.total(list(x[i]), dtype) if x.shape[-1] else np.zeros((), dtype)[()]
                              for i in np.ndindex(shape)], shape)

    def scatter_add(self, ins, params, dtype) -> np.ndarray:
        operand, indices, updates = ins
        targets = _scatter_targets(operand.shape, indices, updates.shape, params)
        out = _objects(operand).reshape(-1).copy()
        for u, t in zip(_objects(updates).reshape(-1), targets):
            if t >= 0:
                out[t] = self.add(out[t], u, dtype)
        return out.reshape(operand.shape)


@functools.cache
def _lax_equation(name: str):
    """(primitive, params) of jax.lax's binary `name` on two floats, as JAX records it."""
    import jax

    eqn = jax.make_jaxpr(getattr(jax.lax, name))(1.0, 1.0).eqns[0]
    return eqn.primitive, dict(eqn.params)


def _typed(c, dtype):
    """A constant component as a NumPy scalar of dtype (Nodes unchanged)."""
    return c if isinstance(c, Node) else np.asarray(c, dtype)[()]


def _frozen(params: dict):
    try:
        frozen = tuple(sorted(params.items()))
        hash(frozen)
        return frozen
    except TypeError:
        return None


def _simplified(name, args, params, dtype):
    """The result where an identity gives it without an operation (see the module's note on zeros), else None."""
    if name == "mul":
        a, b = args
        for x, y in ((a, b), (b, a)):
            if _is(x, 0):
                return x
            if _is(x, 1):
                return y
    elif name == "add":
        a, b = args
        if _is(a, 0):
            return b
        if _is(b, 0):
            return a
    elif name == "sub" and _is(args[1], 0) and not np.signbit(args[1]):  # x - (+0) is x, also for x = -0
        return args[0]
    elif name == "div" and _is(args[1], 1):
        return args[0]
    elif name == "select_n":
        which, *cases = args
        if not isinstance(which, Node):
            return cases[int(which)]
        if all(c is cases[0] for c in cases):
            return cases[0]
    return None


def _integer_division(name, a, b):
    """XLA's integer div (towards zero) or rem (the dividend's sign), with its results for a zero divisor
    (div -1, rem a) and for INT_MIN / -1 (div INT_MIN, rem 0), element by element in Python integers."""
    a, b = np.broadcast_arrays(np.asarray(a), np.asarray(b))
    dtype = np.result_type(a, b)
    low = int(np.iinfo(dtype).min)

    def one(x, y):
        if y == 0:
            return -1 if name == "div" else x
        if x == low and y == -1:
            return low if name == "div" else 0
        q = abs(x) // abs(y) * (1 if (x < 0) == (y < 0) else -1)
        return q if name == "div" else x - y * q

    return np.array([one(int(x), int(y)) for x, y in zip(a.reshape(-1), b.reshape(-1))], dtype).reshape(a.shape)


def _eval_constant(primitive, ins, params) -> list:
    """primitive on constant arrays, by NumPy where it is the same IEEE operation (arithmetic, comparisons,
    data movement), else by JAX on the CPU (transcendental functions, powers, conversions from floats to
    integers and the rest: XLA's CPU results, which a GPU's can differ from in the last bit)."""
    name = primitive.name
    if name in _NUMPY and all(v is None for v in params.values()):
        return [_NUMPY[name](*ins)]
    if name in ("div", "rem") and all(np.issubdtype(np.asarray(x).dtype, np.integer) for x in ins):
        return [_integer_division(name, *ins)]
    if name == "div" and all(np.issubdtype(np.asarray(x).dtype, np.floating) for x in ins):
        return [np.divide(*ins)]
    if name == "rem" and all(np.issubdtype(np.asarray(x).dtype, np.floating) for x in ins):
        return [np.fmod(*ins)]
    if name == "convert_element_type" and not (np.issubdtype(np.asarray(ins[0]).dtype, np.floating)
                                               and np.issubdtype(params["new_dtype"], np.integer)):
        return [np.asarray(ins[0]).astype(params["new_dtype"])]
    if name == "select_n":
        which, *cases = np.broadcast_arrays(*ins)
        return [np.choose(which.astype(int), cases)]
    table = _STRUCTURE if name in _STRUCTURE else _CONSTANT_ONLY
    integer_keys = name != "sort" or all(np.asarray(k).dtype.kind in "biu" for k in ins[: params["num_keys"]])
    if name in table and integer_keys:
        out = table[name](list(ins), params)
        return out if primitive.multiple_results else [out]
    import jax
    import jax.numpy as jnp

    with jax.ensure_compile_time_eval(), jax.default_device(jax.devices("cpu")[0]):
        out = primitive.bind(*[jnp.asarray(x) for x in ins], **params)
    return [np.asarray(o) for o in (out if primitive.multiple_results else [out])]


# --- data movement, on arrays of components ---------------------------------------------------------------

def _broadcast_in_dim(ins, p):
    x = ins[0]
    shape = [1] * len(p["shape"])
    for i, d in enumerate(p["broadcast_dimensions"]):
        shape[d] = x.shape[i]
    return np.broadcast_to(x.reshape(shape), p["shape"]).copy()


def _pad(ins, p):
    x, value = ins
    value = _objects(value)[()] if x.dtype == object else np.asarray(value)[()]
    out_shape, where = [], []
    for n, (lo, hi, interior) in zip(x.shape, p["padding_config"]):
        size = lo + hi + n + max(n - 1, 0) * interior
        out_shape.append(size)
        where.append(lo + np.arange(n) * (interior + 1))
    out = np.full(out_shape, value, dtype=x.dtype) if x.dtype != object else _object_array(
        [value] * math.prod(out_shape), out_shape)
    for i in itertools.product(*[range(n) for n in x.shape]):
        j = tuple(w[k] for w, k in zip(where, i))
        if all(0 <= jj < s for jj, s in zip(j, out_shape)):
            out[j] = x[i]
    return out


def _clamped_starts(operand_shape, sizes, starts):
    return [int(min(max(int(np.asarray(s)), 0), n - k)) for s, n, k in zip(starts, operand_shape, sizes)]


def _dynamic_slice(ins, p):
    x, *starts = ins
    starts = _clamped_starts(x.shape, p["slice_sizes"], starts)
    return x[tuple(slice(s, s + k) for s, k in zip(starts, p["slice_sizes"]))].copy()


def _dynamic_update_slice(ins, p):
    x, update, *starts = ins
    starts = _clamped_starts(x.shape, update.shape, starts)
    out = _objects(x).copy() if update.dtype == object else x.copy()
    out[tuple(slice(s, s + k) for s, k in zip(starts, update.shape))] = update
    return out


def _gather(ins, p):
    operand, indices = ins
    dn = p["dimension_numbers"]
    if dn.operand_batching_dims or dn.start_indices_batching_dims:
        raise NotImplementedError("flatten: gather with batching dimensions")
    slice_sizes = p["slice_sizes"]
    indices = np.asarray(indices)
    batch_shape = indices.shape[:-1]
    window_dims = [d for d in range(operand.ndim) if d not in dn.collapsed_slice_dims]
    window_shape = [slice_sizes[d] for d in window_dims]
    out_rank = len(batch_shape) + len(window_dims)
    batch_positions = [d for d in range(out_rank) if d not in dn.offset_dims]
    fill = p["mode"].name == "FILL_OR_DROP"
    fill_value = p.get("fill_value")  # lax.gather records it
    out_shape = [0] * out_rank
    for pos, n in zip(batch_positions, batch_shape):
        out_shape[pos] = n
    for pos, n in zip(dn.offset_dims, window_shape):
        out_shape[pos] = n
    items = []
    for o in np.ndindex(*out_shape):
        b = tuple(o[pos] for pos in batch_positions)
        start = [0] * operand.ndim
        for k, d in enumerate(dn.start_index_map):
            start[d] = int(indices[b][k])
        inside = all(0 <= start[d] <= operand.shape[d] - slice_sizes[d] for d in range(operand.ndim))
        start = [min(max(s, 0), operand.shape[d] - slice_sizes[d]) for d, s in enumerate(start)]
        full = list(start)
        for d, pos in zip(window_dims, dn.offset_dims):
            full[d] += o[pos]
        items.append(operand[tuple(full)] if inside or not fill else np.asarray(fill_value, operand.dtype)[()]
                     if operand.dtype != object else fill_value)
    return _object_array(items, out_shape) if operand.dtype == object else np.asarray(
        items, operand.dtype).reshape(out_shape)


def _scatter_targets(operand_shape, indices, updates_shape, p) -> list[int]:
    """For each update element (C order), the flat operand index it lands on (-1: dropped out of bounds)."""
    dn = p["dimension_numbers"]
    if dn.operand_batching_dims or dn.scatter_indices_batching_dims:
        raise NotImplementedError("flatten: scatter with batching dimensions")
    indices = np.asarray(indices)
    scatter_dims = [d for d in range(len(updates_shape)) if d not in dn.update_window_dims]
    window_operand_dims = [d for d in range(len(operand_shape)) if d not in dn.inserted_window_dims]
    window_sizes = [updates_shape[d] for d in dn.update_window_dims]
    clip = p["mode"].name == "CLIP"
    targets = []
    for u in np.ndindex(*updates_shape):
        g = tuple(u[d] for d in scatter_dims)
        start = [0] * len(operand_shape)
        for k, d in enumerate(dn.scatter_dims_to_operand_dims):
            start[d] = int(indices[g][k])
        sizes = [1] * len(operand_shape)
        for d, n in zip(window_operand_dims, window_sizes):
            sizes[d] = n
        if clip:
            start = [min(max(s, 0), n - k) for s, n, k in zip(start, operand_shape, sizes)]
        full = list(start)
        for d, ud in zip(window_operand_dims, dn.update_window_dims):
            full[d] += u[ud]
        inside = all(0 <= s <= n - k for s, n, k in zip(start, operand_shape, sizes))
        targets.append(int(np.ravel_multi_index(full, operand_shape)) if inside else -1)
    return targets


def _scatter(ins, p):
    operand, indices, updates = ins
    targets = _scatter_targets(operand.shape, indices, updates.shape, p)
    obj = operand.dtype == object or updates.dtype == object
    out = (_objects(operand) if obj else operand).reshape(-1).copy()
    for u, t in zip((_objects(updates) if obj else updates).reshape(-1), targets):
        if t >= 0:
            out[t] = u
    return out.reshape(operand.shape)


def _scatter_add(ins, p):
    operand, indices, updates = ins
    out = np.array(operand).reshape(-1)
    for u, t in zip(np.asarray(updates).reshape(-1), _scatter_targets(operand.shape, indices, updates.shape, p)):
        if t >= 0:
            out[t] = out[t] + u
    return out.reshape(operand.shape)


def _sort(ins, p):
    keys = [np.asarray(k) for k in ins[: p["num_keys"]]]
    axis = p["dimension"]
    order = np.lexsort([np.moveaxis(k, axis, -1) for k in reversed(keys)], axis=-1)
    return [np.moveaxis(np.take_along_axis(np.moveaxis(np.asarray(x), axis, -1), order, -1), -1, axis) for x in ins]


_STRUCTURE = {  # data movement: name -> f(operands, params); what it returns is the eqn's output(s)
    "slice": lambda ins, p: ins[0][tuple(slice(s, e, st) for s, e, st in zip(
        p["start_indices"], p["limit_indices"], p["strides"] or [1] * ins[0].ndim))].copy(),
    "squeeze": lambda ins, p: ins[0].reshape([n for d, n in enumerate(ins[0].shape) if d not in p["dimensions"]]),
    "broadcast_in_dim": _broadcast_in_dim,
    "reshape": lambda ins, p: (ins[0] if p["dimensions"] is None else ins[0].transpose(p["dimensions"])).reshape(
        p["new_sizes"]),
    "transpose": lambda ins, p: ins[0].transpose(p["permutation"]).copy(),
    "rev": lambda ins, p: np.flip(ins[0], p["dimensions"]).copy(),
    "concatenate": lambda ins, p: np.concatenate([_objects(x) for x in ins] if any(
        x.dtype == object for x in ins) else ins, axis=p["dimension"]),
    "stack": lambda ins, p: np.stack([_objects(x) for x in ins] if any(
        x.dtype == object for x in ins) else ins, axis=p["axis"]),
    "unstack": lambda ins, p: [np.take(ins[0], i, axis=p["axis"]) for i in range(ins[0].shape[p["axis"]])],
    "tile": lambda ins, p: np.tile(ins[0], p["reps"]),
    "pad": _pad,
    "dynamic_slice": _dynamic_slice,
    "dynamic_update_slice": _dynamic_update_slice,
    "gather": _gather,
    "scatter": _scatter,
}
_CONSTANT_ONLY = {  # on constants alone (indices)
    "iota": lambda ins, p: np.broadcast_to(np.arange(p["shape"][p["dimension"]], dtype=p["dtype"]).reshape(
        [-1 if d == p["dimension"] else 1 for d in range(len(p["shape"]))]), p["shape"]).copy(),
    "sort": _sort,
    "scatter-add": _scatter_add,
    "cumsum": lambda ins, p: (np.flip(np.cumsum(np.flip(ins[0], p["axis"]), axis=p["axis"]), p["axis"])
                              if p["reverse"] else np.cumsum(ins[0], axis=p["axis"])),
}
_DATA = {"gather": (0,), "dynamic_slice": (0,), "dynamic_update_slice": (0, 1), "scatter": (0, 2), "pad": (0, 1)}


def _data_operands(name, n):
    return _DATA.get(name, range(n))
