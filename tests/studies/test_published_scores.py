"""The published leaderboard re-scored: the performance costs and score of three published acrobot runs
(tests/data/leaderboard_simulation_v2, see its README) computed with the package's definitions equal the
leaderboard's `scores.csv` to 1e-9.  The published scores follow the code's tanh(pi c / n); the leaderboard
page's formula, tanh(c / n), gives other numbers (checked)."""

import csv
import gzip
from pathlib import Path

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control import leaderboard
from spong_mj.core.errors import InputError
from spong_mj.studies.scores.published import score_trajectory_csv

DATA = Path(__file__).parents[1] / "data" / "leaderboard_simulation_v2"
ENTRIES = sorted(p.name for p in DATA.iterdir() if p.is_dir())
# scores.csv's columns and the package's names
PUBLISHED = {"Swingup Time [s]": "swingup_time", "Energy [J]": "energy", "Torque Cost[N²m²]": "tau_cost",
             "Torque Smoothness [Nm]": "tau_smoothness", "Velocity Cost [m²/s²]": "velocity_cost",
             "RealAI Score": "performance"}


def _published(entry: str) -> dict[str, float]:
    with open(DATA / entry / "scores.csv", encoding="utf-8") as f:
        return {k: float(v) for k, v in next(csv.DictReader(f)).items()}


def test_the_fixture_holds_three_entries():
    assert ENTRIES == ["evolsac", "ilqr_riccati_lqr", "mcpilco"]


@pytest.mark.parametrize("entry", ENTRIES)
def test_a_published_run_scores_what_the_leaderboard_published(entry):
    published, ours = _published(entry), sm.score_trajectory_csv(DATA / entry / "sim_swingup.csv.gz")
    assert ours.swingup_success == (published["Swingup Success"] == 1.0)
    assert (ours.n_samples, ours.dt) == (5000, 0.002)
    for column, name in PUBLISHED.items():
        assert getattr(ours, name) == pytest.approx(published[column], rel=1e-9, abs=0), (column, entry)


def test_the_published_scores_are_the_code_s_formula_not_the_page_s():
    """1 - 1/5 sum tanh(c / n) (the leaderboard page) misses every published score by more than 0.01."""
    for entry in ENTRIES:
        ours = score_trajectory_csv(DATA / entry / "sim_swingup.csv.gz")
        page = 1 - np.mean([np.tanh(getattr(ours, k) / n) for k, n in leaderboard.NORMALIZE.items()])
        assert abs(page - _published(entry)["RealAI Score"]) > 0.01


def test_a_file_that_is_not_a_leaderboard_run_is_refused_in_one_line(tmp_path):
    rows = gzip.open(DATA / "evolsac" / "sim_swingup.csv.gz", "rt").read().splitlines()
    cases = {
        "columns.csv": ["t,q1,q2", "0,0,0"],
        "short.csv": rows[:3],
        "uneven.csv": [rows[0], rows[1], rows[2], rows[4]],
        "shoulder.csv": [rows[0], *rows[1:3], rows[3].rsplit(",", 2)[0] + ",1.0," + rows[3].rsplit(",", 1)[1]],
        "text.csv": [rows[0], "a,b,c,d,e,f,g"] * 2,
    }
    messages = {"columns.csv": "columns 't,q1,q2'", "short.csv": "at least three rows",
                "uneven.csv": "evenly spaced", "shoulder.csv": "shoulder torque", "text.csv": "not a table of numbers"}
    for name, lines in cases.items():
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=messages[name]) as info:
            score_trajectory_csv(path)
        assert "\n" not in str(info.value)
    with pytest.raises(InputError, match="no such file"):
        score_trajectory_csv(tmp_path / "none.csv")


def test_at_the_hanging_rest_sigma1_moves_and_sigma2_and_energy_shaping_do_not():
    """docs/scores.md, "Two profiles": under the leaderboard profile's start (the hanging rest) and motor (6 N m,
    zoh at 2 ms) on Spong's arm, Sigma1's first torque is -41.7 N m (documented gains) and -45.9 N m at (44, 9),
    and it swings q1 up to 1.05 rad in 10 s; the rest is an equilibrium of Sigma2 and energy shaping."""
    rest = (-np.pi / 2, 0.0, 0.0, 0.0)
    first = {law: float(sm.simulate(law, x0=rest, duration=0.002, dt=0.002, feedback="zoh").tau[0])
             for law in ("pfl1", "pfl2", "energy")}
    assert first["pfl1"] == pytest.approx(-41.684, abs=1e-3) and first["pfl2"] == first["energy"] == 0.0
    assert float(sm.simulate("pfl1", kp=44.0, kd=9.0, x0=rest, duration=0.002, dt=0.002, feedback="zoh").tau[0]) \
        == pytest.approx(-45.853, abs=1e-3)
    run = sm.simulate("pfl1", x0=rest, duration=10.0, dt=0.002, feedback="zoh", torque_limit=6.0)
    assert np.abs(run.x[:, 0] - rest[0]).max() == pytest.approx(1.048, abs=1e-3) and not run.captured
