"""DFKI's non-collocated PFL (`dfki_pfl`, spong_mj.control.dfki; issue 3/5, item 1): Sigma1's torque where
neither its wrapping nor its kick acts, the wrap after a full turn of q1, the kick at rest, its energy term, and
the same run on MuJoCo C and JAX."""

import math

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control.dfki import dfki_pfl_torque
from spong_mj.control.laws import pfl1_torque
from spong_mj.model import analytic

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def terms(model):
    """M, b and the lumped parameters at random states whose q1 lies within half a turn of upright."""
    c = model.params.lumped()
    x = np.column_stack([RNG.uniform(-math.pi / 2, 3 * math.pi / 2 - 1e-3, 64), RNG.uniform(-3, 3, 64),
                         RNG.uniform(-4, 4, 64), RNG.uniform(-6, 6, 64)])
    return x, analytic.mass_matrix(c, x), analytic.bias(c, x), c


def test_without_its_energy_term_it_is_sigma1_toward_upright(terms):
    x, M, b, c = terms
    got = dfki_pfl_torque(M, b, x, 44.0, 9.0, 0.0, 500.0, c)
    np.testing.assert_allclose(got, pfl1_torque(M, b, x, 44.0, 9.0, math.pi / 2), rtol=1e-12, atol=1e-9)


def test_q1_is_wrapped_so_a_full_turn_changes_nothing(terms):
    x, M, b, c = terms
    turned = x + [2 * math.pi, -2 * math.pi, 0, 0]
    got = dfki_pfl_torque(M, b, turned, 44.0, 9.0, 0.0, 500.0, c)
    np.testing.assert_allclose(got, dfki_pfl_torque(M, b, x, 44.0, 9.0, 0.0, 500.0, c), rtol=1e-9, atol=1e-7)
    assert not np.allclose(pfl1_torque(M, b, turned, 44.0, 9.0, math.pi / 2), got)  # Sigma1 does not wrap


def test_its_energy_term_adds_k3_dq2_times_the_energy_above_upright(terms):
    x, M, b, c = terms
    d11, d12, d21, d22 = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
    extra = dfki_pfl_torque(M, b, x, 44.0, 9.0, 0.5, 500.0, c) - dfki_pfl_torque(M, b, x, 44.0, 9.0, 0.0, 500.0, c)
    e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
    np.testing.assert_allclose(extra, (d21 - d22 * d11 / d12) * 0.5 * x[:, 3] * e_err, rtol=1e-9, atol=1e-9)


def test_the_kick_at_rest_and_only_there(terms):
    _, _, _, c = terms
    rest = np.array([[-math.pi / 2, 0.0, 0.0, 0.0], [-math.pi / 2 + 0.005, -1.0, -2.0, -3.0],  # DFKI's test: no abs
                     [-math.pi / 2 - 0.005, 0.0, 0.0, 0.0], [-math.pi / 2, 0.02, 0.0, 0.0]])
    M, b = analytic.mass_matrix(c, rest), analytic.bias(c, rest)
    tau = dfki_pfl_torque(M, b, rest, 44.0, 9.0, 0.0, 500.0, c)
    assert tau[:2].tolist() == [500.0, 500.0] and 500.0 not in tau[2:].tolist()
    run = sm.simulate("dfki_pfl", x0=(-math.pi / 2, 0, 0, 0), duration=0.01, torque_limit=6.0)
    assert run.tau[0] == 6.0  # the kick, clipped by the run's limit as DFKI clips it by the motor's


def test_it_swings_up_alike_on_mujoco_c_and_jax():
    """MuJoCo C (the law traced into its C loop) and JAX (the analytic engine; MJX runs the same jitted law on
    other terms, which tests/engines check) give the same run: the capture at 1.661 s (with DFKI's LQR, Q = I,
    R = 0.01; settled by 8 s)."""
    runs = {engine: sm.simulate("dfki_pfl", duration=8.0, engine=engine) for engine in ("mujoco", "analytic")}
    assert all(r.captured for r in runs.values())
    assert {float(r.verdict.t_capture) for r in runs.values()} == {1.661}
    np.testing.assert_allclose(runs["analytic"].x, runs["mujoco"].x, atol=1e-8)


def test_xin_s_torque_makes_his_lyapunov_function_fall_as_kv_dq2_squared(terms):
    """Xin's law is the torque for which V = (E - E_top)^2 / 2 + kd dq2^2 / 2 + kp q2^2 / 2 has dV/dt = -kv dq2^2:
    (E - E_top) tau + kd q2'' + kp q2 = -kv dq2, with q2'' from eqs. (1)-(2) under that torque."""
    from spong_mj.control.dfki import dfki_energy_torque

    x, M, b, c = terms
    kp, kd, kv = 61.2, 35.8, 66.3
    tau = dfki_energy_torque(M, b, x, kp, kd, kv, c)
    qdd = analytic.accelerations(M, b, tau)
    e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
    q2 = (x[:, 1] + math.pi) % (2 * math.pi) - math.pi
    residual = e_err * tau + kd * qdd[:, 1] + kp * q2 + kv * x[:, 3]
    np.testing.assert_allclose(residual, 0.0, atol=1e-8 * (1 + np.abs(e_err * tau)).max())
    run = sm.simulate("dfki_energy", duration=0.5, torque_limit=25.0, engine="analytic")
    assert run.meta["controller"]["law"] == "dfki_energy" and np.abs(run.tau).max() <= 25.0


def test_dfki_s_laws_carry_dfki_s_lqr_and_the_controller_designs_it(model):
    """dfki_pfl and dfki_energy balance with DFKI's LQRController's default weights (Q = I, R = 0.01 I; the
    shoulder's column of B is zero, so R = 0.01 on the elbow): K and S are python-control's for those weights;
    the package's own laws keep Q = I, R = 1."""
    import control

    from spong_mj.control.lqr import linearize_analytic
    from spong_mj.control.supervisor import ControllerConfig, compile_controller

    A, B = linearize_analytic(model.params)
    for law, r in (("dfki_pfl", 0.01), ("dfki_energy", 0.01), ("pfl1", 1.0), ("energy", 1.0)):
        assert sm.resolve_law(law).lqr == sm.LQRWeights(q=(1.0, 1.0, 1.0, 1.0), r=r)
        K, S, _ = control.lqr(A, B.reshape(4, 1), np.eye(4), r * np.eye(1))
        _, _, nominal = compile_controller(ControllerConfig(law), model.params)
        np.testing.assert_allclose(nominal.K, np.asarray(K).reshape(4), rtol=1e-9)
        np.testing.assert_allclose(nominal.S, S, rtol=1e-9)


def test_a_law_s_own_lqr_weights_are_checked_and_change_the_card_s_digest():
    import dataclasses

    from spong_mj.core.errors import InputError
    from spong_mj.studies.scores.cards import card_digest

    for bad, message in ((dict(q=(1.0, 1.0, 1.0)), "q must be four finite numbers >= 0"),
                         (dict(q=(1.0, -1.0, 1.0, 1.0)), "q must be four"), (dict(r=0.0), "r must be a finite number > 0"),
                         (dict(r=float("inf")), "r must be")):
        with pytest.raises(InputError, match=message):
            sm.LQRWeights(**bad)
    with pytest.raises(InputError, match="lqr must be an LQRWeights"):
        dataclasses.replace(sm.PFL1, lqr=(1.0, 0.01))
    own = dataclasses.replace(sm.PFL1, name="pfl1_dfki_lqr", lqr=sm.LQRWeights(r=0.01))
    plain = dataclasses.replace(sm.PFL1, name="pfl1_dfki_lqr")
    gains = {"kp": 40.0, "kd": 8.0}
    assert card_digest(own, gains) != card_digest(plain, gains)
    assert card_digest(sm.PFL1, gains) == card_digest("pfl1", gains)
