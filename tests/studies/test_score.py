"""Leaderboard scores (issue 5/7): the costs as the leaderboard's code computes them, the scores of a
setting that never swings up, and the same cards on the analytic engine, MJX and MuJoCo C."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control import leaderboard
from spong_mj.core.errors import InputError
from spong_mj.engines.simulation import DEFAULT_X0
from spong_mj.studies.scores import scoring


def leaderboard_costs(T, X, U, l1, l2):
    """double_pendulum analysis/leaderboard.py (v2), transcribed: X in its coordinates (q1 from the
    hanging position), U = (shoulder, elbow) torques, rows 0..N-1."""
    energy = sum(np.sum(np.abs(np.diff(X.T[j]) * U.T[j][:-1])) for j in (0, 1))
    delta_t = np.diff(T)
    tau_cost = np.einsum("ij, i, jk, ik", U[:-1], delta_t, np.eye(2), U[:-1])
    smoothness = np.std(np.diff(U.T[0])) + np.std(np.diff(U.T[1]))
    V = X.T[2:].T
    velocity_cost = np.einsum("ij, i, jk, ik", V[:-1], delta_t, np.eye(2), V[:-1])
    up = -l1 * np.cos(X[:, 0]) - l2 * np.cos(X[:, 0] + X[:, 1]) > 0.9 * (l1 + l2)
    time_index = len(T) - 1
    for i in range(len(up) - 2, 0, -1):
        if up[i]:
            time_index = i
        else:
            break
    swingup_time = T[time_index]
    return {"swingup_time": swingup_time, "energy": energy, "tau_cost": tau_cost, "tau_smoothness": smoothness,
            "velocity_cost": velocity_cost, "height_success": swingup_time < T[-1]}


@pytest.fixture(scope="module")
def spong_settings(model):
    return leaderboard.settings("spong", model.params.as_dict(), DEFAULT_X0)


@pytest.mark.slow
def test_costs_and_performance_score_are_the_leaderboards(model, spong_settings):
    st, p = spong_settings, model.params
    n = round(st.duration / st.dt)
    run = sm.simulate("energy", duration=n * st.dt, dt=st.dt, x0=st.x0, engine="analytic", feedback="zoh",
                      torque_limit=st.torque_limit)
    X = run.x[:n] + np.array([math.pi / 2, 0, 0, 0])  # the leaderboard's coordinates, its N recorded rows
    U = np.stack([np.zeros(n), run.tau[:n]], -1)
    want = leaderboard_costs(run.t[:n], X, U, p.l1, p.l2)
    spec = leaderboard.CostSpec(n_samples=n, dt=st.dt, l1=p.l1, l2=p.l2, height=0.9 * (p.l1 + p.l2))
    got = leaderboard.costs_of_trajectory(run.x, run.tau, spec)._asdict()
    assert want["height_success"] and got["height_success"]
    for k in leaderboard.COST_NAMES:
        assert got[k] == pytest.approx(want[k], rel=1e-9), k
    score = 1 - np.mean([np.tanh(np.pi * want[k] / st.normalize[k]) for k in leaderboard.COST_NAMES])
    assert leaderboard.performance_score(got, st.normalize) == pytest.approx(score, rel=1e-12)
    # the same costs folded into the batched rollout (float64)
    online = scoring.score_population("energy", criteria=(), dtype="float64")
    for k in leaderboard.COST_NAMES:
        assert online.costs[k][0] == pytest.approx(got[k], rel=1e-9), k
    assert online.performance[0] == pytest.approx(score, rel=1e-9) and 0.2 < score < 0.9


@pytest.mark.parametrize("joints", [1, 2])
def test_a_stored_runs_costs_are_the_sample_by_sample_folds_to_the_bit(joints):
    """costs_of_trajectory (arrays over the samples) gives the floats of observe_costs folded sample by sample
    (the rollouts' online tally), for runs of every length near n, torques of either sign and zero."""
    rng = np.random.default_rng(joints)
    for trial in range(12):
        n = int(rng.integers(3, 300))
        x = rng.normal(size=(n + 1 - trial % 3, 4)) * np.array([2.0, 2.0, 5.0, 5.0]) + np.array([np.pi / 2, 0, 0, 0])
        tau = rng.normal(size=(n + 1, 2) if joints == 2 else (n + 1,)) * (trial % 4 != 0)
        tau[rng.integers(0, n)] = -0.0
        spec = leaderboard.CostSpec(n_samples=n, dt=0.002, l1=1.0, l2=2.0, height=float(rng.uniform(-3.0, 3.0)))
        samples = [tuple(row) for row in tau] if joints == 2 else list(tau)
        tally = leaderboard.start_costs(x[0], leaderboard.actuated(samples[0]))
        for k, sample in enumerate(samples[:len(x)]):
            tally = leaderboard.observe_costs(tally, spec, np.int32(k), x[k], sample)
        folded, got = leaderboard.finish_costs(tally, spec)._asdict(), leaderboard.costs_of_trajectory(x, tau, spec)._asdict()
        for name, value in folded.items():
            assert np.asarray(got[name]).tobytes() == np.asarray(value).tobytes(), (trial, name)


def test_costs_over_both_joints_are_the_leaderboards_and_an_elbow_alone_is_the_same_to_the_bit():
    """The general definitions (a double pendulum's two motors): energy, torque cost and smoothness sum over
    both joints, as DFKI's code does; with the shoulder's torque zero they are the acrobot's, bit for bit."""
    rng = np.random.default_rng(3)
    n, dt, l1, l2 = 400, 0.002, 1.0, 2.0
    t = np.arange(n + 1) * dt
    x = np.stack([np.pi / 2 - 0.1 * np.cos(3 * t), 0.2 * np.sin(5 * t), 0.3 * np.sin(3 * t), np.cos(5 * t)], -1)
    u = rng.normal(0.0, 2.0, (n + 1, 2))
    spec = leaderboard.CostSpec(n_samples=n, dt=dt, l1=l1, l2=l2, height=0.9 * (l1 + l2))
    got = leaderboard.costs_of_trajectory(x, u, spec)._asdict()
    want = leaderboard_costs(t[:n], x[:n] + np.array([math.pi / 2, 0, 0, 0]), u[:n], l1, l2)
    for k in ("energy", "tau_cost", "tau_smoothness", "velocity_cost"):
        assert got[k] == pytest.approx(want[k], rel=1e-12), k
    elbow = leaderboard.costs_of_trajectory(x, u[:, 1], spec)._asdict()
    assert elbow["energy"] < got["energy"] and elbow["tau_smoothness"] < got["tau_smoothness"]  # the shoulder counts
    u[:, 0] = 0.0
    both = leaderboard.costs_of_trajectory(x, u, spec)._asdict()
    assert all(np.asarray(both[k]).tobytes() == np.asarray(elbow[k]).tobytes() for k in elbow), "elbow alone"


def test_the_profiles_scale_by_dynamic_similarity(model, spong_settings):
    lb = leaderboard.settings("leaderboard", model.params.as_dict(), (0, 0, 0, 0))
    assert (lb.dt, lb.duration, lb.torque_limit, lb.normalize) == (0.002, 10.0, 6.0, leaderboard.NORMALIZE)
    assert lb.x0 == (-math.pi / 2, 0.0, 0.0, 0.0)  # the leaderboard starts at the hanging rest
    st = spong_settings
    m, l, t = (2.0 / (0.5234602302310271 + 0.6255677234174437), 3.0 / 0.5, math.sqrt(3.0 / 9.8) / math.sqrt(0.5 / 9.81))
    assert st.torque_limit == pytest.approx(6.0 * m * l * l / t**2)
    assert st.normalize["swingup_time"] == pytest.approx(20.0 * t)
    assert st.normalize["tau_cost"] == pytest.approx(20.0 * (m * l * l / t**2) ** 2 * t)
    assert st.dt == 0.002 and st.duration == pytest.approx(10.0 * t, abs=st.dt)
    with pytest.raises(InputError, match="score profile 'drake' unknown"):
        leaderboard.settings("drake", model.params.as_dict(), (0, 0, 0, 0))


@pytest.mark.slow
def test_a_setting_that_never_swings_up_scores_zero():
    card = sm.score("userlaws:PASSIVE", profile="leaderboard")
    assert card.performance == 0.0 and card.robustness == 0.0 and not card.swung_up
    assert set(card.criteria) == set(scoring.CRITERIA) and all(v == 0.0 for v in card.criteria.values())
    assert len(card.level_success["model"]) == 210 and card.run["rollouts"] == 723


@pytest.mark.slow
def test_cards_agree_on_analytic_mjx_and_mujoco_c(model):
    criteria = ("torque_response", "delay", "perturbations")
    a = scoring.score_population("energy", criteria=criteria, dtype="float64")
    # the committed energy card (scores/, float64, all criteria): these three criteria alone reproduce it (a run
    # draws from its index in the card of every criterion), and the performance run to the last bits but for XLA's
    # vectorization of a batch of another size
    card = json.loads((Path(__file__).parents[2] / "scores" / "spong_energy_default.json").read_text())
    for name in criteria:
        assert np.asarray(a.criteria[name]["level_success"][0]).tolist() == card["level_success"][name], name
    assert 0 < card["criteria"]["perturbations"] < 1  # the draws matter: some pulse profiles pass, some fail
    for k in leaderboard.COST_NAMES:
        assert float(a.costs[k][0]) == pytest.approx(card["costs"][k], rel=1e-12), k
    mjx = scoring.score_population("energy", criteria=("delay",), engine="mjx", dtype="float64")
    assert np.array_equal(a.criteria["delay"]["level_success"], mjx.criteria["delay"]["level_success"])
    assert np.allclose([a.costs[k] for k in leaderboard.COST_NAMES], [mjx.costs[k] for k in leaderboard.COST_NAMES],
                       rtol=1e-9)
    assert 0 < a.robustness[0] < 1  # some levels pass, some fail
    p, st = a.plan, a.settings
    successes = {}
    for i in (5, 22 + 12, 22 + 21 + 3):  # torque response k = 0.48, delay 12 steps, pulse profile 3
        plant, dist = scoring.cell_run(p, i, model.params.as_dict())
        assert not plant
        run = sm.simulate("energy", duration=round(st.duration / st.dt) * st.dt, dt=st.dt, x0=st.x0,
                          engine="mujoco", feedback="zoh", torque_limit=a.torque_limit, disturbances=dist)
        spec = leaderboard.CostSpec(n_samples=len(run.t) - 1, dt=st.dt, l1=1.0, l2=2.0, height=2.7)
        successes[i] = bool(leaderboard.costs_of_trajectory(run.x, run.tau, spec).final_success)
    ok = {i: bool(scoring_cell_success(a, i)) for i in successes}
    assert successes == ok and len(set(ok.values())) == 2  # both verdicts occur among the three


@pytest.mark.slow
def test_groups_compiled_at_once_in_threads_score_as_one_after_another(without_compile_cache):
    """Three groups (the nominal run, torque response, delay) compiled on three threads; under a JAX
    context of the caller's thread, which the threads do not see, they leave the compiles to it."""
    import jax

    options = dict(criteria=("torque_response", "delay"), profile="leaderboard")
    gains = {"k1": [1.0, 2.0]}
    serial = scoring.score_population("energy", gains, compile_threads=1, **options)
    scorer = scoring.Scorer("energy", ("k1",), compile_threads=3, **options)
    with jax.default_matmul_precision("highest"), scorer.compiling(2) as compiled:
        for wait in compiled:
            wait()
    assert len(scorer.runners) == 3 and not any(runner.program for runner, _ in scorer.runners)
    threaded = scorer(gains)
    assert [runner.program for runner, _ in scorer.runners] == ["traced"] * 3
    assert np.asarray(threaded["robustness"]).tobytes() == np.asarray(serial.robustness).tobytes()
    for name, criterion in serial.criteria.items():
        assert np.array_equal(threaded["criteria"][name]["level_success"], criterion["level_success"])
    with pytest.raises(InputError, match="compile_threads must be a whole number >= 1"):
        scoring.Scorer("energy", ("k1",), compile_threads=0, **options)
    assert scoring.Scorer("energy", ("k1",), **options).compile_threads == 1  # the CPU's default
    assert [scoring.default_compile_threads(p, 5) for p in ("cpu", "gpu")] == [1, 5]


def scoring_cell_success(scores, i):
    p = scores.plan
    ci, li = p.criterion[i], p.level[i]
    return scores.criteria[p.criteria[ci]]["level_success"][0][li] > 0.5


@pytest.mark.slow
def test_score_cli_writes_cards_and_refuses_bad_input(tmp_path, command):
    out = tmp_path / "cards"
    proc = subprocess.run([sys.executable, "-m", "spong_mj.score", "--controller", "energy", "--k3", "40",
                           "--criteria", "torque_response", "--profile", "leaderboard", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "leaderboard v2" in proc.stdout and "torque_response [%]" in proc.stdout
    card = json.loads((out / "leaderboard_energy_k1_2_k2_2_k3_40.json").read_text())
    assert card["version"] == leaderboard.VERSION and card["gains"]["k3"] == 40.0
    assert sm.ScoreCard.from_dict(card).as_dict() == card
    assert (out / "leaderboard_energy_k1_2_k2_2_k3_40.png").stat().st_size > 10_000
    labelled = command("score", "--controller", "energy", "--k3", "40", "--criteria", "torque_response", "--profile",
                       "leaderboard", "--label", "my energy", "--out", out, cwd=tmp_path)
    assert labelled.returncode == 0, labelled.stderr
    mine = json.loads((out / "leaderboard_my_energy.json").read_text())  # the same card, under its label
    assert mine["label"] == "my energy" and mine["robustness"] == card["robustness"]
    for args, message in ((["--criteria", "bogus"], "criteria"), (["--kp", "3"], "give --controller too"),
                          (["--label", "x"], "--label names the --controller's card"),
                          (["--controller", "energy", "--label", " "], "a card's label must hold"),
                          (["--controller", "energy", "--kp", "3"], "kp")):
        proc = command("score", *args, "--out", out, cwd=tmp_path)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_score_map_equals_the_population_scores(tmp_path, command):
    from spong_mj.studies.scores.maps import score_map

    config = sm.sweep_config(controller="energy", k1=[1.0, 2.0, 3.0], k3=[30.0], engine="analytic")
    ds = score_map(config, score="robustness", profile="leaderboard", criteria=["torque_response"],
                   checkpoint=tmp_path / "m.partial", log=lambda line: None)
    want = scoring.score_population(sm.ControllerConfig("energy", k3=30.0), {"k1": [1.0, 2.0, 3.0]},
                            criteria=["torque_response"], profile="leaderboard")
    assert np.array_equal(ds["robustness"].values, want.robustness) and ds.attrs["score"] == "robustness"
    assert ds.attrs["axes"] == ["k1"] and ds.attrs["fixed_gains"] == {"k2": 2.0, "k3": 30.0}
    assert not (tmp_path / "m.partial").exists()  # the finished map leaves no checkpoint
    out = tmp_path / "m.npz"
    sm.save_map(ds, out)
    assert sm.open_map(out)["robustness"].values.tolist() == ds["robustness"].values.tolist()
    bad = command("sweep", "--controller", "energy", "--k1", "1:3:3", "--score", "robustness", "--duration", "5",
                  "--out", tmp_path / "b.npz")
    assert bad.returncode == 2 and "does not apply to a score map" in bad.stderr and "Traceback" not in bad.stderr


def test_card_names_keep_every_digit():
    from spong_mj.studies.scores.cards import card_stem

    a, b = card_stem("spong", "energy (k1 2, k2 2, k3 30.2)"), card_stem("spong", "energy (k1 2, k2 2, k3 30.7)")
    assert a == "spong_energy_k1_2_k2_2_k3_30.2" and a != b
    assert card_stem("spong", "paper Sigma1 (16, 8)") == "spong_paper_Sigma1_16_8"  # the committed cards' names


def test_card_files_never_collide_and_keep_other_configurations(tmp_path):
    """card_paths, before any work: one file per setting, an existing card of another configuration kept
    unless force, the same configuration written again."""
    from spong_mj.studies.scores.cards import card_digest, card_paths

    settings = [("energy (k3 30.2)", "energy", {"k3": 30.2}), ("energy (k3 30.7)", "energy", {"k3": 30.7})]
    paths = card_paths(settings, tmp_path, criteria=["delay"])
    assert len({p for p, _ in paths}) == 2 and all(p.name.endswith(".json") for p, _ in paths)
    assert card_digest("energy", {"k3": 30.2}, criteria=["delay"]) == paths[0][1] != paths[1][1]
    assert card_digest("energy", {"k3": 30.2}) != paths[0][1]  # all criteria: another card
    assert card_digest("energy", {"k3": 30.2, "k1": 2.0}, criteria=["delay"]) == paths[0][1]  # k1's default
    paths[0][0].write_text(json.dumps({"run": {"config_sha256": paths[0][1]}}))
    assert card_paths(settings, tmp_path, criteria=["delay"]) == paths  # the same configuration: written again
    with pytest.raises(InputError, match="holds a score card of another configuration: choose another out, or"
                                         " give force=True"):
        card_paths(settings, tmp_path, criteria=["delay"], seed=1)
    assert card_paths(settings, tmp_path, criteria=["delay"], seed=1, force=True)[0][0] == paths[0][0]
    paths[1][0].write_text("{}")  # a card written before cards recorded their configuration
    with pytest.raises(InputError, match="another configuration"):
        card_paths(settings, tmp_path, criteria=["delay"])
    with pytest.raises(InputError, match="two settings would write"):
        card_paths([settings[0], settings[0]], tmp_path / "new", criteria=["delay"])


@pytest.mark.parametrize("criteria, message", [
    ("", "--criteria '' names no criterion"),
    ("model,,delay", "--criteria 'model,,delay' has an empty item"),
    ("delay,delay", "names delay twice"),
    ("bogus", "unknown criterion 'bogus'"),
])
def test_score_criteria_lists_are_checked(criteria, message, tmp_path, capsys):
    from spong_mj.cli import run
    from spong_mj.cli.score import main

    assert run("spong_mj.score", main, ["--criteria", criteria, "--out", str(tmp_path / "cards")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not (tmp_path / "cards").exists()


def test_score_refuses_to_overwrite_another_configuration_before_the_work(tmp_path, capsys):
    from spong_mj.cli import run
    from spong_mj.cli.score import main

    out = tmp_path / "cards"
    out.mkdir()
    card = out / "spong_energy_k1_2_k2_2_k3_30.2.json"
    card.write_text("{}")
    args = ["--controller", "energy", "--k3", "30.2", "--out", str(out)]
    assert run("spong_mj.score", main, args) == 2
    assert "holds a score card of another configuration" in capsys.readouterr().err and card.read_text() == "{}"


def test_a_run_draws_the_same_whatever_criteria_are_scored_beside_it():
    """A run's seed comes from its index in the plan of every criterion: a subset of the criteria, in any order,
    gives each run the seed the whole card gives it (the runs of each criterion as CRITERION_RUNS counts them)."""
    import spong_mj.control.leaderboard as lb

    st = lb.settings("spong", sm.load_model().params.as_dict(), (-np.pi / 2 + 0.1, 0.0, 0.0, 0.0))
    params = sm.load_model().params.as_dict()
    whole = scoring.plan(st, params, seed=7)
    assert whole.n_cells == 1 + sum(scoring.CRITERION_RUNS.values()) == 723
    seeds = {c: whole.inputs["seed"][whole.criterion == i] for i, c in enumerate(whole.criteria)}
    assert all(len(seeds[c]) == n for c, n in scoring.CRITERION_RUNS.items())
    some = scoring.plan(st, params, criteria=("perturbations", "delay"), seed=7)
    for i, c in enumerate(some.criteria):
        np.testing.assert_array_equal(some.inputs["seed"][some.criterion == i], seeds[c])
    assert some.inputs["seed"][0] == whole.inputs["seed"][0]  # the performance run
