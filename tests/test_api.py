"""The public Python API: a user's own law through simulate, gain_map and the CLIs; maps in memory;
no global state changed; the committed default map as the regression oracle."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import spong_mj as sm
from spong_mj.control.laws import lyapunov_value
from spong_mj.control.supervisor import compile_controller
from spong_mj.engines.simulation import DEFAULT_X0
from spong_mj.model import analytic
from spong_mj.studies.robustness import plant_set_values

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))
import userlaws  # noqa: E402
from commands import run_fresh_python  # noqa: E402

USER_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def reference_loop(law, gains, x0, n_steps, dt, params):
    """A hand-built closed loop: RK4 of eqs. (1)-(2) in NumPy, the law's torque at every stage, the LQR
    from the first sample inside x~'Sx~ < 30 on (latched)."""
    config = sm.ControllerConfig(law, **gains)
    _, g, nominal = compile_controller(config, params)
    c = params.lumped()
    balance = False

    def tau_at(x):
        if balance:
            return sm.lqr_torque(x, nominal.K)
        return law.torque(analytic.mass_matrix(c, x), analytic.bias(c, x), x, g.law, nominal)

    def f(x):
        M, b = analytic.mass_matrix(c, x), analytic.bias(c, x)
        return np.concatenate([x[2:], analytic.accelerations(M, b, tau_at(x))])

    x, xs = np.asarray(x0, float), []
    for _ in range(n_steps + 1):
        balance = balance or lyapunov_value(x, nominal.S) < 30.0
        xs.append(x)
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(xs)


@pytest.mark.slow
def test_user_law_simulate_equals_a_hand_built_loop(params):
    gains = {"k1": 2.0, "k2": 2.0, "u": 30.0}
    ref = reference_loop(userlaws.BANG_BANG, gains, DEFAULT_X0, 8000, 1e-3, params)
    traj = sm.simulate(userlaws.BANG_BANG, **gains, duration=8.0, engine="analytic")
    np.testing.assert_allclose(traj.x, ref, atol=1e-9)
    assert traj.captured and 2.3 < float(traj.verdict.t_capture) < 2.4
    c_traj = sm.simulate(userlaws.BANG_BANG, **gains, duration=8.0)  # MuJoCo C: the same loop, MuJoCo's terms
    np.testing.assert_allclose(c_traj.x, ref, atol=1e-7)


@pytest.mark.slow
def test_user_law_gain_map_verdicts_equal_simulate():
    k1, u = [1.0, 2.0], [10.0, 30.0]
    ds = sm.gain_map(userlaws.BANG_BANG, k1=k1, u=u, duration=8.0, engine="analytic", dtype="float64")
    assert list(ds.attrs["axes"]) == ["k1", "k2", "u"] and ds["captured"].shape == (2, 1, 2)
    assert ds.attrs["config"]["controller"] == "bang_bang"
    for i, a in enumerate(k1):
        for j, b in enumerate(u):
            traj = sm.simulate(userlaws.BANG_BANG, k1=a, u=b, duration=8.0, engine="analytic")
            assert bool(ds["captured"][i, 0, j]) == traj.captured
            assert float(ds["peak_torque"][i, 0, j]) == pytest.approx(float(traj.verdict.peak_torque), rel=1e-9)
    assert 0 < int(ds["captured"].sum()) < 4, "the grid should straddle the success boundary"


@pytest.mark.slow
def test_user_law_through_the_command_lines(tmp_path):
    out = tmp_path / "bb.npz"
    proc = subprocess.run([sys.executable, "-m", "spong_mj.sweep", "--controller", "userlaws:BANG_BANG",
                           "--gain", "u=10,30", "--k1", "2", "--duration", "8", "--engine",
                           "analytic", "--no-progress", "--out", str(out)], capture_output=True, text=True, env=USER_ENV)
    assert proc.returncode == 0, proc.stderr
    ds = sm.open_map(out)
    assert ds["u"].values.tolist() == [10.0, 30.0] and ds["captured"].values.ravel().tolist() == [False, True]
    sim = subprocess.run([sys.executable, "-m", "spong_mj.simulate", "--controller", "userlaws:BANG_BANG",
                          "--gain", "u=30", "--duration", "8"], capture_output=True, text=True, env=USER_ENV)
    assert sim.returncode == 0, sim.stderr
    assert "bang-bang energy pump (collocated PFL): k1 = 2, k2 = 2, u = 30" in sim.stdout and "Captured" in sim.stdout


@pytest.mark.parametrize("spec, message", [
    ("nosuchmodule:LAW", "cannot import module 'nosuchmodule'"),
    ("userlaws:MISSING", "module 'userlaws' has no attribute 'MISSING'"),
    ("userlaws:NOT_A_LAW", "is a int, not a spong_mj.Law"),
    ("userlaws:", "expected an import path MODULE:NAME"),
    ("pid", "controller 'pid'"),
])
def test_bad_controller_paths_get_one_line(spec, message, command):
    for name in ("simulate", "sweep"):  # tests/ is on sys.path, as USER_ENV's PYTHONPATH puts it for a process
        proc = command(name, "--controller", spec, "--duration", "0.01")
        assert proc.returncode == 2 and message in proc.stderr, (name, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_law_definitions_are_checked():
    with pytest.raises(sm.InputError, match="names a map axis of its own"):
        sm.Law(name="x", torque=lambda *a: 0.0, gains=(sm.Gain("m2", 1.0),))
    with pytest.raises(sm.InputError, match="given twice"):
        sm.Law(name="x", torque=lambda *a: 0.0, gains=(sm.Gain("k", 1.0), sm.Gain("k", 2.0)))
    with pytest.raises(sm.InputError, match="u must be > 0, got -1"):
        sm.ControllerConfig(userlaws.BANG_BANG, u=-1.0)
    with pytest.raises(sm.InputError, match=r"kp is not a gain of bang_bang \(its gains: k1, k2, u\)"):
        sm.ControllerConfig(userlaws.BANG_BANG, kp=1.0)
    with pytest.raises(sm.InputError, match="LO:HI:N is command-line syntax"):
        sm.sweep_config("pfl1", kp="4:48:23")


@pytest.mark.slow
def test_import_and_gain_map_leave_global_state_alone(tmp_path):
    """In a fresh process: jax.config flags, os.environ and the matplotlib backend are as before."""
    script = """
import json, os, sys
import spong_mj as sm
import jax, matplotlib
flags0 = {k: getattr(jax.config, k) for k in ("jax_enable_x64", "jax_default_matmul_precision")}
backend0 = matplotlib.rcParams["backend"]
env1 = dict(os.environ)  # importing jax itself may set variables of its own: take them as the baseline
ds = sm.gain_map("pfl1", kp=[20, 40], kd=[8], duration=0.5, window=0.1, engine="analytic", dtype="float64")
png = sm.plot_map(ds, sys.argv[1])
flags1 = {k: getattr(jax.config, k) for k in flags0}
print(json.dumps({"flags": [flags0, flags1], "backend": [backend0, matplotlib.rcParams["backend"]],
                  "env_run": sorted(set(env1.items()) ^ set(dict(os.environ).items())),
                  "dtype": str(ds["t_capture"].dtype)}))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "JAX_ENABLE_X64")}
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "m.png")], capture_output=True, text=True,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["flags"][0] == r["flags"][1] and r["flags"][0]["jax_enable_x64"] is False
    assert r["backend"][0] == r["backend"][1]
    assert r["env_run"] == [], r["env_run"]
    assert r["dtype"] == "float64", "the float64 map ran in x64 mode, inside a context"
    assert (tmp_path / "m.png").exists()


@pytest.mark.slow
def test_import_spong_mj_imports_nothing_heavy():
    proc = subprocess.run([sys.executable, "-c", "import os, sys; e = dict(os.environ); import spong_mj;"
                           " print(sorted(m for m in ('jax', 'mujoco', 'matplotlib') if m in sys.modules),"
                           " e == dict(os.environ), sorted(spong_mj.__all__)[:3])"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("]")[0] == "[" and " True" in proc.stdout


def test_map_dataset_round_trips_and_old_files_open(tmp_path):
    ds = sm.gain_map("pfl1", kp=np.linspace(20, 44, 3), kd=[5.0, 11.0], duration=1.0, window=0.5, engine="analytic")
    assert dict(ds.sizes) == {"kp": 3, "kd": 2} and ds.attrs["kind"] == "spong_mj gain map"
    for suffix in (".npz", ".nc"):
        path = sm.save_map(ds, tmp_path / f"m{suffix}")
        back = sm.open_map(path)
        for k in ds.data_vars:
            np.testing.assert_array_equal(back[k].values, ds[k].values)
        assert back.attrs["config"] == ds.attrs["config"]
    old = sm.open_map(ROOT / "sweeps" / "large_pfl1_h100.npz")  # written before the law protocol
    config = sm.config_from_meta(old.attrs)
    assert config.gain_axes()["kp"][-1] == 48.0 and config.law is sm.PFL1


@pytest.mark.slow
def test_the_committed_default_map_is_reproduced_on_a_subgrid():
    """Regression oracle: every 4th kp and kd cell of the default map (MJX, float32), computed anew as `make map`
    computes it (a fresh process, x64 off), gives the committed verdicts."""
    script = """
import sys, numpy as np, spong_mj as sm
ref = sm.open_map(sys.argv[1])
config = sm.config_from_meta(ref.attrs)
ds = sm.gain_map(config.law, kp=ref["kp"].values[::4], kd=ref["kd"].values[::4], duration=config.duration,
                 engine=config.engine, dtype=config.dtype)
for name in ("captured", "status", "t_capture", "peak_torque"):
    np.testing.assert_array_equal(ds[name].values, ref[name].values[::4, ::4])
print("cells", ds["captured"].size, "captured", int(ds["captured"].sum()))
"""
    proc = run_fresh_python(script, ROOT / "sweeps" / "reference" / "default_pfl1.npz")
    assert proc.returncode == 0, proc.stderr
    assert "cells 48 captured" in proc.stdout


@pytest.mark.slow
def test_the_compile_cache_is_used_on_the_second_run(tmp_path):
    """A repeated command loads its traced program (`spong_mj.engines._compile.programs`) and its compiled program from
    JAX's persistent cache (counted by JAX's own monitoring events, recorded in meta['timing']), and the
    LQR's Riccati solution from beside them."""
    env = {**os.environ, "SPONG_MJ_COMPILE_CACHE": str(tmp_path / "cache")}
    env.pop("JAX_ENABLE_X64", None)
    counts = []
    for i in range(2):
        out = tmp_path / f"m{i}.npz"
        proc = subprocess.run([sys.executable, "-m", "spong_mj.sweep", "--kp", "20:44:2", "--kd", "5:11:2",
                               "--duration", "1", "--window", "0.5", "--engine", "analytic", "--no-progress",
                               "--out", str(out)], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr
        timing = sm.open_map(out).attrs["timing"]
        counts.append((timing["compile_cache"], timing["program"]))
    # the second run neither traces (the exported program is loaded) nor compiles (XLA's cache)
    assert counts == [({"hits": 0, "misses": 1}, "exported"), ({"hits": 1, "misses": 0}, "loaded")]
    assert len(list((tmp_path / "cache" / "spong_mj-programs" / "riccati").glob("*.f8"))) == 1
    first, second = sm.open_map(tmp_path / "m0.npz"), sm.open_map(tmp_path / "m1.npz")
    for name in first.data_vars:
        np.testing.assert_array_equal(second[name].values, first[name].values)
    off = subprocess.run([sys.executable, "-m", "spong_mj.sweep", "--kp", "20:44:2", "--kd", "5:11:2", "--duration",
                          "1", "--window", "0.5", "--engine", "analytic", "--no-progress", "--no-compile-cache",
                          "--out", str(tmp_path / "off.npz")], capture_output=True, text=True, env=env)
    assert off.returncode == 0 and sm.open_map(tmp_path / "off.npz").attrs["timing"]["compile_cache"]["hits"] == 0


@pytest.mark.slow
def test_a_repeated_mjx_map_loads_its_program_without_building_an_mjx_model(tmp_path):
    """The MJX model is built when the batch is traced: a repeated map loads its program and imports no
    MJX (nor trimesh and scipy.spatial, which MJX imports), with the same arrays."""
    env = {**os.environ, "SPONG_MJ_COMPILE_CACHE": str(tmp_path / "cache")}
    env.pop("JAX_ENABLE_X64", None)
    runs = []
    for i in range(2):
        out = tmp_path / f"m{i}.npz"
        proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "spong_mj.sweep", "--kp", "20:44:2", "--kd",
                               "5:11:2", "--duration", "1", "--window", "0.5", "--no-progress", "--out", str(out)],
                              capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
        assert "jax" in imported  # the log is the command's imports
        timing = sm.open_map(out).attrs["timing"]
        runs.append((timing["program"], timing["compile_cache"], "mujoco.mjx" in imported, "trimesh" in imported))
    # the MJX model is built before the compile JAX's cache events are counted in (BatchRunner.prepare)
    assert runs == [("exported", {"hits": 0, "misses": 1}, True, True), ("loaded", {"hits": 1, "misses": 0}, False, False)]
    first, second = sm.open_map(tmp_path / "m0.npz"), sm.open_map(tmp_path / "m1.npz")
    assert first.attrs["engine"] == "mjx"
    for name in first.data_vars:
        np.testing.assert_array_equal(second[name].values, first[name].values)


@pytest.mark.slow
def test_a_repeated_simulate_reads_the_riccati_solution_and_imports_no_scipy(tmp_path):
    """`simulate` on MuJoCo C imports no JAX (the compile cache set in JAX's environment variables), so with
    the LQR's Riccati solution kept (the compile cache's folder) a repeated command imports no scipy.linalg
    (0.1-0.3 s) and gives the same trajectory.
    (A map on the CPU imports it all the same: jax.export loads LAPACK from scipy for CPU programs.)"""
    env = {**os.environ, "SPONG_MJ_COMPILE_CACHE": str(tmp_path / "cache")}
    env.pop("JAX_ENABLE_X64", None)
    imports = []
    for i in range(2):
        proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "spong_mj.simulate", "--kp", "40", "--kd",
                               "8", "--duration", "2", "--out", str(tmp_path / f"t{i}.npz")],
                              capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        imports.append({line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()
                        if line.startswith("import time:")})
    assert "mujoco" in imports[1] and not {"jax"} & (imports[0] | imports[1])  # the log is the command's imports
    assert ["scipy.linalg" in names for names in imports] == [True, False]
    first, second = (np.load(tmp_path / f"t{i}.npz") for i in range(2))
    for name in ("t", "q1", "q2", "dq1", "dq2", "tau", "mode"):
        np.testing.assert_array_equal(second[name], first[name])


CACHE_BEFORE_JAX = """
import os, sys
from spong_mj.core.caches import default_folder, use_compile_cache
folder = use_compile_cache()
assert "jax" not in sys.modules
import jax
print(folder, default_folder(), jax.config.jax_compilation_cache_dir,
      jax.config.jax_persistent_cache_min_compile_time_secs)
"""


def test_the_compile_cache_turned_on_before_jax_is_imported_is_jaxs_once_imported(tmp_path):
    """use_compile_cache() where JAX is not imported (a MuJoCo C command) sets JAX's environment variables: JAX,
    imported after, has the folder and the threshold the call gives; a folder the user chose stays theirs."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}

    def run(**extra):
        proc = subprocess.run([sys.executable, "-c", CACHE_BEFORE_JAX], capture_output=True, text=True,
                              env={**env, **extra})
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc.stdout.split()

    ours = str(tmp_path / "ours")
    assert run(SPONG_MJ_COMPILE_CACHE=ours) == [ours, f"{ours}/spong_mj-programs", ours, "0.0"]
    theirs = str(tmp_path / "theirs")
    assert run(SPONG_MJ_COMPILE_CACHE="", JAX_COMPILATION_CACHE_DIR=theirs) == [
        theirs, f"{theirs}/spong_mj-programs", theirs, "1.0"]


@pytest.mark.slow
def test_user_law_in_the_robustness_ranking(tmp_path, capsys):
    """A user's law is a candidate of the robustness ranking (the command runs `rank_robustness`), its
    row the share of the plants that simulate() captures one by one."""
    from spong_mj.cli.robustness import main

    model = sm.load_model()
    plants = plant_set_values(model, [("m2", 10.0, 2)], {})
    direct = [sm.simulate(userlaws.BANG_BANG, u=30.0, duration=8.0, plant_set={"m2": m2}, engine="analytic",
                          dtype="float32").captured for m2 in plants["m2"]]
    out = tmp_path / "r.json"
    assert main(["--vary", "m2=±10:2", "--engine", "analytic", "--controller", "userlaws:BANG_BANG", "--gain", "u=30",
                 "--duration", "8", "--out", str(out)]) == 0
    assert "  bang_bang (u 30): " in capsys.readouterr().out
    report = json.loads(out.read_text())
    pump = next(r for r in report["rows"] if r["law"] == "bang_bang")
    assert pump["n_plants"] == 2 and pump["captured_fraction"] == np.mean(direct)
    assert {r["law"] for r in report["rows"]} == {"pfl1", "pfl2", "energy", "bang_bang"}


@pytest.mark.slow
@pytest.mark.parametrize("feedback", ["continuous", "zoh"])
def test_simulate_with_plant_set_keeps_the_nominal_model_in_the_controller(feedback):
    """A map with plant factors gives the controller the nominal model (its M and bias in the PFL
    torque, its LQR); simulate(plant_set=...) on every engine does the same, so --verify re-simulates
    such a map's cells as the map ran them."""
    common = dict(kp=[40.0], kd=[8.0], duration=3.0, window=0.5, feedback=feedback, dtype="float64")
    ds = sm.gain_map("pfl1", engine="analytic", vary=[("m2", 20.0, 3)], **common)
    nominal_m2 = sm.load_model().params.m2
    peaks = []
    for i, factor in enumerate(ds["m2"].values):
        cell = ds.isel(kp=0, kd=0, m2=i)
        for engine in ("mujoco", "analytic"):
            traj = sm.simulate("pfl1", kp=40.0, kd=8.0, duration=3.0, window=0.5, feedback=feedback, engine=engine,
                               plant_set={"m2": factor * nominal_m2})
            for name in ("peak_torque", "peak_energy", "final_error"):
                np.testing.assert_allclose(float(getattr(traj.verdict, name)), float(cell[name]), rtol=1e-9,
                                           err_msg=f"{name}, m2 x {factor}, {engine}")
            assert bool(traj.captured) == bool(cell["captured"])
        peaks.append(float(cell["peak_torque"]))
    assert len(set(peaks)) == 3, "the plant factors must change the run"


@pytest.mark.slow
def test_disturbed_runs_with_plant_set_keep_the_nominal_model_in_the_controller(model):
    """The disturbed MuJoCo C loop (the controller's terms at the sensed state) equals the batch
    runner that scores run, the controller on the nominal model and the plant's m2 changed."""
    from spong_mj.control.supervisor import ControllerConfig
    from spong_mj.engines.batch import BatchRunner, CellSpec

    dist = sm.Disturbances(damping=(0.1, 0.05), velocity_noise=0.02, torque_response=0.5, seed=3)
    runner = BatchRunner(model, ControllerConfig.for_law("pfl1", kp=40.0, kd=8.0, feedback="zoh"), CellSpec(plant=("m2",)),
                         duration=3.0, x0=DEFAULT_X0, engine="analytic", dtype="float64",
                         rule=sm.SuccessRule(window=0.5), controller_params=model.params, disturbances=dist)
    batch = runner({"m2": np.array([1.2, model.params.m2])})
    for i, m2 in enumerate((1.2, model.params.m2)):
        run = sm.simulate("pfl1", kp=40.0, kd=8.0, duration=3.0, window=0.5, feedback="zoh", engine="mujoco",
                          plant_set={"m2": m2}, disturbances=dist).verdict
        for name in ("peak_torque", "peak_energy", "final_error"):
            np.testing.assert_allclose(float(getattr(run, name)), batch[name][i], rtol=1e-9, err_msg=f"{name}, m2 {m2}")
    assert batch["peak_torque"][0] != batch["peak_torque"][1]


def test_the_capabilities_take_the_controller_first_then_keywords_only():
    """One signature style (issue 1/5, item 4): a capability takes at most its controller (or, for a
    population, the controller and its gains; for cards, their settings) by position, all else by keyword,
    and every keyword has a default (but random_search's budget)."""
    import inspect

    leading = {"simulate": ["controller"], "gain_map": ["controller"], "score": ["controller"],
               "tune": ["controller"], "random_search": ["controller"], "tune_config": ["controller"],
               "sweep_config": ["controller"], "score_population": ["config", "gains"], "score_cards": ["settings"],
               "basin_of_attraction": [], "rank_robustness": [], "validation_report": []}
    for name, want in leading.items():
        params = inspect.signature(getattr(sm, name)).parameters.values()
        positional = [p.name for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        required = [p.name for p in params if p.default is p.empty and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        assert positional == want, name
        assert required == (["config"] if name == "score_population" else ["evaluations"] if name == "random_search"
                            else []), name
