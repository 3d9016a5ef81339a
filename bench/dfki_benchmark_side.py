"""DFKI's side of `bench/dfki_benchmark.py`: run by the Python of an environment with DFKI's double_pendulum.

DFKI's controllers on Spong's Table-1 plant, scored by DFKI's own code as the RealAIGym acrobot leaderboard v2
scores an entry (double_pendulum 1e8544e): the performance run and `leaderboard_scores` of
`leaderboard/acrobot/simulation_v2` (`sim_controller.py`, `calculate_leaderboard_score.py`), the `benchmarker`
and `get_scores` of `leaderboard/acrobot/robustness_v2/benchmark_controller.py`, with those files' settings
(dt 2 ms, 10 s, RK4, start at the hanging rest, the v2 normalisations and criteria), the plant and torque limit
given.  The 723 runs of a card are split into jobs (one level of a criterion each: the benchmarker's own
check_* methods called with that level alone; its simulator resets every setting after each run, so a level
alone runs as it runs in the whole benchmark) run by a pool of processes; each job's result is appended to
OUT/jobs.jsonl as it ends, and a rerun does only the jobs missing there.  DFKI's code seeds nothing; each job
seeds NumPy's global generator from the job's name, so a rerun draws the same.  `--assemble` then writes
OUT/cards.json: per controller the performance row, each criterion's successes (in DFKI's order), the
perturbation profiles drawn, and the scores of DFKI's `get_scores` on the assembled results.

    python dfki_benchmark_side.py --out DIR --workers 16 pfl:44,9,0 pfl:16,8,0 energy:61.2,35.8,66.3
    python dfki_benchmark_side.py --out DIR --assemble pfl:44,9,0 pfl:16,8,0 energy:61.2,35.8,66.3
"""

import argparse
import hashlib
import json
import multiprocessing
import os
import pickle
import tempfile

import numpy as np
import pandas
from double_pendulum.analysis.benchmark import benchmarker
from double_pendulum.analysis.benchmark_scores import get_scores
from double_pendulum.analysis.leaderboard import leaderboard_scores
from double_pendulum.analysis.utils import get_par_list
from double_pendulum.controller.combined_controller import CombinedController
from double_pendulum.controller.energy.energy_Xin import EnergyController
from double_pendulum.controller.lqr.lqr_controller import LQRController
from double_pendulum.controller.partial_feedback_linearization.symbolic_pfl import SymbolicPFLAndLQRController
from double_pendulum.model.model_parameters import model_parameters
from double_pendulum.model.symbolic_plant import SymbolicDoublePendulum
from double_pendulum.simulation.simulation import Simulator
from double_pendulum.utils.csv_trajectory import save_trajectory

GOAL = [np.pi, 0.0, 0.0, 0.0]
X0, DT, T_FINAL, INTEGRATOR = [0.0, 0.0, 0.0, 0.0], 0.002, 10.0, "runge_kutta"  # the v2 sim_parameters.py


def spong_plant(torque_limit):
    """Spong's Table 1 in DFKI's terms: inertias about the joints (Table 1's I + m r^2), no friction or motor
    inertia."""
    m, l, r = [1.0, 1.0], [1.0, 2.0], [0.5, 1.0]
    i_com = [0.083, 0.33]
    return model_parameters(mass=m, length=l, com=r, damping=[0.0, 0.0], cfric=[0.0, 0.0], gravity=9.8,
                            inertia=[i_com[k] + m[k] * r[k] ** 2 for k in range(2)], motor_inertia=0.0,
                            torque_limit=[0.0, torque_limit])


def controller_of(name, gains, mpar):
    """'pfl': SymbolicPFLAndLQRController(noncollocated) with DFKI's LQR defaults (Q = I, R = 0.01 I, cut 15).
    'energy': Xin's EnergyController and the same LQR, combined as SymbolicPFLAndLQRController combines its two:
    the LQR at every step whose x~'Sx~ <= 15, the swing-up law otherwise."""
    if name == "pfl":
        c = SymbolicPFLAndLQRController(model_pars=mpar, robot="acrobot", pfl_method="noncollocated")
        c.set_goal(GOAL)
        c.set_cost_parameters_(list(gains))
        c.init()
        return c
    energy = EnergyController(model_pars=mpar)
    energy.set_parameters(kp=gains[0], kd=gains[1], kv=gains[2])
    energy.set_goal(GOAL)
    lqr = LQRController(model_pars=mpar)
    lqr.set_goal(GOAL)

    def cost_to_go(x):  # LQRController.get_control_output_'s own wrap and test
        y = np.asarray(x, dtype=float).copy()
        y[0] = (y[0] + np.pi - lqr.xd[0]) % (2 * np.pi) - (np.pi - lqr.xd[0])
        y[1] = (y[1] + np.pi - lqr.xd[1]) % (2 * np.pi) - (np.pi - lqr.xd[1])
        y -= lqr.xd
        return y.dot(np.asarray(lqr.S.dot(y))[0])

    c = CombinedController(controller1=energy, controller2=lqr, condition1=lambda t, x: cost_to_go(x) > 15.0,
                           condition2=lambda t, x: cost_to_go(x) <= 15.0)
    c.init()
    return c


def performance(controller, mpar, folder):
    """The simulation_v2 run and its leaderboard_scores row (and the run's samples: T, X, U)."""
    sim = Simulator(plant=SymbolicDoublePendulum(model_pars=mpar))
    T, X, U = sim.simulate(t0=0.0, x0=X0, tf=T_FINAL, dt=DT, controller=controller, integrator=INTEGRATOR)
    csv = os.path.join(folder, "sim_swingup.csv")
    save_trajectory(csv, T=T, X_meas=X, U_con=U)
    out = os.path.join(folder, "leaderboard_entry.csv")
    leaderboard_scores(
        data_paths={"entry": {"csv_path": csv, "name": "entry", "username": "bench", "short_description": "", "simple_name": "entry"}}, save_to=out, mpar=mpar,
        weights={"swingup_time": 1.0, "max_tau": 0.0, "energy": 1.0, "integ_tau": 0.0, "tau_cost": 1.0,
                 "tau_smoothness": 1.0, "velocity_cost": 1.0},
        normalize={"swingup_time": 20.0, "max_tau": 1.0, "energy": 60.0, "integ_tau": 1.0, "tau_cost": 20.0,
                   "tau_smoothness": 0.1, "velocity_cost": 400},
        link_base="", score_version="v2")
    rows = [pandas.read_csv(f).iloc[0].to_dict() for f in (out, os.path.join(folder, "scores_v2.csv"))]
    # the leaderboard's row (rounded) and the unrounded figures leaderboard_scores writes beside the run
    return {"row": {k: (v.item() if hasattr(v, "item") else v) for k, v in rows[0].items()},
            "unrounded": {k: float(v) for k, v in rows[1].items()},
            "T": np.asarray(T).tolist(), "X": np.asarray(X).tolist(), "U": np.asarray(U).tolist()}


N_LEVELS = 21
MODEL_PARAMETERS = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2")
CRITERIA = ("model", "velocity_noise", "torque_noise", "torque_response", "delay", "perturbations")
N_PULSE_PROFILES = 50


def levels(mpar):
    """robustness_v2/benchmark_controller.py's levels."""
    n = N_LEVELS
    return {"Ir": np.linspace(0.0, 1e-4, n), "m1r1": get_par_list(mpar.m[0] * mpar.r[0], 0.75, 1.25, n),
            "I1": get_par_list(mpar.I[0], 0.75, 1.25, n), "b1": np.linspace(-0.1, 0.1, n),
            "cf1": np.linspace(-0.2, 0.2, n), "m2r2": get_par_list(mpar.m[1] * mpar.r[1], 0.75, 1.25, n),
            "m2": get_par_list(mpar.m[1], 0.75, 1.25, n), "I2": get_par_list(mpar.I[1], 0.75, 1.25, n),
            "b2": np.linspace(-0.1, 0.1, n), "cf2": np.linspace(-0.2, 0.2, n),
            "velocity_noise": np.linspace(0.0, 0.5, n), "torque_noise": np.linspace(0.0, 1.1, n),
            "torque_response": np.linspace(0.1, 2.0, n), "delay": np.linspace(0.0, 0.04, n)}


def jobs_of(entry):
    """The jobs of one card: (entry, 'performance'), (entry, 'model', parameter, level), (entry, criterion,
    level) and (entry, 'perturbations', profile)."""
    out = [(entry, "performance")]
    out += [(entry, "model", p, i) for p in MODEL_PARAMETERS for i in range(N_LEVELS)]
    for criterion in CRITERIA[1:-1]:
        out += [(entry, criterion, i) for i in range(N_LEVELS)]
    return out + [(entry, "perturbations", j) for j in range(N_PULSE_PROFILES)]


_CONTROLLERS = {}


def _controller(entry, mpar):
    if entry not in _CONTROLLERS:  # built once per process (the symbolic PFL takes ~30 s)
        name, gains = entry.split(":")
        _CONTROLLERS[entry] = controller_of(name, [float(g) for g in gains.split(",")], mpar)
    return _CONTROLLERS[entry]


def run_job(job, torque_limit):
    """One job's result: {'job': job, ...} (successes of its runs; the performance row; a pulse profile)."""
    mpar = spong_plant(torque_limit)
    np.random.seed(int.from_bytes(hashlib.sha256(json.dumps(job).encode()).digest()[:4], "little"))
    controller = _controller(job[0], mpar)
    if job[1] == "performance":
        with tempfile.TemporaryDirectory() as folder:
            return {"job": job, "performance": performance(controller, mpar, folder)}
    ben = benchmarker(controller=controller, x0=X0, dt=DT, t_final=T_FINAL, goal=GOAL,
                      epsilon=[0.35, 0.35, 1.0, 1.0], check_only_final_state=True, integrator=INTEGRATOR)
    ben.set_model_parameter(model_pars=mpar)
    lv = levels(mpar)
    if job[1] == "model":
        p, i = job[2], job[3]
        res = ben.check_modelpar_robustness(mpar_vars=[p], var_lists={p: [lv[p][i]]})
        return {"job": job, "successes": [bool(s) for s in res[p]["successes"]]}
    if job[1] == "velocity_noise":
        res = ben.check_meas_noise_robustness(repetitions=10, meas_noise_mode="vel",
                                              meas_noise_sigma_list=[lv["velocity_noise"][job[2]]])
        return {"job": job, "successes": [bool(s) for s in res["None"]["successes"][0]]}
    if job[1] == "torque_noise":
        res = ben.check_unoise_robustness(repetitions=10, u_noise_sigma_list=[lv["torque_noise"][job[2]]])
        return {"job": job, "successes": [bool(s) for s in res["successes"][0]]}
    if job[1] == "torque_response":
        res = ben.check_uresponsiveness_robustness(u_responses=[lv["torque_response"][job[2]]])
        return {"job": job, "successes": [bool(s) for s in res["successes"]]}
    if job[1] == "delay":
        res = ben.check_delay_robustness(delay_mode="posvel", delays=[lv["delay"][job[2]]])
        return {"job": job, "successes": [bool(s) for s in res["successes"]]}
    res = ben.check_perturbation_robustness(repetitions=1, n_pert_per_joint=3, min_t_dist=1.0,
                                            sigma_minmax=[0.05, 0.1], amplitude_min_max=[0.5, 5.0])
    return {"job": job, "successes": [bool(s) for s in res["successes"]],
            "pulses": {"mu": np.asarray(res["mu_list"][0]).tolist(), "sigma": np.asarray(res["sigma_list"][0]).tolist(),
                       "amplitude": np.asarray(res["amplitudes_list"][0]).tolist()}}


def _run(args):
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):  # the benchmarker's progress counters
        return run_job(*args)


def done_jobs(path):
    if not os.path.exists(path):
        return {}
    found = {}
    with open(path) as f:
        for line in f:
            try:
                r = json.loads(line)
            except json.JSONDecodeError:  # a line cut short by a killed run: that job runs again
                continue
            found[json.dumps(r["job"])] = r
    return found


def assemble(entries, found, torque_limit):
    """Per entry: the results in DFKI's order and the scores of get_scores on them."""
    mpar = spong_plant(torque_limit)
    cards = {}
    for entry in entries:
        def get(*job):
            return found[json.dumps(list((entry,) + job))]

        missing = [j for j in jobs_of(entry) if json.dumps(list(j)) not in found]
        if missing:
            raise SystemExit(f"{entry}: {len(missing)} jobs not run yet (first: {missing[0]})")
        lv = levels(mpar)
        res = {"model_robustness": {p: {"successes": [get("model", p, i)["successes"][0] for i in range(N_LEVELS)],
                                        "model_par_list": lv[p].tolist()} for p in MODEL_PARAMETERS},
               "meas_noise_robustness": {"None": {"successes": [get("velocity_noise", i)["successes"]
                                                                for i in range(N_LEVELS)]}},
               "u_noise_robustness": {"successes": [get("torque_noise", i)["successes"] for i in range(N_LEVELS)]},
               "u_responsiveness_robustness": {"successes": [get("torque_response", i)["successes"][0]
                                                             for i in range(N_LEVELS)]},
               "delay_robustness": {"successes": [get("delay", i)["successes"][0] for i in range(N_LEVELS)]},
               "perturbation_robustness": {"successes": [get("perturbations", j)["successes"][0]
                                                         for j in range(N_PULSE_PROFILES)]}}
        with tempfile.TemporaryDirectory() as folder:
            with open(os.path.join(folder, "benchmark_results.pkl"), "wb") as f:
                pickle.dump(res, f)
            scores = get_scores(folder, "benchmark_results.pkl")
        perf = get("performance")["performance"]
        cards[entry] = {
            "performance": perf["unrounded"], "leaderboard_row": perf["row"], "robustness_scores": scores,
            "levels": {k: v.tolist() for k, v in lv.items()},
            "successes": {"model": {p: res["model_robustness"][p]["successes"] for p in MODEL_PARAMETERS},
                          "velocity_noise": res["meas_noise_robustness"]["None"]["successes"],
                          "torque_noise": res["u_noise_robustness"]["successes"],
                          "torque_response": res["u_responsiveness_robustness"]["successes"],
                          "delay": res["delay_robustness"]["successes"],
                          "perturbations": res["perturbation_robustness"]["successes"]},
            "pulses": [get("perturbations", j)["pulses"] for j in range(N_PULSE_PROFILES)],
            "performance_run": {k: perf[k] for k in ("T", "X", "U")}}
    return cards


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("entries", nargs="+", help="pfl:KPOS,KVEL,KEN or energy:KP,KD,KV")
    parser.add_argument("--out", required=True, help="folder of jobs.jsonl (and cards.json)")
    parser.add_argument("--torque-limit", type=float, default=500.0)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--assemble", action="store_true", help="write OUT/cards.json from OUT/jobs.jsonl")
    parser.add_argument("--limit", type=int, default=None, help="run at most this many of the missing jobs")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "jobs.jsonl")
    found = done_jobs(path)
    if args.assemble:
        with open(os.path.join(args.out, "cards.json"), "w") as f:
            json.dump({"dfki_commit": "1e8544e", "torque_limit": args.torque_limit,
                       "cards": assemble(args.entries, found, args.torque_limit)}, f)
        return
    todo = [j for e in args.entries for j in jobs_of(e) if json.dumps(list(j)) not in found]
    # the performance runs first (the symbolic plant: the slowest), then the criteria that do not draw, the
    # pulses, and the noise (ten runs a job) last
    order = ("performance", "model", "torque_response", "delay", "perturbations", "torque_noise", "velocity_noise")
    todo.sort(key=lambda j: order.index(j[1]))
    todo = todo[:args.limit]
    print(f"{len(todo)} jobs to run, {len(found)} done", flush=True)
    with multiprocessing.Pool(args.workers) as pool, open(path, "a") as f:
        for k, r in enumerate(pool.imap_unordered(_run, [(j, args.torque_limit) for j in todo], chunksize=1)):
            f.write(json.dumps(r) + "\n")
            f.flush()
            if k % 50 == 0:
                print(f"{k + 1}/{len(todo)}", flush=True)


if __name__ == "__main__":
    main()
