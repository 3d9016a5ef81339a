import subprocess
import sys

import numpy as np
import pytest

from spong_mj.results import load_trajectory
from spong_mj.cli.simulate import main


def test_help():
    proc = subprocess.run([sys.executable, "-m", "spong_mj.simulate", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    for flag in ("--controller", "--kp", "--kd", "--alpha", "--duration", "--dt", "--feedback", "--capture",
                 "--x0", "--no-switch", "--torque-limit", "--out"):
        assert flag in proc.stdout


def test_run_writes_trajectory(tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["--controller", "lqr", "--x0", "pi/2+0.01,0,0,0", "--duration", "5", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "LQR balance only" in text and "Balanced" in text and "peak |tau|" in text
    arrays, meta = load_trajectory(out)
    assert set(arrays) == {"t", "q1", "q2", "dq1", "dq2", "tau", "mode", "energy"}
    assert len(arrays["t"]) == 5001 and arrays["t"][-1] == pytest.approx(5.0)
    assert arrays["q1"][0] == pytest.approx(np.pi / 2 + 0.01)
    assert meta["controller"]["law"] == "lqr" and meta["verdict"]["captured"] is True
    assert meta["engine"] == "mujoco" and meta["integrator"] == "RK4" and len(meta["K"]) == 4
    assert abs(arrays["q1"][-1] - np.pi / 2) < 1e-3


def test_summary_reports_capture_time(capsys):
    assert main(["--controller", "pfl1", "--duration", "6"]) == 0
    out = capsys.readouterr().out
    assert "Sigma1" in out and "Captured: the LQR took over at t = 1.8" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--kp", "-3"], "argument --kp: '-3' must be a finite number > 0"),
        (["--kd", "nan"], "argument --kd: 'nan' must be a finite number > 0"),
        (["--controller", "pid"], "controller 'pid' unknown; allowed: pfl1, pfl2, energy, lqr"),
        (["--duration", "0"], "argument --duration: '0' must be a finite number > 0"),
        (["--duration", "1.0005"], "whole multiple of dt"),
        (["--x0", "1,2,3"], "--x0 expects 4 comma-separated numbers"),
        (["--capture", "sphere:3"], "expected RHO, lyapunov:RHO or box:ANGLE,RATE"),
        (["--torque-limit", "0"], "argument --torque-limit: '0' must be a finite number > 0"),
        (["--out", "/proc/nope/x.npz"], "cannot create folder"),
        (["--out", "run.txt"], "must end in .npz"),
        (["--set", "m1=0"], "m1 must be > 0"),
    ],
)
def test_bad_input(args, message):
    short = [] if "--duration" in args else ["--duration", "0.01"]
    proc = subprocess.run([sys.executable, "-m", "spong_mj.simulate", *short, *args], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
