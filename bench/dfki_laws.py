"""The package's `dfki_pfl` and `dfki_energy` laws against DFKI's own code, state by state (issue 3/5, item 1).

DFKI's `SymbolicPFLController(robot="acrobot", pfl_method="noncollocated", reference="energy")` and Xin's
`EnergyController` (double_pendulum 1e8544e) run in a Python environment of its own, on the package's model (Table 1) in DFKI's
terms (m = (1, 1), l = (1, 2), r = (0.5, 1), I about the joints = Table 1's I + m r^2, g = 9.8, no friction,
torque limit (0, 500)); the package computes its torque at the same states, converted to its coordinates
(q1 + pi/2 is DFKI's q1).  Set up DFKI's environment once, outside the repository:

    python3 -m venv /tmp/dfki_venv && /tmp/dfki_venv/bin/pip install numpy scipy sympy matplotlib pandas pyyaml tabulate
    mkdir /tmp/dfki && git -C <double_pendulum checkout> archive HEAD src/python | tar -x -C /tmp/dfki
    /tmp/dfki_venv/bin/pip install --no-deps -e /tmp/dfki/src/python

then: python bench/dfki_laws.py --dfki-python /tmp/dfki_venv/bin/python [--out bench/results/dfki_laws_torque.json]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

import numpy as np

DFKI_SIDE = r"""
import json, sys
import numpy as np
from double_pendulum.controller.partial_feedback_linearization.symbolic_pfl import SymbolicPFLController
case = json.load(sys.stdin)
out = []
for k1, k2, k3 in case["gains"]:
    c = SymbolicPFLController(**case["plant"], damping=[0.0, 0.0], coulomb_fric=[0.0, 0.0], torque_limit=[0.0, 500.0],
                              robot="acrobot", pfl_method="noncollocated", reference="energy")
    c.set_goal([np.pi, 0.0, 0.0, 0.0])
    c.set_cost_parameters(kpos=k1, kvel=k2, ken=k3)
    c.init_()
    out.append([float(c.get_control_output_(np.asarray(x, float))[1]) for x in case["states"]])
from double_pendulum.controller.energy.energy_Xin import EnergyController
energy = []
for kp, kd, kv in case["energy_gains"]:
    c = EnergyController(**case["plant"], damping=[0.0, 0.0], coulomb_fric=[0.0, 0.0], torque_limit=[0.0, 1e12])
    c.set_parameters(kp=kp, kd=kd, kv=kv)
    c.set_goal([np.pi, 0.0, 0.0, 0.0])
    c.init_()
    energy.append([float(c.get_control_output_(np.asarray(x, float))[1]) for x in case["states"]])
json.dump({"pfl": out, "energy": energy}, sys.stdout)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dfki-python", required=True, help="the Python of an environment with DFKI's double_pendulum")
    parser.add_argument("--states", type=int, default=2000)
    parser.add_argument("--out", default=None, help="JSON of the figures (default: print only)")
    args = parser.parse_args()

    import spong_mj as sm
    from spong_mj.control.dfki import dfki_energy_torque, dfki_pfl_torque
    from spong_mj.model import analytic

    rng = np.random.default_rng(0)
    dfki_states = np.column_stack([rng.uniform(-2 * math.pi, 4 * math.pi, args.states),
                                   rng.uniform(-2 * math.pi, 2 * math.pi, args.states),
                                   rng.uniform(-8, 8, args.states), rng.uniform(-12, 12, args.states)])
    dfki_states[:3] = [[0.0, 0.0, 0.0, 0.0], [0.005, -1.0, -2.0, -3.0], [2 * math.pi - 0.005, 0.0, 0.0, 0.0]]  # kick?
    gains = [(44.0, 9.0, 0.0), (16.0, 8.0, 0.0), (9.19534629, 2.24529733, 5.90567362)]  # the last: DFKI's benchmark's
    model = sm.load_model()
    p = model.params
    plant = {"mass": [p.m1, p.m2], "length": [p.l1, p.l2], "com": [p.lc1, p.lc2], "gravity": p.g,
             "inertia": [p.I1 + p.m1 * p.lc1**2, p.I2 + p.m2 * p.lc2**2]}  # DFKI's inertias are about the joints
    energy_gains = [(61.2, 35.8, 66.3), (80.0, 40.0, 50.0)]  # the first: DFKI's Xin example's (Spong's plant)
    proc = subprocess.run([args.dfki_python, "-c", DFKI_SIDE], input=json.dumps(
        {"gains": gains, "energy_gains": energy_gains, "states": dfki_states.tolist(), "plant": plant}),
        capture_output=True, text=True, check=True)
    answer = json.loads(proc.stdout)
    theirs = np.asarray(answer["pfl"])
    c = p.lumped()
    x = dfki_states - [math.pi / 2, 0.0, 0.0, 0.0]  # the package's coordinates
    M, b = analytic.mass_matrix(c, x), analytic.bias(c, x)
    rows = []
    for (k1, k2, k3), want in zip(gains, theirs):
        ours = dfki_pfl_torque(M, b, x, k1, k2, k3, 500.0, c)
        ours = np.clip(ours, -500.0, 500.0)  # DFKI clips its output at the motor's limit
        diff = np.abs(ours - want)
        rows.append({"k": [k1, k2, k3], "states": args.states, "max_abs_diff_N_m": float(diff.max()),
                     "max_rel_diff": float(np.max(diff / np.maximum(np.abs(want), 1.0))),
                     "kicks_dfki": int(np.sum(want == 500.0)), "kicks_package": int(np.sum(ours == 500.0))})
        print(f"k = {k1:g}, {k2:g}, {k3:g}: {args.states} states, max |tau - tau_DFKI| = {diff.max():.3g} N m"
              f" (relative {rows[-1]['max_rel_diff']:.3g}); at the limit: DFKI {rows[-1]['kicks_dfki']},"
              f" the package {rows[-1]['kicks_package']}")
    energy_rows = []
    for (kp, kd, kv), want in zip(energy_gains, np.asarray(answer["energy"])):
        ours = dfki_energy_torque(M, b, x, kp, kd, kv, c)
        diff = np.abs(ours - want) / np.maximum(np.abs(want), 1.0)  # relative above 1 N m
        energy_rows.append({"k": [kp, kd, kv], "states": args.states, "max_rel_diff": float(diff.max()),
                            "median_abs_torque_N_m": float(np.median(np.abs(want)))})
        print(f"Xin kp, kd, kv = {kp:g}, {kd:g}, {kv:g}: {args.states} states, max |tau - tau_DFKI| / max(|tau_DFKI|,"
              f" 1 N m) = {diff.max():.3g} (median |tau_DFKI| {energy_rows[-1]['median_abs_torque_N_m']:.3g} N m)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"dfki_commit": "1e8544e", "plant": plant, "pfl": rows, "energy": energy_rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
