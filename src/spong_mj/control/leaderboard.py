"""The RealAIGym acrobot leaderboard's definitions: settings, costs, success criteria and scores.

Source: dfki-ric-underactuated-lab/double_pendulum (commit 1e8544e), folders
`leaderboard/acrobot/simulation_v2` (performance) and `robustness_v2` (robustness),
introduced 2024-06-06 ("v2"), with `src/python/double_pendulum/analysis/leaderboard.py`,
`benchmark.py`, `benchmark_scores.py` and `simulation/simulation.py`.  What the code
computes is implemented; where the published text says otherwise, README "Scores" says
both.

Performance (simulation_v2): S = success (1 - 1/5 sum_i tanh(pi c_i / n_i)) over five costs
of the run's N = t_final / dt recorded samples (true state, applied torque):
swing-up time, energy sum |dq2 tau|, torque cost sum tau^2 dt, torque smoothness std(diff tau),
velocity cost sum |dq|^2 dt.  Success: the tip is above 0.9 (l1 + l2) at sample N - 2; the
swing-up time is the start of the last unbroken stretch above that line (at least sample 1).
Robustness (robustness_v2): success of a run = its true final state (t_final) within
(0.35, 0.35, 1, 1) of upright (angles wrapped); see `spong_mj.score` for the criteria.

Two settings profiles: 'leaderboard' (the published numbers, for the leaderboard's 0.2 m /
0.3 m arm with a 6 N m motor) and 'spong' (the same numbers carried to Spong's plant by
dynamic similarity: every quantity scaled by the mass M0 = m1 + m2, the length L0 = l1 + l2
and the time T0 = sqrt(L0 / g) of each plant, so a dynamically similar controller scores
the same, except the controller's sampling: dt stays 2 ms (500 Hz; scaled, 4.9 ms, Sigma1's
default balance gains lose the arm), the run lasts the scaled 10 s in whole steps; and
Spong's start 0.1 rad from the hanging rest, where the leaderboard starts at rest, an equilibrium of
Sigma2 and energy shaping; Sigma1 moves from it, docs/scores.md "Two profiles" gives the numbers).
"""

from __future__ import annotations

import dataclasses
import math
from functools import reduce
from operator import add
from typing import NamedTuple

import numpy as np

from spong_mj.core.namespace import namespace
from spong_mj.model.coords import upright_error

VERSION = "RealAIGym acrobot leaderboard v2 (double_pendulum simulation_v2 + robustness_v2, 2024-06-06)"

# the leaderboard's robot (design_C.1 model_1.1): masses, lengths, g; its settings
LEADERBOARD_PLANT = {"m1": 0.5234602302310271, "m2": 0.6255677234174437, "l1": 0.2, "l2": 0.3, "g": 9.81}
COST_NAMES = ("swingup_time", "energy", "tau_cost", "tau_smoothness", "velocity_cost")
NORMALIZE = {"swingup_time": 20.0, "energy": 60.0, "tau_cost": 20.0, "tau_smoothness": 0.1, "velocity_cost": 400.0}
# dimensions of each cost as powers of (mass, length, time): energy J, N^2 m^2 s, N m, rad^2/s
# (the smoothness: torque increments per step of an unscaled dt, so torque per time)
COST_DIMENSIONS = {"swingup_time": (0, 0, 1), "energy": (1, 2, -2), "tau_cost": (2, 4, -3),
                   "tau_smoothness": (1, 2, -3), "velocity_cost": (0, 0, -1)}
FINAL_BOX = (0.35, 0.35, 1.0, 1.0)  # robustness success: |wrapped errors| and |rates| below
HEIGHT = 0.9  # performance success: tip above HEIGHT (l1 + l2)


def scales(params: dict) -> tuple[float, float, float]:
    """(mass, length, time) of a plant: m1 + m2, l1 + l2, sqrt((l1 + l2) / g)."""
    mass, length = params["m1"] + params["m2"], params["l1"] + params["l2"]
    return mass, length, math.sqrt(length / params["g"])


@dataclasses.dataclass(frozen=True, kw_only=True)
class Settings:
    """The leaderboard's run and score constants for one plant (see `settings`)."""

    profile: str
    dt: float
    duration: float
    torque_limit: float
    x0: tuple[float, float, float, float]
    normalize: dict
    factors: tuple[float, float, float, float]  # mass, length, time, torque (M0 L0^2 / T0^2) vs the leaderboard's

    def scale(self, dims: tuple[int, int, int]) -> float:
        """The factor of a quantity of dimensions mass^a length^b time^c."""
        m, l, t, _ = self.factors
        return m ** dims[0] * l ** dims[1] * t ** dims[2]


PROFILES = ("leaderboard", "spong")
# each profile's supervisor: (capture level of x~'Sx~, latched).  'leaderboard': DFKI's PFL + LQR controllers'
# switch (double_pendulum 1e8544e, controller/partial_feedback_linearization/symbolic_pfl.py,
# SymbolicPFLAndLQRController with lqr/lqr_controller.py's cost_to_go_cut = 15): the LQR at every step whose
# x~'Sx~ <= 15, the swing-up law otherwise, never latched (on the LQR the law carries: DFKI's for its laws).
# 'spong': the package's, the LQR from the first x~'Sx~ < 30 on.
SUPERVISORS = {"leaderboard": (15.0, False), "spong": (30.0, True)}


def settings(profile: str, params: dict, spong_x0: tuple[float, float, float, float]) -> Settings:
    """The constants of a profile for the plant `params` (m1, m2, l1, l2, g at least).

    'leaderboard': dt 2 ms, 10 s, |tau| <= 6 N m, start at the hanging rest, the published
    normalisations.  'spong': the same scaled by dynamic similarity (module docstring, dt kept), from spong_x0.
    """
    from spong_mj.core.errors import InputError

    if profile not in PROFILES:
        raise InputError(f"score profile {profile!r} unknown; allowed: {', '.join(PROFILES)}")
    hanging = (-math.pi / 2, 0.0, 0.0, 0.0)
    if profile == "leaderboard":
        return Settings(profile=profile, dt=0.002, duration=10.0, torque_limit=6.0, x0=hanging,
                        normalize=dict(NORMALIZE), factors=(1.0, 1.0, 1.0, 1.0))
    m0, l0, t0 = scales(params)
    m1, l1, t1 = scales(LEADERBOARD_PLANT)
    fm, fl, ft = m0 / m1, l0 / l1, t0 / t1
    torque = fm * fl * fl / (ft * ft)
    n_steps = round(10.0 * ft / 0.002)
    base = Settings(profile=profile, dt=0.002, duration=n_steps * 0.002, torque_limit=6.0 * torque, x0=spong_x0,
                    normalize={}, factors=(fm, fl, ft, torque))
    return dataclasses.replace(base, normalize={k: v * base.scale(COST_DIMENSIONS[k]) for k, v in NORMALIZE.items()})


# --- the costs, folded into a rollout sample by sample ---------------------------------------


class CostSpec(NamedTuple):
    """Static constants of the running costs: N recorded samples, dt, the tip's link lengths, the
    success height."""

    n_samples: int
    dt: float
    l1: float
    l2: float
    height: float


class CostTally(NamedTuple):
    q_prev: object  # (q1, q2) of the previous sample
    tau_prev: tuple  # the previous sample's torque of each actuated joint (`actuated`)
    energy: object
    tau_cost: object
    velocity_cost: object
    d_sum: tuple  # per actuated joint: sum and sum of squares of the torque increments
    d_sq: tuple
    k_down: object  # latest sample in 1..N-2 below the line (0: none)
    up_last: object  # above the line at sample N - 2
    final_ok: object  # the state at sample N (t_final) within FINAL_BOX


class Costs(NamedTuple):
    swingup_time: object
    energy: object
    tau_cost: object
    tau_smoothness: object
    velocity_cost: object
    height_success: object  # performance success (tip above the line at sample N - 2)
    final_success: object  # robustness success (final state in the box)


def tip_height(x, l1: float, l2: float):
    """Height of the tip above the shoulder (paper coordinates: q1 from the horizontal)."""
    xp = namespace(x)
    return l1 * xp.sin(x[..., 0]) + l2 * xp.sin(x[..., 0] + x[..., 1])


def in_final_box(x):
    """The robustness criteria's success of a final state: its wrapped errors and rates within FINAL_BOX."""
    xp = namespace(x)
    e = upright_error(x)
    return ((xp.abs(e[..., 0]) < FINAL_BOX[0]) & (xp.abs(e[..., 1]) < FINAL_BOX[1])
            & (xp.abs(e[..., 2]) < FINAL_BOX[2]) & (xp.abs(e[..., 3]) < FINAL_BOX[3]))


def actuated(tau) -> tuple:
    """The joints a sample's torque acts on: an elbow torque alone (the acrobot: (1,)) or a pair (shoulder,
    elbow) of a double pendulum's two motors ((0, 1); the leaderboard's formulas sum over both)."""
    return (0, 1) if isinstance(tau, tuple) else (1,)


def start_costs(x0, joints: tuple = (1,)) -> CostTally:
    """The empty tally of a run from x0 whose torques act on `joints` (see `actuated`)."""
    xp = namespace(x0)
    zero = 0.0 * x0[..., 0]
    zeros = tuple(zero for _ in joints)
    return CostTally(q_prev=(x0[..., 0], x0[..., 1]), tau_prev=zeros, energy=zero, tau_cost=zero, velocity_cost=zero,
                     d_sum=zeros, d_sq=zeros, k_down=zero.astype(xp.int32), up_last=zero > 0, final_ok=zero > 0)


def observe_costs(c: CostTally, spec: CostSpec, k, x, tau) -> CostTally:
    """Fold sample k (true state x, applied torque tau: the elbow's, or (shoulder, elbow)) into the costs."""
    taus = tau if isinstance(tau, tuple) else (tau,)
    joints = actuated(tau)
    xp = namespace(x, *taus)
    n = spec.n_samples
    inner, later = k <= n - 2, (k >= 1) & (k <= n - 1)
    speed = x[..., 2] ** 2 + x[..., 3] ** 2
    d = tuple(t - p for t, p in zip(taus, c.tau_prev))
    up = tip_height(x, spec.l1, spec.l2) > spec.height
    zero = 0.0 * taus[0]
    work = reduce(add, [xp.abs((x[..., j] - c.q_prev[j]) * p) for j, p in zip(joints, c.tau_prev)])
    return CostTally(
        q_prev=(x[..., 0], x[..., 1]), tau_prev=taus,
        energy=c.energy + xp.where(later, work, zero),
        tau_cost=c.tau_cost + xp.where(inner, reduce(add, [t * t for t in taus]) * spec.dt, zero),
        velocity_cost=c.velocity_cost + xp.where(inner, speed * spec.dt, zero),
        d_sum=tuple(s + xp.where(later, dj, zero) for s, dj in zip(c.d_sum, d)),
        d_sq=tuple(s + xp.where(later, dj * dj, zero) for s, dj in zip(c.d_sq, d)),
        k_down=xp.where((k >= 1) & inner & ~up, k, c.k_down).astype(xp.int32),
        up_last=xp.where(k == n - 2, up, c.up_last),
        final_ok=xp.where(k == n, in_final_box(x), c.final_ok),
    )


def finish_costs(c: CostTally, spec: CostSpec) -> Costs:
    """The costs of a finished tally; the smoothness is the sum over the actuated joints of the standard
    deviation of their torque increments (DFKI's get_tau_smoothness)."""
    xp = namespace(c.energy)
    m = spec.n_samples - 1  # torque increments
    smooth = reduce(add, [xp.sqrt(xp.maximum(sq / m - (s / m) * (s / m), 0.0)) for s, sq in zip(c.d_sum, c.d_sq)])
    finite = xp.isfinite(c.energy) & xp.isfinite(c.tau_cost) & xp.isfinite(c.velocity_cost)
    return Costs(swingup_time=(c.k_down + 1) * spec.dt, energy=c.energy, tau_cost=c.tau_cost, tau_smoothness=smooth,
                 velocity_cost=c.velocity_cost, height_success=c.up_last & finite, final_success=c.final_ok & finite)


def performance_score(costs: dict, normalize: dict) -> np.ndarray:
    """success (1 - 1/5 sum tanh(pi c / n)) (the code's formula; its text drops the pi), 0 where not a success."""
    terms = sum(np.tanh(np.pi * np.asarray(costs[k], float) / normalize[k]) for k in COST_NAMES)
    success = np.asarray(costs["height_success"], bool)
    return np.where(success, 1.0 - terms / len(COST_NAMES), 0.0)


def costs_of_trajectory(x, tau, spec: CostSpec) -> Costs:
    """The same costs from a stored run (x (n+1, 4); applied tau (n+1,), the elbow's, or (n+1, 2), both
    joints'; n = spec.n_samples steps): `observe_costs` of every sample at once (each given its previous sample),
    the terms then summed in the fold's order, so the same floats as the sample-by-sample fold."""
    tau = np.asarray(tau, float)
    k_end = min(len(tau), len(x))
    x, tau = np.asarray(x, float)[:k_end], tau[:k_end]
    taus = tuple(tau.T) if tau.ndim == 2 else (tau,)
    samples = taus if tau.ndim == 2 else tau  # every sample's torques, as observe_costs takes one
    start = start_costs(x[0], actuated(samples))
    terms = np.full(k_end, -0.0)  # the identity of +: observe_costs then returns each sample's own term
    prior = CostTally(
        q_prev=tuple(np.concatenate([[q], x[:-1, j]]) for j, q in enumerate(start.q_prev)),
        tau_prev=tuple(np.concatenate([[p], t[:-1]]) for p, t in zip(start.tau_prev, taus)),
        energy=terms, tau_cost=terms, velocity_cost=terms, d_sum=(terms,) * len(taus), d_sq=(terms,) * len(taus),
        k_down=np.zeros(k_end, np.int32), up_last=np.zeros(k_end, bool), final_ok=np.zeros(k_end, bool))
    each = observe_costs(prior, spec, np.arange(k_end), x, samples)

    def total(first, per_sample):
        return np.add.accumulate(np.concatenate([[first], per_sample]))[-1]  # ((first + t0) + t1) + ...

    return finish_costs(CostTally(
        q_prev=None, tau_prev=None, energy=total(start.energy, each.energy),
        tau_cost=total(start.tau_cost, each.tau_cost), velocity_cost=total(start.velocity_cost, each.velocity_cost),
        d_sum=tuple(map(total, start.d_sum, each.d_sum)), d_sq=tuple(map(total, start.d_sq, each.d_sq)),
        k_down=np.int32(each.k_down.max()),  # the last sample below the line (0: none)
        up_last=each.up_last.any(), final_ok=each.final_ok.any(),  # set at one sample only
    ), spec)
