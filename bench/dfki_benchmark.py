"""DFKI's own leaderboard numbers for its controllers on Spong's plant, beside the package's cards (issue 3/5, item 2).

DFKI's side, `bench/dfki_benchmark_side.py`, runs DFKI's code (double_pendulum 1e8544e) in an environment of its
own (set up as `bench/dfki_laws.py` says) and leaves its results in DIR (jobs.jsonl, then cards.json):

    python bench/dfki_benchmark_side.py --out DIR --workers N pfl:44,9,0 pfl:16,8,0 energy:61.2,35.8,66.3
    python bench/dfki_benchmark_side.py --out DIR --assemble pfl:44,9,0 pfl:16,8,0 energy:61.2,35.8,66.3

(with DFKI's Python).  This script then scores the same controllers with the package (`dfki_pfl`, `dfki_energy`:
their LQR is DFKI's, Q = I, R = 0.01; profile 'leaderboard', torque limit 500 N m, float64 on the analytic engine),
replays DFKI's 50 drawn pulse profiles through `simulate` (`Pulses(profile=...)`), and writes what both gave:

    python bench/dfki_benchmark.py --dfki DIR [--out bench/results/dfki_benchmark.json]

`tests/studies/test_dfki_benchmark.py` holds the package to the DFKI numbers of that file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from spong_mj.studies.scores.plan import MODEL_PARAMETERS  # DFKI's order, the card's

TORQUE_LIMIT = 500.0
LAWS = {"pfl": ("dfki_pfl", ("k1", "k2", "k3")), "energy": ("dfki_energy", ("kp", "kd", "kv"))}
COSTS = {"swingup_time": "Swingup Time [s]", "energy": "Energy [J]", "tau_cost": "Torque Cost[N²m²]",
         "tau_smoothness": "Torque Smoothness [Nm]", "velocity_cost": "Velocity Cost [m²/s²]"}
SCORES = {"model": "model", "velocity_noise": "measurement_noise", "torque_noise": "u_noise",
          "torque_response": "u_responsiveness", "delay": "delay", "perturbations": "perturbation"}


def setting(entry: str) -> tuple[str, str, dict]:
    """(label, law, gains) of a DFKI side's entry 'pfl:44,9,0'."""
    kind, numbers = entry.split(":")
    law, names = LAWS[kind]
    return entry, law, dict(zip(names, (float(v) for v in numbers.split(","))))


def dfki_summary(card: dict) -> dict:
    """What DFKI's code gave for one entry, in the package's names (the pulses kept for the replay)."""
    s = card["successes"]
    return {
        "performance": card["performance"]["RealAI Score"],
        "swung_up": bool(card["performance"]["Swingup Success"]),
        "costs": {k: card["performance"][v] for k, v in COSTS.items()},
        "criteria": {k: card["robustness_scores"][v] for k, v in SCORES.items()},
        "model_successes": {p: [bool(v) for v in s["model"][p]] for p in MODEL_PARAMETERS},
        "model_counts": {p: int(sum(s["model"][p])) for p in MODEL_PARAMETERS},
        "noise_passes": {k: [int(sum(level)) for level in s[k]] for k in ("velocity_noise", "torque_noise")},
        "torque_response": [bool(v) for v in s["torque_response"]],
        "delay": [bool(v) for v in s["delay"]],
        "perturbations": [bool(v) for v in s["perturbations"]],
        "pulses": card["pulses"],
    }


def dfki_lagged_samples(dt: float = 0.002, n: int = 5000) -> tuple[int, int]:
    """The first and last step k at which DFKI's simulator applies the previous sample of its perturbation
    array: it indexes it by int(t / dt) of a time accumulated as t += dt (simulation.py, get_real_applied_u),
    which falls just below k dt from k = 1007 to 4985 at dt = 2 ms (every step between)."""
    t, lagged = 0.0, []
    for k in range(n):
        if int(t / dt) != k:
            lagged.append(k)
        t += dt
    assert lagged == list(range(lagged[0], lagged[-1] + 1))  # one stretch
    return lagged[0], lagged[-1]


def replay_pulses(law: str, gains: dict, pulses: list[dict], *, timing: str = "dfki") -> list[bool]:
    """Each DFKI pulse profile through the package's loop (the leaderboard profile's run, the elbow's pulses
    acting): whether the final state is in the leaderboard's box.  timing 'exact': the pulses at their times
    (as the package's drawn pulses act); 'dfki': as DFKI's simulator applies them, one step late within
    `dfki_lagged_samples`: each centre in that stretch moved by dt (exact for a pulse far from the stretch's
    ends; `timing_error` says how far from exact where one is near)."""
    import spong_mj as sm
    from spong_mj.control import leaderboard
    from spong_mj.control.disturbances import Disturbances, Pulses

    st = leaderboard.settings("leaderboard", {}, (0.0, 0.0, 0.0, 0.0))  # the profile's run (no scaling)
    level, _ = leaderboard.SUPERVISORS["leaderboard"]  # released at the capture level: DFKI's switch
    dt = st.dt
    first, last = (k * dt for k in dfki_lagged_samples(dt, round(st.duration / dt)))
    out = []
    for p in pulses:
        profile = []
        for j in range(2):
            for mu, sigma, a in zip(p["mu"][j], p["sigma"][j], p["amplitude"][j]):
                if timing == "dfki":
                    mu = mu + dt if first < mu < last else mu
                profile.append((mu, sigma, a, j))
        run = sm.simulate(law, duration=st.duration, dt=dt, x0=st.x0, engine="analytic", capture=f"{level:g}",
                          release=level, torque_limit=TORQUE_LIMIT, feedback="zoh",
                          disturbances=Disturbances(pulses=Pulses(joints=(1,), profile=tuple(profile))), **gains)
        out.append(bool(leaderboard.in_final_box(np.asarray(run.x)[-1])))
    return out


def timing_error(pulses: dict, dt: float = 0.002, n: int = 5000) -> float:
    """The largest difference [N m] over the run's steps between the elbow's pulse torque as DFKI's simulator
    applies it (the previous sample within `dfki_lagged_samples`) and the 'dfki' replay's (shifted centres)."""
    first, last = dfki_lagged_samples(dt, n)
    k = np.arange(n)
    dfki_t = np.where((k >= first) & (k <= last), k - 1, k) * dt
    theirs, ours = np.zeros(n), np.zeros(n)
    for mu, sigma, a in zip(pulses["mu"][1], pulses["sigma"][1], pulses["amplitude"][1]):
        theirs += a * np.exp(-((dfki_t - mu) ** 2) / (2 * sigma**2))
        mu = mu + dt if first * dt < mu < last * dt else mu
        ours += a * np.exp(-((k * dt - mu) ** 2) / (2 * sigma**2))
    return float(np.abs(theirs - ours).max())


def package_cards(settings, criteria=None):
    """The package's cards of (label, law, gains) settings as DFKI's were scored (all criteria by default)."""
    import spong_mj as sm

    return sm.score_cards(settings, profile="leaderboard", torque_limit=TORQUE_LIMIT, dtype="float64",
                          engine="analytic", criteria=criteria)


def compare(dfki: dict, card) -> dict:
    """The package's card beside DFKI's numbers: relative differences, equal lists, counts."""
    n = len(MODEL_PARAMETERS)
    model = np.asarray(card.level_success["model"], dtype=bool).reshape(n, -1)
    ours_model = {p: model[k].tolist() for k, p in enumerate(MODEL_PARAMETERS)}
    def relative(ours, theirs):  # absolute where DFKI's is 0
        return abs(ours - theirs) / abs(theirs) if theirs else abs(ours)

    return {
        "performance": card.performance, "costs": card.costs, "criteria": card.criteria,
        "performance_relative_difference": relative(card.performance, dfki["performance"]),
        "costs_relative_difference": {k: relative(card.costs[k], v) for k, v in dfki["costs"].items()},
        "model_counts": {p: int(sum(v)) for p, v in ours_model.items()},
        "model_equal": ours_model == dfki["model_successes"],
        "model_differing_runs": [[p, i] for p in MODEL_PARAMETERS for i, (a, b) in
                                 enumerate(zip(ours_model[p], dfki["model_successes"][p])) if a != b],
        "torque_response_equal": [bool(v) for v in card.level_success["torque_response"]] == dfki["torque_response"],
        "delay_equal": [bool(v) for v in card.level_success["delay"]] == dfki["delay"],
        "noise_pass_fraction": {k: [float(v) for v in card.level_success[k]] for k in ("velocity_noise", "torque_noise")},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dfki", required=True, help="DFKI side's folder (its cards.json)")
    parser.add_argument("--out", default=None, help="JSON of the figures (default: print only)")
    args = parser.parse_args()
    raw = json.loads((Path(args.dfki) / "cards.json").read_text())
    entries = list(raw["cards"])
    settings = [setting(e) for e in entries]
    cards = dict(zip(entries, package_cards(settings)))
    rows = {}
    for (label, law, gains), entry in zip(settings, entries):
        dfki = dfki_summary(raw["cards"][entry])
        ours = compare(dfki, cards[entry])
        replay = replay_pulses(law, gains, dfki["pulses"])
        exact = replay_pulses(law, gains, dfki["pulses"], timing="exact")
        ours["pulses_replayed"] = replay
        ours["pulses_replayed_equal"] = replay == dfki["perturbations"]
        ours["pulses_replayed_exact_timing"] = exact
        ours["pulses_timing_error_N_m"] = max(timing_error(p) for p in dfki["pulses"])
        rows[entry] = {"law": law, "gains": gains, "dfki": dfki, "package": ours}
        print(f"{entry} ({law}): performance DFKI {dfki['performance']:.12g}, package {ours['performance']:.12g}"
              f" (largest relative difference of the score and costs"
              f" {max([ours['performance_relative_difference'], *ours['costs_relative_difference'].values()]):.2g})")
        for k in SCORES:
            print(f"  {k:16s} DFKI {dfki['criteria'][k]:.4f}  package {ours['criteria'][k]:.4f}")
        print(f"  model per parameter equal: {ours['model_equal']}; torque response equal: {ours['torque_response_equal']};"
              f" delay equal: {ours['delay_equal']}; DFKI's pulse profiles replayed as DFKI times them: "
              f"{sum(a == b for a, b in zip(replay, dfki['perturbations']))}/{len(replay)} verdicts equal, at their"
              f" times: {sum(a == b for a, b in zip(exact, dfki['perturbations']))}/{len(exact)} (the replay's pulses"
              f" within {ours['pulses_timing_error_N_m']:.2g} N m of DFKI's at every step)")
    if args.out:
        Path(args.out).write_text(json.dumps({"dfki_commit": raw["dfki_commit"], "torque_limit": TORQUE_LIMIT,
                                              "command": "bench/dfki_benchmark.py", "entries": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
