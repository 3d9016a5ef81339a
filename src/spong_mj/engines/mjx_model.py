"""The Acrobot model on MJX: the JAX implementation of MuJoCo, and M and the bias forces from it."""

from __future__ import annotations

import collections
import warnings

import mujoco
import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.model._mujoco_versions import for_mjx
from spong_mj.model.coords import paper_to_mujoco
from spong_mj.model.mjcf import AcrobotModel


def import_mjx():
    """mujoco.mjx, imported quietly: without the optional Warp backend, MJX 3.17
    prints 'Failed to import warp' to stdout, which would corrupt --json output."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def physics_only(model: AcrobotModel) -> mujoco.MjModel:
    """The model without geoms, sites, cameras and lights: the same dynamics (explicit
    inertials), with nothing for kinematics to place that the controller never reads."""
    try:
        spec = mujoco.MjSpec.from_string(model.xml)
        for element in (*spec.geoms, *spec.sites, *spec.cameras, *spec.lights):
            spec.delete(element)
        return spec.compile()
    except ValueError:  # e.g. assets referenced by relative paths: keep the full model
        return model.mj


def put_mjx(model: AcrobotModel, dtype=None, strip: bool = True):
    """The MJX model (JAX implementation), floating-point leaves cast to dtype if given.

    strip: build it from `physics_only(model)` (same M and bias, less kinematics work).  It lives on
    this process's first device (under jax.distributed, JAX's default device may be another host's).
    """
    import jax
    import jax.numpy as jnp

    mjx = import_mjx()
    mx = mjx.put_model(for_mjx(physics_only(model) if strip else model.mj), impl="jax", device=jax.local_devices()[0])
    if dtype is not None:
        dtype = jnp.dtype(dtype)
        mx = jax.tree_util.tree_map(
            lambda a: a.astype(dtype) if isinstance(a, jax.Array) and jnp.issubdtype(a.dtype, jnp.floating) else a,
            mx,
        )
    return mx


def mjx_mass_and_bias(mx, dx):
    """(M, h + phi) from an mjx.Data after fwd_position/fwd_velocity (or forward)."""
    mjx = import_mjx()
    return mjx.full_m(mx, dx), dx.qfrc_bias - dx.qfrc_passive


def mjx_terms(mx, dx, x, with_passive: bool = True):
    """(M, h + phi) of MJX at x (paper coordinates), computing only what they need.

    Runs kinematics, com_pos, crb (M), com_vel, passive and rne (bias): the
    stages of fwd_position/fwd_velocity less collision, constraints, camera,
    tendon and factorization work.  with_passive=False skips the passive stage
    (valid when the model has no damping, stiffness or fluid forces).
    """
    mjx = import_mjx()
    qpos, qvel = paper_to_mujoco(x)
    dx = dx.replace(qpos=qpos.astype(dx.qpos.dtype), qvel=qvel.astype(dx.qvel.dtype))
    dx = mjx.kinematics(mx, dx)
    dx = mjx.com_pos(mx, dx)
    dx = mjx.crb(mx, dx)
    dx = mjx.com_vel(mx, dx)
    if with_passive:
        dx = mjx.passive(mx, dx)
    dx = mjx.rne(mx, dx)
    bias_forces = dx.qfrc_bias - dx.qfrc_passive if with_passive else dx.qfrc_bias
    dtype = dx.qpos.dtype  # MJX promotes some of its constants to float64 where x64 is on
    return mjx.full_m(mx, dx).astype(dtype), bias_forces.astype(dtype)


_FLAT_PROGRAMS: collections.OrderedDict = collections.OrderedDict()  # a few recent models' flat terms programs


def _own_terms(mx, dx, x, with_passive: bool):
    """`mjx_terms` at x's components (any common shape), as `mjx_flat_terms` returns them: its fallback."""
    import jax
    import jax.numpy as jnp

    from spong_mj.core.namespace import Vec

    state = jnp.stack([jnp.asarray(x[..., i]) for i in range(4)], -1)
    M, b = jax.vmap(lambda s: mjx_terms(mx, dx, s, with_passive=with_passive))(state.reshape(-1, 4))
    M, b = M.reshape(state.shape[:-1] + (2, 2)), b.reshape(state.shape[:-1] + (2,))
    return Vec(Vec(M[..., i, j] for j in range(2)) for i in range(2)), Vec(b[..., i] for i in range(2))


def mjx_flat_terms(mx, dx, x, with_passive: bool = True):
    """`mjx_terms` at x (a `spong_mj.core.namespace.Vec` of four components: scalars under vmap, or a block's
    arrays), evaluated as its flat program (`spong_mj.engines._compile.flat`): MJX's operations on components, the
    model's constants folded in, so that XLA fuses the terms with the rest of a step.  Inputs of the
    program besides x: leaves of mx and dx that are traced (varied plant parameters under vmap, a
    jitted plant), and the per-cell components of fields written as `with_component` object arrays
    (varied plant parameters in the fused kernel).  Returns (M as a Vec of row Vecs, h + phi as a Vec).
    Where MJX uses an operation the flat program does not know, a RuntimeWarning names it and MJX's own
    terms run instead (in the fused kernel, which needs the flat program, an InputError)."""
    import jax

    from spong_mj.core.namespace import Vec
    from spong_mj.engines._compile.flat import flatten

    leaves, treedef = jax.tree_util.tree_flatten((mx, dx))
    varying = [i for i, a in enumerate(leaves) if isinstance(a, jax.core.Tracer)]
    per_cell = [(i, j) for i, a in enumerate(leaves) if _is_components(a)
                for j, c in enumerate(a.flat) if not isinstance(c, np.generic)]
    dtype = np.dtype(x.dtype)
    key = (id(mx), id(dx), tuple(varying), tuple(per_cell), dtype.str, with_passive)
    entry = _FLAT_PROGRAMS.get(key)
    if entry is None or entry[0] is not mx or entry[1] is not dx:
        def terms(state, *values):
            replaced = list(leaves)
            for i, v in zip(varying, values):
                replaced[i] = v
            cell_values = dict(zip(per_cell, values[len(varying):]))
            for i in {i for i, _ in per_cell}:
                elements = [cell_values.get((i, j), c) for j, c in enumerate(leaves[i].flat)]
                replaced[i] = jax.numpy.stack(elements).astype(dtype).reshape(leaves[i].shape)
            m, d = treedef.unflatten(replaced)
            return mjx_terms(m, d, state, with_passive=with_passive)

        examples = [jax.ShapeDtypeStruct(leaves[i].shape, leaves[i].dtype) for i in varying]
        examples += [jax.ShapeDtypeStruct((), dtype)] * len(per_cell)
        try:
            program = flatten(terms, np.zeros(4, dtype), *examples)
        except NotImplementedError as exc:  # an operation of MJX's that the flat program does not know
            if per_cell:
                raise InputError(f"MJX's terms: {exc}; the fused kernel needs the flat program: use kernel 'xla'"
                                 ) from None
            warnings.warn(f"MJX's terms: {exc}; running MJX's own terms instead (the same numbers, slower)",
                          RuntimeWarning, stacklevel=2)
            program = None
        entry = (mx, dx, program)
        _FLAT_PROGRAMS[key] = entry
        while len(_FLAT_PROGRAMS) > 8:
            _FLAT_PROGRAMS.popitem(last=False)
    if entry[2] is None:
        return _own_terms(mx, dx, x, with_passive)
    values = [c for i in varying for c in _components(leaves[i])] + [leaves[i].flat[j] for i, j in per_cell]
    M, bias = entry[2](*(x[..., i] for i in range(4)), *values)
    return Vec(Vec(M[i, j] for j in range(2)) for i in range(2)), Vec(bias[i] for i in range(2))


def with_component(field, index, value, dtype):
    """A model field with field[index] = value (as dtype): a JAX array where value is one number (a cell
    under vmap); where value is a block of cells (the fused kernel), an object array of the field's
    components, NumPy scalars but for the block, which `mjx_flat_terms` takes as inputs."""
    import jax.numpy as jnp

    value = jnp.asarray(value, dtype)
    if value.ndim == 0 and not _is_components(field):
        return field.at[index].set(value)
    if _is_components(field):
        out = field.copy()
    else:
        out = np.empty(np.shape(field), object)
        out.flat[:] = list(np.asarray(field, dtype).flat)
    out[index] = value
    return out


def _is_components(a) -> bool:
    return isinstance(a, np.ndarray) and a.dtype == object


def _components(a):
    """A traced array's elements, in C order (each a traced scalar)."""
    flat = a.reshape(-1)
    return [flat[i] for i in range(flat.shape[0])]
