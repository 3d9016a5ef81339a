"""The supervisor of a score card (issue 3/5, item 1): the leaderboard profile switches as DFKI's PFL + LQR
controllers do (the LQR whenever x~'Sx~ < 15, not latched), `score`, `sweep --score` and the API take
--capture and --release, and the card records the supervisor it ran (its digest too)."""

import json
import math

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control.supervisor import Capture
from spong_mj.studies.scores.cards import card_digest
from spong_mj.studies.scores.scoring import card_supervisor


@pytest.mark.parametrize("profile, own, capture, release, want", [
    ("leaderboard", Capture(), None, None, Capture(level=15.0, release=15.0)),  # DFKI's switch
    ("spong", Capture(), None, None, Capture()),  # the package's: latched at 30
    ("leaderboard", Capture(), "20", None, Capture(level=20.0, release=20.0)),  # the profile's rule at another level
    ("leaderboard", Capture(), None, 40.0, Capture(level=15.0, release=40.0)),
    ("leaderboard", Capture(), "15", math.inf, Capture(level=15.0)),  # latched, as asked
    ("spong", Capture(), "lyapunov:10", 12.0, Capture(level=10.0, release=12.0)),
    ("spong", Capture(level=5.0), None, None, Capture(level=5.0)),  # a config's own capture is kept
    ("leaderboard", Capture(level=5.0), None, None, Capture(level=5.0, release=5.0)),
    ("leaderboard", Capture(kind="box"), None, None, Capture(kind="box")),  # a box has no level to release at
])
def test_a_card_s_supervisor_is_the_profile_s_unless_given(profile, own, capture, release, want):
    assert card_supervisor(profile, own, capture, release) == want


def test_the_digest_holds_the_supervisor_and_the_default_keeps_the_cards_written_before():
    base = card_digest("pfl1", {}, profile="spong")
    assert card_digest("pfl1", {}, profile="spong", capture="30", release=math.inf) == base  # the same supervisor
    assert card_digest("pfl1", {}, profile="spong", capture="20") != base
    lb = card_digest("pfl1", {}, profile="leaderboard")
    assert card_digest("pfl1", {}, profile="leaderboard", capture="15", release=15.0) == lb
    assert card_digest("pfl1", {}, profile="leaderboard", release=math.inf) != lb  # latched at 15: another run


@pytest.mark.slow
def test_the_cards_run_and_record_the_supervisor_asked_for(tmp_path, command):
    """The same Sigma1 (44, 9) setting at 500 N m on the leaderboard profile: the profile's switch (15, not latched;
    the command) and the package's latched 30 (from Python) give other criteria, and each card records its
    supervisor."""
    proc = command("score", "--controller", "pfl1", "--kp", "44", "--kd", "9", "--torque-limit", "500", "--profile",
                   "leaderboard", "--criteria", "delay", "--json", "--out", tmp_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    card = json.loads(proc.stdout)[0]
    assert card["run"]["supervisor"] == {
        "kind": "lyapunov", "level": 15.0, "release": 15.0,
        "describe": "lyapunov: capture when x~'Sx~ < 15; released when x~'Sx~ > 15"}
    latched = sm.score("pfl1", kp=44.0, kd=9.0, torque_limit=500.0, profile="leaderboard", criteria=["delay"],
                       capture="30", release=math.inf)
    assert latched.run["supervisor"]["release"] is None and latched.run["supervisor"]["level"] == 30.0
    assert latched.criteria["delay"] != card["criteria"]["delay"]  # 14.3 % of the levels against 9.5 %
    assert latched.run["config_sha256"] != card["run"]["config_sha256"]


@pytest.mark.slow
def test_a_score_map_takes_capture_and_release(tmp_path):
    from spong_mj.studies.scores.maps import score_map

    config = sm.sweep_config(controller="pfl1", kp=[40.0, 44.0], kd=[9.0], engine="analytic", release=50.0)
    ds = score_map(config, score="robustness", profile="leaderboard", criteria=["delay"], torque_limit=500.0,
                   checkpoint=tmp_path / "m.partial", log=lambda line: None)
    want = sm.score_population(sm.ControllerConfig("pfl1", kd=9.0), {"kp": [40.0, 44.0]}, criteria=["delay"],
                               profile="leaderboard", torque_limit=500.0, release=50.0)
    assert np.array_equal(ds["robustness"].values.ravel(), want.robustness)
    assert want.config.capture == Capture(level=15.0, release=50.0)


def test_tune_takes_release_and_scores_with_the_profile_s_supervisor():
    from spong_mj.model.mjcf import load_model
    from spong_mj.studies.tuning.config import tune_config
    from spong_mj.studies.tuning.search import Evaluator

    plain = tune_config("pfl1", objective="robustness", profile="leaderboard", criteria=("delay",))
    assert "release" not in plain.as_dict()  # never released: the fingerprint of the runs before release= existed
    assert Evaluator(plain, load_model()).scorer.config.capture == Capture(level=15.0, release=15.0)
    released = tune_config("pfl1", objective="robustness", profile="leaderboard", criteria=("delay",), release=40.0)
    assert released.as_dict()["release"] == 40.0 and released.fingerprint() != plain.fingerprint()
    assert released.controller_config().capture == Capture(release=40.0)
    assert Evaluator(released, load_model()).scorer.config.capture == Capture(level=15.0, release=40.0)
