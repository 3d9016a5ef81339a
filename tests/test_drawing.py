"""spong_mj.drawing: the heatmap drawn by the second process is, byte for byte, the one drawn here."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from spong_mj import plots
from spong_mj.drawing import Drawer
from spong_mj.results import open_map

REFERENCE = Path(__file__).parents[1] / "sweeps" / "reference" / "default_pfl1.npz"


@pytest.fixture(scope="module")
def ds():
    return open_map(REFERENCE)


def test_the_process_draws_what_plot_map_draws(ds, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with Drawer() as drawer:
        pid = drawer.pid
        assert pid is not None
        got = drawer.plot_map(ds, "there.png")  # relative to this process's folder
        assert drawer.pid == pid
        own = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, pid) == min(19, own + 10)  # it yields the cores to this one
    assert got == Path("there.png")
    assert got.read_bytes() == plots.plot_map(ds, tmp_path / "here.png").read_bytes()
    assert drawer.pid is None
    with pytest.raises(ProcessLookupError):  # closed: the process has ended
        os.kill(pid, 0)


def test_its_exceptions_are_raised_here(ds, tmp_path):
    broken = ds.drop_vars("captured")
    with pytest.raises(KeyError) as here:
        plots.plot_map(broken, tmp_path / "here.png")
    with Drawer() as drawer, pytest.raises(KeyError) as there:
        drawer.plot_map(broken, tmp_path / "there.png")
    assert str(there.value) == str(here.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no file, not even a temporary one


def test_a_dead_process_or_none_draws_here(ds, tmp_path):
    want = plots.plot_map(ds, tmp_path / "want.png").read_bytes()
    with Drawer() as drawer:
        os.kill(drawer.pid, signal.SIGKILL)
        assert drawer.plot_map(ds, tmp_path / "after_death.png").read_bytes() == want
        assert drawer.pid is None
    with Drawer() as drawer:  # what cannot be pickled is drawn here, and the process stays for the next
        odd = ds.copy()
        odd.attrs["not_picklable"] = lambda: None
        assert drawer.plot_map(odd, tmp_path / "unpicklable.png").read_bytes() == want
        assert drawer.pid is not None
    with Drawer(process=False) as drawer:
        assert drawer.pid is None
        assert drawer.plot_map(ds, tmp_path / "no_process.png").read_bytes() == want


def test_the_sweep_command_leaves_matplotlib_to_the_drawer(tmp_path):
    tiny = ["--kp", "20:44:2", "--kd", "5:11:2", "--duration", "1", "--window", "0.5", "--engine", "analytic"]
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "spong_mj.sweep", *tiny, "--no-progress",
                           "--out", "map.npz"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert "jax" in imported and "xarray" in imported  # the log is this process's imports
    assert not any(name.split(".")[0] == "matplotlib" for name in imported)
    assert "wrote map.npz and map.png" in proc.stdout
    drawn_here = plots.plot_map(open_map(tmp_path / "map.npz"), tmp_path / "here.png")
    assert (tmp_path / "map.png").read_bytes() == drawn_here.read_bytes()
