"""The same closed loop on MuJoCo C, MJX and the analytic model; verdicts online vs offline."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from spong_mj.control import metrics
from spong_mj.control.metrics import SuccessRule, verdict_of_trajectory
from spong_mj.control.supervisor import BALANCE, ControllerConfig, compile_controller
from spong_mj.core.errors import InputError
from spong_mj.core.steps import steps_for
from spong_mj.engines.rollout import make_plant, rollout_jit
from spong_mj.engines.trajectory import simulate
from spong_mj.model.coords import mujoco_to_paper, paper_to_mujoco

X0 = np.array([-np.pi / 2 + 0.1, 0.0, 0.0, 0.0])


@pytest.fixture(scope="session")
def paths(model):
    """Sigma1 (documented gains) for 2 s, through its LQR switch near 1.8 s, on all engines and both feedbacks."""
    out = {}
    for feedback in ("zoh", "continuous"):
        cfg = ControllerConfig.for_law("pfl1", feedback=feedback)
        for engine in ("mujoco", "mjx", "analytic"):
            out[feedback, engine] = simulate(model, cfg, X0, duration=2.0, dt=1e-3, engine=engine)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("feedback", ["zoh", "continuous"])
@pytest.mark.parametrize("engine", ["mjx", "analytic"])
def test_mujoco_c_and_jax_rollouts_agree(paths, feedback, engine):
    c, j = paths[feedback, "mujoco"], paths[feedback, engine]
    assert j.meta["dtype"] == "float64"
    assert np.any(c.mode == BALANCE), "the 2 s window should include the switch to the LQR"
    np.testing.assert_array_equal(c.mode, j.mode)
    assert np.abs(c.x - j.x).max() <= 1e-6
    assert np.abs(c.tau - j.tau).max() <= 1e-6 * max(1.0, np.abs(c.tau).max())


@pytest.mark.slow
def test_feedback_modes_differ(paths):
    """zoh and continuous feedback are different closed loops (not a relabelling)."""
    a, b = paths["zoh", "mujoco"].x, paths["continuous", "mujoco"].x
    assert np.abs(a - b).max() > 1e-6


def test_zoh_jax_rk4_equals_mujoco_step(model):
    """The JAX path's own RK4 with held torque is MuJoCo's RK4 (mj_step) step for step."""
    cfg = ControllerConfig.for_law("pfl1", feedback="zoh", switch=False)
    traj = simulate(model, cfg, X0, duration=0.05, dt=1e-3, engine="analytic")
    mj = model.mj
    data = mujoco.MjData(mj)
    saved = mj.opt.timestep
    mj.opt.timestep = 1e-3
    try:
        for k in range(50):
            data.qpos[:], data.qvel[:] = paper_to_mujoco(traj.x[k])
            data.ctrl[0] = traj.tau[k]
            mujoco.mj_step(mj, data)
            np.testing.assert_allclose(mujoco_to_paper(data.qpos, data.qvel), traj.x[k + 1], rtol=0, atol=1e-12)
    finally:
        mj.opt.timestep = saved


@pytest.mark.slow
def test_online_verdict_equals_verdict_of_stored_trajectory(paths):
    for traj in paths.values():
        offline = verdict_of_trajectory(traj.x, traj.mode, traj.tau, traj.energy, 1e-3, SuccessRule())
        for name in ("captured", "n_captures", "status"):
            assert np.asarray(getattr(offline, name)) == np.asarray(getattr(traj.verdict, name))
        for name in ("final_error", "peak_torque", "peak_energy"):
            assert float(getattr(offline, name)) == pytest.approx(float(getattr(traj.verdict, name)), rel=1e-12)


def test_verdict_rules():
    rule = SuccessRule(window=0.002, tol=0.05)
    up = np.array([np.pi / 2, 0, 0, 0])
    x = np.stack([up + [0.5, 0, 0, 0], up + [0.04, 0, 0, 0], up + [0.01, 0, 0, 0], up])
    energy = np.zeros(4)
    tau = np.array([1.0, -3.0, 2.0, 0.0])
    v = verdict_of_trajectory(x, np.array([0, 1, 1, 1]), tau, energy, 1e-3, rule)
    assert v.captured and v.t_capture == pytest.approx(1e-3) and v.peak_torque == 3.0 and v.n_captures == 1
    # a sample outside tol inside the window fails
    x_bad = x.copy()
    x_bad[2] = up + [0.06, 0, 0, 0]
    assert not verdict_of_trajectory(x_bad, np.array([0, 1, 1, 1]), tau, energy, 1e-3, rule).captured
    # leaving balance mode inside the window fails
    assert not verdict_of_trajectory(x, np.array([0, 1, 0, 1]), tau, energy, 1e-3, rule).captured
    # an excursion beyond hold_tol after capture fails, even if it comes back
    x_hold = x.copy()
    x_hold[1] = up + [2.0, 0, 0, 0]
    assert not verdict_of_trajectory(x_hold, np.array([0, 1, 1, 1]), tau, energy, 1e-3, SuccessRule(window=0.001)).captured
    # wrapped angles: 2 pi away is upright
    x_wrap = x + [2 * np.pi, -2 * np.pi, 0, 0]
    assert verdict_of_trajectory(x_wrap, np.array([0, 1, 1, 1]), tau, energy, 1e-3, rule).captured
    # a non-finite sample marks the run diverged and freezes the tally
    x_nan = x.copy()
    x_nan[2] = np.nan
    v = verdict_of_trajectory(x_nan, np.array([0, 1, 1, 1]), tau, energy, 1e-3, rule)
    assert not v.captured and v.status == metrics.DIVERGED and v.final_error == pytest.approx(0.04)


def test_diverging_element_gets_a_status_and_spares_the_batch(model):
    """A vmapped batch with a runaway element: that element is flagged, the others are untouched."""
    cfg = ControllerConfig.for_law("lqr")
    law, gains, nom = compile_controller(cfg, model.params)
    eng, plant = make_plant("analytic", model, model.params, jnp.float64)
    rule = SuccessRule(window=0.5)
    x0 = jnp.array([[np.pi / 2 + 1e-3, 0, 0, 0], [np.pi / 2, 0, 2000.0, 0], [np.pi / 2, 0, jnp.nan, 0]])
    f = jax.vmap(lambda x: rollout_jit(eng, law, rule, 1000, 1e-3, False, plant, gains, nom, x)[0])
    v = f(x0)
    np.testing.assert_array_equal(v.status, [metrics.COMPLETED, metrics.DIVERGED, metrics.DIVERGED])
    np.testing.assert_array_equal(v.captured, [True, False, False])
    clean = f(jnp.stack([x0[0]] * 3))  # the same batch without the bad elements
    assert float(clean.final_error[0]) == float(v.final_error[0])
    assert float(clean.peak_torque[0]) == float(v.peak_torque[0])


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["analytic", "mjx"])
def test_float32_tracks_float64(model, paths, engine):
    """float32 under x64 (the conftest turns it on): MJX keeps float32 through its stage loop."""
    cfg = ControllerConfig.for_law("pfl1", feedback="continuous")
    t32 = simulate(model, cfg, X0, duration=2.0, dt=1e-3, engine=engine, dtype="float32")
    assert t32.x.dtype == np.float32 and t32.meta["dtype"] == "float32"
    assert np.abs(t32.x[:1500] - paths["continuous", engine].x[:1500]).max() < 1e-2


@pytest.mark.slow
def test_rollout_is_deterministic(model, paths):
    again = simulate(model, ControllerConfig.for_law("pfl1", feedback="zoh"), X0, duration=2.0, engine="mjx")
    np.testing.assert_array_equal(again.x, paths["zoh", "mjx"].x)


@pytest.mark.parametrize("duration, dt, message", [(0.0, 1e-3, "duration must be a finite number > 0"),
                                                   (1.0, -1e-3, "dt must be a finite number > 0"),
                                                   (1.0005, 1e-3, "whole multiple of dt")])
def test_steps_for_refuses_bad_times(duration, dt, message):
    with pytest.raises(InputError, match=message):
        steps_for(duration, dt)


def test_simulate_refuses_bad_state_and_engine(model):
    cfg = ControllerConfig.for_law("pfl1")
    with pytest.raises(InputError, match="x0 must be 4 finite numbers"):
        simulate(model, cfg, [0, 0, np.nan, 0], 1.0)
    with pytest.raises(InputError, match="engine 'gpu' unknown"):
        simulate(model, cfg, X0, 1.0, engine="gpu")



def test_batched_like_batches_the_carry_and_keeps_its_value():
    """The loops' initial carries are batched like the inputs under vmap (so vmap batches a loop's
    body in one pass), with their values, NaN and -0.0 included, unchanged."""
    from spong_mj.engines.rollout import batched_like

    carry = (jnp.float32(-0.0), jnp.asarray([1.0, jnp.nan]), jnp.int32(3), jnp.bool_(True))
    gains = jnp.asarray([1.0, jnp.nan, -2.0])
    with pytest.raises(ValueError):  # out_axes=None: only an unbatched result may come out
        jax.vmap(lambda g: batched_like(carry, (), g), out_axes=None)(gains)
    assert jax.vmap(lambda g: carry, out_axes=None)(gains) is not None  # a constant carry stays unbatched
    out = jax.vmap(lambda g: batched_like(carry, (), g))(gains)
    for a, b in zip(out, carry):
        want = np.broadcast_to(np.asarray(b), (3, *np.shape(b)))
        np.testing.assert_array_equal(np.asarray(a), want)
        assert np.asarray(a).dtype == np.asarray(b).dtype
    assert np.all(np.signbit(np.asarray(out[0])))
