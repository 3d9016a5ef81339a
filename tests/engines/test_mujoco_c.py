"""The MuJoCo C closed loop (a scalar program per step) against a plain NumPy reference loop,
and the scalar programs of `spong_mj.core.namespace` against NumPy."""

import math
import sys
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from spong_mj.control import metrics
from spong_mj.control import supervisor as controllers
from spong_mj.control.metrics import DIVERGED, SuccessRule, Verdict
from spong_mj.control.supervisor import Capture, ControllerConfig, compile_controller
from spong_mj.core.namespace import VEC, Vec, as_vec, namespace
from spong_mj.core.steps import steps_for
from spong_mj.engines import mujoco_c as cloop
from spong_mj.engines._compile.tracer import TRACE, external, scalar_program
from spong_mj.engines.mjx_terms import (
    BoundData,
    accelerations_from_terms,
    has_passive_forces,
    mass_and_bias,
    mujoco_accelerations,
    set_state,
)
from spong_mj.engines.trajectory import simulate
from spong_mj.model import analytic
from spong_mj.model.coords import mujoco_to_paper, paper_to_mujoco

sys.path.insert(0, str(Path(__file__).parents[1]))
from model_edits import odd_motor, springs_and_dampers, variant  # noqa: E402

X0 = np.array([-np.pi / 2 + 0.1, 0.0, 0.0, 0.0])


def reference_loop(model, config, duration, dt=1e-3, rule=SuccessRule()):
    """The closed loop written out plainly: NumPy arrays, the laws on the NumPy namespace,
    MuJoCo's own calls, the classic RK4 tableau; stops after a diverged sample."""
    law, gains, nominal = compile_controller(config, model.params, model.torque_range)
    mj, c, gear = model.mj, model.params.lumped(), model.torque_per_ctrl
    data = mujoco.MjData(mj)

    def terms(x):
        data.qpos[:], data.qvel[:] = paper_to_mujoco(x)
        mujoco.mj_fwdPosition(mj, data)
        mujoco.mj_fwdVelocity(mj, data)
        M = np.zeros((2, 2))
        mujoco.mj_fullM(mj, data, M)
        return M, data.qfrc_bias - data.qfrc_passive

    def torque(x, mode):
        return float(controllers.torque(*terms(x), x, mode, law, gains, nominal))

    def derivative(x, tau):
        data.ctrl[0] = tau / gear
        mujoco.mj_fwdActuation(mj, data)
        mujoco.mj_fwdAcceleration(mj, data)
        mujoco.mj_fwdConstraint(mj, data)
        return np.concatenate([x[2:], data.qacc])

    n = steps_for(duration, dt)
    x, mode = X0.copy(), np.int32(controllers.initial_mode(law))
    tally, samples = metrics.start(x, mode), []
    saved = mj.opt.timestep, mj.opt.integrator
    mj.opt.timestep, mj.opt.integrator = dt, mujoco.mjtIntegrator.mjINT_RK4
    try:
        for k in range(n + 1):
            mode = np.int32(controllers.next_mode(mode, x, law, gains, nominal))
            tau = torque(x, mode)
            energy = float(analytic.total_energy(c, x))
            samples.append((x, tau, mode, energy))
            tally = metrics.observe(tally, np.int32(k), x, mode, tau, energy, rule)
            if k == n or tally.diverged:
                break
            if law.feedback == "zoh":
                data.ctrl[0] = tau / gear
                mujoco.mj_step(mj, data)
                x = mujoco_to_paper(data.qpos.copy(), data.qvel.copy())
            else:  # data holds x's stages from torque(x, mode)
                k1 = derivative(x, tau)
                x2 = x + 0.5 * dt * k1
                k2 = derivative(x2, torque(x2, mode))
                x3 = x + 0.5 * dt * k2
                k3 = derivative(x3, torque(x3, mode))
                x4 = x + dt * k3
                k4 = derivative(x4, torque(x4, mode))
                x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    finally:
        mj.opt.timestep, mj.opt.integrator = saved
    x, tau, mode, energy = (np.asarray(a) for a in zip(*samples))
    return x, tau, mode, energy, metrics.finish(tally, n, dt, rule)


def assert_same_run(traj, ref, atol=1e-12):
    x, tau, mode, energy, verdict = ref
    n = len(x)
    np.testing.assert_allclose(traj.x[:n], x, rtol=0, atol=atol)
    np.testing.assert_allclose(traj.tau[:n], tau, rtol=0, atol=atol * max(1.0, np.abs(tau).max()))
    np.testing.assert_allclose(traj.energy[:n], energy, rtol=0, atol=atol * max(1.0, np.abs(energy).max()))
    np.testing.assert_array_equal(traj.mode[:n], mode)
    for name in Verdict._fields:
        got, want = np.asarray(getattr(traj.verdict, name)), np.asarray(getattr(verdict, name))
        assert got.dtype == want.dtype, name
        np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.mark.slow
@pytest.mark.parametrize("law, feedback, duration", [("pfl1", "continuous", 8.0), ("pfl1", "zoh", 5.0),
                                                     ("pfl2", "continuous", 5.0), ("energy", "continuous", 5.0)])
def test_mujoco_c_loop_equals_the_numpy_reference_loop(model, law, feedback, duration):
    """Over 8 s (pfl1 continuous: 6 s of balance after the capture) or 5 s, each past the capture where the law
    captures (~1.8-2.3 s);
    compiled to C but for pfl2 (`tests/engines/test_c_compiler.py`: the same numbers on either path)."""
    config = ControllerConfig.for_law(law, feedback=feedback)
    traj = simulate(model, config, X0, duration)
    n = steps_for(duration, 1e-3) + 1
    assert traj.x.shape == (n, 4) and traj.mode.dtype == np.int32
    how = "mj_step" if feedback == "zoh" else "qacc solved from MuJoCo's M and bias as MuJoCo solves it"
    loop = "traced scalar program per step" if law == "pfl2" else "the loop compiled to C"  # pfl2: arctan
    assert traj.meta["path"].startswith(f"MuJoCo C, {loop}, {how}")
    assert_same_run(traj, reference_loop(model, config, duration))


@pytest.mark.parametrize("edit", [None, springs_and_dampers, odd_motor], ids=["default", "damped", "odd motor"])
def test_mujoco_accelerations_are_mujocos_qacc_bit_for_bit(rng, edit):
    """At random states and torques, (M, h + phi) read by BoundData, solved in MuJoCo's order."""
    mj = variant(edit or (lambda spec: None))
    data = mujoco.MjData(mj)
    bound = BoundData(mj, data)
    gear, gain = float(mj.actuator_gear[0, 0]), float(mj.actuator_gainprm[0, 0])
    assert accelerations_from_terms(mj)
    for x, tau in zip(rng.uniform(-20, 20, (3000, 4)) * rng.choice([1e-3, 1.0, 10.0], (3000, 4)),
                      rng.uniform(-100, 100, 3000)):
        M, b = bound.split(bound.forward(*x.tolist()))
        ctrl = float(tau) / (gear * gain)
        want = bound.accelerate(ctrl)
        assert mujoco_accelerations(M, b, gear * (gain * ctrl)).tolist() == want


@pytest.mark.parametrize("feedback", ["continuous", "zoh"])
def test_accelerations_solved_from_the_terms_give_the_loop_of_mujocos_acceleration_stages(model, monkeypatch,
                                                                                          feedback):
    """The same run, bit for bit, with the acceleration stages called (accelerations_from_terms off)."""
    config = ControllerConfig.for_law("pfl1", feedback=feedback)
    fast = simulate(model, config, X0, 5.0)
    monkeypatch.setattr(cloop, "accelerations_from_terms", lambda mj: False)
    staged = simulate(model, config, X0, 5.0)
    if feedback == "continuous":
        assert staged.meta["path"].endswith("qacc by MuJoCo's acceleration stages")
    for name in ("x", "tau", "mode", "energy"):
        assert getattr(fast, name).tobytes() == getattr(staged, name).tobytes(), name
    for got, want in zip(fast.verdict, staged.verdict):
        assert np.asarray(got).tobytes() == np.asarray(want).tobytes()


NOT_FROM_TERMS = {
    "control range": lambda spec: setattr(spec.actuators[0], "ctrlrange", [-5.0, 5.0]),
    "force range": lambda spec: setattr(spec.actuators[0], "forcerange", [-5.0, 5.0]),
    "joint force range": lambda spec: setattr(spec.joints[1], "actfrcrange", [-5.0, 5.0]),
    "actuation off": lambda spec: setattr(spec.option, "disableflags",
                                          spec.option.disableflags | mujoco.mjtDisableBit.mjDSBL_ACTUATION),
    "joint limit": lambda spec: setattr(spec.joints[1], "range", [-3.0, 3.0]),
    "frictionloss": lambda spec: setattr(spec.joints[0], "frictionloss", 0.1),
}


@pytest.mark.parametrize("edit", NOT_FROM_TERMS)
def test_accelerations_are_not_solved_from_the_terms_where_mujoco_clamps_constrains_or_ignores(model, edit):
    assert accelerations_from_terms(model.mj)
    assert not accelerations_from_terms(variant(NOT_FROM_TERMS[edit]))
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        assert not accelerations_from_terms(model.mj)
    finally:
        mujoco.set_mjcb_control(None)


@pytest.mark.parametrize("feedback", ["continuous", "zoh"])
def test_the_loop_of_a_model_with_springs_and_dampers_equals_the_reference_loop(tmp_path, feedback):
    """qfrc_passive read and subtracted from the bias (BoundData.reads_passive)."""
    damped = variant(springs_and_dampers, tmp_path / "damped.xml")
    config = ControllerConfig.for_law("pfl1", feedback=feedback)
    assert BoundData(damped.mj, mujoco.MjData(damped.mj)).reads_passive
    assert_same_run(simulate(damped, config, X0, 1.0), reference_loop(damped, config, 1.0))


def test_a_diverged_rollout_stops_and_is_padded_as_before(model):
    """max_rate 2 rad/s: the swing-up 'diverges' within the first second; samples after it are NaN."""
    rule = SuccessRule(max_rate=2.0)
    config = ControllerConfig.for_law("pfl1")
    traj = simulate(model, config, X0, 2.0, rule=rule)
    ref = reference_loop(model, config, 2.0, rule=rule)
    n = len(ref[0])
    assert int(traj.verdict.status) == DIVERGED and n < 1000
    assert_same_run(traj, ref)
    assert np.all(np.isnan(traj.x[n:])) and np.all(np.isnan(traj.tau[n:])) and np.all(np.isnan(traj.energy[n:]))
    assert np.all(traj.mode[n:] == traj.mode[n - 1])


# `simulate` on MuJoCo C with a plant of its own, every kind of disturbance, a box capture and a torque limit, and a
# cell of `reference` (a map) as the explorer re-runs it
MUJOCO_C_RUNS = """
import spong_mj as sm
from spong_mj.explorer.cells import CellRunner
from spong_mj.explorer.views import open_maps

disturbances = sm.Disturbances(delay=0.01, damping=(0.05, 0.0), coulomb=(0.0, 0.1), motor_inertia=1e-3,
                               position_noise=1e-3, pulses=sm.Pulses(), seed=3)
runs = [sm.simulate("pfl1", engine="mujoco", duration=3.0, feedback="zoh", plant_set={"m2": 1.1},
                    disturbances=disturbances),
        sm.simulate("energy", engine="mujoco", duration=3.0, capture="box:0.3,1.5", torque_limit=30.0)]
maps = open_maps([reference])
runs.append(CellRunner(maps, video=False).run(maps[0].name, {"kp": 18, "kd": 14}).trajectory)
arrays = [a for run in runs for a in (run.x, run.tau, run.mode, run.energy)]
"""
NO_JAX_RUNS = """
import sys
import numpy as np
reference = sys.argv[2]
""" + MUJOCO_C_RUNS + """
assert "jax" not in sys.modules, "JAX was imported"
np.savez(sys.argv[1], *arrays)
"""


@pytest.mark.slow
def test_a_mujoco_c_run_imports_no_jax_and_gives_the_runs_of_a_process_with_jax(tmp_path):
    """MUJOCO_C_RUNS in a fresh process import no JAX and give the same runs, bit for bit, as in this process
    (JAX imported)."""
    import subprocess

    reference = str(Path(__file__).parents[2] / "sweeps" / "reference" / "default_pfl1.npz")
    proc = subprocess.run([sys.executable, "-c", NO_JAX_RUNS, str(tmp_path / "runs.npz"), reference],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    here = {"reference": reference}
    exec(MUJOCO_C_RUNS, here)
    there = np.load(tmp_path / "runs.npz")
    assert len(there.files) == len(here["arrays"]) == 12
    for i, a in enumerate(here["arrays"]):
        assert there[f"arr_{i}"].tobytes() == np.asarray(a).tobytes(), i


def test_a_jax_trajectory_names_its_path(model):
    traj = simulate(model, ControllerConfig.for_law("pfl1"), X0, 0.01, engine="analytic")
    assert traj.meta["path"] == "jax (jit)"


PASSIVE_SOURCES = {
    "joint damping": lambda spec: setattr(spec.joints[0], "damping", [0.1, 0.0, 0.0]),
    "polynomial damping": lambda spec: setattr(spec.joints[1], "damping", [0.0, 0.2, 0.0]),
    "joint stiffness": lambda spec: setattr(spec.joints[1], "stiffness", [0.3, 0.0, 0.0]),
    "polynomial stiffness": lambda spec: setattr(spec.joints[0], "stiffness", [0.0, 0.3, 0.0]),
    "actuator damping": lambda spec: setattr(spec.actuators[0], "damping", [0.1, 0.0, 0.0]),
    "gravity compensation": lambda spec: setattr(spec.bodies[1], "gravcomp", 0.5),
    "fluid density": lambda spec: setattr(spec.option, "density", 1.2),
    "fluid viscosity": lambda spec: setattr(spec.option, "viscosity", 0.1),
}


@pytest.mark.parametrize("source", PASSIVE_SOURCES)
def test_has_passive_forces_sees_each_source_of_them(rng, source):
    mj = variant(PASSIVE_SOURCES[source])
    data = mujoco.MjData(mj)
    assert has_passive_forces(mj) and BoundData(mj, data).reads_passive
    forces = []
    for x in rng.uniform(-3, 3, (5, 4)):
        set_state(mj, data, x)
        forces.append(data.qfrc_passive.copy())
    assert np.any(forces), "the source acts"


def test_bound_data_reads_mujocos_own_terms_bit_for_bit(model, rng):
    """M from data.M equals mj_fullM, h + phi equals qfrc_bias - qfrc_passive; without passive
    forces (qfrc_passive not read), qfrc_passive is +0.0 at every state."""
    damped = variant(springs_and_dampers)
    assert not has_passive_forces(model.mj)
    for mj in (model.mj, damped):
        data = mujoco.MjData(mj)
        bound = BoundData(mj, data)
        assert bound.reads_passive is (mj is damped)
        for x in np.concatenate([rng.uniform(-4, 4, (50, 4)), [[-np.pi / 2, -0.0, 0.0, -0.0]]]):
            bound.set_state(x.tolist())
            M, b = bound.mass_and_bias()
            full = np.zeros((2, 2))
            mujoco.mj_fullM(mj, data, full)
            assert np.asarray(M).tobytes() == full.tobytes()
            assert np.asarray(b).tobytes() == (data.qfrc_bias - data.qfrc_passive).tobytes()
            if mj is model.mj:
                assert not np.any(data.qfrc_passive) and not np.any(np.signbit(data.qfrc_passive))


def test_a_passive_callback_makes_bound_data_read_qfrc_passive(model):
    mujoco.set_mjcb_passive(lambda m, d: None)
    try:
        assert BoundData(model.mj, mujoco.MjData(model.mj)).reads_passive
    finally:
        mujoco.set_mjcb_passive(None)
    assert not BoundData(model.mj, mujoco.MjData(model.mj)).reads_passive


# --- scalar programs -------------------------------------------------------------------

SPECIAL = [0.0, -0.0, 1.5, -2.25, 1e300, -1e-300, math.inf, -math.inf, math.nan]


def same_number(a, b) -> bool:
    """Equal as floats, the sign of zero and NaN included."""
    a, b = float(a), float(b)
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


@pytest.mark.parametrize("name", ["abs", "cos", "sin", "arctan", "sign", "isfinite"])
def test_program_functions_of_one_number_equal_numpy(name):
    program = scalar_program(lambda a: getattr(TRACE, name)(a), 0.0)
    with np.errstate(invalid="ignore"):
        for a in SPECIAL:
            assert same_number(program(a), getattr(np, name)(a)), (name, a)


@pytest.mark.parametrize("name", ["maximum", "minimum"])
def test_program_maximum_and_minimum_propagate_nan_as_numpy(name):
    program = scalar_program(lambda a, b: getattr(TRACE, name)(a, b), 0.0, 0.0)
    for a in SPECIAL:
        for b in SPECIAL:
            want = getattr(np, name)(a, b)
            assert same_number(program(a, b), want) or (a == b == 0.0), (name, a, b)  # max(0, -0) may be either


def test_program_arithmetic_comparisons_logic_and_where_equal_numpy():
    def f(a, b):
        xp = namespace(a, b)
        return (a + b, a - b, a * b, a / b, a % b, -a, 2.0 - a, 3.0 / b, a < b, a >= b, a == b,
                ~(a < b) & (b > 0) | (a == 0), xp.where(a < b, a, b), xp.clip(a, -1.0, 1.0),
                (a < b).astype(np.int32) + 1)

    program = scalar_program(f, 0.0, 0.0)
    for a, b in [(0.5, 2.0), (-3.0, 1.5), (2.0, -0.75), (0.0, 4.0)]:
        want = f(np.float64(a), np.float64(b))
        for got, ref in zip(program(a, b), want):
            assert same_number(got, ref), (a, b)


def test_program_folds_constants_shares_subexpressions_and_keeps_structure():
    def f(x, pair):
        e = x[..., 0] * 2.0 + (3.0 * 4.0)
        return Vec([e, x[..., 0] * 2.0]), (pair[..., 1], 7)

    program = scalar_program(f, [0.0, 0.0], (0.0, 0.0))
    assert program.source.count("* 2.0") == 1 and "12.0" in program.source
    assert program([1.5, 9.0], (4.0, 5.0)) == ((15.0, 3.0), (5.0, 7))


def test_operations_with_a_known_result_need_no_line_and_give_the_programs_numbers():
    """x * 1, x / 1, x - 0 and casts to x's own type, & and | with a constant bool, comparisons with
    an infinity that never hold, maximum/minimum with the infinity that never wins, where with equal
    branches: no line, the same numbers and types as NumPy (float x: -0.0, inf and nan included)."""
    def f(a, n, c):
        xp = namespace(a)
        return (1.0 * a, a * 1.0, a / 1.0, a - 0.0, a.astype(np.float64), n * 1, n - 0, n.astype(np.int32),
                c.astype(bool), c & True, True & c, c | False, c & False, True | c, a > np.inf, -np.inf > a,
                a < -np.inf, np.inf < a, xp.maximum(a, -np.inf), xp.minimum(np.inf, a), xp.clip(a, -np.inf, np.inf),
                xp.where(c, a, a))

    program = scalar_program(f, 0.0, 0, False)
    assert program.operations == 0
    for a in SPECIAL:
        for n in (0, -3):
            for c in (False, True):
                got, want = program(a, n, c), f(np.float64(a), np.int64(n), np.bool_(c))
                for g, w in zip(got, want):
                    assert same_number(g, w) and type(g) is type(w.item()), (a, n, c, g, w)


def test_operations_that_change_a_number_keep_their_line():
    """x + 0.0 (-0.0 + 0.0 is 0.0), x - -0.0, 1.0 * n of an int n (a float), True & n (an int), x > 1e308."""
    def f(a, n):
        return a + 0.0, 0.0 + a, a - -0.0, 1.0 * n, True & n, a > 1e308

    program = scalar_program(f, 0.0, 0)
    assert program.operations == 6
    assert [type(v) for v in program(-0.0, 3)] == [float, float, float, float, int, bool]
    assert program(-0.0, 3)[:2] == (0.0, 0.0) and math.copysign(1, program(-0.0, 3)[0]) == 1


def test_external_calls_run_in_order_with_numbers_and_are_never_shared():
    log = []

    def double(a):
        log.append(a)
        return [2.0 * a]

    twice = external(double, [0.0])
    program = scalar_program(lambda a: twice(a)[..., 0] + twice(a + 1.0)[..., 0] + twice(a)[..., 0], 0.0)
    assert program(1.5) == 3.0 + 5.0 + 3.0 and log == [1.5, 2.5, 1.5]
    with pytest.raises(TypeError, match="traced arguments"):
        twice(1.0)


def test_values_used_once_are_written_into_their_use_yet_computed_where_the_lines_were():
    """A value used once goes into its use, but never past a call nor into a branch: 1 / 0 still
    raises before the next call and in the branch not taken; a chain of 300 such values compiles."""
    log = []
    record = external(lambda a: log.append(a) or [a], [0.0])

    def f(a, b, c, d):
        xp = namespace(a)
        inverse = 1.0 / b
        called = record(a)[..., 0]
        chain = a
        for k in range(300):
            chain = chain * 1.5 + float(k)
        return inverse + called, xp.where(c, a, 2.0 / d) * 3.0, chain

    program = scalar_program(f, 0.0, 0.0, False, 0.0)
    assert program.operations == 2 + 3 + 600 and len(program.source.splitlines()) < 4 + 600
    got = program(0.25, 4.0, True, 1.0)
    chain = 0.25
    for k in range(300):
        chain = chain * 1.5 + float(k)
    assert got == (0.25 + 0.25, 0.75, chain) and log == [0.25]
    with pytest.raises(ZeroDivisionError):
        program(0.5, 0.0, True, 1.0)
    assert log == [0.25]  # 1 / b raised before the call, as its line did
    with pytest.raises(ZeroDivisionError):
        program(0.5, 4.0, True, 0.0)  # 2 / d, though the branch takes a


def test_traced_number_refuses_a_python_branch():
    with pytest.raises(TypeError, match="truth value"):
        scalar_program(lambda a: a if a > 0 else -a, 0.0)


def test_namespace_picks_trace_for_traced_numbers_and_is_unchanged_otherwise():
    seen = []

    def f(x):
        seen.extend([namespace(x), namespace(x[..., 0], 1.0), namespace((1.0, x[..., 1])), x.dtype])
        return x[..., 0]

    scalar_program(f, [0.0, 0.0])
    assert [getattr(s, "backend", s) for s in seen] == [TRACE, TRACE, TRACE, np.float64]  # Namespace views of each
    assert namespace(1.0).backend is np and namespace(np.zeros(4)).backend is np
    assert namespace(jnp.zeros(4)).backend is jnp and namespace(as_vec(jnp.zeros(4))).backend is VEC


SUPERVISED = [
    ControllerConfig.for_law("pfl1", torque_limit=20.0),
    ControllerConfig.for_law("pfl1", capture=Capture(kind="box"), switch=True),
    ControllerConfig.for_law("pfl1", capture=Capture(level=60.0, release=80.0)),
    ControllerConfig.for_law("pfl1", switch=False),
    ControllerConfig.for_law("pfl2", reference="sat"),
    ControllerConfig.for_law("pfl2", reference="sgn", torque_limit=5.0),
    ControllerConfig.for_law("energy"),
    ControllerConfig.for_law("lqr"),
]


@pytest.mark.parametrize("config", SUPERVISED, ids=lambda c: c.describe())
def test_traced_torque_and_supervisor_equal_the_numpy_laws(model, rng, config):
    """At random states and both modes, with M and b from MuJoCo: the same numbers as the NumPy path."""
    law, gains, nominal = compile_controller(config, model.params)
    torque = scalar_program(lambda x, M, b, mode: controllers.torque(M, b, x, mode, law, gains, nominal),
                            [0.0] * 4, [[0.0] * 2] * 2, [0.0] * 2, 0)
    next_mode = scalar_program(lambda mode, x: controllers.next_mode(mode, x, law, gains, nominal), 0, [0.0] * 4)
    modes = (controllers.SWING, controllers.BALANCE)
    torque_in = {mode: scalar_program(lambda x, M, b, mode=mode: controllers.torque(M, b, x, mode, law, gains, nominal),
                                      [0.0] * 4, [[0.0] * 2] * 2, [0.0] * 2) for mode in modes}  # the mode folded in
    next_mode_from = {mode: scalar_program(lambda x, mode=mode: controllers.next_mode(mode, x, law, gains, nominal),
                                           [0.0] * 4) for mode in modes}
    data = mujoco.MjData(model.mj)
    for x in np.concatenate([rng.uniform(-4, 4, (40, 4)), np.pi / 2 * np.eye(4)[:1] + rng.normal(0, 0.1, (20, 4))]):
        set_state(model.mj, data, x)
        M, b = mass_and_bias(model.mj, data)
        for mode in modes:
            want = controllers.torque(np.asarray(M), np.asarray(b), x, np.int32(mode), law, gains, nominal)
            assert torque(x.tolist(), M, b, mode) == want == torque_in[mode](x.tolist(), M, b)
            want = controllers.next_mode(np.int32(mode), x, law, gains, nominal)
            assert next_mode(mode, x.tolist()) == want == next_mode_from[mode](x.tolist())
