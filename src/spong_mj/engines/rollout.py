"""The JAX closed-loop rollout: a lax loop on MJX or the analytic model (also inside one fused GPU kernel,
`spong_mj.engines.fused`); its twin on MuJoCo C is `spong_mj.engines.mujoco_c`, and one run on either engine is
`spong_mj.engines.trajectory.simulate`.

Both integrate with classic RK4 at a fixed dt and apply the supervised elbow
torque of `spong_mj.control.supervisor`, computed from the simulator's own mass matrix
and bias forces at the current state:

- feedback 'zoh': the torque is computed once per step and held over it (a
  digital controller; MuJoCo's `ctrl` semantics).  MuJoCo C uses mj_step with
  its RK4 integrator; MJX uses the same four RK4 stages written out here.
- feedback 'continuous': the torque is re-evaluated from the state at each of
  the four RK4 stages (the paper's continuous-time feedback).  MuJoCo C runs
  its own forward-dynamics stages (mj_fwdPosition ... mj_fwdConstraint) with the
  stage's ctrl; MJX evaluates its terms at each stage.

Samples k = 0..n_steps are the states at t = k dt with the supervisor's mode and
the torque applied from them; their metrics fold into `spong_mj.control.metrics`.
"""

from __future__ import annotations

import functools
import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spong_mj.control import disturbances as disturb
from spong_mj.control import leaderboard, metrics, supervisor
from spong_mj.control.disturbances import NO_DISTURBANCE, DisturbanceSpec, DisturbanceValues
from spong_mj.control.law_checks import check_law, law_errors
from spong_mj.control.leaderboard import CostSpec
from spong_mj.control.metrics import SuccessRule, Verdict
from spong_mj.control.supervisor import (
    ControllerConfig,
    Gains,
    Loop,
    Nominal,
)
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import VEC, Vec, as_vec, namespace
from spong_mj.engines.mjx_model import import_mjx, mjx_flat_terms, put_mjx
from spong_mj.engines.mjx_terms import has_passive_forces
from spong_mj.engines.tableau import STAGE_OFFSET, STAGE_WEIGHT
from spong_mj.model import analytic
from spong_mj.model.mjcf import AcrobotModel
from spong_mj.model.params import AcrobotParams, Lumped


class Plant(NamedTuple):
    """The simulated plant of a JAX rollout: MJX model and data template (None for the
    analytic engine) and the plant's own lumped constants (for its energy)."""

    mx: object
    dx: object
    lumped: Lumped


class Engine(NamedTuple):
    """Static choice of dynamics: 'mjx' or 'analytic'; passive: whether MJX needs its passive stage."""

    name: str
    passive: bool = False


def jax_sensor_noise(values: DisturbanceValues, k, dtype):
    """Step k's noise on the measured (q1, q2, dq1, dq2) drawn by jax.random (a Disturbances' noise_generator
    'jax', a gain map's obs_noise): normal(fold_in(PRNGKey(seed), k), (4,)) scaled by the deviations."""
    z = jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(values.seed), k), (4,), dtype)
    sig = (values.position_noise, values.position_noise, values.velocity_noise, values.velocity_noise)
    return Vec(s * zi for s, zi in zip(sig, as_vec(z)))


def plant_terms(engine: Engine, plant: Plant, x):
    """(M, h + phi) of the plant at x (paper coordinates); as Vecs when x is a Vec."""
    if engine.name != "mjx":
        return analytic.mass_matrix(plant.lumped, x), analytic.bias(plant.lumped, x)
    return mjx_flat_terms(plant.mx, plant.dx, as_vec(x), with_passive=engine.passive)


def state_derivative(M, b, x, tau):
    xp = namespace(x, M, b)
    return xp.concatenate([x[..., 2:], analytic.accelerations(M, b, tau)], axis=-1)


# --- JAX rollout ----------------------------------------------------------------------


def batched_like(tree, shape, *inputs):
    """`tree` with each array leaf tied to the traced leaves of `inputs` of the cells' `shape` by a select
    between two copies of itself (the value unchanged; XLA drops the select).  Under vmap a loop's
    initial carry then has the batching of the rollout's inputs, and the loop's batching rule traces
    its body once, where a carry built from constants makes it re-trace the body until the batching
    settles (the MJX map's trace took 2.1 s instead of 1.1 s)."""
    leaves = [a for a in jax.tree_util.tree_leaves(inputs) if isinstance(a, jax.core.Tracer) and a.shape == shape]
    if not leaves:
        return tree
    flag = functools.reduce(operator.or_, [a != a for a in leaves])  # NaN anywhere: the value does not matter
    return jax.tree_util.tree_map(lambda a: jnp.where(flag, a, a) if isinstance(a, jax.Array) else a, tree)


class Carry(NamedTuple):
    x: Vec
    mode: object
    tally: metrics.Tally
    history: object  # the last `delay` states (Vecs), oldest first; () without delay
    tau_prev: object  # the torque applied at the previous step (torque response); None without
    costs: object  # the leaderboard's running costs (`spong_mj.control.leaderboard`); None without


def rollout(
    engine: Engine, law: Loop, rule: SuccessRule, n_steps: int, dt: float, record: bool,
    plant: Plant, gains: Gains, nominal: Nominal, x0, controller_plant: Plant | None = None,
    unroll: int = 1, disturbance: DisturbanceSpec = NO_DISTURBANCE, dvalues: DisturbanceValues | None = None,
    costs: "CostSpec | None" = None,
):
    """One closed-loop rollout of n_steps RK4 steps from x0 (paper coordinates).

    Returns (Verdict, trajectory), trajectory = (x, tau, mode, energy) per sample
    k = 0..n_steps when `record`, else None; with `costs` (a static
    `spong_mj.control.leaderboard.CostSpec`) (Verdict, trajectory, Costs).  Pure: jit/vmap it at the call site.
    disturbance (static) and dvalues: the `spong_mj.control.disturbances` disturbances and their values;
    the controller never sees the plant's disturbance forces.  With a sampled controller's disturbances
    (measurement noise or delay, the actuator's response) the controller evaluates its torque once per
    step at the sensed state with `controller_plant`'s terms (default: the plant's).
    unroll: RK4 steps per iteration of the loop (lets XLA fuse several steps).

    x0: (4,) or a Vec of four components, each a scalar or an array of cells (the
    block of a fused kernel); every number of the rollout then has that shape.
    The state is carried as a Vec (one array per component: the carry of a
    vmapped batch is then a set of same-shaped arrays, which XLA fuses well);
    MJX's terms are evaluated on it as their flat program (`spong_mj.engines.mjx_model.mjx_flat_terms`).
    The loop runs over the samples k = 0..n_steps; iteration k folds sample k into
    the metrics and integrates one step (the step after the last sample is not used).
    """
    x0 = as_vec(x0)
    dtype = x0.dtype
    cell_shape = jnp.shape(tuple.__getitem__(x0, 0))
    dist, dv = disturbance, dvalues if dvalues is not None else DisturbanceValues()
    if (sensed := dist.sampled) and law.feedback != "zoh":
        raise ValueError("delay, measurement noise and the actuator's response model a sampled controller:"
                         " use feedback 'zoh'")
    if dist.jax_noise and cell_shape != ():
        raise ValueError("noise_generator 'jax' (jax.random) draws one cell's noise: not in the fused kernel")
    own_model = controller_plant is not None
    controller_model = controller_plant if own_model else plant
    pulses = disturb.pulse_parameters(dist.pulses, dv, dtype) if dist.pulses else None

    n_history = dist.max_delay
    ring = n_history and cell_shape == ()  # one cell (under vmap): a ring buffer

    def delayed(x, history, k):
        """The state `delay` steps ago (x0 before the run had as many) and the new history.

        One cell keeps the last n_history states in a ring buffer, (n_history, 4), slot k mod n_history
        holding sample k's; a fused kernel's block keeps them as Vecs, oldest first, and selects."""
        if not n_history:
            return x, history
        if ring:
            back = history[jnp.remainder(k - dv.delay, n_history)]
            y = VEC.where(dv.delay == 0, x, as_vec(back))
            return y, history.at[jnp.remainder(k, n_history)].set(x.stacked())
        y = x
        for j, old in enumerate(history):  # history[j]: n_history - j steps ago
            y = VEC.where(dv.delay == n_history - j, old, y)
        return y, history[1:] + (x,)

    def sensed_torque(x, mode_prev, k, history, z):
        """Mode and torque at sample k from the sensed (delayed, noisy) state; the new history."""
        y, history = delayed(x, history, k)
        if dist.sensor_noise and dist.jax_noise:
            y = y + jax_sensor_noise(dv, k, dtype)
        elif dist.sensor_noise:
            y = y + Vec(disturb.sensor_noise(dv, z))
        mode = supervisor.next_mode(mode_prev, y, law, gains, nominal)
        if not sensed:
            return mode, None, history
        Mc, bc = plant_terms(engine, controller_model, y)
        return mode, supervisor.torque(Mc, bc, y, mode, law, gains, nominal), history

    def stage(x, mode, state, j, external):
        """RK4 stage j at x + offset dt k_prev; state = (k_prev, weighted sum, torque).

        The torque is re-evaluated at the stage ('continuous') or only at the first
        stage and held ('zoh'); j is a Python int (the stages are unrolled).
        Returns the new state and the torque applied at the stage."""
        k_prev, acc, tau = state
        xs = x + STAGE_OFFSET[j] * dt * k_prev
        Ms, bs = plant_terms(engine, plant, xs)
        if not sensed and (law.feedback == "continuous" or j == 0):
            Mc, bc = plant_terms(engine, controller_model, xs) if own_model else (Ms, bs)
            tau = supervisor.torque(Mc, bc, xs, mode, law, gains, nominal)
        if dist.friction or dist.motor or external is not None:
            Ms, bs = disturb.disturbed_terms(dist, dv, Ms, bs, xs, external)
        k_j = state_derivative(Ms, bs, xs, tau)
        return (k_j, acc + STAGE_WEIGHT[j] * k_j, tau), tau

    def step(x, mode, tau, external):
        """One RK4 step from x; returns the next state, the torque applied at x and whether the step's
        torques (at x and at the later stages) were finite."""
        zero = VEC.zeros_like(x)
        state = (zero, zero, jnp.zeros(cell_shape, dtype) if tau is None else tau)
        state, tau_at_x = stage(x, mode, state, 0, external)  # unrolled: XLA fuses the stages with the step
        finite = jnp.isfinite(tau_at_x)
        for j in range(1, 4):
            state, tau_j = stage(x, mode, state, j, external)
            finite = finite & jnp.isfinite(tau_j)
        return (x + (dt / 6.0) * state[1]).astype(dtype), tau_at_x, finite

    def body(carry: Carry, k):
        x = carry.x
        counter_noise = (dist.sensor_noise and not dist.jax_noise) or dist.actuator
        z = disturb.standard_normals(dv, k, dtype) if counter_noise else None
        mode, tau, history = sensed_torque(x, carry.mode, k, carry.history, z)
        if dist.actuator:
            tau = disturb.actuate(dv, tau, carry.tau_prev, z, gains.torque_lo, gains.torque_hi)
        external = disturb.pulse_torques(dist.pulses, pulses, dv, k * dt) if pulses else None
        x_next, tau, finite = step(x, mode, tau, external)
        energy = analytic.total_energy(plant.lumped, x)
        tally = metrics.stop_unless(metrics.observe(carry.tally, k, x, mode, tau, energy, rule), finite)
        tau_prev = None if carry.tau_prev is None else (tau if external is None else tau + external[1])
        running = None if costs is None else leaderboard.observe_costs(carry.costs, costs, k, x, tau)
        out = (x, tau, mode, energy) if record else None
        return Carry(x_next, mode, tally, history, tau_prev, running), out

    mode0 = jnp.asarray(supervisor.initial_mode(law), jnp.int32)
    mode0, tally0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, cell_shape), (mode0, metrics.start(x0, mode0)))
    history = jnp.broadcast_to(x0.stacked(), (n_history, 4)).astype(dtype) if ring else (x0,) * n_history
    tau0 = jnp.zeros(cell_shape, dtype) if dist.actuator else None
    costs0 = None if costs is None else leaderboard.start_costs(x0)
    carry = batched_like(Carry(x0, mode0, tally0, history, tau0, costs0), cell_shape, plant, gains, nominal, x0, dv)
    if record:
        carry, traj = jax.lax.scan(body, carry, jnp.arange(n_steps + 1, dtype=jnp.int32), unroll=unroll)
        traj = (traj[0].stacked(), *traj[1:])
    else:
        carry, traj = jax.lax.fori_loop(0, n_steps + 1, lambda k, c: body(c, k)[0], carry, unroll=unroll), None
    verdict = metrics.finish(carry.tally, n_steps, dt, rule)
    if costs is None:
        return verdict, traj
    return verdict, traj, leaderboard.finish_costs(carry.costs, costs)


rollout_jit = jax.jit(rollout, static_argnames=("engine", "law", "rule", "n_steps", "dt", "record", "unroll",
                                                "disturbance", "costs"))


def cast_floats(tree, dtype):
    """Cast every floating-point leaf (NumPy, JAX or Python float) of a pytree to dtype."""
    dtype = jnp.dtype(dtype)

    def cast(a):
        if isinstance(a, (float, int)) and not isinstance(a, bool):
            return jnp.asarray(a, dtype) if isinstance(a, float) else a
        if hasattr(a, "dtype") and jnp.issubdtype(a.dtype, jnp.floating):
            return jnp.asarray(a, dtype)
        return a

    return jax.tree_util.tree_map(cast, tree)


def check_dtype(dtype) -> jnp.dtype:
    dtype = jnp.dtype(dtype)
    if dtype not in (jnp.float32, jnp.float64):
        raise InputError(f"dtype must be float32 or float64, got {dtype}")
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        raise InputError("float64 needs JAX's x64 mode: set JAX_ENABLE_X64=1 or jax.config.update('jax_enable_x64', True)")
    return dtype


def make_plant(engine: str, model: AcrobotModel | None, params: AcrobotParams, dtype) -> tuple[Engine, Plant]:
    """Engine and plant data for a JAX rollout (engine 'mjx' needs the MuJoCo model)."""
    if engine == "mjx":
        mx = put_mjx(model, dtype)
        dx = cast_floats(import_mjx().make_data(mx, device=jax.local_devices()[0]), dtype)
        eng = Engine("mjx", passive=has_passive_forces(model.mj))
        return eng, Plant(mx, dx, cast_floats(params.lumped(), dtype))
    if engine == "analytic":
        return Engine("analytic"), Plant(None, None, cast_floats(params.lumped(), dtype))
    raise InputError(f"engine {engine!r} is not a JAX engine; allowed: mjx, analytic")


# --- one run on a JAX engine (`spong_mj.engines.trajectory.simulate`) --------------------------------


def run_jax(engine: str, model: AcrobotModel, config: ControllerConfig, law, gains, nominal, x0: np.ndarray,
            n_steps: int, dt: float, rule: SuccessRule, dtype, disturbances: "disturb.Disturbances | None",
            controller_model: AcrobotModel | None):
    """One closed loop on 'mjx' or 'analytic' (dtype: float64 by default where x64 is on): x, tau, mode, energy
    as NumPy arrays, the verdict, the dtype's name.  controller_model: the controller's own model (None: the
    plant's)."""
    check_law(config.law, paths=("jax",), options=dict(config.options))
    dtype = check_dtype(dtype or (jnp.float64 if jax.config.jax_enable_x64 else jnp.float32))
    eng, plant = make_plant(engine, model, model.params, dtype)
    controller_plant = None if controller_model is None else \
        make_plant(engine, controller_model, controller_model.params, dtype)[1]
    dist = disturbances or disturb.Disturbances()
    with law_errors(config.law):  # an exception the law raises while it is traced: its own message
        verdict, (x, tau, mode, energy) = rollout_jit(
            eng, law, rule, n_steps, dt, True, plant, cast_floats(gains, dtype), cast_floats(nominal, dtype),
            jnp.asarray(x0, dtype), disturbance=dist.spec(dt), dvalues=cast_floats(dist.values(dt), dtype),
            controller_plant=controller_plant)
    x, tau, mode, energy = (np.asarray(a) for a in (x, tau, mode, energy))
    return x, tau, mode, energy, Verdict(*(np.asarray(v) for v in verdict)), str(jnp.dtype(dtype))
