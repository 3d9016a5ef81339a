"""Plant and loop disturbances (issue 5/7): off = undisturbed bit for bit, the same on every engine,
and each one doing what its definition says."""

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control import disturbances as disturb
from spong_mj.control import noise
from spong_mj.control.disturbances import Disturbances, DisturbanceSpec, DisturbanceValues, Pulses
from spong_mj.control.supervisor import ControllerConfig, compile_controller
from spong_mj.core.errors import InputError
from spong_mj.engines.batch import BatchRunner, CellSpec
from spong_mj.engines.rollout import cast_floats, make_plant, rollout_jit
from spong_mj.model import analytic

X0 = (-math.pi / 2 + 0.1, 0.0, 0.0, 0.0)
EVERY_PATH = DisturbanceSpec(friction=True, motor=True, sensor_noise=True, actuator=True, max_delay=3,
                             pulses=Pulses(horizon=2.0, gap=0.2))


def run_rollout(model, spec, values, feedback="zoh", n_steps=1500, dt=2e-3):
    law, gains, nominal = compile_controller(ControllerConfig("pfl1", feedback=feedback), model.params,
                                             model.torque_range)
    eng, plant = make_plant("analytic", model, model.params, jnp.float64)
    return rollout_jit(eng, law, sm.SuccessRule(), n_steps, dt, True, plant, gains, nominal, jnp.asarray(X0),
                       disturbance=spec, dvalues=cast_floats(values, jnp.float64))


@pytest.mark.slow
@pytest.mark.parametrize("feedback", ["zoh", "continuous"])
def test_every_disturbance_at_zero_is_the_undisturbed_run_bit_for_bit(model, feedback):
    """Every path compiled in, every value zero.  (Continuous feedback: the sampled paths don't apply,
    and a zero motor inertia differs in the last bits, 5e-13 rad: XLA contracts M + 0 into the
    law's arithmetic differently.  A Disturbances with motor_inertia=0 compiles no such path.)"""
    spec = EVERY_PATH if feedback == "zoh" else EVERY_PATH._replace(sensor_noise=False, actuator=False, max_delay=0,
                                                                   motor=False)
    (v0, t0), (v1, t1) = run_rollout(model, disturb.NO_DISTURBANCE, None, feedback), \
        run_rollout(model, spec, DisturbanceValues(seed=7), feedback)
    for a, b in zip(t0, t1):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert all(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True) for a, b in zip(v0, v1))


@pytest.mark.slow
def test_zero_values_mapped_in_a_batch_equal_the_plain_batch(model):
    config = ControllerConfig.for_law("pfl1", feedback="zoh")
    kp = np.linspace(20, 60, 6)
    plain = BatchRunner(model, config, CellSpec(gains=("kp",)), duration=3.0, dt=2e-3, x0=X0, engine="analytic")
    names = tuple(disturb.VALUE_DEFAULTS)
    mapped = BatchRunner(model, config, CellSpec(gains=("kp",), seed=True, disturb=names), duration=3.0, dt=2e-3,
                         x0=X0, engine="analytic", disturbance=EVERY_PATH)
    inputs = {"kp": kp, "seed": np.arange(6, dtype=np.uint32),
              **{n: np.full(6, v, float if n != "delay" else int) for n, v in disturb.VALUE_DEFAULTS.items()}}
    a, b = plain({"kp": kp}), mapped(inputs)
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


DISTURBED = {
    "plant: friction, motor inertia, pulses on both joints": Disturbances(
        damping=(0.05, 0.08), coulomb=(0.1, 0.2), motor_inertia=1e-3,
        pulses=Pulses(horizon=1.5, gap=0.2, amplitude=(5.0, 20.0)), seed=3),
    "loop: noise, torque response, delay": Disturbances(position_noise=0.01, velocity_noise=0.1, torque_noise=2.0,
                                                        torque_response=0.6, delay=0.006, seed=5),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(DISTURBED))
def test_the_three_engines_agree_under_each_disturbance(name):
    d = DISTURBED[name]
    runs = {e: sm.simulate("pfl1", duration=1.5, dt=2e-3, engine=e, feedback="zoh", disturbances=d)
            for e in ("mujoco", "analytic", "mjx")}
    for e in ("mujoco", "mjx"):
        assert np.abs(runs[e].x - runs["analytic"].x).max() < 1e-9, e
        assert np.abs(runs[e].tau - runs["analytic"].tau).max() < 1e-7, e
    undisturbed = sm.simulate("pfl1", duration=1.5, dt=2e-3, engine="analytic", feedback="zoh")
    assert np.abs(undisturbed.x - runs["analytic"].x).max() > 1e-4  # it did disturb
    assert runs["mujoco"].meta["disturbances"] == dataclasses.asdict(d)


def test_damping_and_friction_drain_a_passive_swing_at_the_rate_of_the_analytic_model(model):
    """Zero torque: dE/dt = -sum_i dq_i (b_i dq_i + cf_i atan(100 dq_i)) (friction's power)."""
    d = Disturbances(damping=(0.3, 0.2), coulomb=(0.4, 0.5))
    run = sm.simulate("userlaws:PASSIVE", duration=4.0, dt=1e-3, engine="mujoco", feedback="zoh", disturbances=d,
                      x0=(0.3, 0.5, 0.0, 0.0))
    dq = run.x[:, 2:]
    power = -(dq * (np.array(d.damping) * dq + np.array(d.coulomb) * np.arctan(100 * dq))).sum(1)
    predicted = np.concatenate([[0.0], np.cumsum((power[1:] + power[:-1]) / 2 * 1e-3)])
    lost = run.energy - run.energy[0]
    assert lost[-1] < -5.0  # a real loss over 4 s
    assert np.abs(lost - predicted).max() < 1e-3 * abs(lost[-1])
    mjcf = sm.simulate("userlaws:PASSIVE", duration=4.0, dt=1e-3, engine="mujoco", feedback="zoh",
                       disturbances=Disturbances(damping=(1e-12, 0.0)), x0=(0.3, 0.5, 0.0, 0.0))
    assert np.abs(mjcf.energy[-1] - run.energy[0]) < 1e-6  # without friction: no loss


def test_viscous_damping_equals_mjcf_damping_on_mujoco(tmp_path):
    xml = sm.load_model().xml.replace('<joint name="elbow"', '<joint name="elbow" damping="0.2"')
    assert 'damping="0.2"' in xml
    path = tmp_path / "damped.xml"
    path.write_text(xml)
    passive = {"duration": 2.0, "dt": 1e-3, "engine": "mujoco", "feedback": "zoh", "x0": (0.3, 0.5, 0.0, 0.0)}
    mjcf = sm.simulate("userlaws:PASSIVE", model=str(path), **passive)
    ours = sm.simulate("userlaws:PASSIVE", disturbances=Disturbances(damping=(0.0, 0.2)), **passive)
    assert np.abs(mjcf.x - ours.x).max() < 1e-9


def test_a_pulse_changes_the_momentum_by_its_impulse(model):
    """A short shoulder pulse on the hanging, unactuated arm: M dq after it = (A sigma sqrt(2 pi), 0)."""
    pulses = Pulses(per_joint=1, gap=1.0, horizon=3.5, width=(0.004, 0.004), amplitude=(2.0, 2.0), joints=(0,))
    d = Disturbances(pulses=pulses, seed=11)
    params = disturb.pulse_parameters(pulses, d.values(1e-3)._replace(seed=np.uint32(11)), np.float64)
    shoulder = [(mu, s, a) for mu, s, a, joint in params if joint == 0]
    assert len(shoulder) == 1
    mu, sigma, amp = shoulder[0]
    run = sm.simulate("userlaws:PASSIVE", duration=3.5, dt=1e-4 * 4, engine="analytic", feedback="zoh",
                      disturbances=d, x0=(-math.pi / 2, 0.0, 0.0, 0.0))
    k = int(round((float(mu) + 6 * sigma) / 4e-4))
    x = run.x[k]
    p = analytic.mass_matrix(model.params.lumped(), x) @ x[2:]
    impulse = float(amp) * sigma * math.sqrt(2 * math.pi)
    assert abs(p[0] - impulse) < 0.02 * abs(impulse) and abs(p[1]) < 0.05 * abs(impulse)
    assert np.abs(run.x[: int(float(mu - 6 * sigma) / 4e-4), 2:]).max() < 1e-8  # at rest before it


def test_a_given_pulse_profile_acts_as_given_on_its_joints_and_the_same_on_mujoco_c_and_jax():
    """Pulses(profile=...) (a profile the leaderboard's benchmarker drew, replayed): the torque at t is the sum of
    its Gaussians on the joints named, whatever the seed; MuJoCo C and JAX run it alike."""
    profile = ((1.2, 0.05, 2.0, 1), (2.0, 0.08, -3.0, 1), (1.5, 0.06, 4.0, 0))
    pulses = Pulses(joints=(1,), profile=profile)
    values = Disturbances(pulses=pulses, seed=5).values(2e-3)
    params = disturb.pulse_parameters(pulses, values, np.float64)
    assert params == [(1.2, 0.05, 2.0, 1.0), (2.0, 0.08, -3.0, 1.0), (1.5, 0.06, 4.0, 0.0)]
    for t in (0.0, 1.2, 1.25, 1.5, 2.03):
        want = 2.0 * math.exp(-((t - 1.2) ** 2) / (2 * 0.05**2)) - 3.0 * math.exp(-((t - 2.0) ** 2) / (2 * 0.08**2))
        shoulder, elbow = disturb.pulse_torques(pulses, params, values, t)
        assert shoulder == 0.0 and abs(elbow - want) < 1e-12  # the shoulder's pulse does not act: joints (1,)
    runs = {e: sm.simulate("userlaws:PASSIVE", duration=3.0, dt=2e-3, engine=e, feedback="zoh",
                           disturbances=Disturbances(pulses=pulses), x0=(-math.pi / 2, 0.0, 0.0, 0.0))
            for e in ("mujoco", "analytic")}
    assert np.abs(runs["mujoco"].x - runs["analytic"].x).max() < 1e-9
    assert np.abs(runs["analytic"].x[-1, 2:]).max() > 0.1  # the pulses moved the arm


@pytest.mark.parametrize("profile, message", [
    (((1.0, 0.0, 1.0, 1),), "sigma > 0"), (((1.0, 0.1, 1.0, 2),), "joint 0 or 1"),
    (((1.0, 0.1, float("nan"), 1),), "finite mu, amplitude"), (((1.0, 0.1),), r"must be \(mu, sigma, amplitude, joint\)"),
])
def test_bad_pulse_profiles_are_refused_in_one_line(profile, message):
    with pytest.raises(InputError, match=message):
        Pulses(profile=profile)


def test_noise_is_reproducible_from_the_seed_and_the_same_on_numpy_and_jax():
    k = np.arange(2000, dtype=np.uint32)
    a = noise.normal(np.uint32(3), 1, k, np.float64)
    assert np.array_equal(a, noise.normal(np.uint32(3), 1, k, np.float64))
    assert np.array_equal(noise.bits(np.uint32(3), 1, k), np.asarray(noise.bits(jnp.uint32(3), 1, jnp.asarray(k))))
    assert np.abs(a - np.asarray(noise.normal(jnp.uint32(3), 1, jnp.asarray(k), jnp.float64))).max() < 1e-12
    assert abs(a.mean()) < 0.1 and abs(a.std() - 1) < 0.05
    assert abs(np.corrcoef(a, noise.normal(np.uint32(4), 1, k, np.float64))[0, 1]) < 0.1
    d = Disturbances(velocity_noise=0.2, seed=9)
    runs = [sm.simulate("pfl1", duration=1.0, dt=2e-3, engine="analytic", feedback="zoh", disturbances=s)
            for s in (d, d, dataclasses.replace(d, seed=10))]
    assert np.array_equal(runs[0].x, runs[1].x) and not np.array_equal(runs[0].x, runs[2].x)


def test_delay_and_torque_response_act_as_defined(model):
    """The applied torque at sample k follows tau_k = k_r tau_des(x_(k-d)) + (1 - k_r) tau_(k-1)."""
    d = Disturbances(torque_response=0.5, delay=0.004)
    run = sm.simulate("pfl1", duration=1.0, dt=2e-3, engine="analytic", feedback="zoh", disturbances=d)
    law, gains, nominal = compile_controller(ControllerConfig("pfl1", feedback="zoh"), model.params, model.torque_range)
    from spong_mj.control import supervisor as controllers

    c = model.params.lumped()
    prev = 0.0
    for k in range(0, 200):
        y = run.x[max(k - 2, 0)]
        want = controllers.torque(analytic.mass_matrix(c, y), analytic.bias(c, y), y, run.mode[k], law, gains, nominal)
        prev = 0.5 * want + 0.5 * prev
        assert abs(run.tau[k] - prev) < 1e-9 * max(1.0, abs(prev)), k


@pytest.mark.parametrize("bad, message", [
    ({"damping": (0.1,)}, "damping must be two finite numbers"),
    ({"velocity_noise": -1.0}, "velocity_noise must be a finite number >= 0"),
    ({"torque_response": 0.0}, "torque_response must be a finite number > 0"),
    ({"seed": -1}, "seed must be a whole number"),
    ({"pulses": "yes"}, "pulses must be a spong_mj.Pulses or None"),
])
def test_bad_disturbances_are_refused(bad, message):
    with pytest.raises(InputError, match=message):
        Disturbances(**bad)


def test_sampled_disturbances_need_zoh_and_whole_steps():
    with pytest.raises(InputError, match="use feedback 'zoh'"):
        sm.simulate("pfl1", duration=0.1, engine="analytic", disturbances=Disturbances(velocity_noise=0.1))
    with pytest.raises(InputError, match="whole number of steps"):
        sm.simulate("pfl1", duration=0.1, dt=2e-3, feedback="zoh", disturbances=Disturbances(delay=0.003))
    with pytest.raises(InputError, match="horizon"):
        Pulses(per_joint=3, gap=2.0, horizon=10.0)
