"""Issue 5/5: energy shaping, the LQR basin, robustness maps."""

import json
import math

import mujoco
import numpy as np
import pytest

from spong_mj.cli.sweep import main as sweep_main
from spong_mj.control.laws import energy_torque
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import BALANCE, ControllerConfig
from spong_mj.engines.mjx_terms import terms_at
from spong_mj.engines.trajectory import simulate
from spong_mj.maps.files import map_parts, open_map
from spong_mj.model import analytic
from spong_mj.model.coords import paper_to_mujoco
from spong_mj.studies.basin import check_sublevel, compute_basin, ellipsoid_volume, largest_clean_level, wilson_interval

X0 = [-np.pi / 2 + 0.1, 0.0, 0.0, 0.0]


def test_energy_law_makes_q2_acceleration_equal_its_command(model, rng):
    data = model.make_data()
    c = model.params.lumped()
    for x in np.column_stack([rng.uniform(-np.pi, np.pi, (100, 2)), rng.uniform(-6, 6, (100, 2))]):
        M, b = terms_at(model, data, x)
        k1, k2, k3 = 2.0, 2.0, 30.0
        tau = energy_torque(M, b, x, k1, k2, k3, c)
        e_err = analytic.total_energy(c, x) - analytic.upright_energy(c)
        v2 = -k1 * x[1] - k2 * x[3] + k3 * np.clip(x[2] * e_err, -1, 1)
        data.qpos[:], data.qvel[:] = paper_to_mujoco(x)
        data.ctrl[0] = tau
        mujoco.mj_forward(model.mj, data)
        assert data.qacc[1] == pytest.approx(v2, rel=1e-9, abs=1e-9)


@pytest.fixture(scope="module")
def energy_run(model):
    return simulate(model, ControllerConfig.for_law("energy"), X0, duration=20.0)


def test_documented_energy_gains_swing_up_and_balance_within_20s(energy_run):
    traj = energy_run
    assert traj.captured
    last = traj.t >= 18.0
    e = (traj.x[last, :2] - [np.pi / 2, 0] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(e).max() <= 0.05 and np.all(traj.mode[last] == BALANCE)


def test_energy_error_decays_as_the_lyapunov_argument_says(model, energy_run):
    """V = E~^2 / 2.  With collocated PFL, link 1 feels the coupling torque -d12 q2'' (eq. 32), whose
    power -d12 q2'' dq1 with q2'' = k3 sat(dq1 E~) gives dV/dt ~ -k3 d12 dq1 E~ sat(dq1 E~) <= 0 (d12 > 0:
    strong inertial coupling).  During the swing, until the energy first reaches E_top, |E~| must fall
    (the neglected PD terms may add at most a tiny increase)."""
    traj = energy_run
    c = model.params.lumped()
    e_err = traj.energy - analytic.upright_energy(c)
    reached = int(np.argmax(np.abs(e_err) < 0.5))
    assert reached > 100, "the swing should take more than 0.1 s"
    assert np.all(traj.mode[:reached] == 0)
    rises = np.clip(np.diff(np.abs(e_err[: reached + 1])), 0, None)
    assert rises.sum() < 0.01 * abs(e_err[0])
    assert abs(e_err[reached]) < 0.05 * abs(e_err[0])
    # the approximate Lyapunov derivative has the sign of the actual one wherever the energy changes noticeably
    dE = np.gradient(traj.energy, traj.t)[:reached]
    d12 = analytic.terms(c, traj.x[:reached]).d12
    approx = -30.0 * d12 * traj.dq1[:reached] * e_err[:reached] * np.clip(traj.dq1[:reached] * e_err[:reached], -1, 1)
    big = np.abs(dE) > 1.0
    assert big.sum() > 50
    assert np.mean(np.sign(e_err[:reached][big] * dE[big]) == np.sign(approx[big])) > 0.95


def test_wilson_interval_and_ellipsoid_volume(rng):
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    S = np.diag([1.0, 4.0, 9.0, 16.0])
    pts = rng.uniform(-2, 2, (200000, 4))
    inside = np.einsum("ni,ij,nj->n", pts, S, pts) < 2.0
    assert ellipsoid_volume(S, 2.0) == pytest.approx(4**4 * inside.mean(), rel=0.03)


def test_largest_clean_level():
    levels = np.array([1.0, 2.0, 3.0, 4.0])
    assert largest_clean_level(levels, np.array([True, True, False, True])) == 3.0
    assert largest_clean_level(levels, np.ones(4, bool)) == 4.0


@pytest.fixture(scope="module")
def tiny_basin(model):
    return compute_basin(model, box={"q1": 0.5, "q2": 1.0, "dq1": 3.0, "dq2": 6.0}, slices=[("q1", "q2")], grid=5,
                         samples=200, level_samples=300, level_range=(0.1, 3000.0), seed=0, duration=5.0,
                         torque_limit=math.inf, engine="analytic", dtype="float32", rule=SuccessRule())


@pytest.mark.slow
def test_basin_captures_near_upright_and_not_far(tiny_basin):
    sl = tiny_basin.slices["q1,q2"]["captured"]
    assert sl[2, 2], "upright itself is in the basin"
    # far from upright across the basin's thin band (q1 - pi/2 ~ -q2 / 2): both links 0.5 rad and more off
    assert not sl[0, 0] and not sl[-1, -1]
    levels, cap = tiny_basin.levels, tiny_basin.level_captured
    assert cap[levels < 0.5].all() and not cap[levels > 1000].any()


@pytest.mark.slow
def test_sublevel_estimate_lies_inside_the_sampled_basin(model, tiny_basin):
    r = tiny_basin
    assert r.level_captured[r.levels < r.rho_star].all()
    assert (~r.level_captured[r.levels >= r.rho_star]).any()
    frac = check_sublevel(model, r, 200, duration=5.0, engine="analytic", dtype="float32", rule=SuccessRule())
    assert frac >= 0.9
    v, lo, hi = r.volume_estimate()
    assert 0 < lo <= v <= hi < r.box_volume


@pytest.mark.slow
def test_basin_cli(tmp_path, capsys):
    from spong_mj.cli.basin import main

    out = tmp_path / "b.npz"
    assert main(["--grid", "5", "--samples", "100", "--level-samples", "100", "--check", "50", "--duration", "4",
                 "--slice", "q1,dq1", "--engine", "analytic", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "basin volume inside the box" in text and "rho* =" in text
    assert (tmp_path / "b_slices.png").exists()
    from spong_mj.core.files import load_npz

    arrays, meta = load_npz(out)
    assert arrays["slice_q1_dq1"].shape == (5, 5) and meta["rho_star"] > 0 and len(meta["volume"]) == 3


@pytest.mark.parametrize(
    "args, message",
    [(["--box", "q1=0.3"], "give all of q1, q2, dq1, dq2"), (["--box", "q1=-1,q2=1,dq1=1,dq2=1"], "half-width > 0"),
     (["--slice", "q1,q1"], "two different names"), (["--slice", "x,q2"], "two different names"),
     (["--levels", "5:1"], "expected 0 < LO < HI"), (["--rho-sweep", "0:10:3"], "levels must be > 0"),
     (["--grid", "0"], "--grid: '0' must be a whole number >= 2")],
)
def test_basin_bad_options(args, message, command):
    proc = command("basin", *args)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


TINY = ["--kp", "20:44:3", "--kd", "5:11:3", "--duration", "5", "--window", "1", "--engine", "analytic",
        "--no-progress"]


@pytest.mark.slow
def test_zero_plant_variation_equals_the_nominal_sweep(tmp_path):
    nominal, varied = tmp_path / "n.npz", tmp_path / "v.npz"
    f64 = ["--dtype", "float64"]  # float64, so that the comparison can be tight
    assert sweep_main([*TINY, *f64, "--out", str(nominal)]) == 0
    assert sweep_main([*TINY, *f64, "--vary", "m2=±0:2", "--vary", "I2=±0:2", "--out", str(varied)]) == 0
    cn, an, _ = map_parts(open_map(nominal))
    cv, av, mv = map_parts(open_map(varied))
    assert list(cv) == ["kp", "kd", "m2", "I2"] and av["captured"].shape == (3, 3, 2, 2)
    np.testing.assert_array_equal(av["robust_fraction"], an["captured"].astype(float))
    for i in range(2):
        for j in range(2):
            np.testing.assert_array_equal(av["captured"][..., i, j], an["captured"])
            np.testing.assert_allclose(av["peak_torque"][..., i, j], an["peak_torque"], rtol=1e-9)
    assert mv["plant_axes_are_factors"]


@pytest.mark.slow
def test_plant_variation_changes_outcomes(tmp_path):
    out = tmp_path / "r.npz"
    assert sweep_main([*TINY, "--vary", "m2=±30:3", "--out", str(out)]) == 0
    _, a, _ = map_parts(open_map(out))
    frac = a["robust_fraction"]
    assert frac.shape == (3, 3) and np.all((0 <= frac) & (frac <= 1))
    assert not np.array_equal(a["captured"][..., 0], a["captured"][..., 1]), "a 30 % lighter link 2 changes verdicts"
    assert (tmp_path / "r.png").exists()


@pytest.mark.slow
def test_noise_and_delay(tmp_path):
    base, sensed = tmp_path / "z.npz", tmp_path / "s.npz"
    assert sweep_main([*TINY, "--feedback", "zoh", "--out", str(base)]) == 0
    assert sweep_main([*TINY, "--feedback", "zoh", "--obs-noise", "0", "--delay", "0", "--out", str(sensed)]) == 0
    np.testing.assert_array_equal(map_parts(open_map(base))[1]["captured"], map_parts(open_map(sensed))[1]["captured"])
    noisy = tmp_path / "noisy.npz"
    assert sweep_main([*TINY, "--feedback", "zoh", "--obs-noise", "0.002", "--noise-samples", "3", "--delay", "0.002",
                       "--out", str(noisy)]) == 0
    c, a, m = map_parts(open_map(noisy))
    assert list(c) == ["kp", "kd", "seed"] and a["robust_fraction"].shape == (3, 3)
    assert m["config"]["delay"] == 0.002 and m["config"]["obs_noise"] == 0.002


@pytest.mark.slow
def test_robustness_report(tmp_path, capsys):
    from spong_mj.cli.robustness import main

    robust_map = tmp_path / "r.npz"
    sweep_main([*TINY, "--vary", "m2=±10:2", "--out", str(robust_map)])
    out = tmp_path / "rank.json"
    assert main(["--vary", "m2=±10:2", "--engine", "analytic", "--map", str(robust_map), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for label in ("paper Sigma1 (16, 8)", "paper Sigma1 (20, 8)", "energy default", "Sigma2 default", "most robust"):
        assert label in text
    report = json.loads(out.read_text())
    fractions = [r["captured_fraction"] for r in report["rows"]]
    assert fractions == sorted(fractions, reverse=True) and len(fractions) == 6


@pytest.mark.parametrize(
    "args, message",
    [(["--delay", "-1"], "--delay: '-1' must be a finite number >= 0"), (["--vary", "m9=±5:3"], "expected NAME=±PCT:N"),
     (["--out", "x.txt"], "must end in .json"), (["--map", "/no/such.npz"], "file not found")],
)
def test_robustness_bad_options(args, message, command):
    proc = command("robustness", *args)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
