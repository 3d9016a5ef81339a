"""DFKI's own leaderboard numbers for its controllers on Spong's plant, held against the package's cards (issue
3/5, item 2).

The numbers are those DFKI's code gave (double_pendulum 1e8544e: `leaderboard_scores` of simulation_v2 and the
`benchmarker` and `get_scores` of robustness_v2, run by `bench/dfki_benchmark_side.py` on Spong's Table-1 plant
with a 500 N m limit), kept in `bench/results/dfki_benchmark.json` by `bench/dfki_benchmark.py` (commands in
bench/README.md); this test does not run DFKI's code.  The package scores `dfki_pfl` (44, 9, 0), (16, 8, 0) and
`dfki_energy` (61.2, 35.8, 66.3) on the leaderboard profile, float64: the performance card to 1e-6 relative,
the deterministic robustness criteria run by run (one run of 630 differs, where rounding decides: its own test
says why), and DFKI's drawn pulse profiles, replayed as DFKI's simulator times them, give DFKI's verdicts.
The velocity and torque noise (unseeded in DFKI's code) are compared by bench/dfki_benchmark.py only."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from spong_mj.studies.scores.plan import MODEL_PARAMETERS

BENCH = Path(__file__).parents[2] / "bench"
# the bench's own scoring and replay, so that this test checks them too
_spec = importlib.util.spec_from_file_location("dfki_benchmark", BENCH / "dfki_benchmark.py")
dfki_benchmark = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dfki_benchmark)

ENTRIES = json.loads((BENCH / "results/dfki_benchmark.json").read_text())["entries"]
EXACT = ("model", "torque_response", "delay")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cards():
    settings = [(entry, row["law"], row["gains"]) for entry, row in ENTRIES.items()]
    return dict(zip(ENTRIES, dfki_benchmark.package_cards(settings, criteria=list(EXACT))))


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_the_performance_card_is_dfki_s_to_1e_6(cards, entry):
    dfki, card = ENTRIES[entry]["dfki"], cards[entry]
    assert card.swung_up == dfki["swung_up"]
    assert card.performance == pytest.approx(dfki["performance"], rel=1e-6, abs=1e-12)
    for name, value in dfki["costs"].items():
        assert card.costs[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name


# the one run of 630 whose verdict differs (test_the_differing_model_run_starts_where_rounding_decides)
DIFFERING = {("energy:61.2,35.8,66.3", "cf2", 4)}


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_the_deterministic_robustness_criteria_are_dfki_s_run_by_run(cards, entry):
    """Model parameters (each parameter's 21 runs), torque response and delay: the same runs pass (but the one
    of DIFFERING); so the criteria equal DFKI's get_scores where no run differs."""
    dfki, card = ENTRIES[entry]["dfki"], cards[entry]
    model = np.asarray(card.level_success["model"], dtype=bool).reshape(len(MODEL_PARAMETERS), -1)
    differing = {(entry, name, i) for k, name in enumerate(MODEL_PARAMETERS)
                 for i, (a, b) in enumerate(zip(model[k].tolist(), dfki["model_successes"][name])) if a != b}
    assert differing == {d for d in DIFFERING if d[0] == entry}
    if not differing:
        assert card.criteria["model"] == dfki["criteria"]["model"]
    for name in ("torque_response", "delay"):
        assert [bool(v) for v in card.level_success[name]] == dfki[name], name
        assert card.criteria[name] == dfki["criteria"][name], name


def test_the_differing_model_run_starts_where_rounding_decides():
    """Xin's controller at the hanging rest with negative Coulomb friction on the elbow (cf2 = -0.12, level 4):
    the rest is an equilibrium, unstable under anti-friction.  In the package's coordinates it is q1 = -pi/2,
    whose cosine is 6.1e-17, so the first torque is ~1e-16 N m, not 0, and the friction amplifies it into a
    swing (here one that ends in the box); in DFKI's, q1 = 0 and sin(0) = 0: its arm never moves."""
    import math

    import spong_mj as sm
    from spong_mj.control.disturbances import Disturbances

    run = sm.simulate("dfki_energy", x0=(-math.pi / 2, 0.0, 0.0, 0.0), duration=1.0, dt=0.002, engine="analytic",
                      capture="15", release=15.0, torque_limit=500.0, feedback="zoh",
                      disturbances=Disturbances(coulomb=(0.0, -0.12)))
    assert 0.0 < abs(run.tau[0]) < 1e-15
    speed = np.abs(np.asarray(run.x)[:, 2:]).max(axis=1)
    assert speed[50] < 1e-12 and speed[-1] > 0.1


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_dfki_s_drawn_pulse_profiles_replayed_give_dfki_s_verdicts(entry):
    """Profiles DFKI's benchmarker drew (its perturbation criterion), timed as DFKI's simulator applies them
    (`dfki_benchmark.dfki_lagged_samples`), through the package's loop: DFKI's verdict each.  Chosen: the
    first of each verdict, two more, and those whose verdict differs where the pulses act at their exact
    times (bench/dfki_benchmark.py replays all 50 both ways)."""
    row = ENTRIES[entry]
    verdicts = row["dfki"]["perturbations"]
    exact = row["package"]["pulses_replayed_exact_timing"]
    chosen = sorted({verdicts.index(v) for v in set(verdicts)} | {1, 2}
                    | {j for j, (a, b) in enumerate(zip(exact, verdicts)) if a != b})
    replayed = dfki_benchmark.replay_pulses(row["law"], row["gains"], [row["dfki"]["pulses"][j] for j in chosen])
    assert replayed == [verdicts[j] for j in chosen], chosen
