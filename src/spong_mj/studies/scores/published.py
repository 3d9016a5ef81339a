"""The leaderboard's performance score of a run stored as the leaderboard publishes its entries' runs.

RealAIGym's leaderboard repository (dfki-ric-underactuated-lab/real_ai_gym_leaderboard) keeps each
acrobot entry's simulated swing-up as `data/acrobot/simulation_v2/<entry>/sim_swingup.csv` (columns
time, pos_meas1, pos_meas2, vel_meas1, vel_meas2, tau_con1, tau_con2: double_pendulum's coordinates,
q1 = 0 hanging, the shoulder's and the elbow's torques) beside the `scores.csv` it published.
`score_trajectory_csv` computes the five costs and the score from such a file with the package's own
definitions (`spong_mj.control.leaderboard`: the code's tanh(pi c / n), not the text's tanh(c / n)).
"""

from __future__ import annotations

import dataclasses
import gzip
from pathlib import Path

import numpy as np

from spong_mj.control import leaderboard
from spong_mj.core.errors import InputError
from spong_mj.core.records import Record
from spong_mj.model.coords import mujoco_to_paper

COLUMNS = ("time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2", "tau_con1", "tau_con2")


@dataclasses.dataclass(frozen=True)
class TrajectoryScore(Record):
    """A stored run's performance costs (swing-up time [s], energy [J], torque cost [N^2 m^2 s], torque
    smoothness [N m], velocity cost [rad^2/s]), whether it swung up (the tip above 0.9 (l1 + l2) at sample
    N - 2) and its performance score (0 where it did not), over its N samples of dt [s]."""

    swingup_success: bool
    swingup_time: float
    energy: float
    tau_cost: float
    tau_smoothness: float
    velocity_cost: float
    performance: float
    n_samples: int
    dt: float


def score_trajectory_csv(path: str | Path, *, l1: float = leaderboard.LEADERBOARD_PLANT["l1"],
                         l2: float = leaderboard.LEADERBOARD_PLANT["l2"]) -> TrajectoryScore:
    """The leaderboard's performance costs and score of an acrobot run stored as `sim_swingup.csv` (gzipped
    too); l1, l2 [m]: the links of the tip height (default the leaderboard's arm, 0.2 m and 0.3 m).  Refused
    in one line: a file of other columns, uneven or fewer than three samples, non-finite values, or a
    shoulder torque (an acrobot's is zero; the costs are the elbow's)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (a leaderboard run, sim_swingup.csv)")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        header = tuple(f.readline().strip().split(","))
        if header != COLUMNS:
            raise InputError(f"{path}: columns {','.join(header)!r}; a leaderboard run has {','.join(COLUMNS)}")
        try:
            data = np.loadtxt(f, delimiter=",", ndmin=2)
        except ValueError as e:
            raise InputError(f"{path}: not a table of numbers ({e})") from None
    if data.shape[0] < 3 or data.shape[1] != len(COLUMNS) or not np.isfinite(data).all():
        raise InputError(f"{path}: expected at least three rows of {len(COLUMNS)} finite numbers")
    t, q, dq, tau = data[:, 0], data[:, 1:3], data[:, 3:5], data[:, 5:7]
    steps = np.diff(t)
    dt = float(steps[0])
    if not (dt > 0 and np.allclose(steps, dt, rtol=1e-9, atol=0)):
        raise InputError(f"{path}: the samples must be evenly spaced in time")
    if np.any(tau[:, 0] != 0):
        raise InputError(f"{path}: a shoulder torque (tau_con1) is not zero: not an acrobot's run")
    spec = leaderboard.CostSpec(n_samples=len(t), dt=dt, l1=l1, l2=l2, height=leaderboard.HEIGHT * (l1 + l2))
    costs = leaderboard.costs_of_trajectory(mujoco_to_paper(q, dq), tau, spec)._asdict()
    score = float(leaderboard.performance_score(costs, leaderboard.NORMALIZE))
    return TrajectoryScore(swingup_success=bool(costs["height_success"]),
                           **{k: float(costs[k]) for k in leaderboard.COST_NAMES},
                           performance=score, n_samples=len(t), dt=dt)
