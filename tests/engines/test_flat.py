"""Flat programs (spong_mj.engines._compile.flat): a jaxpr evaluated on components, and MJX's terms as one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spong_mj.core.namespace import Vec
from spong_mj.engines import rollout
from spong_mj.engines._compile.flat import flatten
from spong_mj.engines.batch import plant_with_params
from spong_mj.engines.mjx_model import mjx_flat_terms, mjx_terms
from spong_mj.model.mjcf import load_model

RNG = np.random.default_rng(7)
STATES = RNG.uniform(-4, 4, (512, 4)) * np.array([1, 1, 3, 3])


def flat_on_rows(program, rows):
    """The program's outputs, vmapped over rows of input components, each output as a (rows, size) array."""

    def one(row):
        outs = program(*(row[i] for i in range(row.shape[0])))
        return [jnp.stack([jnp.broadcast_to(jnp.asarray(c, row.dtype), ()) for c in o.reshape(-1)]) for o in outs]

    return [np.asarray(o) for o in jax.jit(jax.vmap(one))(jnp.asarray(rows))]


def small_function(x):
    """Data movement and arithmetic of the kinds MJX's terms use: gathers and scatters with constant
    indices, a dot product, a sum, concatenation, broadcasting, where, sin/cos, division."""
    table = jnp.array([[1.0, 0.0, 2.0], [0.5, -1.0, 0.0]])
    v = jnp.concatenate([x[:2], jnp.sin(x[2:3]), jnp.array([0.0])])
    m = jnp.zeros((3, 3)).at[jnp.array([0, 2]), jnp.array([1, 1])].set(v[1:3]).at[1].add(x[3])
    w = table @ m[:, [2, 0, 1]] @ jnp.cos(v[:3])
    s = jnp.where(x[0] > 0, w, -w).sum() / (2.0 + x[1] ** 2)
    return jnp.stack([s, w[0] * 1.0 + 0.0, jnp.take(v, 3)]), m.T.reshape(-1)[::2]


def test_a_flat_program_computes_what_jax_computes():
    program = flatten(small_function, np.zeros(4))
    assert program.n_inputs == 4
    got = flat_on_rows(program, STATES)
    want = [np.asarray(a) for a in jax.vmap(small_function)(jnp.asarray(STATES))]
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-14, atol=1e-14)
    # the constant zero of v and the folded products: fewer operations than the jaxpr's equations
    assert len(program.operations) < len(jax.make_jaxpr(small_function)(np.zeros(4)).jaxpr.eqns)


def edge_cases(x):
    """What folding and sharing must keep as JAX has it: signed zeros (not the two exceptions of x * 0 and
    x + 0 that spong_mj.engines._compile.flat names), XLA's integer division (by zero, of INT_MIN by -1), saturating
    float-to-integer conversion, reshape with a permutation, the sign of -0."""
    ints = jnp.array([-7, 7, -2**31, 5, 3], jnp.int32)
    by = jnp.array([2, 0, -1, -3, 0], jnp.int32)
    folded = (jax.lax.div(ints, by) + jax.lax.rem(ints, by)).astype(x.dtype)
    saturated = jax.lax.convert_element_type(jnp.array([jnp.nan, 1e20, -1e20, -2.7]), jnp.int32).astype(x.dtype)
    zeros = jnp.stack([x[0] / 0.0, x[0] / -0.0, x[1] - 0.0, jnp.sign(x[1]), jnp.sign(jnp.array(-0.0))])
    permuted = jax.lax.reshape(jnp.stack([x[:2], x[2:]]), (4,), dimensions=(1, 0))
    return folded, saturated, zeros, permuted


def test_a_flat_program_keeps_signed_zeros_and_xlas_integer_arithmetic():
    program = flatten(edge_cases, np.zeros(4))
    rows = np.array([[1.5, -0.0, 2.0, -3.0], [-2.0, 0.0, -1.0, 4.0]])
    got = flat_on_rows(program, rows)
    want = [np.asarray(a) for a in jax.vmap(edge_cases)(jnp.asarray(rows))]
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g.reshape(w.shape), w)
        np.testing.assert_array_equal(np.signbit(g.reshape(w.shape)), np.signbit(w))


def test_a_flat_program_refuses_what_it_cannot_flatten():
    def loop(x):
        return jax.lax.while_loop(lambda c: c[0] < 10.0, lambda c: c * 2.0, x)

    def counted(x):  # a scan: its body is not a call, to be inlined once
        return jax.lax.fori_loop(0, 3, lambda i, c: c * 2.0, x)

    def indexed(x):
        return x[x[0].astype(jnp.int32)]

    with pytest.raises(NotImplementedError, match="'while'"):
        flatten(loop, np.ones(2))
    with pytest.raises(NotImplementedError, match="'scan'|'while'"):
        flatten(counted, np.ones(2))
    with pytest.raises(NotImplementedError, match="computed indices"):
        flatten(indexed, np.ones(2))
    constant_loop = flatten(lambda x: x + jax.lax.fori_loop(0, 3, lambda i, c: c * 2.0, 1.0), np.ones(2))
    np.testing.assert_array_equal(flat_on_rows(constant_loop, np.ones((1, 2)))[0], [[9.0, 9.0]])


@pytest.fixture(scope="module")
def mjx_plant():
    model = load_model()
    engine, plant = rollout.make_plant("mjx", model, model.params, jnp.float64)
    return model, engine, plant


@pytest.mark.slow
def test_mjx_flat_terms_equal_mjx_terms(mjx_plant):
    """M and h + phi of the flat program and of MJX's arrays, at 512 states (float64): equal to rounding
    (MJX's own vmapped and single-state programs differ as much), from a program of a few hundred
    scalar operations where MJX's jaxpr has about 1,900 equations."""
    _, engine, plant = mjx_plant

    def flat(x):
        M, b = mjx_flat_terms(plant.mx, plant.dx, Vec(x[i] for i in range(4)), with_passive=engine.passive)
        return jnp.stack([M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1], b[..., 0], b[..., 1]])

    def arrays(x):
        M, b = mjx_terms(plant.mx, plant.dx, x, with_passive=engine.passive)
        return jnp.concatenate([M.reshape(-1), b])

    got, want = (np.asarray(jax.jit(jax.vmap(f))(jnp.asarray(STATES))) for f in (flat, arrays))
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)
    from spong_mj.engines.mjx_model import _FLAT_PROGRAMS

    program = next(p for mx, dx, p in _FLAT_PROGRAMS.values() if mx is plant.mx)
    assert program.n_inputs == 4 and len(program.operations) < 400


@pytest.mark.slow
def test_mjx_flat_terms_with_varied_plant_parameters(mjx_plant):
    """Traced leaves of the MJX model (a map's plant factors) are inputs of the program: the terms of
    a plant with m2 and l1 varied per cell equal MJX's on that plant."""
    model, engine, plant = mjx_plant
    m2, l1 = RNG.uniform(0.5, 2.0, 64), RNG.uniform(0.5, 1.5, 64)
    x = jnp.asarray(STATES[:64])

    def both(m2, l1, x):
        varied = plant_with_params(plant, model, {"m2": m2, "l1": l1}, jnp.float64)
        M, b = rollout.plant_terms(engine, varied, Vec(x[i] for i in range(4)))
        Ma, ba = mjx_terms(varied.mx, varied.dx, x, with_passive=engine.passive)
        return jnp.stack([M[..., 0, 0], M[..., 0, 1], M[..., 1, 1], b[..., 0], b[..., 1]]), jnp.stack([Ma[0, 0], Ma[0, 1], Ma[1, 1], *ba])

    got, want = jax.jit(jax.vmap(both))(jnp.asarray(m2), jnp.asarray(l1), x)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-13, atol=1e-12)
    assert not np.allclose(np.asarray(got)[:, 0], np.asarray(got)[0, 0])  # the plants do differ
