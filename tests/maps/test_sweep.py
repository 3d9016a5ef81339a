"""The batch engine and `python -m spong_mj.sweep` on a tiny grid."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from spong_mj.cli.parsing import parse_axis, parse_vary
from spong_mj.cli.sweep import config_from_mapping, main
from spong_mj.core.errors import InputError
from spong_mj.engines.batch import plant_with_params
from spong_mj.engines.mjx_model import mjx_terms, physics_only
from spong_mj.engines.mjx_terms import terms_at
from spong_mj.engines.rollout import make_plant
from spong_mj.engines.trajectory import simulate
from spong_mj.maps.files import map_parts, open_map
from spong_mj.model.mjcf import load_model

sys.path.insert(0, str(Path(__file__).parents[1]))
from stopped import sweep_stopped_after  # noqa: E402

TINY = ["--kp", "20:44:4", "--kd", "5:11:4", "--duration", "5", "--window", "1", "--no-progress"]


def test_physics_only_model_has_the_same_dynamics(model, rng):
    stripped = physics_only(model)
    assert stripped.ngeom == 0 and stripped.nsite == 0
    import mujoco

    d_full, d_strip = mujoco.MjData(model.mj), mujoco.MjData(stripped)
    for x in rng.uniform(-3, 3, (20, 4)):
        from spong_mj.engines.mjx_terms import mass_and_bias, set_state

        set_state(model.mj, d_full, x)
        set_state(stripped, d_strip, x)
        for a, b in zip(mass_and_bias(model.mj, d_full), mass_and_bias(stripped, d_strip)):
            np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_plant_with_params_matches_a_recompiled_model(model, rng):
    """Writing parameters into the MJX model (as the robustness batches do) = compiling them into the MJCF."""
    changes = {"m1": 1.2, "m2": 0.9, "l1": 1.1, "lc1": 0.45, "lc2": 1.05, "I1": 0.09, "I2": 0.3, "g": 9.81}
    eng, plant = make_plant("mjx", model, model.params, jnp.float64)
    varied = plant_with_params(plant, model, changes, jnp.float64)
    ref = load_model(overrides=changes)
    data = ref.make_data()
    states = rng.uniform(-3, 3, (10, 4))
    # MJX's terms at every state, one compiled program (op by op, MJX's first call compiles each op: 2-3 x longer)
    Ms, bs = jax.jit(jax.vmap(lambda x: mjx_terms(varied.mx, varied.dx, x, with_passive=False)))(jnp.asarray(states))
    for x, M, b in zip(states, Ms, bs):
        M_ref, b_ref = terms_at(ref, data, x)
        np.testing.assert_allclose(M, M_ref, rtol=1e-12)
        np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-12)
    c_ref = ref.params.lumped()
    for a, b in zip(varied.lumped, c_ref):
        assert float(a) == pytest.approx(b, rel=1e-12)


@pytest.mark.slow
def test_sweep_verdicts_equal_simulate_cell_by_cell(tmp_path, capsys):
    out = tmp_path / "tiny.npz"
    assert main([*TINY, "--engine", "mjx", "--dtype", "float64", "--out", str(out)]) == 0
    coords, arrays, meta = map_parts(open_map(out))
    assert list(coords) == ["kp", "kd"] and arrays["captured"].shape == (4, 4)
    for name in ("captured", "t_capture", "final_error", "peak_torque", "status", "peak_energy", "n_captures"):
        assert name in arrays
    for key in ("config", "params", "integrator", "feedback", "capture_rule", "success_rule", "dtype", "device",
                "versions", "model_sha256", "git_revision", "timing"):
        assert key in meta
    assert meta["integrator"] == "RK4" and meta["dtype"] == "float64" and meta["versions"]["mujoco"] == mujoco.__version__
    assert 0 < arrays["captured"].sum() < 16, "the tiny grid should straddle the success boundary"
    model = load_model()
    from spong_mj.control.metrics import SuccessRule

    config = config_from_mapping({"kp": "20:44:4", "kd": "5:11:4", "duration": 5, "window": 1}, "test")
    for i, kp in enumerate(coords["kp"]):
        for j, kd in enumerate(coords["kd"]):
            traj = simulate(model, config.controller_config({"kp": kp, "kd": kd}), config.x0, 5.0,
                            rule=SuccessRule(window=1.0), engine="mjx")
            assert bool(traj.captured) == bool(arrays["captured"][i, j]), (kp, kd)
            assert float(traj.verdict.peak_torque) == pytest.approx(float(arrays["peak_torque"][i, j]), rel=1e-9)
    assert os.path.exists(out.with_suffix(".png"))
    assert not os.path.exists(str(out) + ".partial")


@pytest.mark.slow
def test_float32_sweep_and_verify(tmp_path, capsys):
    out = tmp_path / "v.npz"
    assert main([*TINY, "--engine", "analytic", "--out", str(out), "--verify", "3"]) == 0
    text = capsys.readouterr().out
    assert "verify: " in text and "of 3 verdicts agree with MuJoCo C" in text
    _, _, meta = map_parts(open_map(out))
    assert meta["verify"]["n"] == 3 and meta["verify"]["agree"] + meta["verify"]["disagree_on_boundary"] \
        + meta["verify"]["disagree_off_boundary"] == 3
    assert meta["dtype"] == "float32"


@pytest.mark.slow
def test_netcdf_output_and_show(tmp_path, capsys):
    out = tmp_path / "tiny.nc"
    assert main([*TINY, "--engine", "analytic", "--out", str(out)]) == 0
    coords, arrays, meta = map_parts(open_map(out))
    assert arrays["captured"].dtype == bool and arrays["captured"].shape == (4, 4)
    npz = tmp_path / "tiny.npz"
    main([*TINY, "--engine", "analytic", "--out", str(npz)])
    _, arrays_npz, _ = map_parts(open_map(npz))
    for k in arrays_npz:
        np.testing.assert_array_equal(arrays[k], arrays_npz[k])
    capsys.readouterr()
    (tmp_path / "tiny.png").unlink()
    assert main(["--show", str(out)]) == 0
    assert (tmp_path / "tiny.png").exists() and "cells captured" in capsys.readouterr().out
    assert main(["--compare", str(out), str(npz)]) == 0
    assert "16 of 16 verdicts agree" in capsys.readouterr().out


@pytest.mark.slow
def test_resume_after_kill_gives_identical_result(tmp_path):
    args = ["--kp", "10:40:8", "--kd", "4:11:4", "--duration", "2", "--window", "0.5", "--engine", "analytic",
            "--chunk", "4", "--no-progress"]
    # every run in a process of its own on one CPU device (the store refuses a resume on another device
    # layout, and this process's layout depends on which test initialized JAX first)
    env = {**os.environ, "SPONG_MJ_HOST_DEVICES": "off"}

    def sweep(*more):
        done = subprocess.run([sys.executable, "-m", "spong_mj.sweep", *args, *more], capture_output=True, text=True,
                              env=env, timeout=300)
        return done.returncode

    full = tmp_path / "full.npz"
    assert sweep("--out", str(full)) == 0
    killed = tmp_path / "killed.npz"
    proc = sweep_stopped_after(3, signal.SIGKILL, [*args, "--out", str(killed)], env=env)
    assert proc.returncode == -signal.SIGKILL
    partial = tmp_path / "killed.npz.partial"
    n_done = len(list(partial.glob("chunk_*.npz")))
    assert n_done == 3, "the run should have been killed part-way"
    assert not killed.exists(), "a killed sweep must not leave a result that looks complete"
    assert sweep("--out", str(killed)) == 0
    c1, a1, m1 = map_parts(open_map(full))
    c2, a2, m2 = map_parts(open_map(killed))
    for k in a1:
        np.testing.assert_array_equal(a1[k], a2[k])
    assert m2["timing"]["resumed_chunks"] >= 3 and m1["timing"]["resumed_chunks"] == 0
    strip = lambda m: {k: v for k, v in m.items() if k not in ("timing", "host")}  # noqa: E731
    assert strip(m1) == strip(m2)
    assert not partial.exists()


def test_resume_refuses_a_different_configuration(tmp_path):
    out = tmp_path / "x.npz"
    partial = tmp_path / "x.npz.partial"
    partial.mkdir()
    (partial / "manifest.json").write_text(json.dumps({"fingerprint": "other"}))
    with pytest.raises(InputError, match="interrupted sweep of a different configuration"):
        main([*TINY, "--engine", "analytic", "--out", str(out)])


@pytest.mark.parametrize(
    "text, message",
    [("1:2:0", "N must be >= 1"), ("3:1:4", "LO must not exceed HI"), ("nan:2:3", "is not finite"), ("inf", "is not finite"),
     ("1:2", "expected LO:HI:N"), ("1:2:x", "N must be a whole number"), ("abc", "is not a number"),
     ("1:2:1", "N = 1 needs LO = HI")],
)
def test_bad_axes_are_refused(text, message):
    with pytest.raises(InputError, match=message):
        parse_axis(text, "kp")


def test_axis_forms():
    assert parse_axis("1:3:3", "kp") == (1.0, 2.0, 3.0)
    assert parse_axis(5, "kp") == (5.0,)
    assert parse_axis("5", "kp") == (5.0,)
    assert parse_axis([1, 2.5], "kp") == (1.0, 2.5)
    assert parse_vary("m2=±10:3") == ("m2", 10.0, 3)
    assert parse_vary("I1=+-5:2") == ("I1", 5.0, 2)
    with pytest.raises(InputError, match="expected NAME=±PCT:N"):
        parse_vary("l2=±10:3")


def test_config_file_and_unknown_keys(tmp_path, command):
    good = tmp_path / "good.toml"
    good.write_text('controller = "pfl1"\nkp = "20:30:2"\nkd = 6\nduration = 2.0\nwindow = 0.5\n')
    cfg = config_from_mapping(__import__("tomllib").loads(good.read_text()), "good.toml")
    assert cfg.gain_axes() == {"kp": (20.0, 30.0), "kd": (6.0,)}
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "pfl1"\nkpp = "20:30:2"\n')
    proc = command("sweep", "--config", bad)
    assert proc.returncode == 2 and "unknown key 'kpp'" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--kp", "1:2:0"], "N must be >= 1"),
        (["--kp", "5:1:3"], "LO must not exceed HI"),
        (["--kd", "nan"], "is not finite"),
        (["--kp", "-5:5:3"], "kp must be > 0"),
        (["--kp=-5:5:3"], "kp must be > 0"),
        (["--alpha", "1"], "--alpha is not a gain of pfl1"),
        (["--out", "/proc/forbidden/x.npz"], "cannot create folder"),
        (["--out", "x.csv"], "must end in .npz or .nc"),
        (["--config", "/no/such.toml"], "config file not found"),
        (["--controller", "lqr"], "controller 'lqr': allowed pfl1, pfl2, energy"),
        (["--duration", "1.0005"], "whole multiple of dt"),
        (["--feedback", "continuous", "--obs-noise", "0.01"], "use --feedback zoh"),
        (["--vary", "m2=10"], "expected NAME=±PCT:N"),
    ],
)
def test_bad_sweep_options(args, message, command):
    proc = command("sweep", "--no-progress", *args)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_unwritable_out_is_refused_before_any_work(tmp_path, monkeypatch):
    import spong_mj.maps.gain_map

    def must_not_run(*args, **kwargs):
        raise AssertionError("the output path must be checked before the sweep runs")

    monkeypatch.setattr(spong_mj.maps.gain_map, "gain_map", must_not_run)
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    with pytest.raises(InputError, match="cannot create folder"):
        main([*TINY, "--out", str(blocker / "x.npz")])
    assert not list(tmp_path.glob("**/*.partial"))


def test_verify_map_is_typed_and_the_old_names_warn(monkeypatch):
    import spong_mj as sm
    from spong_mj.core import deprecation

    ds = sm.gain_map("pfl1", kp=[36.0, 44.0], kd=[8.0], duration=3.0, window=0.5, engine="analytic")
    report = sm.verify_map(ds, 2)
    assert isinstance(report, sm.VerifyReport) and report.n == 2
    assert report.agree + report.disagree_on_boundary + report.disagree_off_boundary == 2
    assert set(report.as_dict()["cells"][0]) == {"cell", "map", "mujoco_c", "agree", "boundary"}
    assert [c.map for c in report.cells] == [bool(ds["captured"].sel(kp=c.cell["kp"], kd=8.0)) for c in report.cells]
    monkeypatch.setattr(deprecation, "_WARNED", set())
    with pytest.warns(DeprecationWarning, match=r"^verify is deprecated: use verify_map"):
        assert sm.verify(ds, 1).n == 1
    with pytest.warns(DeprecationWarning, match=r"^compare is deprecated: use compare_maps"):
        assert sm.compare(ds, ds) == sm.compare_maps(ds, ds)
    assert sm.compare_maps(ds, ds).startswith("2 of 2 verdicts agree (100.00 %)")
