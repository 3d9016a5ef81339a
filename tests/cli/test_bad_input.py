"""Issue 10, "What a new user hit": one test per numbered item.

Command-line items run through `python -m spong_mj.<command>`: a refusal exits with status 2 and one
line on stderr, no traceback, and leaves every file as it was.  To keep this file fast, the refusals
run in this process, one after the other, each as the command's entry point runs it (tests/commands.py);
the map, its interrupted and resumed sweep and its rerun run the command's own process.
"""

import functools
import hashlib
import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from spong_mj.core.errors import InputError
from spong_mj.maps.files import open_map, save_map

sys.path.insert(0, str(Path(__file__).parents[1]))
from commands import run_command  # noqa: E402
from stopped import sweep_stopped_after  # noqa: E402

TINY = ["--kp", "20:44:2", "--kd", "5:11:2", "--duration", "1", "--window", "0.5", "--engine", "analytic"]
QUIET = [*TINY, "--no-progress"]


def cli(command: str, *args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"spong_mj.{command}", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def snapshot(folder: Path) -> dict[str, tuple]:
    """Every file (its hash and mtime) and folder under `folder`."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
            if p.is_file() else "folder" for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder with a tiny map (made by the CLI, progress shown), a smaller one, broken files."""
    work = tmp_path_factory.mktemp("new_user")
    made = cli("sweep", *TINY, "--out", "map.npz", cwd=work)
    assert made.returncode == 0, made.stderr
    ds = open_map(work / "map.npz")
    save_map(ds.isel(kp=[0]), work / "small.npz")
    (work / "truncated.npz").write_bytes((work / "map.npz").read_bytes()[:500])
    (work / "text.npz").write_text("not an archive\n")
    (work / "binary.toml").write_bytes(bytes(range(256)))
    (work / "folder").mkdir()
    (work / "keys.toml").write_text('preset = "default"\nverify = 1\nno_progress = true\nforce = true\n'
                                    'out = "/proc/keys.npz"\n')
    (work / "show.toml").write_text('show = "map.npz"\n')
    (work / "made.stderr").write_text(made.stderr)
    return work


REFUSALS = {  # item: [(command, args, words the one line must hold)]
    1: [("sweep", ["--compare", "map.npz", "small.npz"], ["different axes", "kp has 2 values", "vs 1"])],
    2: [("sweep", ["--show", "truncated.npz"], ["cannot read truncated.npz"]),
        ("render", ["--from-sweep", "truncated.npz", "--cell", "20,5"], ["cannot read truncated.npz"]),
        ("render", ["--trajectory", "text.npz"], ["cannot read text.npz", "not an .npz archive"]),
        ("robustness", ["--map", "truncated.npz", "--out", "r.json"], ["cannot read truncated.npz"])],
    3: [("sweep", [*QUIET, "--out", "/proc/x.npz"], ["/proc is not writable"]),
        ("simulate", ["--out", "/sys/x.npz"], ["/sys is not writable"]),
        ("render", ["--out", "/proc/x.mp4", "--no-progress"], ["/proc is not writable"]),
        ("basin", ["--out", "/sys/x.npz"], ["/sys is not writable"]),
        ("robustness", ["--out", "/proc/x.json"], ["/proc is not writable"])],
    4: [("sweep", ["--kp", "1:50:100000", "--kd", "1:15:100000", "--out", "big.npz"],
         ["a map of 10,000,000,000 cells needs", "GiB of memory", "use at most"]),
        ("sweep", ["--kp", "1:50:1000000000", "--out", "big.npz"], ["--kp with 1,000,000,000 values", "use at most"])],
    5: [("simulate", ["--duration", "1e12"], ["--duration 1e+12 s", "at most"]),
        ("validate", ["--states", "1e12"], ["--states 1,000,000,000,000", "at most --states"]),
        ("basin", ["--grid", "100000", "--out", "b.npz"], ["--grid 100,000", "at most --grid"]),
        ("basin", ["--samples", "1e10", "--out", "b.npz"], ["--samples 10,000,000,000", "at most --samples"])],
    6: [("sweep", ["--config", "binary.toml"], ["cannot parse binary.toml as TOML"])],
    8: [("sweep", [*QUIET[:3], "5:11:3", *QUIET[4:], "--out", "map.npz"],
         ["map.npz exists and holds the map of another configuration", "--force"])],
    9: [("figures", ["--only", ""], ["names no figure"])],
    13: [("sweep", ["--window", "10", "--duration", "2", "--out", "w.npz"], ["--window 10 s is longer than the run"]),
         ("sweep", ["--delay", "100000", "--out", "d.npz"], ["--delay 100000 s", "shorter than the run"]),
         ("sweep", ["--show", "map.npz", "--kp", "40"], ["--kp: not used with --show"]),
         ("simulate", ["--alpha", "1"], ["alpha is not a gain of pfl1"]),
         ("simulate", ["--controller", "pfl2", "--k1", "1"], ["k1 is not a gain of pfl2"])],
    14: [("sweep", ["--config", "folder"], ["folder is a folder"]),
         ("sweep", ["--show", "folder"], ["folder is a folder"]),
         ("simulate", ["--model", "folder"], ["folder is a folder, not a model file"])],
    21: [("sweep", ["--config", "keys.toml"], ["/proc is not writable"]),
         ("sweep", ["--config", "show.toml"], ["'show' is a command-line action"])],
}


@pytest.fixture(scope="module")
def refused(work):
    """Every refusal of REFUSALS (item -> [(case, CompletedProcess)]), each as `python -m spong_mj.<command>`
    runs it, in this process (tests/commands.py; test_07, test_08 and test_18 run the command's process);
    the files of `work` must be unchanged."""
    before = snapshot(work)
    results = {}
    for item, cases in REFUSALS.items():
        for case in cases:
            results.setdefault(item, []).append((case, run_command(case[0], *case[1], cwd=work)))
    assert snapshot(work) == before, "a refused command changed a file"
    return results


def check_refusals(refused, item: int) -> None:
    for (command, args, words), proc in refused[item]:
        what = f"{command} {shlex.join(args)}: {proc.stderr}"
        assert proc.returncode == 2, what
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, what
        for word in words:
            assert word in proc.stderr, what
        assert not proc.stdout.strip(), f"{command} {shlex.join(args)} did work before refusing: {proc.stdout}"


def test_01_compare_of_maps_of_different_sizes(refused):
    check_refusals(refused, 1)


def test_02_corrupted_and_text_npz(refused):
    check_refusals(refused, 2)


def test_03_unwritable_out_refused_before_any_work(refused):
    check_refusals(refused, 3)


def test_04_huge_map_refused_with_its_size(refused, tmp_path, monkeypatch):
    check_refusals(refused, 4)
    from spong_mj.core import files
    from spong_mj.maps.gain_map import check_size

    monkeypatch.setattr(files.shutil, "disk_usage", lambda _: SimpleNamespace(free=1000))
    with pytest.raises(InputError, match=r"a map of 1,000 cells needs 58.6 KiB on disk, .* has 1000 bytes free"):
        check_size(1000, 2, folder=tmp_path, copies=2)


def test_05_huge_runs_refused_before_allocating(refused):
    check_refusals(refused, 5)


def test_06_binary_config(refused):
    check_refusals(refused, 6)


@pytest.fixture(scope="module")
def interrupted(work):
    """A sweep stopped by Ctrl-C after 2 of its chunks (32 cells of one a chunk: at least 4 chunks on up to 8
    CPU devices, so the stop falls part-way)."""
    args = ["--kp", "20:44:8", "--kd", "5:11:4", "--duration", "1", "--window", "0.5", "--engine", "analytic",
            "--chunk", "1", "--no-progress", "--out", "resumed.npz"]
    partial = work / "resumed.npz.partial"
    # a fresh start even where pytest-xdist set this module's fixtures up again (`resumed` writes resumed.npz)
    (work / "resumed.npz").unlink(missing_ok=True)
    shutil.rmtree(partial, ignore_errors=True)
    proc = sweep_stopped_after(2, signal.SIGINT, args, cwd=work)
    if proc.returncode != 130:  # say what the sweep did instead
        pytest.fail(f"the sweep was not stopped after its 2nd chunk: exit {proc.returncode}; stdout:"
                    f" {proc.stdout[-1500:]!r}; stderr: {proc.stderr[-500:]!r}")
    return args, proc.returncode, proc.stderr, sorted(partial.glob("chunk_*.npz"))


@pytest.fixture(scope="module")
def resumed(work, interrupted):
    """The interrupted sweep rerun with --force over another configuration's map, one chunk corrupted."""
    args, _, _, chunks = interrupted
    assert 2 <= len(chunks) < 8  # stopped part-way
    chunks[0].write_bytes(chunks[0].read_bytes()[:100])
    shutil.copy(work / "map.npz", work / "resumed.npz")
    return len(chunks), cli("sweep", *args, "--force", cwd=work)


@pytest.mark.slow
def test_07_corrupted_chunk_is_recomputed(work, resumed):
    n_chunks, proc = resumed
    assert proc.returncode == 0, proc.stderr
    assert "unreadable or incomplete; computing that chunk again" in proc.stdout
    ds = open_map(work / "resumed.npz")
    assert ds.attrs["timing"]["resumed_chunks"] == n_chunks - 1 and ds["captured"].shape == (8, 4)


@pytest.fixture(scope="module")
def rerun(work, refused):
    """The map's own command again, with --verify 1000000 (progress shown); the map's timing before."""
    before = open_map(work / "map.npz").attrs["timing"]
    return before, cli("sweep", *TINY, "--out", "map.npz", "--verify", "1000000", cwd=work)


@pytest.mark.slow
def test_08_existing_out_reused_or_refused(work, refused, resumed, rerun):
    check_refusals(refused, 8)  # another configuration: refused
    assert resumed[1].returncode == 0  # ... unless --force (test_07: another map overwritten)
    before, proc = rerun  # the same configuration: reused
    assert proc.returncode == 0, proc.stderr
    assert "reused, no cells run" in proc.stdout and "compiled" not in proc.stdout
    assert "cells captured" in proc.stdout and (work / "map.png").exists()
    assert open_map(work / "map.npz").attrs["timing"] == before


def test_09_empty_figure_selection(refused, work):
    check_refusals(refused, 9)
    assert not (work / "renders").exists()


@pytest.fixture(scope="module")
def rho_map():
    """A tiny Sigma1 map over kp x kd x rho around the documented (40, 8), in memory (out=None)."""
    from spong_mj.maps.gain_map import gain_map

    return gain_map("pfl1", kp=[36.0, 44.0], kd=[6.0, 10.0], rho=[10.0, 30.0, 100.0], duration=1.0, window=0.5,
                    engine="analytic", log=lambda _: None)


def drawn(ds, monkeypatch, tmp_path):
    """The matplotlib Figure plot_map draws for ds."""
    from spong_mj.viz import plots

    figures = []
    monkeypatch.setattr(plots, "save", lambda fig, path: figures.append(fig) or Path(path))
    plots.plot_map(ds, tmp_path / "map.png")
    return figures[0]


def test_10_rho_axis_no_fixed_level(rho_map, monkeypatch, tmp_path):
    from spong_mj.maps.analysis import summary

    assert "< 30" not in summary(rho_map)
    title = drawn(rho_map, monkeypatch, tmp_path)._suptitle.get_text()
    assert "< 30" not in title and "< rho" in title


def test_11_robust_summary_in_percent(rho_map):
    from spong_mj.maps.analysis import summary

    robust = rho_map.assign(robust_fraction=(rho_map["captured"].dims, np.ones(rho_map["captured"].shape)))
    assert "(100 % of plants)" in summary(robust)


@pytest.mark.slow
def test_12_verify_clamped_with_a_note_and_a_progress_bar(work, rerun):
    proc = rerun[1]
    assert proc.returncode == 0, proc.stderr
    assert "verifying 4 random cells on MuJoCo C (float64) (the map has 4 cells)" in proc.stdout
    assert "of 4 verdicts agree" in proc.stdout
    assert "verify on MuJoCo C" in proc.stderr and "4/4" in proc.stderr  # item 17: a tqdm bar
    assert open_map(work / "map.npz").attrs["verify"]["n"] == 4


def test_13_options_that_cannot_work_or_are_ignored(refused):
    check_refusals(refused, 13)


def test_14_folder_given_for_a_file(refused):
    check_refusals(refused, 14)


def test_15_gain_map_in_memory(rho_map):
    assert rho_map["captured"].shape == (2, 2, 3) and rho_map.attrs["n_cells"] == 12  # gain_map(out=None)


def test_15_batch_runner_without_x0(model):
    from spong_mj.control.supervisor import ControllerConfig
    from spong_mj.engines.batch import BatchRunner, CellSpec

    with pytest.raises(InputError, match="x0"):
        runner = BatchRunner(model, ControllerConfig.for_law("pfl1"), CellSpec(gains=("kp",)), duration=0.01,
                             x0=None, engine="analytic")
        runner({"kp": np.array([40.0])})


def test_17_long_jobs_say_what_they_do(work, model, monkeypatch, tmp_path, capsys):
    # the sweep: a line before set-up and compile, then the bar (test_12: the verify bar)
    err = (work / "made.stderr").read_text()
    assert err.index("setting up the analytic engine and compiling") < err.index("pfl1 map")
    # the MuJoCo C loop (simulate, render's pre-simulation): how long it will take, before it runs
    from spong_mj.cli import announce_run
    from spong_mj.control.supervisor import ControllerConfig

    announce_run(model, ControllerConfig.for_law("pfl1"), np.array([-np.pi / 2 + 0.1, 0, 0, 0]), 6.0, 1e-3)
    assert "simulating 6 s (6,000 RK4 steps) on MuJoCo C: about" in capsys.readouterr().err


@pytest.mark.slow
def test_18_interrupt_prints_the_resume_command(interrupted):
    args, returncode, err, _ = interrupted
    assert returncode == 130, err
    assert f"resume with: python -m spong_mj.sweep {shlex.join(args)}" in err


@pytest.mark.slow
def test_19_compare_maps_go_under_out(monkeypatch, tmp_path, capsys):
    from spong_mj.cli.figures import main
    from spong_mj.viz import paper_figures as figures

    monkeypatch.setitem(figures.FIGURES, "compare", functools.partial(figures.fig_compare, n=2, duration=3.0))
    monkeypatch.chdir(tmp_path)
    assert main(["--only", "compare", "--out", "figs"]) == 0
    assert sorted(p.name for p in (tmp_path / "figs").glob("compare_*.npz")) == \
        ["compare_energy.npz", "compare_pfl1.npz", "compare_pfl2.npz"]
    assert not (tmp_path / "sweeps").exists()
    err = capsys.readouterr().err
    assert all(f"compare: {law} map" in err for law in ("pfl1", "pfl2", "energy"))  # item 17: a bar per map


def test_21_config_keys(refused):
    check_refusals(refused, 21)  # keys.toml: preset, verify, no_progress, force accepted, out used


def test_23_runs_folder_ignored():
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run(["git", "-C", str(root), "check-ignore", "-q", "runs/pfl1.npz"])
    assert proc.returncode == 0


def test_24_results_name_the_model_without_a_machine_path(work, model, tmp_path, monkeypatch):
    from spong_mj.control.supervisor import ControllerConfig
    from spong_mj.engines.trajectory import simulate
    from spong_mj.maps.files import load_trajectory, save_trajectory
    from spong_mj.model.mjcf import load_model

    assert open_map(work / "map.npz").attrs["model"] == "packaged default"
    x0 = np.array([-np.pi / 2 + 0.1, 0, 0, 0])
    config = ControllerConfig.for_law("pfl1")
    save_trajectory(tmp_path / "t.npz", simulate(model, config, x0, 0.01))
    assert load_trajectory(tmp_path / "t.npz")[1]["model"] == "packaged default"
    (tmp_path / "mine").mkdir()
    shutil.copy(model.source, tmp_path / "mine" / "acrobot.xml")
    monkeypatch.chdir(tmp_path)
    save_trajectory("u.npz", simulate(load_model(tmp_path / "mine" / "acrobot.xml"), config, x0, 0.01))
    assert load_trajectory("u.npz")[1]["model"] == str(Path("mine") / "acrobot.xml")


def test_25_map_titles_and_marks(rho_map, monkeypatch, tmp_path):
    fig = drawn(rho_map, monkeypatch, tmp_path)
    title = fig._suptitle.get_text()
    assert "Σ₁" in title and "x̃ᵀSx̃" in title and title.count("\n") == 1
    legend = [t.get_text() for t in fig.legends[0].get_texts()]  # the marks explained below the panels
    assert "documented gains (40, 8)" in legend and not any(ax.texts for ax in fig.axes)
    robust = rho_map.assign(robust_fraction=(rho_map["captured"].dims, np.ones(rho_map["captured"].shape)))
    fig = drawn(robust, monkeypatch, tmp_path)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "no plant captured" in legend and "not captured" not in legend
    assert "fraction of plants captured" in [ax.get_ylabel() for ax in fig.axes]  # the colour bar's
