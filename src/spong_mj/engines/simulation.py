"""One closed loop by keywords: `spong_mj.simulate(controller, kp=..., duration=..., engine=...)`; and
`check_law_for`, a law's checks on the engines it will run on."""

from __future__ import annotations

import contextlib
import inspect
import math
from typing import Any, Mapping

from spong_mj.control.law_checks import check_law
from spong_mj.control.laws import Law
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import (
    CAPTURE_OPTION,
    FEEDBACK_OPTION,
    RELEASE_OPTION,
    TORQUE_LIMIT_OPTION,
    Capture,
    ControllerConfig,
)
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, declare, option_spec
from spong_mj.engines._compile.tracer import trace
from spong_mj.engines.trajectory import ENGINES
from spong_mj.model.params import MODEL_OPTION, PLANT_SET_OPTION, SET_OPTION

DEFAULT_X0 = (-math.pi / 2 + 0.1, 0.0, 0.0, 0.0)  # paper coordinates: 0.1 rad from the hanging rest
DEFAULT_X0_TEXT = "-pi/2+0.1,0,0,0"  # DEFAULT_X0 as the command line writes it
KERNELS = ("auto", "xla", "pallas")  # a batch's kernels (`spong_mj.engines.batch.choose_kernel`)


@declare(
    duration=Option("simulated time", unit="s", minimum=0, strict=True),
    dt=Option("RK4 step", unit="s", minimum=0, strict=True),
    x0=Option("initial state q1,q2,dq1,dq2 in paper coordinates, 'pi' allowed", kind="state",
              default_text=f"{DEFAULT_X0_TEXT}: 0.1 rad from the hanging rest"),
    engine=Option("mujoco: MuJoCo C, float64, its loop compiled to C where a C compiler is found (the summary names the"
                  " path that ran); mjx: MJX lax.scan; analytic: JAX eqs. (1)-(2)", kind="choice",
                  choices=ENGINES),
    model=MODEL_OPTION, set=SET_OPTION, plant_set=PLANT_SET_OPTION,
    capture=CAPTURE_OPTION, release=RELEASE_OPTION, torque_limit=TORQUE_LIMIT_OPTION, feedback=FEEDBACK_OPTION,
    window=option_spec(SuccessRule, "window"), tol=option_spec(SuccessRule, "tol"),
    hold_tol=option_spec(SuccessRule, "hold_tol"),
    dtype=Option("the JAX engines' precision (MuJoCo C is float64)", kind="choice", choices=("float32", "float64")),
)
def simulate(controller: Any = "pfl1", *, duration: float = 20.0, dt: float = 1e-3, x0=DEFAULT_X0,
             engine: str = "mujoco", model=None, set: Mapping[str, float] | None = None,
             plant_set: Mapping[str, float] | None = None, capture: "str | Capture" = "30",
             release: float = math.inf, switch: bool = True, torque_limit: float = math.inf,
             feedback: str = "continuous", window: float = 2.0, tol: float = 0.05, hold_tol: float = math.pi / 2,
             dtype: str = "float64", disturbances=None, **gains):
    """Run one closed loop from x0 and return its `Trajectory` (samples at t = k dt, k = 0..n).

    controller: a law name ('pfl1' Sigma1, eqs. 7-13; 'pfl2' Sigma2, eqs. 29-35; 'energy'; 'lqr',
    eqs. 24-28), an import path 'module:NAME', a `Law` or a `ControllerConfig`; gains as keywords
    (kp=40, kd=8; defaults: the law's documented values).  duration, dt [s]: RK4 at fixed dt.
    x0: (q1, q2, dq1, dq2) [rad, rad/s] in paper coordinates.  engine: 'mujoco' (MuJoCo C,
    float64), 'mjx' or 'analytic' (JAX, `dtype`; float64 runs under jax.enable_x64 without
    changing the global flag).  model: an AcrobotModel or an MJCF path (default: the packaged
    model) with `set` parameters (plant and controller); plant_set: the simulated plant's only (the
    controller keeps the nominal model: its M and bias in the torque, its LQR, as in a robustness map).
    capture: RHO, 'lyapunov:RHO', 'box:ANGLE,RATE' or a Capture; release: x~'Sx~ above which the
    supervisor returns to swing-up; torque_limit [N m]; feedback 'continuous' or 'zoh'.
    window, tol, hold_tol: the success rule (`SuccessRule`).  disturbances: a
    `spong_mj.control.disturbances.Disturbances` (damping, friction, motor inertia, noise, delay, the actuator's
    response, pulses; the default None: none).
    """
    from spong_mj.engines.trajectory import simulate as run_loop
    from spong_mj.model.mjcf import AcrobotModel, load_model

    if engine not in ENGINES:
        raise InputError(f"engine {engine!r} unknown; allowed: {', '.join(ENGINES)}")
    if isinstance(controller, ControllerConfig):
        if gains:
            raise InputError(f"simulate: give a ControllerConfig or gains, not both ({', '.join(gains)})")
        config = controller
    else:
        region = Capture.parse(capture) if isinstance(capture, str) else capture
        if not isinstance(region, Capture):
            raise InputError(f"capture must be RHO, 'lyapunov:RHO', 'box:ANGLE,RATE' or a Capture, got {capture!r}")
        region = Capture(kind=region.kind, level=region.level, angle=region.angle, rate=region.rate, release=release)
        config = ControllerConfig(controller, **gains, capture=region, switch=switch, torque_limit=torque_limit,
                                  feedback=feedback)
    check_law_for(config.law, (engine,), reserved=SIMULATE_RESERVED, options=dict(config.options))
    if isinstance(model, AcrobotModel):
        if set:
            raise InputError("simulate: give `set` with a model path (or None), not with a loaded AcrobotModel")
        nominal = model
    else:
        nominal = load_model(model, dict(set or {}))
    plant = load_model(model if not isinstance(model, AcrobotModel) else None, {**dict(set or {}), **dict(plant_set)}) \
        if plant_set else nominal
    if plant_set and isinstance(model, AcrobotModel):
        raise InputError("simulate: plant_set needs a model path (or None), not a loaded AcrobotModel")
    rule = SuccessRule(window=window, tol=tol, hold_tol=hold_tol)
    if engine != "mujoco" and dtype not in ("float32", "float64"):
        raise InputError(f"dtype {dtype!r}: allowed float32, float64")
    x64 = contextlib.nullcontext()
    if engine != "mujoco" and dtype == "float64":  # a MuJoCo C run imports no JAX
        import jax

        x64 = jax.enable_x64(True)
    with x64:
        return run_loop(plant, config, x0, duration, dt, engine=engine, rule=rule,
                        controller_model=nominal,
                        dtype=None if engine == "mujoco" else dtype, disturbances=disturbances)


SIMULATE_RESERVED = tuple(inspect.signature(simulate).parameters)[1:-1]  # its keywords: no gain may be named so
ENGINE_PATHS = {"mujoco": "numpy", "mjx": "jax", "analytic": "jax", "fused": "fused"}


def check_law_for(law: Law, engines, *, reserved=(), options=None) -> Law:
    """`spong_mj.control.law_checks.check_law` on the paths of `engines` ('mujoco': the MuJoCo C loop,
    its traced numbers too; 'mjx', 'analytic': jax.jit; 'fused': the fused kernel's blocks), before
    any long work; reserved: the keywords and options of what takes the gains."""
    unknown = [e for e in engines if e not in ENGINE_PATHS]
    if unknown:
        raise InputError(f"engine {unknown[0]!r} unknown; allowed: {', '.join(ENGINE_PATHS)}")
    return check_law(law, reserved=reserved, paths=dict.fromkeys(ENGINE_PATHS[e] for e in engines),
                     options=options, trace=trace)
