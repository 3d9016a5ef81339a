"""Plant and loop disturbances, each off by default, defined once for every engine.

Plant (they act on the simulated plant only; the controller keeps its nominal model):
- viscous damping b_i and Coulomb friction cf_i per joint, the joint torque
  -(b_i dq_i + cf_i atan(100 dq_i)): the smooth friction model of the leaderboard's own plant
  (double_pendulum `model/plant.py`).  MuJoCo's `frictionloss` is a constraint with stiction,
  which the analytic engine cannot match, so no engine uses it; the viscous part equals MJCF
  `damping` (tested on MuJoCo C).
- motor (rotor) inertia Ir reflected through the gear ratio, the leaderboard's
  Ir [[gr^2 + 1, -gr], [-gr, gr^2]] added to M (gr = GEAR_RATIO).
- external torque pulses: Gaussian profiles A exp(-(t - mu)^2 / (2 sigma^2)), drawn per
  cell from its seed as the leaderboard draws them (`Pulses`), held over each step.
Loop (a sampled controller, feedback 'zoh'):
- measurement noise on the positions and velocities the controller sees;
- a measurement delay of a whole number of steps (positions and velocities);
- the actuator: a first-order torque response tau = k tau_des + (1 - k) tau_prev (tau_prev:
  the previously applied torque), then Gaussian torque noise, then the torque limit.
Noise and pulses come from `spong_mj.control.noise` (counter-based, per cell seed and step); the
measurement noise of a gain map's `obs_noise` is drawn by `jax.random` instead (noise_generator 'jax',
the JAX engines only), as those maps always drew it, so that a map written before reproduces.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from spong_mj.control import noise
from spong_mj.core.checks import real_number, real_or_same
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import namespace
from spong_mj.core.options import check_declared, declared, option

GEAR_RATIO = 6.0  # the leaderboard plant's gear ratio (double_pendulum model_parameters gr)
# the measurement noise's draws: 'counter' (spong_mj.control.noise, the same on every engine), 'jax'
# (jax.random.normal(fold_in(PRNGKey(seed), k), (4,)): a gain map's obs_noise, on the JAX engines' xla kernel)
NOISE_GENERATORS = ("counter", "jax")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Pulses:
    """Random torque pulses, drawn as double_pendulum's `get_random_gauss_perturbation_array`:
    2 per_joint centres, the first at gap + U wiggle, each next gap + U wiggle later
    (wiggle = (horizon - (n + 1) gap) / n), shuffled over the two joints; widths sigma
    ~ U(width); magnitudes ~ U(amplitude) with a random sign.  joints: those the pulses
    act on (the leaderboard's acrobot plant drops the shoulder's: joints = (1,)).  profile: pulses
    given instead of drawn, the same for every cell: (mu [s], sigma [s], amplitude [N m], joint 0 or 1)
    each (e.g. a profile the leaderboard's benchmarker drew, replayed)."""

    per_joint: int = 3
    gap: float = 1.0
    horizon: float = 10.0
    width: tuple[float, float] = (0.05, 0.1)
    amplitude: tuple[float, float] = (0.5, 5.0)
    joints: tuple[int, ...] = (0, 1)
    profile: tuple[tuple[float, float, float, int], ...] = ()

    def __post_init__(self) -> None:
        try:
            profile = tuple((float(mu), float(sigma), float(a), int(j)) for mu, sigma, a, j in self.profile)
        except (TypeError, ValueError):
            raise InputError("pulse profile must be (mu, sigma, amplitude, joint) tuples,"
                             f" got {self.profile!r}") from None
        bad = [p for p in profile if not (all(map(math.isfinite, p[:3])) and p[1] > 0 and p[3] in (0, 1))]
        if bad:
            raise InputError(f"pulse profile entry {bad[0]} must have finite mu, amplitude, sigma > 0 and joint 0"
                             " or 1")
        object.__setattr__(self, "profile", profile)
        if isinstance(self.per_joint, bool) or not isinstance(self.per_joint, int) or self.per_joint < 1:
            raise InputError(f"pulses per joint must be a whole number >= 1, got {self.per_joint!r}")
        n = 2 * self.per_joint
        if not (self.gap > 0 and self.horizon > (n + 1) * self.gap):
            raise InputError(f"pulses: horizon {self.horizon:g} s must exceed (2 per_joint + 1) x gap"
                             f" = {(n + 1) * self.gap:g} s")
        for name in ("width", "amplitude"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise InputError(f"pulses {name} must be (lo, hi) with 0 < lo <= hi, got {(lo, hi)}")
        if not self.joints or any(j not in (0, 1) for j in self.joints):
            raise InputError(f"pulse joints must be 0 (shoulder) and/or 1 (elbow), got {self.joints}")

    def scaled(self, time: float, torque: float) -> "Pulses":
        return dataclasses.replace(self, gap=self.gap * time, horizon=self.horizon * time,
                                   width=tuple(w * time for w in self.width),
                                   amplitude=tuple(a * torque for a in self.amplitude),
                                   profile=tuple((mu * time, sigma * time, a * torque, j)
                                                 for mu, sigma, a, j in self.profile))


class DisturbanceSpec(NamedTuple):
    """Which disturbance paths a rollout compiles (static); their values are `DisturbanceValues`."""

    friction: bool = False  # b, cf
    motor: bool = False  # Ir
    sensor_noise: bool = False
    actuator: bool = False  # torque response and torque noise
    max_delay: int = 0  # steps of measurement history kept
    pulses: Pulses | None = None
    jax_noise: bool = False  # the measurement noise drawn by jax.random (noise_generator 'jax')

    @property
    def sampled(self) -> bool:
        """Whether the controller must be a sampled one (feedback 'zoh')."""
        return self.sensor_noise or self.actuator or self.max_delay > 0

    def check_feedback(self, feedback: str) -> None:
        """Refuse continuous feedback where the disturbances model a sampled controller."""
        if self.sampled and feedback != "zoh":
            raise InputError("measurement noise and delay, torque noise and torque response model a sampled"
                             " controller: use feedback 'zoh'")

    def union(self, other: "DisturbanceSpec") -> "DisturbanceSpec":
        if self.pulses and other.pulses and self.pulses != other.pulses:
            raise InputError("disturbances with different pulse definitions cannot share a batch")
        if self.sensor_noise and other.sensor_noise and self.jax_noise != other.jax_noise:
            raise InputError("measurement noise of both noise generators cannot share a batch")
        return DisturbanceSpec(self.friction or other.friction, self.motor or other.motor,
                               self.sensor_noise or other.sensor_noise, self.actuator or other.actuator,
                               max(self.max_delay, other.max_delay), self.pulses or other.pulses,
                               self.jax_noise or other.jax_noise)


NO_DISTURBANCE = DisturbanceSpec()

class DisturbanceValues(NamedTuple):
    """One cell's disturbance values (scalars; blocks of cells in the fused kernel)."""

    b1: object = 0.0
    b2: object = 0.0
    cf1: object = 0.0
    cf2: object = 0.0
    Ir: object = 0.0
    position_noise: object = 0.0
    velocity_noise: object = 0.0
    torque_noise: object = 0.0
    torque_response: object = 1.0
    delay: object = 0  # steps
    pulses: object = 0.0  # 1: the cell's pulses act, 0: none
    seed: object = 0


# per-cell values: names a batch can map (besides the seed), with their defaults (off)
VALUE_DEFAULTS = {k: v for k, v in DisturbanceValues()._asdict().items() if k != "seed"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Disturbances:
    """Disturbances of one run (all off by default).  damping, coulomb: (joint 1, joint 2) [N m s/rad],
    [N m]; motor_inertia [kg m^2]; position_noise [rad] and velocity_noise [rad/s]: standard
    deviations of the measured state; torque_noise [N m]; torque_response: k (1: ideal); delay
    [s]: a whole number of steps; pulses: a `Pulses` or None; seed: of the noise and pulses;
    noise_generator: of the measurement noise (NOISE_GENERATORS; 'jax': a gain map's obs_noise)."""

    damping: tuple[float, float] = option((0.0, 0.0), kind="pair", unit="N m s/rad", metavar="B1,B2",
                                          help="viscous damping of the shoulder, elbow")
    coulomb: tuple[float, float] = option((0.0, 0.0), kind="pair", unit="N m", metavar="C1,C2",
                                          help="Coulomb friction of the shoulder, elbow, as c atan(100 dq)")
    motor_inertia: float = option(0.0, minimum=0, unit="kg m^2", metavar="IR",
                                  help=f"the elbow motor's rotor inertia, through the gear ratio {GEAR_RATIO:g}")
    position_noise: float = option(0.0, minimum=0, unit="rad", metavar="SIGMA", help="std of the measured angles")
    velocity_noise: float = option(0.0, minimum=0, unit="rad/s", metavar="SIGMA", help="std of the measured rates")
    torque_noise: float = option(0.0, minimum=0, unit="N m", metavar="SIGMA", help="std of the torque's noise")
    torque_response: float = option(1.0, minimum=0, strict=True, metavar="K",
                                    help="first-order response tau = tau_prev + K (tau_des - tau_prev) per step (1: ideal)")
    delay: float = option(0.0, minimum=0, unit="s", metavar="SECONDS", help="measurement delay, a whole number of steps")
    pulses: Pulses | None = option(None, kind="pulses", optional=True, cli=False,
                                   help="Gaussian torque pulses (a Pulses), drawn from the seed as the leaderboard draws them")
    seed: int = option(0, kind="whole", minimum=0, cli=False, help="seed of the noise and the pulses")
    noise_generator: str = option("counter", kind="choice", choices=NOISE_GENERATORS, cli=False,
                                  help="the measurement noise's draws: counter (spong_mj.control.noise, every engine)"
                                       " or jax (jax.random, as a gain map's obs_noise: the JAX engines only)")

    def __post_init__(self) -> None:
        for name in ("damping", "coulomb"):
            v = getattr(self, name)
            if not (isinstance(v, (tuple, list)) and len(v) == 2 and all(_finite(a) for a in v)):
                raise InputError(f"{name} must be two finite numbers (joint 1, joint 2), got {v!r}")
            object.__setattr__(self, name, tuple(float(a) for a in v))
        for name, spec, _ in declared(Disturbances):
            if spec.kind == "number":
                object.__setattr__(self, name, real_or_same(getattr(self, name)))  # a NumPy scalar as a Python number
                object.__setattr__(self, name, check_declared(name, spec, getattr(self, name)))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise InputError(f"seed must be a whole number in [0, 2^32), got {self.seed!r}")
        if self.pulses is not None and not isinstance(self.pulses, Pulses):
            raise InputError(f"pulses must be a spong_mj.Pulses or None, got {self.pulses!r}")
        spec = dict((n, s) for n, s, _ in declared(Disturbances))["noise_generator"]
        check_declared("noise_generator", spec, self.noise_generator)
        if self.noise_generator == "jax" and (self.torque_noise or self.pulses):
            raise InputError("noise_generator 'jax' draws the measurement noise only: torque noise and pulses"
                             " need noise_generator 'counter'", options=("noise_generator",))

    def delay_steps(self, dt: float) -> int:
        return delay_steps(self.delay, dt)

    def spec(self, dt: float) -> DisturbanceSpec:
        return DisturbanceSpec(friction=any(self.damping) or any(self.coulomb), motor=self.motor_inertia > 0,
                               sensor_noise=self.position_noise > 0 or self.velocity_noise > 0,
                               actuator=self.torque_response != 1.0 or self.torque_noise > 0,
                               max_delay=self.delay_steps(dt), pulses=self.pulses,
                               jax_noise=self.noise_generator == "jax")

    def values(self, dt: float) -> DisturbanceValues:
        return DisturbanceValues(*self.damping[:1], self.damping[1], *self.coulomb, self.motor_inertia,
                                 self.position_noise, self.velocity_noise, self.torque_noise, self.torque_response,
                                 self.delay_steps(dt), 1.0 if self.pulses else 0.0, self.seed)

    @property
    def random(self) -> bool:
        """Whether anything of these disturbances is drawn from the seed (noise or pulses)."""
        return bool(self.position_noise or self.velocity_noise or self.torque_noise or self.pulses)

    @property
    def active(self) -> bool:
        return self != Disturbances(seed=self.seed, noise_generator=self.noise_generator)


def observation_disturbances(obs_noise: float, delay: float) -> Disturbances:
    """A gain map's (or a robustness ranking's) observation noise and delay as Disturbances: obs_noise, the
    std of each measured angle [rad] and rate [rad/s], drawn by jax.random as those maps always drew it
    (noise_generator 'jax'), and the delay [s]."""
    return Disturbances(position_noise=obs_noise, velocity_noise=obs_noise, delay=delay,
                        noise_generator="jax" if obs_noise else "counter")


def delay_steps(delay: float, dt: float) -> int:
    """A measurement delay [s] as the whole number of steps of dt it must be."""
    n = round(delay / dt)
    if abs(n * dt - delay) > 1e-9 * max(1.0, delay):
        raise InputError(f"delay {delay:g} s must be a whole number of steps of dt {dt:g} s", options=("delay",))
    return int(n)


def check_delay(delay: float, dt: float, duration: float) -> None:
    """Refuse a measurement delay [s] that is not whole steps of dt or not shorter than the run."""
    if delay_steps(delay, dt) >= round(duration / dt):
        raise InputError(f"delay {delay:g} s must be shorter than the run (duration {duration:g} s)",
                         options=("delay", "duration"))


def _finite(v) -> bool:
    return real_number(v) is not None and math.isfinite(v)


# --- the pieces a rollout calls (NumPy, JAX, a kernel's blocks or a scalar program) ------------------


def friction_torques(values: DisturbanceValues, dq1, dq2):
    """(joint 1, joint 2) friction torques b dq + cf atan(100 dq), to add to the bias forces."""
    xp = namespace(dq1, dq2, values)
    return (values.b1 * dq1 + values.cf1 * xp.arctan(100.0 * dq1),
            values.b2 * dq2 + values.cf2 * xp.arctan(100.0 * dq2))


def motor_inertia(values: DisturbanceValues):
    """The reflected rotor inertia, ((m00, m01), (m10, m11)), to add to M."""
    ir, gr = values.Ir, GEAR_RATIO
    return ((ir * (gr * gr + 1.0), -gr * ir), (-gr * ir, ir * (gr * gr)))


def standard_normals(values: DisturbanceValues, k, dtype):
    """Step k's draws: four for the measured (q1, q2, dq1, dq2), one for the torque."""
    return tuple(noise.normal(values.seed, stream, k, dtype) for stream in (*noise.SENSOR, noise.TORQUE))


def sensor_noise(values: DisturbanceValues, z):
    """The noise on the measured (q1, q2, dq1, dq2), from step k's `standard_normals` z."""
    sig = (values.position_noise, values.position_noise, values.velocity_noise, values.velocity_noise)
    return tuple(s * zi for s, zi in zip(sig, tuple(z)[:4]))


def actuate(values: DisturbanceValues, tau_des, tau_prev, z, lo, hi):
    """The applied elbow torque: first-order response to tau_des, then noise (z: step k's
    `standard_normals`), then the limit [lo, hi]."""
    xp = namespace(tau_des, tau_prev, values)
    k_resp = values.torque_response
    tau = k_resp * tau_des + (1.0 - k_resp) * tau_prev
    return xp.clip(tau + values.torque_noise * tuple(z)[4], lo, hi)


def pulse_parameters(pulses: Pulses, values: DisturbanceValues, dtype):
    """The cell's 2 per_joint pulses as (mu, sigma, amplitude, joint) tuples (joint 1 or 0 per pulse, as
    a number), drawn from its seed: centres as the leaderboard spaces them, then a random half to
    the elbow (ranked random keys: a shuffle without a sort)."""
    xp = namespace(values)
    if pulses.profile:
        return [(mu, sigma, a, float(j)) for mu, sigma, a, j in pulses.profile]
    n = 2 * pulses.per_joint
    wiggle = (pulses.horizon - (n + 1) * pulses.gap) / n
    u = lambda i, j: noise.uniform(values.seed, noise.PULSE + 4 * i + j, 0, dtype)  # noqa: E731
    mus, t = [], 0.0
    for i in range(n):
        t = t + pulses.gap + u(i, 0) * wiggle
        mus.append(t)
    keys = [u(i, 3) for i in range(n)]
    out = []
    for i in range(n):
        rank = sum(((keys[j] < keys[i]) | ((keys[j] == keys[i]) & (j < i))).astype(dtype) for j in range(n) if j != i)
        joint = (rank < pulses.per_joint).astype(dtype)  # the first half of the shuffle: the elbow
        sigma = pulses.width[0] + u(i, 2) * (pulses.width[1] - pulses.width[0])
        a = 2.0 * u(i, 1) - 1.0  # magnitude in amplitude, sign of a
        magnitude = pulses.amplitude[0] + xp.abs(a) * (pulses.amplitude[1] - pulses.amplitude[0])
        out.append((mus[i], sigma, xp.where(a < 0, -magnitude, magnitude), joint))
    return out


def pulse_torques(pulses: Pulses, params, values: DisturbanceValues, t):
    """(joint 1, joint 2) external torques of the cell's pulses at time t (zero where pulses are off)."""
    xp = namespace(t, values)
    torques = [0.0, 0.0]
    for mu, sigma, amp, joint in params:
        g = values.pulses * amp * xp.exp(-((t - mu) ** 2) / (2.0 * sigma * sigma))
        if 1 in pulses.joints:
            torques[1] = torques[1] + joint * g
        if 0 in pulses.joints:
            torques[0] = torques[0] + (1.0 - joint) * g
    return tuple(torques)


def disturbed_terms(spec: DisturbanceSpec, values: DisturbanceValues, M, b, x, external=None):
    """M and the bias forces of the disturbed plant at x: the motor inertia added to M, the friction
    torques to the bias and the external torques (joint 1, joint 2) taken off it."""
    xp = namespace(M, b, x, values)
    if spec.motor:
        d = motor_inertia(values)
        M = M + xp.stack([xp.stack(list(d[0]), -1), xp.stack(list(d[1]), -1)], -2)
    extra = list(friction_torques(values, x[..., 2], x[..., 3])) if spec.friction else [0.0, 0.0]
    if external is not None:
        e1, e2 = tuple(external)
        extra = [extra[0] - e1, extra[1] - e2]
    if spec.friction or external is not None:
        b = b + xp.stack(extra, -1)
    return M, b


def check_sampled(obs_noise, delay, feedback: str) -> None:
    """Observation noise and a measurement delay model a sampled controller: refused with continuous feedback."""
    if (obs_noise or delay) and feedback != "zoh":
        raise InputError("obs_noise and delay model a sampled controller: use feedback zoh",
                         options=("obs_noise", "delay", "feedback"))
