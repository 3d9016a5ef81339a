"""One closed-loop run on any engine and its `Trajectory`: MuJoCo C (`spong_mj.engines.mujoco_c`) or a JAX
engine (`spong_mj.engines.rollout`, imported only for those: a MuJoCo C run imports no JAX)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from spong_mj.control import disturbances as disturb
from spong_mj.control.metrics import SuccessRule, Verdict
from spong_mj.control.supervisor import ControllerConfig, compile_controller
from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError
from spong_mj.core.steps import steps_for
from spong_mj.model import analytic

if TYPE_CHECKING:
    from spong_mj.model.mjcf import AcrobotModel

ENGINES = ("mujoco", "mjx", "analytic")  # MuJoCo C, then the JAX engines
SCAN_STEPS_CPU = 1_000_000  # a JAX engine's single run on a CPU: about a minute at most (MJX ~15,000 steps/s)


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A closed-loop run: samples at t = k dt, k = 0..n (paper coordinates)."""

    t: np.ndarray
    x: np.ndarray  # (n + 1, 4): q1, q2, dq1, dq2
    tau: np.ndarray
    mode: np.ndarray
    energy: np.ndarray
    verdict: Verdict
    meta: dict

    q1 = property(lambda self: self.x[:, 0])
    q2 = property(lambda self: self.x[:, 1])
    dq1 = property(lambda self: self.x[:, 2])
    dq2 = property(lambda self: self.x[:, 3])

    @property
    def captured(self) -> bool:
        return bool(self.verdict.captured)

    def switch_times(self) -> np.ndarray:
        """Times at which the mode changed (swing-up -> balance and back)."""
        idx = np.nonzero(np.diff(self.mode) != 0)[0] + 1
        return self.t[idx]


def check_state(x0, name: str = "x0") -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise InputError(f"{name} must be 4 finite numbers (q1, q2, dq1, dq2), got {x0.tolist()}")
    return x0


def check_scan_steps(engine: str, n_steps: int) -> None:
    """Refuse a single JAX-engine run ('mjx', 'analytic') of more than SCAN_STEPS_CPU steps on a CPU."""
    if engine == "mujoco" or n_steps <= SCAN_STEPS_CPU:
        return
    import jax

    if jax.default_backend() == "cpu":
        raise InputError(f"engine {engine!r}: {n_steps:,} steps in one compiled scan, with no progress, at 10^4-10^5 steps/s"
                         f" on a CPU: at most {SCAN_STEPS_CPU:,} here (a larger dt, a shorter duration, or engine"
                         " 'mujoco', MuJoCo C)", options=("engine", "dt", "duration"))


def simulate(
    model: AcrobotModel, config: ControllerConfig, x0, duration: float, dt: float = 1e-3,
    engine: str = "mujoco", rule: SuccessRule = SuccessRule(), controller_model: AcrobotModel | None = None,
    dtype=None, disturbances: "disturb.Disturbances | None" = None,
) -> Trajectory:
    """Run `config` on the model for `duration` s from x0 (paper coordinates).

    engine: 'mujoco' (MuJoCo C, float64), 'mjx' or 'analytic' (JAX; dtype float64
    by default where x64 is on).  controller_model: the controller's model (default: the
    plant's): its parameters design the law and the LQR, and its M and bias give the torque,
    as in a map with plant factors (`spong_mj.engines.batch.BatchRunner`'s controller_params).
    disturbances: a `spong_mj.Disturbances` (spong_mj.control.disturbances).
    """
    if disturbances is not None and not isinstance(disturbances, disturb.Disturbances):
        raise InputError(f"disturbances must be a spong_mj.Disturbances, got {disturbances!r}")
    if engine not in ENGINES:
        raise InputError(f"engine {engine!r} unknown; allowed: {', '.join(ENGINES)}")
    n_steps = steps_for(duration, dt)
    duration, dt = float(real_number(duration)), float(real_number(dt))  # NumPy scalars as Python floats
    if disturbances is not None:
        disturb.check_delay(disturbances.delay, dt, duration)
        if engine == "mujoco" and disturbances.noise_generator == "jax":
            raise InputError("noise_generator 'jax' (jax.random's draws) runs on the JAX engines: engine mjx or"
                             " analytic, or noise_generator 'counter'", options=("noise_generator", "engine"))
    x0 = check_state(x0)
    own_model = controller_model is not None and controller_model is not model
    ctrl_params = controller_model.params if own_model else model.params
    law, gains, nominal = compile_controller(config, ctrl_params, model.torque_range)
    meta = {
        "engine": engine, "controller": config.as_dict(), "description": config.describe(),
        "x0": x0.tolist(), "duration": duration, "dt": dt, "integrator": "RK4",
        "feedback": config.feedback, "success_rule": dataclasses.asdict(rule),
        "params": model.params.as_dict(), "controller_params": ctrl_params.as_dict(),
        "model": model.source, "model_sha256": model.sha256,
        "K": np.asarray(nominal.K).tolist(), "S": np.asarray(nominal.S).tolist(),
        "e_top": float(analytic.upright_energy(model.params.lumped())),
    }
    if disturbances is not None and disturbances.active:
        disturbances.spec(dt).check_feedback(config.feedback)
        meta["disturbances"] = dataclasses.asdict(disturbances)
    if engine == "mujoco":
        from spong_mj.engines.mujoco_c import simulate_mujoco

        x, tau, mode, energy, verdict, path = simulate_mujoco(model, law, gains, nominal, x0, n_steps, dt, rule,
                                                              disturbances, controller_model if own_model else None)
        meta["dtype"], meta["path"] = "float64", path
    else:
        check_scan_steps(engine, n_steps)
        from spong_mj.engines.rollout import run_jax

        x, tau, mode, energy, verdict, meta["dtype"] = run_jax(
            engine, model, config, law, gains, nominal, x0, n_steps, dt, rule, dtype, disturbances,
            controller_model if own_model else None)
        meta["path"] = "jax (jit)"
    t = np.arange(n_steps + 1) * dt
    return Trajectory(t=t, x=x, tau=tau, mode=mode, energy=energy, verdict=verdict, meta=meta)
