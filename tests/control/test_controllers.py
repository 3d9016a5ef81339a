"""The control laws, checked through MuJoCo's own forward dynamics."""

import math

import mujoco
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from spong_mj.control import laws
from spong_mj.control.laws import lqr_torque, lyapunov_value, pfl1_torque, pfl2_torque, q2_reference
from spong_mj.control.supervisor import BALANCE, SWING, Capture, ControllerConfig, compile_controller, next_mode, torque
from spong_mj.core.errors import InputError
from spong_mj.engines.mjx_terms import terms_at
from spong_mj.engines.trajectory import simulate
from spong_mj.model import analytic


def _qacc_with_torque(model, data, x, tau):
    """MuJoCo's forward dynamics at x with the elbow torque tau (mj_forward with ctrl set)."""
    from spong_mj.model.coords import paper_to_mujoco

    data.qpos[:], data.qvel[:] = paper_to_mujoco(x)
    data.ctrl[0] = tau / model.torque_per_ctrl
    mujoco.mj_forward(model.mj, data)
    return data.qacc.copy()


def test_sigma1_makes_q1_acceleration_equal_v1(model, rng):
    data = model.make_data()
    for x in np.column_stack([rng.uniform(-np.pi, np.pi, (200, 2)), rng.uniform(-8, 8, (200, 2))]):
        kp, kd, q1d = rng.uniform(1, 50), rng.uniform(0.5, 20), rng.uniform(-3, 3)
        M, b = terms_at(model, data, x)
        tau = pfl1_torque(M, b, x, kp, kd, q1d)
        v1 = kp * (q1d - x[0]) - kd * x[2]
        qacc = _qacc_with_torque(model, data, x, tau)
        assert qacc[0] == pytest.approx(v1, rel=1e-9, abs=1e-9)


def test_sigma2_makes_q2_acceleration_equal_v2(model, rng):
    data = model.make_data()
    for x in np.column_stack([rng.uniform(-np.pi, np.pi, (200, 2)), rng.uniform(-8, 8, (200, 2))]):
        kp, kd, alpha = rng.uniform(1, 100), rng.uniform(0.5, 20), rng.uniform(0.1, 2)
        shape = laws.REFERENCES[rng.integers(3)]
        M, b = terms_at(model, data, x)
        tau = pfl2_torque(M, b, x, kp, kd, alpha, shape)
        v2 = kp * (q2_reference(x[2], alpha, shape) - x[1]) - kd * x[3]
        qacc = _qacc_with_torque(model, data, x, tau)
        assert qacc[1] == pytest.approx(v2, rel=1e-9, abs=1e-9)


def test_reference_shapes_are_first_and_third_quadrant():
    dq1 = np.linspace(-5, 5, 101)
    for shape in laws.REFERENCES:
        r = q2_reference(dq1, 0.7, shape)
        assert np.all(r * dq1 >= 0) and np.all(np.abs(r) <= 0.7 * (np.pi / 2 if shape == "atan" else 1) + 1e-12)
    np.testing.assert_allclose(q2_reference(dq1, 0.7, "atan"), 0.7 * np.arctan(dq1))
    with pytest.raises(ValueError, match="unknown reference shape 'cos'"):
        q2_reference(dq1, 1.0, "cos")


def test_lqr_torque_wraps_angles(params):
    _, _, nom = compile_controller(ControllerConfig(law="lqr"), params)
    x = np.array([np.pi / 2 + 0.01, 0.02, 0.1, -0.1])
    shifted = x + np.array([2 * np.pi, -4 * np.pi, 0, 0])
    assert lqr_torque(shifted, nom.K) == pytest.approx(lqr_torque(x, nom.K), abs=1e-9)
    assert lqr_torque(x, nom.K) == pytest.approx(-nom.K @ (x - [np.pi / 2, 0, 0, 0]))


def test_supervisor_switches_on_capture_and_optionally_releases(params):
    cfg = ControllerConfig.for_law("pfl1", capture=Capture(level=30.0, release=200.0))
    law, gains, nom = compile_controller(cfg, params)
    near = np.array([np.pi / 2 + 0.01, 0, 0, 0])
    far = np.array([np.pi / 2 + 0.3, 0, 0, 0])
    assert lyapunov_value(near, nom.S) < 30 < 200 < lyapunov_value(far, nom.S)
    assert next_mode(SWING, near, law, gains, nom) == BALANCE
    assert next_mode(SWING, far, law, gains, nom) == SWING
    assert next_mode(BALANCE, far, law, gains, nom) == SWING  # released
    never = compile_controller(cfg.replace(capture=Capture(level=30.0)), params)
    assert next_mode(BALANCE, far, *never) == BALANCE
    off = compile_controller(cfg.replace(switch=False, capture=Capture(level=30.0)), params)
    assert next_mode(SWING, near, *off) == SWING
    box = compile_controller(cfg.replace(capture=Capture(kind="box", angle=0.05, rate=0.5)), params)
    assert next_mode(SWING, near, *box) == BALANCE
    assert next_mode(SWING, near + [0, 0, 0.6, 0], *box) == SWING


def test_torque_limit_applies_in_every_mode(params):
    cfg = ControllerConfig.for_law("pfl1", torque_limit=2.0)
    law, gains, nom = compile_controller(cfg, params)
    M = analytic.mass_matrix(params.lumped(), np.zeros(4))
    b = analytic.bias(params.lumped(), np.zeros(4))
    x = np.array([-np.pi / 2, 0, 0, 0])
    assert abs(pfl1_torque(M, b, x, gains.law.kp, gains.law.kd, gains.law.q1_des)) > 2
    for mode in (SWING, BALANCE):
        assert abs(torque(M, b, x, mode, law, gains, nom)) == pytest.approx(2.0)
    # the model's own ctrlrange (x gear) narrows the limit further
    _, g2, _ = compile_controller(cfg, params, torque_range=(-1.5, 3.0))
    assert (g2.torque_lo, g2.torque_hi) == (-1.5, 2.0)


def test_sigma1_refuses_weak_inertial_coupling(params):
    weak = params.replace({"lc2": 0.5, "I2": 0.1})
    with pytest.raises(InputError, match=r"strong inertial coupling.*I2 - m2 lc2 \(l1 - lc2\) = -0\.15"):
        compile_controller(ControllerConfig.for_law("pfl1"), weak)
    compile_controller(ControllerConfig.for_law("pfl2"), weak)  # Sigma2 has no such need


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"law": "pid"}, "controller 'pid' unknown; allowed: pfl1, pfl2, energy, lqr"),
        ({"kp": -1.0}, "kp must be > 0, got -1.0"),
        ({"kd": float("nan")}, "kd must be a finite number"),
        ({"law": "pfl2", "alpha": 0.0}, "alpha must be > 0"),
        ({"alpha": 0.5}, r"alpha is not a gain of pfl1 \(its gains: kp, kd"),
        ({"law": "energy", "k3": -1.0}, "k3 must be >= 0, got -1.0"),
        ({"torque_limit": 0.0}, "torque limit must be > 0"),
        ({"feedback": "foh"}, "feedback 'foh' unknown"),
        ({"law": "pfl2", "reference": "cos"}, "reference 'cos' unknown"),
    ],
)
def test_bad_controller_settings_are_refused(changes, message):
    with pytest.raises(InputError, match=message):
        ControllerConfig(**changes)


@pytest.mark.parametrize(
    "text, expected",
    [("30", Capture(level=30.0)), ("lyapunov:12.5", Capture(level=12.5)),
     ("box:0.2,1.0", Capture(kind="box", angle=0.2, rate=1.0))],
)
def test_capture_parse(text, expected):
    assert Capture.parse(text) == expected


@pytest.mark.parametrize("text, message", [("sphere:1", "expected RHO"), ("box:1", "expected RHO"),
                                           ("-3", "capture level must be > 0"), ("lyapunov:x", "expected RHO")])
def test_capture_parse_errors(text, message):
    with pytest.raises(InputError, match=message):
        Capture.parse(text)


# --- closed-loop behaviour on the MuJoCo C path ------------------------------------------


def test_sigma1_on_the_zero_dynamics_manifold_follows_eq23(model):
    """Started with z = 0 (q1 = pi/2, dq1 = 0), Sigma1 keeps z = 0 and q2 follows eq. (23)."""
    x0 = np.array([np.pi / 2, 0.6, 0.0, 0.4])
    cfg = ControllerConfig.for_law("pfl1", kp=16, kd=8, switch=False)
    traj = simulate(model, cfg, x0, duration=3.0, dt=1e-3)
    assert np.abs(traj.q1 - np.pi / 2).max() < 1e-9 and np.abs(traj.dq1).max() < 1e-9
    c = model.params.lumped()
    ref = solve_ivp(lambda _t, eta: analytic.zero_dynamics(c, eta), (0, 3), x0[[1, 3]], method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=traj.t)
    assert np.ptp(traj.q2) > 1.0  # a real motion of link 2
    assert np.abs(traj.q2 - ref.y[0]).max() < 1e-7
    assert np.abs(traj.dq2 - ref.y[1]).max() < 1e-5  # RK4 at dt = 1 ms


def test_sigma1_error_decays_as_the_linear_system_15_16(model):
    kp, kd = 16.0, 8.0
    x0 = np.array([-np.pi / 2, 0.0, 0.3, 0.0])
    traj = simulate(model, ControllerConfig.for_law("pfl1", kp=kp, kd=kd, switch=False), x0, duration=3.0, dt=1e-3)
    A = np.array([[0, 1], [-kp, -kd]])
    z0 = np.array([x0[0] - np.pi / 2, x0[2]])
    step = scipy.linalg.expm(A * 1e-3)  # z(t + dt) = expm(A dt) z(t): expm(A t) at every sample, to ~1e-13
    z = np.empty((len(traj.t), 2))
    z[0] = z0
    for k in range(1, len(z)):
        z[k] = step @ z[k - 1]
    assert np.abs(traj.q1 - np.pi / 2 - z[:, 0]).max() < 1e-6
    assert np.abs(traj.dq1 - z[:, 1]).max() < 1e-6


def _zero_dynamics_integral(c, q2, dq2):
    """First integral of eq. (23): 1/2 f^2 dq2^2 + theta5 g (theta2 cos q2 + theta3 cos^2 q2 / 2), f = d12."""
    f = c.theta2 + c.theta3 * np.cos(q2)
    return 0.5 * f**2 * dq2**2 + c.theta5 * c.g * (c.theta2 * np.cos(q2) + 0.5 * c.theta3 * np.cos(q2) ** 2)


def test_zoh_drifts_on_the_zero_dynamics_where_continuous_feedback_does_not(model):
    """Held torque (zoh) at 1 kHz pumps Sigma1's zero dynamics; stage-wise feedback keeps its integral."""
    c = model.params.lumped()
    drift = {}
    for feedback in ("continuous", "zoh"):
        cfg = ControllerConfig.for_law("pfl1", kp=16, kd=8, switch=False, feedback=feedback)
        traj = simulate(model, cfg, [-np.pi / 2, 0, 0, 0], duration=20.0, dt=1e-3)
        H = _zero_dynamics_integral(c, traj.q2, traj.dq2)
        drift[feedback] = abs(H[-1] - H[5000])  # after the z transient (5 s)
    assert drift["continuous"] < 1e-4
    assert drift["zoh"] > 1.0


@pytest.mark.slow
def test_sigma2_energy_grows_over_the_first_swings(model):
    cfg = ControllerConfig.for_law("pfl2", switch=False)
    traj = simulate(model, cfg, [-np.pi / 2 + 0.1, 0, 0, 0], duration=20.0, dt=1e-3)
    turning = np.nonzero(np.diff(np.sign(traj.dq1)) != 0)[0]  # turning points of link 1
    energies = traj.energy[turning][:12]
    assert len(energies) >= 12
    assert np.all(np.diff(energies) > 0)
    assert energies[-1] > energies[0] + 0.5


def test_lqr_captures_small_perturbations_with_the_designed_poles(model):
    _, _, nom = compile_controller(ControllerConfig(law="lqr"), model.params)
    from spong_mj.control.lqr import balance_design

    design = balance_design(model.params)
    e0 = np.array([1e-4, -2e-4, 1e-4, 3e-4])
    traj = simulate(model, ControllerConfig(law="lqr"), np.array([np.pi / 2, 0, 0, 0]) + e0, duration=4.0)
    assert traj.captured
    e = traj.x - np.array([np.pi / 2, 0, 0, 0])
    Acl = design.A - np.outer(design.B, design.K)
    lin = np.array([scipy.linalg.expm(Acl * t) @ e0 for t in traj.t[::100]])
    assert np.abs(e[::100] - lin).max() < 1e-3 * np.abs(e0).max()
    # late decay follows the slowest closed-loop pole
    slow = max(design.poles.real)
    ratio = np.linalg.norm(e[3500]) / np.linalg.norm(e[2500])
    assert math.log(ratio) / 1.0 == pytest.approx(slow, rel=0.05)


def test_documented_sigma1_setting_swings_up_and_balances(model):
    cfg = ControllerConfig.for_law("pfl1")
    traj = simulate(model, cfg, [-np.pi / 2 + 0.1, 0, 0, 0], duration=20.0, dt=1e-3)
    assert traj.captured
    last = traj.t >= 18.0
    e = traj.x[last, :2] - [np.pi / 2, 0]
    e = (e + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(e).max() <= 0.05
    assert np.all(traj.mode[last] == BALANCE)


@pytest.mark.slow
def test_documented_sigma2_setting_swings_up_and_balances_within_60s(model):
    cfg = ControllerConfig.for_law("pfl2")
    traj = simulate(model, cfg, [-np.pi / 2 + 0.1, 0, 0, 0], duration=60.0, dt=1e-3)
    assert traj.captured
    last = traj.t >= 58.0
    e = (traj.x[last, :2] - [np.pi / 2, 0] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(e).max() <= 0.05
    assert traj.verdict.t_capture > 10.0  # the energy pumping is slow
