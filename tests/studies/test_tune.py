"""Gain tuning (spong_mj.tune): CMA-ES against a dense map, reproducibility, resume, refusals, the CLI.

Cheap by design: Sigma1 on the analytic engine, float32, 3-6 s rollouts, populations of 4-8.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.core.errors import InputError
from spong_mj.studies.tuning.config import search_space, tune_config
from spong_mj.studies.tuning.search import random_search, tune

# Sigma1 on the nominal plant, time to capture (uncaptured = 6 s): a small objective with a known optimum
SMALL = dict(objective="time", vary=(), ranges={"kp": (10.0, 48.0), "kd": (2.0, 14.0)}, duration=6.0,
             dtype="float32")
FAST = dict(objective="time", vary=(), ranges={"kp": (30.0, 48.0), "kd": (6.0, 12.0)}, duration=3.0,
            population=4, dtype="float32")


@pytest.fixture(scope="module")
def dense_map():
    """The same objective computed independently: an 8 x 8 gain map (spong_mj.gain_map), same engine."""
    return sm.gain_map("pfl1", kp=np.linspace(10, 48, 8), kd=np.linspace(2, 14, 8), duration=6.0,
                       engine="analytic", dtype="float32")


@pytest.mark.slow
def test_tune_beats_the_best_cell_of_a_dense_map(dense_map, tmp_path):
    """At the map's budget (64 settings: its cells), CMA-ES (seed 0, population 8) reaches at least its best
    cell (docs/tuning.md: of ten seeds at population 16, 9 do; random search, 10)."""
    times = np.where(dense_map["captured"].values, dense_map["t_capture"].values, 6.0)
    best_cell = float(times.min())
    assert best_cell < 6.0  # the map captures somewhere: the test is not trivial
    map_path = sm.save_map(dense_map, tmp_path / "map.npz")
    result = tune("pfl1", **SMALL, population=8, max_evaluations=64, verify=False, out=tmp_path / "run",
                  map_path=map_path)
    assert result.evaluations == dense_map["captured"].size == 64 and result.value <= best_cell
    assert 10 <= result.gains["kp"] <= 48 and 2 <= result.gains["kd"] <= 14
    # the winner's figure is its objective: re-simulated on MuJoCo C (float64) it captures then, to a step or two
    traj = sm.simulate("pfl1", **result.gains, duration=6.0)
    assert traj.captured and float(traj.verdict.t_capture) == pytest.approx(result.value, abs=2.5e-3)
    saved = json.loads((tmp_path / "run" / "result.json").read_text())
    assert saved["gains"] == result.gains and saved["value"] == result.value and saved["evaluations"] == 64
    history = json.loads((tmp_path / "run" / "history.json").read_text())["history"]
    assert [r["best_so_far"] for r in history] == sorted((r["best_so_far"] for r in history), reverse=True)
    assert history[-1]["best_so_far"] == result.value
    assert (tmp_path / "run" / "convergence.png").stat().st_size > 0
    assert (tmp_path / "run" / "population.png").stat().st_size > 0


@pytest.mark.slow
def test_random_search_at_equal_evaluations():
    result = random_search("pfl1", **FAST, evaluations=10, seed=3)
    assert result.method == "random" and result.evaluations == 10 and len(result.history) == 3  # 4 + 4 + 2
    values = [v for r in result.history for v in r["value"]]
    assert result.value == min(values) and len(values) == 10
    assert result.history[-1]["best_so_far"] == result.value


@pytest.mark.slow
def test_seeded_runs_repeat_and_a_resumed_run_equals_an_uninterrupted_one(tmp_path):
    whole = tune("pfl1", **FAST, max_evaluations=24, seed=7, verify=False, out=tmp_path / "whole")
    again = tune("pfl1", **FAST, max_evaluations=24, seed=7, verify=False)
    assert again.history == whole.history and again.gains == whole.gains and again.value == whole.value
    # interrupted after two generations (the checkpoint holds them), then the same command again
    first = tune("pfl1", **FAST, max_evaluations=24, seed=7, verify=False, out=tmp_path / "cut", max_generations=2)
    assert first.stop == "generations" and first.evaluations == 8
    resumed = tune("pfl1", **FAST, max_evaluations=24, seed=7, verify=False, out=tmp_path / "cut")
    assert resumed.history == whole.history and resumed.gains == whole.gains and resumed.stop == "budget"
    assert (tmp_path / "cut" / "history.json").read_text() == (tmp_path / "whole" / "history.json").read_text()
    # another configuration in that folder is refused, then replaced with force
    with pytest.raises(InputError, match="different configuration.*force=True"):
        tune("pfl1", **FAST, max_evaluations=8, seed=9, verify=False, out=tmp_path / "cut")
    other = tune("pfl1", **FAST, max_evaluations=8, seed=9, verify=False, out=tmp_path / "cut", force=True)
    assert other.evaluations == 8 and other.history[0]["gains"] != whole.history[0]["gains"]


@pytest.mark.slow
def test_restarts_double_the_population(tmp_path):
    result = tune("pfl1", **{**FAST, "patience": 1}, max_evaluations=28, max_restarts=1, verify=False)
    sizes = [(r["restart"], r["population"]) for r in result.history]
    assert sizes[0] == (0, 4) and (1, 8) in sizes and result.runs == 2
    assert sum(p for _, p in sizes) == result.evaluations <= 28


@pytest.mark.slow
def test_constraints():
    """Same seed, so the same first generation: what each constraint changes, candidate by candidate."""
    base = dict(SMALL, population=8, seed=1, verify=False, max_evaluations=8)
    free = tune("pfl1", **base).history[0]
    assert any(v < 6.0 for v in free["value"]) and any(v == 6.0 for v in free["value"])
    # max_time: a capture after it counts as none (the run's duration); min_capture_rate: a candidate
    # below it ranks after every one that meets it
    strict = tune("pfl1", **base, max_time=1.7, min_capture_rate=1.0).history[0]
    assert strict["gains"] == free["gains"]
    assert strict["value"] == [v if v <= 1.7 else 6.0 for v in free["value"]]
    assert [loss > 1e6 for loss in strict["loss"]] == [v == 6.0 for v in strict["value"]]
    assert strict["best"] == min(strict["value"])
    # the torque limit is the physics': the same gains behave differently, and no capture exceeds it
    limited = tune("pfl1", **base, torque_limit=100.0)
    assert limited.history[0]["gains"] == free["gains"] and limited.history[0]["value"] != free["value"]
    assert not limited.peak_torque > 100.0


@pytest.mark.parametrize("options, message", [
    ({"ranges": {"kp": (-1.0, 10.0)}}, r"--range kp=-1:10: -1 is outside the law's range for kp \(> 0\)"),
    ({"ranges": {"kp": (10.0, 5.0)}}, "--range kp=10:5: LO must be below HI"),
    ({"ranges": {"kp": (1.0, math.inf)}}, "LO and HI must be finite"),
    ({"ranges": {"alpha": (0.1, 1.0)}}, "--range alpha: not a gain of pfl1"),
    ({"ranges": {"kd": (1.0, 2.0)}, "fixed": {"kd": 6.0}}, "kd is fixed at 6.0"),
    ({"fixed": {"kp": 40.0, "kd": 8.0}}, "nothing to tune"),
    ({"objective": "speed"}, "objective 'speed': allowed capture_rate, time, performance, robustness"),
    ({"max_time": 0.0}, "^max_time must be > 0"),
    ({"max_time": 1e-4}, "shorter than one step"),
    ({"min_capture_rate": 1.5}, r"^min_capture_rate must lie in \[0, 1\]"),
    ({"torque_limit": 0.0}, "must be > 0"),
    ({"duration": 1.0}, "^window 2 s is longer than the run"),
    ({"population": 2}, "^population must be a whole number >= 4"),
    ({"vary": (("m9", 10.0, 3),)}, "^vary m9"),
])
def test_bad_input_is_refused_with_one_line(options, message):
    with pytest.raises(InputError, match=message) as info:
        tune_config("pfl1", **options)
    assert "\n" not in str(info.value)


def test_search_space_scales():
    pfl2 = search_space(sm.PFL2)  # unbounded declared ranges: a decade either side of the default, log-scaled
    assert [d.name for d in pfl2] == ["kp", "kd", "alpha"] and all(d.log for d in pfl2)
    assert [v for d in pfl2 for v in (d.lo, d.hi)] == pytest.approx([10.0, 1000.0, 0.6, 60.0, 0.052, 5.2])
    own = sm.Law(name="own", torque=lambda M, b, x, g, nominal: 0.0 * x[..., 0],
                 gains=(sm.Gain("a", 0.5, hi=1.0), sm.Gain("b", 3.0), sm.Gain("c", 0.0, lo=-1.0, hi=1.0, closed_lo=True)))
    a, b, c = search_space(own)  # (0, 1] approached to 0.1 % of the range, linear; (0, inf) a decade each way, log
    assert (a.lo, a.hi, a.log) == (pytest.approx(1e-3), 1.0, False) and (b.lo, b.hi, b.log) == (0.3, 30.0, True)
    assert (c.lo, c.hi, c.log) == (-1.0, 1.0, False)
    with pytest.raises(InputError, match="give --range"):
        search_space(sm.Law(name="zero", torque=own.torque, gains=(sm.Gain("z", 0.0, closed_lo=True),)))
    kp = search_space(sm.PFL1, {"kp": (10.0, 48.0)}, {"kd": 8.0})
    assert len(kp) == 1 and not kp[0].log
    assert kp[0].value(kp[0].unit(23.5)) == pytest.approx(23.5)
    with pytest.raises(InputError, match=r"^max_evaluations must be a whole number >= 4 \(one generation of the first population\), got 3$"):
        tune("pfl1", **FAST, max_evaluations=3)


@pytest.mark.slow
def test_map_must_match_the_tuned_gains(dense_map, tmp_path):
    path = sm.save_map(dense_map, tmp_path / "m.npz")
    with pytest.raises(InputError, match="maps pfl1 over kp x kd; the tuner varies pfl2 over kp x alpha"):
        tune("pfl2", fixed={"kd": 6.0}, map_path=path)


@pytest.mark.slow
def test_cli_score_objective_with_a_capture_constraint_and_verification(tmp_path, capsys, monkeypatch):
    """The command line end to end: the robustness score (one criterion, 21 levels) as the objective, the
    nominal plant's capture as a hard constraint, the winner re-run on MuJoCo C and MJX."""
    from spong_mj.cli import run
    from spong_mj.cli.tune import main

    monkeypatch.setenv("SPONG_MJ_HOST_DEVICES", "off")
    out = tmp_path / "cli"
    args = ["--controller", "energy", "--objective", "robustness", "--criteria", "torque_response", "--nominal",
            "--min-capture-rate", "1", "--range", "k1=1.5:2.5", "--range", "k2=1.5:2.5", "--range", "k3=25:35",
            "--population", "4", "--max-evaluations", "4", "--out", str(out), "--no-compile-cache"]
    assert run("spong_mj.tune", main, args) == 0
    text = capsys.readouterr().out
    assert "4 gain settings evaluated in 1 generations of 1 CMA-ES run" in text and "verification of the winner" in text
    saved = json.loads((out / "result.json").read_text())
    assert saved["config"]["objective"] == "robustness" and saved["feasible"] and saved["capture_rate"] == 1.0
    assert 0 <= saved["value"] <= 1 and saved["value"] * 21 == pytest.approx(round(saved["value"] * 21))
    assert set(saved["gains"]) == {"k1", "k2", "k3"} and 25 <= saved["gains"]["k3"] <= 35
    for engine in ("mujoco", "mjx"):  # captured by the tuning engine, MuJoCo C and MJX alike
        assert saved["verification"][engine]["captured"] == [True]
        assert saved["verification"][engine]["agree_with_tuning"] == 1
    assert (out / "convergence.png").exists() and not (out / "population.png").exists()  # three gains: no plane


@pytest.mark.parametrize("args, message", [
    (["--range", "kp=0:10"], "0 is outside the law's range for kp"),
    (["--range", "kp"], "--range expects NAME=LO:HI"),
    (["--objective", "speed"], "invalid choice: 'speed'"),
    (["--max-time", "-1"], "must be a number > 0 (inf for none)"),
    (["--min-capture-rate", "2"], "--min-capture-rate must lie in"),
    (["--controller", "lqr"], "lqr has no gains to tune"),
    (["--criteria", "model", "--objective", "time"], "--criteria chooses the robustness score's criteria"),
])
def test_cli_refuses_bad_input_in_one_line(args, message, tmp_path, capsys, monkeypatch):
    from spong_mj.cli import run
    from spong_mj.cli.tune import main

    monkeypatch.setenv("SPONG_MJ_HOST_DEVICES", "off")
    try:
        code = run("spong_mj.tune", main, [*args, "--out", str(tmp_path / "bad")])
    except SystemExit as exc:  # argparse's own refusals (spong_mj.cli.Parser: one line, status 2)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.slow
def test_cli_exits_1_when_no_setting_meets_the_capture_constraint(tmp_path, capsys, monkeypatch):
    from spong_mj.cli import run
    from spong_mj.cli.tune import main

    monkeypatch.setenv("SPONG_MJ_HOST_DEVICES", "off")
    out = tmp_path / "infeasible"
    args = ["--controller", "pfl1", "--nominal", "--min-capture-rate", "1", "--max-time", "1", "--duration", "3",
            "--population", "4",
            "--max-evaluations", "4", "--no-verify", "--quiet", "--out", str(out), "--no-compile-cache"]
    assert run("spong_mj.tune", main, args) == 1  # seed 0: none of its four settings captures within 1 s
    assert "NO evaluated setting captured at least 100 % of the plants" in capsys.readouterr().out
    saved = json.loads((out / "result.json").read_text())
    assert not saved["feasible"] and saved["capture_rate"] == 0.0


def _readme_tune_commands() -> list[list[str]]:
    """The `python -m spong_mj.tune ...` lines of the docs' code blocks (docs/tuning.md, where the README's
    tune examples moved), as argument lists."""
    import shlex
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "tuning.md").read_text()
    lines = [line.split("#")[0].strip() for line in text.splitlines()]
    return [shlex.split(line)[3:] for line in lines if line.startswith("python -m spong_mj.tune ")]


def test_the_readme_has_tune_examples_with_fixed_gains():
    commands = _readme_tune_commands()
    assert len(commands) >= 5 and any("--kd" in args for args in commands)


@pytest.mark.slow
@pytest.mark.parametrize("args", _readme_tune_commands(), ids=lambda args: " ".join(args))
def test_every_readme_tune_example_runs_to_the_end(args, tmp_path, capsys, monkeypatch):
    """Each README example, on a small budget (4 settings of 2-3 s rollouts), through the summary it prints;
    a fixed gain (`--kd 6`) is held in the result and, with the winner's verification, in its controller."""
    from spong_mj.cli import run
    from spong_mj.cli.tune import main

    monkeypatch.setenv("SPONG_MJ_HOST_DEVICES", "off")
    monkeypatch.chdir(Path(__file__).parents[2])  # the examples name files of the repository (--map sweeps/...)
    fixed = "--kd" in args
    # 2 s rollouts, or as long as the example's --max-time (a longer one is refused: no capture could come after it)
    duration = max([2.0, *(float(args[i + 1]) for i, a in enumerate(args) if a == "--max-time")])
    small = ["--population", "4", "--max-evaluations", "4", "--duration", f"{duration:g}", "--out", str(tmp_path / "run"),
             "--no-compile-cache", "--quiet", *([] if fixed else ["--no-verify"])]
    assert run("spong_mj.tune", main, [*args, *small]) in (0, 1)
    out, err = capsys.readouterr()
    assert "gain settings evaluated" in out and "Traceback" not in err
    saved = json.loads((tmp_path / "run" / "result.json").read_text())
    if fixed:
        assert saved["gains"]["kd"] == 6.0 and "verification of the winner" in out
        assert "kd = 6," in out.splitlines()[0]


@pytest.mark.slow
def test_tune_reports_the_verification_and_a_resume(tmp_path, monkeypatch):
    """log(text) says what the winner's verification does and what a resumed run kept."""
    monkeypatch.setenv("SPONG_MJ_HOST_DEVICES", "off")
    options = dict(fixed={"kd": 8.0}, vary=(), duration=2.0, population=4, max_evaluations=4, out=tmp_path / "t")
    first: list[str] = []
    tune("pfl1", log=first.append, **options)
    assert first == ["tuning pfl1 over kp (capture_rate; CMA-ES, population 4, up to 4 evaluations of 2 s runs on"
                     " analytic): the first generation compiles its batch first (seconds to a minute) ...",
                     "verifying the winner on MuJoCo C (float64): plant 1 of 1",
                     "verifying the winner on MJX (float64): one batch of 1 plant(s), compiling first"]
    again: list[str] = []
    tune("pfl1", log=again.append, **options)  # the cached verification is not run again
    assert again == [f"resuming in {tmp_path / 't'}: 1 generation(s), 4 gain settings evaluated, kept"]


def test_unknown_score_profile_is_refused():
    with pytest.raises(InputError, match="profile 'foo': allowed leaderboard, spong"):
        tune_config("pfl1", profile="foo")
