"""DFKI's laws for the acrobot, as the RealAIGym leaderboard's entries run them: the non-collocated PFL and
Xin's energy controller.

double_pendulum commit 1e8544e, src/python/double_pendulum/controller/partial_feedback_linearization/
symbolic_pfl.py, `SymbolicPFLController(robot="acrobot", pfl_method="noncollocated", reference="energy")`,
in the package's coordinates (q1 from the horizontal, DFKI's from the hanging position: q1 + pi/2):
- q1 wrapped to [0, 2 pi) in DFKI's coordinates and q2 to [-pi, pi) before the law;
- q1'' = -k1 (q1 - pi) - k2 dq1 + k3 dq2 (E - E_top) (DFKI's kpos, kvel, ken; E - E_top: the energy above
  the upright rest), made by the torque of Sigma1 (eqs. 9-10, 13);
- the kick: at rest near the hanging position (|q1| < 0.01, wrapped q2 < 0.01, dq1 < 0.01, dq2 < 0.01 in DFKI's
  coordinates, the last three without abs, as there) the torque is the motor's limit instead.

Xin's energy controller: controller/energy/energy_Xin.py, `EnergyController` (same commit), whose example
(examples/reimplemented_papers/energy_Xin.py) runs Spong's plant with kp = 61.2, kd = 35.8, kv = 66.3.
"""

from __future__ import annotations

import math

from spong_mj.core.namespace import namespace
from spong_mj.model import analytic


def dfki_pfl_torque(M, b, x, k1, k2, k3, kick, c):
    """The torque of DFKI's non-collocated PFL (module docstring); c: the controller's model (its energy)."""
    xp = namespace(x, M)
    q1 = (x[..., 0] + math.pi / 2) % (2 * math.pi)  # DFKI's q1: from the hanging position, in [0, 2 pi)
    q2 = (x[..., 1] + math.pi) % (2 * math.pi) - math.pi
    e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
    v1 = -k1 * (q1 - math.pi) - k2 * x[..., 2] + k3 * x[..., 3] * e_err
    d11, d12, d21, d22 = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    tau = (d21 - d22 * d11 / d12) * v1 + b[..., 1] - d22 * b[..., 0] / d12
    at_rest = (xp.abs(q1) < 0.01) & (q2 < 0.01) & (x[..., 2] < 0.01) & (x[..., 3] < 0.01)
    return xp.where(at_rest, kick, tau)


def dfki_energy_torque(M, b, x, kp, kd, kv, c):
    """Xin's energy controller as DFKI's `EnergyController` computes it: u = -((kv dq2 + kp q2) det M + kd (M21 b1 -
    M11 b2)) / (kd M11 + (E - E_top) det M), q2 wrapped to [-pi, pi), b = C dq - G the bias (no friction in the
    controller's model), E - E_top the energy above the upright rest; c: the controller's model."""
    q2 = (x[..., 1] + math.pi) % (2 * math.pi) - math.pi
    e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
    d11, d12, d21, d22 = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    det = d11 * d22 - d12 * d21
    return -((kv * x[..., 3] + kp * q2) * det + kd * (d21 * b[..., 0] - d11 * b[..., 1])) / (kd * d11 + e_err * det)
