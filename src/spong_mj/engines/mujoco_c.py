"""The closed loop on MuJoCo C: each RK4 step one traced scalar program, MuJoCo computing M and the bias.

The JAX rollouts are in `spong_mj.engines.rollout`; this loop shares their RK4 tableau
(`spong_mj.engines.tableau`) and runs the same controller, supervisor and metrics
code, traced once per rollout (`spong_mj.engines._compile.tracer`).
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

from spong_mj.control import disturbances as disturb
from spong_mj.control import metrics, supervisor
from spong_mj.control.disturbances import Disturbances
from spong_mj.control.law_checks import arithmetic_fault, check_law, law_errors
from spong_mj.control.metrics import SuccessRule, Verdict
from spong_mj.control.supervisor import Gains, Loop, Nominal
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import Vec
from spong_mj.engines._compile import c_compiler as native_code
from spong_mj.engines._compile.c_emitter import C_FAULTS, C_PRELUDE, NoCForm, c_function
from spong_mj.engines._compile.tracer import TRACE, external, leaves, scalar_program, trace
from spong_mj.engines.mjx_terms import BoundData, accelerations_from_terms, mujoco_accelerations
from spong_mj.engines.mujoco_c_arrays import (
    as_arrays,
    as_numbers,
    canonical_nan,
    python_callbacks,
    sampled_arrays,
)
from spong_mj.engines.tableau import STAGE_OFFSET, STAGE_WEIGHT
from spong_mj.model import analytic
from spong_mj.model.coords import mujoco_to_paper, paper_to_mujoco
from spong_mj.model.mjcf import AcrobotModel

TERMS_EXAMPLE = ([[0.0] * 2] * 2, [0.0] * 2)  # (M, h + phi) as the step programs take them


def simulate_mujoco(
    model: AcrobotModel, law: Loop, gains: Gains, nominal: Nominal, x0: np.ndarray, n_steps: int, dt: float,
    rule: SuccessRule, disturbances: Disturbances | None = None, controller_model: AcrobotModel | None = None,
    native: bool | None = None,
):
    """The closed loop on MuJoCo C (float64): returns x, tau, mode, energy per sample, the Verdict and
    the path that ran, in words (`loop_path`).

    Each step runs as one scalar program (`spong_mj.core.namespace`): the RK4 stages, the laws and
    the metrics traced once for each supervisor mode a step can run in (the other mode's
    branch of the torque dropped), with this rollout's gains and nominal model folded
    in, and evaluated on Python floats; its MuJoCo calls (`BoundData`: the forward
    stages, M and the bias read from mjData, mj_step) run as external functions, in
    order.  Continuous feedback runs MuJoCo's position and velocity stages at the RK4
    stages of STAGE_OFFSET / STAGE_WEIGHT and takes qacc as `loop_path` says; zoh runs
    mj_step.  controller_model: the controller's model where it is not the plant's: the
    torque then takes M and the bias from an MjData of that model, at the same (sensed)
    states.
    """
    check_law(law.law, paths=("numpy",), options=dict(law.options), trace=trace)
    mj = model.mj
    bound = BoundData(mj, mujoco.MjData(mj))
    c = model.params.lumped()
    gear = model.torque_per_ctrl
    c_forms = bound.c_forms()
    forward = external(bound.forward, bound.read(), c_forms["forward"])
    accelerate = external(bound.accelerate, [0.0] * 2, c_forms["accelerate"])
    step_mujoco = external(bound.step, [0.0] * 4, c_forms["step"])

    def terms(x, forward=forward, bound=bound):
        """(M, h + phi) at x: x written into data, its position and velocity stages run."""
        qpos, qvel = paper_to_mujoco(x)
        M, b = bound.split(forward(*qpos, *qvel))
        return Vec(map(Vec, M)), Vec(b)

    if controller_model is not None:
        controller_bound = BoundData(controller_model.mj, mujoco.MjData(controller_model.mj))
        controller_forward = external(controller_bound.forward, controller_bound.read(),
                                      controller_bound.c_forms()["forward"])

    def controller_terms(x):
        """M and the bias of the controller's model at x (the plant's without a controller_model)."""
        return terms(x) if controller_model is None else terms(x, controller_forward, controller_bound)

    def stage_terms(x):
        """The plant's (M, h + phi) at x, its data moved there (the next stage or step starts
        there), and the controller's (the same without a controller_model)."""
        plant = terms(x)
        return plant, plant if controller_model is None else controller_terms(x)

    from_terms = law.feedback == "continuous" and accelerations_from_terms(mj)
    motor_gear, motor_gain = float(mj.actuator_gear[0, 0]), float(mj.actuator_gainprm[0, 0])

    def derivative(x, tau, plant):
        """x' at x under elbow torque tau: MuJoCo's qacc, from the plant's (M, h + phi) at x where
        `from_terms` (`mujoco_accelerations`, the elbow's force rounded as MuJoCo rounds it), else by
        MuJoCo's acceleration stages at x, which data holds."""
        if from_terms:
            qdd = mujoco_accelerations(*plant, motor_gear * (motor_gain * (tau / gear)))
        else:
            qdd = accelerate(tau / gear)
        return TRACE.concatenate([x[..., 2:], qdd], -1)

    def undisturbed(gains, nominal):
        """sample and step_and_sample of the undisturbed loop under these gains and nominal model
        (numbers, or a C function's traced parameters)."""

        def sample(x, mode, k, tally):
            """Sample k at x: the mode, the torque applied from it, the energy, the new tally, and
            the plant's (M, h + phi) at x."""
            plant, (M, b) = stage_terms(x)
            mode = supervisor.next_mode(mode, x, law, gains, nominal)
            tau = supervisor.torque(M, b, x, mode, law, gains, nominal)
            energy = analytic.total_energy(c, x)
            tally = metrics.observe(tally, k, x, mode, tau, energy, rule)
            return mode, tau, energy, metrics.stop_unless(tally, TRACE.isfinite(tau)), plant  # NaN, inf: it stops

        def continuous_step(x, mode, tau, plant):
            """One RK4 step from x, the torque re-evaluated at each stage; tau and plant: the
            torque and the plant's (M, h + phi) at x.  Also: whether the stages' torques were finite."""
            k, finite = derivative(x, tau, plant), True
            total = STAGE_WEIGHT[0] * k
            for offset, weight in zip(STAGE_OFFSET[1:], STAGE_WEIGHT[1:]):
                xs = x + offset * dt * k
                plant, (M, b) = stage_terms(xs)
                tau_s = supervisor.torque(M, b, xs, mode, law, gains, nominal)
                k, finite = derivative(xs, tau_s, plant), finite & TRACE.isfinite(tau_s)
                total = total + weight * k
            return x + (dt / 6.0) * total, finite

        def zoh_step(x, mode, tau, plant):
            """One mj_step (MuJoCo's RK4) from x, whose stages data holds, with tau held."""
            state = step_mujoco(tau / gear)
            return mujoco_to_paper(state[..., :2], state[..., 2:]), True

        step = continuous_step if law.feedback == "continuous" else zoh_step

        def step_and_sample(x, mode, tau, k, tally, plant):
            """One step from sample k - 1 (x, the mode and torque applied from it, the plant's terms
            there), then sample k: its (x, tau, mode, energy) as one flat tuple, and its x, mode, tau,
            the tally and the plant's terms."""
            x, finite = step(x, mode, tau, plant)
            mode, tau, energy, tally, plant = sample(x, mode, k, metrics.stop_unless(tally, finite))
            return (*x, tau, mode, energy), x, mode, tau, tally, plant

        return sample, step_and_sample

    sample, step_and_sample = undisturbed(gains, nominal)

    dist = disturbances if disturbances is not None and disturbances.active else None
    if dist is not None:
        spec, dv = dist.spec(dt), dist.values(dt)
        spec.check_feedback(law.feedback)
        drive = disturbance_drive(spec, dv, n_steps, dt)

        def disturbed_derivative(x, M, b, tau, external):
            M, b = disturb.disturbed_terms(spec, dv, M, b, x, external)
            return TRACE.concatenate([x[..., 2:], analytic.accelerations(M, b, tau)], -1)

        def step(x, mode, tau, external):
            """One RK4 step from x under the disturbed dynamics, tau held (zoh) or re-evaluated."""
            M, b = terms(x)
            k = disturbed_derivative(x, M, b, tau, external)
            total, finite = STAGE_WEIGHT[0] * k, True
            for offset, weight in zip(STAGE_OFFSET[1:], STAGE_WEIGHT[1:]):
                xs = x + offset * dt * k
                M, b = terms(xs)
                tau_s = tau
                if law.feedback == "continuous":
                    Mc, bc = (M, b) if controller_model is None else controller_terms(xs)
                    tau_s = supervisor.torque(Mc, bc, xs, mode, law, gains, nominal)
                    finite = finite & TRACE.isfinite(tau_s)
                k = disturbed_derivative(xs, M, b, tau_s, external)
                total = total + weight * k
            return x + (dt / 6.0) * total, finite

        def sample(x, mode, k, tally, y_old=None, tau_prev=0.0, z=None):
            """Sample k: the controller at the sensed state (delayed: y_old; plus noise), the actuator."""
            y = x if spec.max_delay == 0 else Vec(y_old)
            if spec.sensor_noise:
                y = y + Vec(disturb.sensor_noise(dv, z))
            M, b = controller_terms(y)
            mode = supervisor.next_mode(mode, y, law, gains, nominal)
            tau = supervisor.torque(M, b, y, mode, law, gains, nominal)
            if spec.actuator:
                tau = disturb.actuate(dv, tau, tau_prev, z, gains.torque_lo, gains.torque_hi)
            energy = analytic.total_energy(c, x)
            return mode, tau, energy, metrics.stop_unless(metrics.observe(tally, k, x, mode, tau, energy, rule),
                                                          TRACE.isfinite(tau))

        def step_and_sample(x, mode, tau, k, tally, external, y_old, z):
            x, finite = step(x, mode, tau, external)
            mode, tau, energy, tally = sample(x, mode, k, metrics.stop_unless(tally, finite), y_old,
                                              tau + tuple(external)[1], z)
            return (*x, tau, mode, energy), x, mode, tau, tally

    x = np.asarray(x0, dtype=float).tolist()
    mode = supervisor.initial_mode(law)
    start = metrics.start(np.asarray(x), np.int32(mode))
    tally = as_numbers(start)
    with law_errors(law.law):  # an exception the law raises while it is traced: its own message
        if dist is None:
            first_sample = scalar_program(lambda x, tally: sample(x, mode, 0, tally), x, tally)
        else:
            first = scalar_program(lambda x, tally, z: sample(x, mode, 0, tally, x, 0.0, z), x, tally, [0.0] * 5)
            first_sample = lambda x, tally: (*first(x, tally, drive[0][2:]), None)  # noqa: E731

    def compiling():
        """(compiled_loop's run, None), or (None, why not)."""
        callbacks = python_callbacks()
        if callbacks:
            return None, f"a MuJoCo callback is set ({', '.join(callbacks)}); an error it raised could not stop the C loop"
        if any(np.asarray(v).dtype.kind == "f" and np.asarray(v).dtype != np.float64
               for v in leaves((gains, nominal))):
            return None, "the gains or the nominal model are not float64 (the Python programs compute in their type)"
        try:
            return compiled_loop(lambda gains, nominal: undisturbed(gains, as_arrays(nominal))[1], x, tally,
                                 TERMS_EXAMPLE, as_numbers((gains, nominal))), None
        except (NoCForm, native_code.NativeUnavailable) as e:
            return None, str(e)
        except Exception as e:  # noqa: BLE001  a law that traces with its gains as constants only
            return None, f"the law does not trace with its gains as parameters ({type(e).__name__}: {e})"

    compiled, why_not = compiling() if dist is None and native is not False else (None, None)
    if why_not and native:
        raise InputError(f"native=True, but this loop cannot be compiled: {why_not}")

    def advance_in(mode):
        """step_and_sample with the mode of the step folded in (the laws' other branch dropped)."""
        if dist is not None:
            return scalar_program(lambda x, tau, k, tally, ext, y_old, z: step_and_sample(
                x, mode, tau, k, tally, ext, y_old, z), x, 0.0, 1, tally, [0.0] * 2, x, [0.0] * 5)
        return scalar_program(lambda x, tau, k, tally, plant: step_and_sample(x, mode, tau, k, tally, plant),
                              x, 0.0, 1, tally, TERMS_EXAMPLE)

    with law_errors(law.law):
        advance = {} if compiled else {m: advance_in(m) for m in (supervisor.SWING, supervisor.BALANCE)}
    saved = (mj.opt.timestep, mj.opt.integrator)
    mj.opt.timestep, mj.opt.integrator = dt, mujoco.mjtIntegrator.mjINT_RK4
    k = 0
    try:
        mode, tau, energy, tally, plant = first_sample(x, tally)
        samples = [*x, tau, mode, energy]  # flat numbers: nothing for the garbage collector to trace
        if compiled:
            more, tally = compiled(x, tau, mode, tally, plant, n_steps)
            samples = np.concatenate([samples, more])
        else:
            states = [x]
            delay = 0 if dist is None else spec.max_delay
            for k in range(1, n_steps + 1):
                if tally[DIVERGED]:
                    break
                if dist is None:
                    sample, x, mode, tau, tally, plant = advance[mode](x, tau, k, tally, plant)
                else:
                    y_old = states[max(k - delay, 0)] if delay else x
                    sample, x, mode, tau, tally = advance[mode](x, tau, k, tally, drive[k - 1][:2], y_old,
                                                                drive[k][2:])
                    states.append(x)
                samples += sample
    except (ArithmeticError, ValueError) as exc:  # x / 0 or int(nan) in the programs, where NumPy gives inf, nan
        if isinstance(exc, InputError):
            raise
        raise arithmetic_fault(law.law, exc, getattr(exc, "step", k) * dt) from None
    finally:
        mj.opt.timestep, mj.opt.integrator = saved
    tally = metrics.Tally(*(np.asarray(v, dtype=s.dtype) for v, s in zip(tally, start)))
    verdict = metrics.finish(tally, n_steps, dt, rule)
    path = loop_path(model, law.feedback, disturbances, compiled=compiled is not None, why_not=why_not)
    return (*sampled_arrays(samples, n_steps + 1), Verdict(*(canonical_nan(np.asarray(v)) for v in verdict)), path)


def compiled_loop(step_and_sample_for, x, tally, plant, params):
    """The undisturbed loop's steps 1..n in C, in calls of up to `_CHUNK` steps: run(x, tau, mode,
    tally, plant, n_steps) -> (the samples after sample 0, flat, as `simulate_mujoco` keeps them;
    the last tally).

    step_and_sample_for(*params): the loop's step_and_sample under params (the gains and the
    nominal model), traced with params as parameters, so that one compiled library serves every
    gain; one C function per supervisor mode (`spong_mj.engines._compile.c_emitter.c_function`, the same numbers as the
    scalar programs), its MuJoCo calls made in C on the same mjData (`BoundData.c_forms`).  Raises
    NoCForm or NativeUnavailable where the loop cannot be written in C or compiled here.
    """
    modes = (supervisor.SWING, supervisor.BALANCE)
    forms = []
    functions = [c_function(lambda x, tau, k, tally, plant, params, mode=mode: step_and_sample_for(*params)(
        x, mode, tau, k, tally, plant), x, 0.0, 1, tally, plant, params, name=f"advance_{mode}", forms=forms)
        for mode in modes]
    n_x, n_tally, n_plant = (len(list(leaves(t))) for t in (x, tally, plant))
    n_in = functions[0].n_params
    at_k, at_tally, at_mode = n_x + 1, n_x + 2, n_in  # the state: the parameters, then the mode
    diverged = at_tally + sum(len(list(leaves(v))) for v in tally[:DIVERGED])
    out_x = 3 + n_x  # each result: the sample (x, tau, mode, energy), x, mode, tau, tally, plant
    dispatch = " else ".join(f"if (s[{at_mode}] == {m}) *fault = advance_{m}(s, r, h);" for m in modes)
    driver = f"""
long run_loop(long first, long last, double *s, double *samples, void *const *h, int *fault) {{
    double r[{out_x + n_x + 2 + n_tally + n_plant}];
    for (long k = first; k <= last; k++) {{
        if (s[{diverged}] != 0.0) return k - 1;
        s[{at_k}] = (double)k;
        {dispatch}
        if (*fault) return k - 1;
        memcpy(samples + {out_x} * (k - 1), r, {out_x} * sizeof(double));
        memcpy(s, r + {out_x}, {n_x} * sizeof(double));
        s[{at_mode}] = r[{out_x + n_x}];
        s[{n_x}] = r[{out_x + n_x + 1}];
        memcpy(s + {at_tally}, r + {out_x + n_x + 2}, {n_tally + n_plant} * sizeof(double));
    }}
    return last;
}}
"""
    bodies = {form.name: form.body for form in forms}
    source = "\n".join([C_PRELUDE, "#include <string.h>", "#include <mujoco/mujoco.h>", *bodies.values(),
                        *(f.text for f in functions), driver])
    run_loop = native_code.library(source).run_loop
    pointer = ctypes.POINTER(ctypes.c_double)
    run_loop.argtypes = [ctypes.c_long, ctypes.c_long, pointer, pointer, ctypes.POINTER(ctypes.c_void_p),
                         ctypes.POINTER(ctypes.c_int)]
    run_loop.restype = ctypes.c_long
    handles = [obj for form in forms for obj in form.handles]
    flat_params = list(leaves(params))

    def run(x, tau, mode, tally, plant, n_steps):
        state = np.array([*x, tau, 0, *leaves(tally), *leaves(plant), *flat_params, mode], dtype=float)
        samples = np.empty(out_x * n_steps)
        h = (ctypes.c_void_p * len(handles))(*(obj._address for obj in handles))
        fault, done = ctypes.c_int(0), 0
        while done < n_steps:  # in chunks, so that Python sees Ctrl-C between them
            last = min(done + _CHUNK, n_steps)
            done = run_loop(done + 1, last, state.ctypes.data_as(pointer), samples.ctypes.data_as(pointer), h,
                            ctypes.byref(fault))
            if done < last:
                break
        if fault.value:
            error, message = C_FAULTS[fault.value]
            raised = error(message)
            raised.step = done + 1  # `simulate_mujoco` says when
            raise raised
        values = iter(state[at_tally:at_tally + n_tally].tolist())
        return samples[:out_x * done], _filled(tally, values)

    return run


_CHUNK = 50_000  # steps of one call of the compiled loop: about 0.3 s


def _filled(example, values):
    """example's structure (NamedTuples, tuples, lists) with its numbers taken from values, in
    order, each as its example's Python type."""
    if isinstance(example, (tuple, list)):
        parts = [_filled(e, values) for e in example]
        return type(example)(*parts) if hasattr(example, "_fields") else type(example)(parts)
    return type(example)(next(values))


DIVERGED = metrics.Tally._fields.index("diverged")


def loop_path(model: AcrobotModel, feedback: str, disturbances: Disturbances | None = None,
              compiled: bool = False, why_not: str | None = None) -> str:
    """Which MuJoCo C path `simulate_mujoco` ran, in words: its steps compiled to C or traced scalar
    programs in Python (why_not: why they were not compiled); zoh steps with mj_step; continuous
    feedback takes M and the bias from MuJoCo at every RK4 stage and its qacc either from
    MuJoCo's acceleration stages or, where `accelerations_from_terms` holds, solved from M and
    the bias as MuJoCo solves it (the same numbers, one MuJoCo call fewer per stage);
    disturbed dynamics add their forces to M and the bias."""
    if disturbances is not None and disturbances.active:
        how = "qacc of the disturbed dynamics from MuJoCo's M and bias"
    elif feedback == "zoh":
        how = "mj_step"
    elif accelerations_from_terms(model.mj):
        how = "qacc solved from MuJoCo's M and bias as MuJoCo solves it"
    else:
        how = "qacc by MuJoCo's acceleration stages"
    if compiled:
        return f"MuJoCo C, the loop compiled to C, {how}"
    return f"MuJoCo C, traced scalar program per step, {how}" + (f" (not compiled: {why_not})" if why_not else "")


def disturbance_drive(spec, dv, n_steps: int, dt: float) -> list[list[float]]:
    """Per step k = 0..n_steps: the pulses' (joint 1, joint 2) torques, then the five standard normals
    (`disturb.standard_normals`), drawn with NumPy from the cell's seed as the JAX engines draw them."""
    k = np.arange(n_steps + 1, dtype=np.uint32)
    values = dv._replace(seed=np.uint32(dv.seed))
    z = disturb.standard_normals(values, k, np.float64)
    if spec.pulses:
        params = disturb.pulse_parameters(spec.pulses, values, np.float64)
        ext = disturb.pulse_torques(spec.pulses, params, values, k * dt)
    else:
        ext = (np.zeros(n_steps + 1),) * 2
    return np.stack([*np.broadcast_arrays(*ext), *z], -1).tolist()
