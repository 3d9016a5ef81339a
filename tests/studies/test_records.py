"""The studies' typed results: dataclasses with as_dict() for JSON, still readable as the dicts of earlier
versions (one DeprecationWarning per result type), and the old names of renamed functions, warning once."""

import dataclasses
import json
import warnings

import pytest

import spong_mj as sm
from spong_mj.core import deprecation, records


@pytest.fixture(autouse=True)
def fresh_warnings():
    records._WARNED.clear()
    deprecation._WARNED.clear()


def test_validation_report_is_typed_and_its_json_is_the_commands(capsys):
    from spong_mj.cli.validate import main

    report = sm.validation_report(states=3, duration=0.05)
    assert isinstance(report, sm.ValidationReport) and report.n_states == 3 and report.passive["duration"] == 0.05
    assert main(["--json", "--states", "3", "--duration", "0.05"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed.keys() == report.as_dict().keys() == {f.name for f in dataclasses.fields(report)}
    assert printed["params"] == report.params and printed["K"] == report.K
    with pytest.warns(DeprecationWarning, match=r"ValidationReport\['n_states'\] is deprecated: read the attribute"):
        assert report["n_states"] == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert report["K"] == report.K  # warned once per type
    with pytest.raises(KeyError):
        report["no_such_key"]


def test_ranked_candidates_are_typed_and_the_report_holds_their_dicts(tmp_path, monkeypatch):
    """The ranking's own figures stubbed (a real ranking runs in tests/test_readme_api.py): typed rows, best
    first, and the JSON report's rows their as_dict()."""
    from spong_mj.studies import robustness

    shares = iter([0.25, 1.0, 0.5, 0.75, 0.0, 0.5, 0.25])

    def figures(model, law, gains, plants, **kw):
        return {"captured_fraction": next(shares), "n_plants": 1, "median_t_capture": None,
                "median_peak_torque": None, "description": str(law)}

    monkeypatch.setattr(robustness, "plants_captured", figures)
    rows = sm.rank_robustness(controller="pfl1", gain={"kp": 40.0, "kd": 8.0}, vary=[("m2", 10.0, 1)],
                              engine="analytic", out=tmp_path / "r.json")
    assert all(isinstance(r, sm.RankedCandidate) for r in rows) and len(rows) >= 3
    assert [r.captured_fraction for r in rows] == sorted((r.captured_fraction for r in rows), reverse=True)
    saved = json.loads((tmp_path / "r.json").read_text())["rows"]
    assert saved == [json.loads(json.dumps(r.as_dict(), default=str)) for r in rows]


def test_score_population_returns_a_record_that_still_reads_as_the_dict_once_warned():
    from spong_mj.studies.scores import scoring

    scores = sm.score_population("energy", {"k1": [1.0, 2.0]}, criteria=("torque_response",), profile="leaderboard")
    assert isinstance(scores, scoring.PopulationScores) and scores.performance.shape == (2,)
    assert set(scores.criteria) == {"torque_response"} and scores.nonfinite_torque_runs.tolist() == [0, 0]
    with pytest.warns(DeprecationWarning, match=r"PopulationScores\['robustness'\] is deprecated"):
        assert scores["robustness"] is scores.robustness
    assert scores.as_dict()["gains"]["k1"].tolist() == [1.0, 2.0]


def test_score_population_is_its_own_name_and_the_old_one_warns_once():
    from spong_mj.studies.scores import scoring

    assert sm.score_population is scoring.score_population and sm.score_population.__name__ == "score_population"
    with pytest.warns(DeprecationWarning, match="scoring.evaluate is deprecated: use score_population"):
        with pytest.raises(sm.InputError):
            scoring.evaluate("energy", criteria=("no_such_criterion",))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(sm.InputError):
            scoring.evaluate("energy", criteria=("no_such_criterion",))
