import numpy as np
import pytest

from spong_mj.cli.simulate import main
from spong_mj.maps.files import load_trajectory


def test_help(command):
    proc = command("simulate", "--help")
    assert proc.returncode == 0
    for flag in ("--controller", "--kp", "--kd", "--alpha", "--duration", "--dt", "--feedback", "--capture",
                 "--x0", "--no-switch", "--torque-limit", "--out", "--plant-set", "--damping", "--pulses", "--seed"):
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
        (["--torque-limit", "0"], "argument --torque-limit: '0' must be a number > 0 (inf for none)"),
        (["--out", "/proc/nope/x.npz"], "cannot create folder"),
        (["--out", "run.txt"], "must end in .npz"),
        (["--set", "m1=0"], "m1 must be > 0"),
    ],
)
def test_bad_input(args, message, command):
    short = [] if "--duration" in args else ["--duration", "0.01"]
    proc = command("simulate", *short, *args)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plant_set_and_disturbances_from_the_command_line(tmp_path, capsys):
    """simulate --plant-set and the disturbance flags run what spong_mj.simulate runs with them."""
    import spong_mj as sm

    out = tmp_path / "disturbed.npz"
    assert main(["--plant-set", "m2=1.2", "--damping", "0.1,0.05", "--coulomb", "0,0.2", "--velocity-noise", "0.02",
                 "--torque-response", "0.5", "--delay", "0.004", "--pulses", "--seed", "7", "--feedback", "zoh",
                 "--duration", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert ("Disturbances: damping 0.1, 0.05 N m s/rad, coulomb 0, 0.2 N m, velocity noise 0.02 rad/s, torque response"
            " 0.5, delay 0.004 s, torque pulses (seed 7). Plant: m2 = 1.2 (the controller's model: m2 = 1).") in text
    dist = sm.Disturbances(damping=(0.1, 0.05), coulomb=(0.0, 0.2), velocity_noise=0.02, torque_response=0.5,
                           delay=0.004, pulses=sm.Pulses(), seed=7)
    ref = sm.simulate("pfl1", duration=3.0, feedback="zoh", plant_set={"m2": 1.2}, disturbances=dist)
    arrays, meta = load_trajectory(out)
    np.testing.assert_array_equal(np.stack([arrays[k] for k in ("q1", "q2", "dq1", "dq2")], 1), ref.x)
    assert meta["params"]["m2"] == 1.2 and meta["controller_params"]["m2"] == 1.0 and meta["disturbances"]["seed"] == 7


@pytest.mark.parametrize("args, message", [
    (["--damping", "0.1"], "--damping expects two finite numbers >= 0 (shoulder,elbow), got '0.1'"),
    (["--velocity-noise", "0.02"], "model a sampled controller: use feedback 'zoh'"),
    (["--plant-set", "m9=1"], "unknown parameter 'm9' in --plant-set"),
    (["--delay", "0.0015", "--feedback", "zoh"], "delay 0.0015 s must be a whole number of steps of dt 0.001 s"),
    (["--seed", "-1", "--pulses"], "seed must be a whole number in [0, 2^32), got -1"),
])
def test_bad_disturbances_are_refused_before_the_run(args, message):
    from spong_mj.core.errors import InputError

    with pytest.raises(InputError) as err:
        main(["--duration", "0.01", *args])
    assert message in str(err.value)


def test_a_run_shorter_than_the_success_window_says_so(command):
    """Issue 31, item 10: not "did not stay balanced", which blames the controller for the run's length."""
    proc = command("simulate", "--duration", "0.3")
    assert proc.returncode == 0
    assert "the run (0.3 s) is shorter than the success window (2 s), so no capture can count" in proc.stdout
    assert "did not stay balanced" not in proc.stdout
    longer = command("simulate", "--duration", "0.3", "--window", "0.1")
    assert "shorter than the success window" not in longer.stdout and "did not stay balanced" in longer.stdout
    assert "--window" in command("simulate", "--help").stdout and "--dtype" in command("simulate", "--help").stdout
