"""Issue 31, item 11: the bad inputs of the issue (and more of the fuzz, bench/fuzz_inputs.py), each refused
as a command refuses: exit 2, one line on stderr, no traceback, nothing written or overwritten.

tests/cli/test_bad_input.py has the cases of issue 10; these are the others.  The commands run in this
process (tests/commands.py), each in a copy of one folder of small files (a tiny gain map, a score map, a
map with a NaN axis, a text file named .npz, laws of one's own with the mistakes a user makes); the cases
that hung or aborted the process before run as `python -m spong_mj.COMMAND` with a time limit (slow).
"""

import hashlib
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1]))
from commands import run_command  # noqa: E402

TINY = ["--kp", "40", "--kd", "8", "--duration", "1", "--window", "0.5", "--engine", "analytic", "--no-progress",
        "--out", "m.npz"]
SIM = ["--duration", "0.3"]
SCORE = ["--criteria", "delay", "--engine", "analytic", "--out", "s"]
TUNE = ["--nominal", "--duration", "2.5", "--max-evaluations", "4", "--population", "4", "--no-verify", "--quiet",
        "--engine", "analytic", "--out", "t"]
BASIN = ["--grid", "3", "--samples", "10", "--level-samples", "10", "--check", "5", "--duration", "0.5", "--window", "0.2",
         "--engine", "analytic", "--slice", "q1,q2", "--out", "b.npz"]
RENDER = ["--duration", "0.2", "--width", "64", "--height", "48", "--no-progress", "--out", "v.png"]  # a PNG: no --fps
NONFINITE = ("non-finite", "nonfinite", "not finite")

LAWS = '''\
"""Laws of one's own with the mistakes a user makes (tests/cli/test_refusals.py)."""
import sys

import numpy as np

from spong_mj import Gain, Law


def _law(name, torque):
    return Law(name=name, torque=torque, gains=(Gain("kp", 2.0, "a gain"),))


def _gain(name):
    return Law(name=f"{name}_gain", torque=lambda M, b, x, g, nominal: getattr(g, name) * x[..., 1],
               gains=(Gain(name, 2.0, "named like an option"),))


def vector(M, b, x, g, nominal):
    return g.kp * b


def state(M, b, x, g, nominal):
    return g.kp * x


def string(M, b, x, g, nominal):
    return "tau"


def none(M, b, x, g, nominal):
    g.kp * x[..., 0]


def pyif(M, b, x, g, nominal):
    if x[..., 2] > 0:
        return g.kp * x[..., 1]
    return -g.kp * x[..., 1]


def npsin(M, b, x, g, nominal):
    return g.kp * np.sin(x[..., 1])


def raises(M, b, x, g, nominal):
    raise RuntimeError("my law is not finished")


def four(M, b, x, g):
    return g.kp * x[..., 1]


def exits(M, b, x, g, nominal):
    sys.exit(0)


def nan(M, b, x, g, nominal):
    return 0.0 * x[..., 0] + float("nan")


VECTOR, STATE, STRING, NONE = _law("vector", vector), _law("state", state), _law("string", string), _law("none", none)
PYIF, NPSIN, RAISES, FOUR = _law("pyif", pyif), _law("npsin", npsin), _law("raises", raises), _law("four", four)
NAN, EXITS = _law("nan", nan), _law("exits", exits)
DURATION, FEEDBACK, CAPTURE = _gain("duration"), _gain("feedback"), _gain("capture")
'''


def snapshot(folder: Path) -> dict:
    """Every file (its hash and mtime) and folder under `folder` (byte code left out)."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
            if p.is_file() else "folder" for p in sorted(folder.rglob("*")) if "__pycache__" not in p.parts}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The folder each case gets a copy of: map.npz (2 x 2 cells), score.npz (a performance score map),
    nanaxis.npz (map.npz with a NaN on its kp axis), text.npz, notes.txt, a folder, law modules."""
    from spong_mj.maps.files import open_map, save_map

    work = tmp_path_factory.mktemp("refusals")
    made = run_command("sweep", "--kp", "20:44:2", "--kd", "5:11:2", "--duration", "1", "--window", "0.5", "--engine",
                       "analytic", "--no-progress", "--out", "map.npz", cwd=work)
    assert made.returncode == 0, made.stderr
    made = run_command("sweep", "--score", "performance", "--kp", "2,40", "--kd", "8", "--engine", "analytic",
                       "--no-progress", "--out", "score.npz", cwd=work)
    assert made.returncode == 0, made.stderr
    ds = open_map(work / "map.npz")
    save_map(ds.assign_coords(kp=np.array([np.nan, *ds.kp.values[1:]])), work / "nanaxis.npz")
    for png in work.glob("*.png"):
        png.unlink()
    (work / "text.npz").write_text("not an archive\n")
    (work / "notes.txt").write_text("a text file\n")
    (work / "folder").mkdir()
    (work / "refusal_laws.py").write_text(LAWS)
    (work / "refusal_zero.py").write_text("x = 1 / 0\n")
    (work / "refusal_syntax.py").write_text("def broken(:\n    pass\n")
    (work / "refusal_exit.py").write_text("import sys\nsys.exit(0)\n")
    sys.path.insert(0, str(work))
    yield work
    sys.path.remove(str(work))


@pytest.fixture()
def work(files, tmp_path):
    """A copy of `files` of this test's own."""
    folder = tmp_path / "work"
    shutil.copytree(files, folder)
    return folder


def check_refused(proc, what: str, before: dict, after: dict, words=()) -> None:
    """Exit 2, one line on stderr, no traceback, nothing written, `words` in the line."""
    err = proc.stderr
    lines = err.strip().splitlines()
    written = sorted(set(after) - set(before)) + sorted(k for k in before if after.get(k) != before[k])
    wrong = [why for why, bad in [
        ("a traceback", "Traceback" in err or "Traceback" in proc.stdout),
        (f"exit {proc.returncode}, not 2", proc.returncode != 2),
        (f"{len(lines)} lines on stderr, not 1", len(lines) != 1),
        (f"the line lacks {[w for w in words if w not in err]}", any(w not in err for w in words)),
        (f"wrote or changed {written}", bool(written))] if bad]
    if wrong:
        pytest.fail(f"{what}: {'; '.join(wrong)}\n  stderr: {err.strip()[-1500:]!r}\n  stdout: {proc.stdout.strip()[-300:]!r}",
                    pytrace=False)


def in_process(command: str, args: list, cwd: Path):
    """The command run in this process; an exception that escapes it fails the test in one line (with its
    type), as the traceback a user would see."""
    try:
        return run_command(command, *args, cwd=cwd)
    except (Exception, SystemExit) as exc:  # noqa: BLE001  the user would get a traceback (or the process would end)
        raised = f"{command} {shlex.join(args)} raised {type(exc).__name__}: {' '.join(str(exc).split())}"[:1500]
    pytest.fail(raised, pytrace=False)


# (command, args, words the one line must hold); the examples first, then the fuzz's
REFUSED = {
    # laws of one's own (issue: tracebacks through JAX or the tracer, late)
    "law-import-zerodivision-sweep": ("sweep", ["--controller", "refusal_zero:X", *TINY[4:]], ["ZeroDivisionError"]),
    "law-import-zerodivision-score": ("score", ["--controller", "refusal_zero:X", *SCORE], ["ZeroDivisionError"]),
    "law-import-syntax-simulate": ("simulate", ["--controller", "refusal_syntax:X", *SIM], ["SyntaxError"]),
    "law-vector-sweep": ("sweep", ["--controller", "refusal_laws:VECTOR", *TINY[4:]], ["vector"]),
    "law-state-simulate-mjx": ("simulate", ["--controller", "refusal_laws:STATE", *SIM, "--engine", "mjx"], ["state"]),
    "law-string-simulate": ("simulate", ["--controller", "refusal_laws:STRING", *SIM], ["string"]),
    "law-none-simulate-analytic": ("simulate", ["--controller", "refusal_laws:NONE", *SIM, "--engine", "analytic"],
                                   ["none"]),
    "law-pyif-sweep": ("sweep", ["--controller", "refusal_laws:PYIF", *TINY[4:]], ["pyif", "if"]),
    "law-npsin-simulate": ("simulate", ["--controller", "refusal_laws:NPSIN", *SIM], ["npsin"]),
    "law-npsin-sweep-verify": ("sweep", ["--controller", "refusal_laws:NPSIN", *TINY[4:], "--verify", "1"],
                               ["npsin"]),
    "law-raises-score": ("score", ["--controller", "refusal_laws:RAISES", *SCORE], ["my law is not finished"]),
    "law-raises-simulate-mjx": ("simulate", ["--controller", "refusal_laws:RAISES", *SIM, "--engine", "mjx"],
                                ["my law is not finished"]),
    "law-signature-simulate": ("simulate", ["--controller", "refusal_laws:FOUR", *SIM], ["four"]),
    "law-gain-feedback-simulate": ("simulate", ["--controller", "refusal_laws:FEEDBACK", *SIM], ["feedback"]),
    "law-gain-duration-sweep": ("sweep", ["--controller", "refusal_laws:DURATION", *TINY[4:]], ["duration"]),
    "law-gain-capture-score": ("score", ["--controller", "refusal_laws:CAPTURE", *SCORE], ["capture"]),
    "law-gain-duration-tune": ("tune", ["--controller", "refusal_laws:DURATION", *TUNE], ["duration"]),
    "law-sys-exit-sweep": ("sweep", ["--controller", "refusal_laws:EXITS", *TINY[4:]], ["sys.exit(0)"]),
    "law-sys-exit-score": ("score", ["--controller", "refusal_laws:EXITS", *SCORE], ["sys.exit(0)"]),
    # numbers that broke a command after its work
    "sweep-duration-1e12": ("sweep", [*TINY[:4], "--duration", "1e12", *TINY[6:]], ["--duration"]),
    "sweep-gains-1e308": ("sweep", ["--kp", "1e308,1e308", "--kd", "1e308", *TINY[4:]], []),
    "validate-seed-negative": ("validate", ["--states", "10", "--duration", "0.5", "--seed", "-5"], ["--seed"]),
    "basin-seed-negative": ("basin", [*BASIN, "--seed", "-1"], ["--seed"]),
    "figures-out-unwritable": ("figures", ["--only", "fig2", "--out", "/proc/figs"], ["/proc"]),
    "figures-out-under-a-file": ("figures", ["--only", "fig2", "--out", "notes.txt/figs"], ["notes.txt"]),
    "figures-broken-model-makes-no-folder": ("figures", ["--only", "fig2", "--model", "notes.txt", "--out", "figs"],
                                             ["notes.txt"]),
    "score-out-unwritable": ("score", [*SCORE[:-2], "--out", "/proc/cards"], ["/proc"]),
    "score-controller-empty": ("score", [*SCORE, "--controller", ""], ["controller ''"]),
    "score-controller-lqr": ("score", [*SCORE, "--controller", "lqr"], ["only balances"]),
    "simulate-set-g-1e-300": ("simulate", [*SIM, "--set", "g=1e-300"], ["g"]),
    "sweep-set-g-1e-300": ("sweep", [*TINY, "--set", "g=1e-300"], ["g"]),
    "simulate-set-m1-1e308": ("simulate", [*SIM, "--set", "m1=1e308"], ["parameter m1 must lie in"]),
    "validate-set-m1-1e308": ("validate", ["--states", "10", "--duration", "0.5", "--set", "m1=1e308"],
                              ["parameter m1 must lie in"]),
    # accepted where a user would expect a refusal
    "basin-rho-sweep-grid-abc": ("basin", [*BASIN, "--rho-sweep", "10,30", "--rho-sweep-grid", "abc"],
                                 ["--rho-sweep-grid"]),
    "score-criteria-empty": ("score", [*SCORE[2:], "--criteria", ""], ["--criteria"]),
    "score-criteria-empty-item": ("score", [*SCORE[2:], "--criteria", "model,,delay"], ["--criteria"]),
    "figures-only-repeated": ("figures", ["--only", "fig2,fig2", "--out", "f"], ["fig2"]),
    "render-gif-with-png-out": ("render", [*RENDER, "--gif"], ["--gif"]),
    "sweep-window-0": ("sweep", [*TINY[:6], "--window", "0", *TINY[8:]], ["--window"]),
    # more of the fuzz (bench/fuzz_inputs.py)
    "sweep-score-map-criteria-empty": ("sweep", ["--score", "robustness", "--criteria", "", "--kp", "40", "--kd", "8",
                                                 "--engine", "analytic", "--no-progress", "--out", "m.npz"],
                                       ["--criteria"]),
    "sweep-x0-code": ("sweep", [*TINY, "--x0", "__import__('os').system('touch pwned'),0,0,0"], ["--x0"]),
    "sweep-kp-repeated": ("sweep", ["--kp", "40,40", *TINY[2:]], ["--kp"]),
    "sweep-noise-samples-alone": ("sweep", [*TINY, "--noise-samples", "5"], ["--noise-samples"]),
    "render-out-avi": ("render", [*RENDER[:-1], "x.avi"], ["x.avi"]),
    "basin-slice-repeated": ("basin", [*BASIN[:-4], "--slice", "q1,q1", "--out", "b.npz"], ["--slice"]),
    "simulate-out-txt": ("simulate", [*SIM, "--out", "x.txt"], ["x.txt"]),
    "sweep-show-nan-axis": ("sweep", ["--show", "nanaxis.npz"], ["axis kp holds nan"]),
    "sweep-compare-nan-axis": ("sweep", ["--compare", "map.npz", "nanaxis.npz"], ["axis kp holds nan"]),
    "sweep-compare-score-maps": ("sweep", ["--compare", "score.npz", "map.npz"], ["score map"]),
    # flags that do nothing in the combination given (item 5)
    "simulate-lqr-no-switch": ("simulate", [*SIM, "--controller", "lqr", "--no-switch"], ["no switch"]),
    "simulate-release-without-switch": ("simulate", [*SIM, "--no-switch", "--release", "50"],
                                        ["--release 50", "the switch is off"]),
    "simulate-lqr-release": ("simulate", [*SIM, "--controller", "lqr", "--release", "50"], ["--release 50"]),
    "simulate-seed-without-noise": ("simulate", [*SIM, "--seed", "5"], ["--seed 5 has no effect"]),
    "simulate-delay-past-the-run": ("simulate", [*SIM, "--feedback", "zoh", "--delay", "1e9"],
                                    ["--delay 1e+09 s must be shorter than the run (--duration 0.3 s)"]),
    "simulate-past-the-memory": ("simulate", ["--duration", "1", "--dt", "1e-9", "--engine", "analytic"],
                                 ["--duration 1 s", "memory"]),
    "render-fps-with-png": ("render", [*RENDER, "--fps", "1e9"], ["--fps", "PNG"]),
    "figures-out-an-image": ("figures", ["--only", "fig2", "--out", "x.png"], ["x.png", "folder"]),
    "basin-one-slice-twice": ("basin", [*BASIN, "--slice", "q1,q2"], ["q1,q2 is given twice"]),
    "basin-grid-1": ("basin", [*BASIN, "--grid", "1"], ["--grid: '1' must be a whole number >= 2"]),
    "basin-window-0": ("basin", [*BASIN, "--window", "0"], ["--window 0 s must be > 0"]),
    "basin-window-past-the-run": ("basin", [*BASIN, "--window", "2"], ["--window 2 s", "(--duration 0.5 s)"]),
    "basin-rho-sweep-empty": ("basin", [*BASIN, "--rho-sweep", ""], ["--rho-sweep"]),
    "robustness-duration-without-controller": ("robustness", ["--vary", "m2=±10:2", "--engine", "analytic", "--out",
                                                              "r.json", "--duration", "5"], ["--duration", "--controller"]),
    "tune-max-evaluations-1e12": ("tune", [*TUNE, "--max-evaluations", "1e12"], ["--max-evaluations 1,000,000,000,000"]),
    "tune-out-a-file-name": ("tune", [*TUNE[:-2], "--out", "x.json"], ["--out x.json", "folder"]),
    "tune-range-overflows": ("tune", [*TUNE, "--kd", "8", "--range", "kp=1e-300:1e300"], ["overflows"]),
    "robustness-delay-with-continuous-feedback": ("robustness", ["--vary", "m2=±10:2", "--engine", "analytic", "--out",
                                                                 "r.json", "--feedback", "continuous", "--delay", "0.01"],
                                                  ["use --feedback zoh"]),
    "law-sys-exit-at-import": ("simulate", ["--controller", "refusal_exit:X", *SIM], ["called sys.exit(0)"]),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_refused_in_one_line_writing_nothing(case, work):
    command, args, words = REFUSED[case]
    before = snapshot(work)
    proc = in_process(command, args, work)
    check_refused(proc, f"{command} {shlex.join(args)}", before, snapshot(work), words)


# a score map where a gain map is expected: it opens, or it is refused by its kind (issue item 4)
SCORE_MAPS = {
    "sweep-show": ("sweep", ["--show", "score.npz"]),
    "render-from-sweep": ("render", ["--from-sweep", "score.npz", "--cell", "2,40", "--out", "v.png", "--no-progress"]),
}


@pytest.mark.parametrize("case", list(SCORE_MAPS))
def test_a_score_map_opens_or_is_refused_by_kind(case, work):
    command, args = SCORE_MAPS[case]
    before = snapshot(work)
    proc = in_process(command, args, work)
    what = f"{command} {shlex.join(args)}"
    if proc.returncode == 0:
        assert "Traceback" not in proc.stderr, f"{what}: {proc.stderr}"
        return
    check_refused(proc, what, before, snapshot(work), ["score"])


@pytest.mark.parametrize("command, args", [
    ("simulate", ["--controller", "refusal_laws:NAN", *SIM]),
    ("sweep", ["--controller", "refusal_laws:NAN", *TINY[4:]]),
    ("score", ["--controller", "refusal_laws:NAN", *SCORE]),
    ("tune", ["--controller", "refusal_laws:NAN", *TUNE]),
])
def test_a_nan_torque_ends_with_a_verdict_that_says_so(command, args, work):
    proc = in_process(command, args, work)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert any(word in (proc.stdout + proc.stderr).lower() for word in NONFINITE), proc.stdout


@pytest.fixture(scope="module")
def ds(files):
    from spong_mj.maps.files import open_map

    return open_map(files / "map.npz")


API = {  # name: (call(sm, ds), words)
    "plot_map-none": (lambda sm, ds: sm.plot_map(None, "x.png"), []),
    "plot_map-unwritable": (lambda sm, ds: sm.plot_map(ds, "/proc/x.png"), ["/proc"]),
    "save_map-folder": (lambda sm, ds: sm.save_map(ds, "folder"), ["folder"]),
    "save_map-txt": (lambda sm, ds: sm.save_map(ds, "x.txt"), ["x.txt"]),
    "save_map-under-a-file": (lambda sm, ds: sm.save_map(ds, "notes.txt/x.npz"), ["notes.txt"]),
    "open_map-number": (lambda sm, ds: sm.open_map(42), []),
    "simulate-wrong-gain-type": (lambda sm, ds: sm.simulate("pfl1", kp="40", duration=0.2), ["kp"]),
    "gain_map-empty-axis": (lambda sm, ds: sm.gain_map("pfl1", kp=[], kd=[8], duration=1.0, window=0.5,
                                                       engine="analytic"), ["kp"]),
    "rank_robustness-empty-plants": (lambda sm, ds: sm.rank_robustness(plants={"m2": []}, engine="analytic"), ["m2"]),
    "rank_robustness-plants-lengths": (lambda sm, ds: sm.rank_robustness(plants={"m2": [1.0, 1.1], "I2": [0.08]},
                                                                         engine="analytic"), ["lengths"]),
    "rank_robustness-plants-name": (lambda sm, ds: sm.rank_robustness(plants={"mass": [1.0]}, engine="analytic"),
                                    ["mass"]),
    "rank_robustness-duration-without-controller": (lambda sm, ds: sm.rank_robustness(duration=5.0),
                                                    ["duration", "controller"]),
    "simulate-steps-past-the-bound": (lambda sm, ds: sm.simulate("pfl1", duration=1.0, dt=1e-9),
                                      ["1e+09 steps per rollout: at most 100,000,000"]),
    "score-criteria-empty": (lambda sm, ds: sm.score("pfl1", criteria=[]), ["criteria is empty"]),
    "score_cards-criteria-empty": (lambda sm, ds: sm.score_cards(criteria=()), ["criteria is empty"]),
    "score_cards-settings-not-triples": (lambda sm, ds: sm.score_cards(settings=[("a",)]), ["(label, law, gains)"]),
    "score_cards-settings-text": (lambda sm, ds: sm.score_cards(settings="abc"), ["'abc'"]),
    "score_cards-settings-empty": (lambda sm, ds: sm.score_cards(settings=[]), ["settings is empty"]),
    "render-text": (lambda sm, ds: sm.render("abc"), ["'abc'"]),
    "summary-none": (lambda sm, ds: sm.summary(None), ["summary", "None"]),
    "summary-score-map": (lambda sm, ds: sm.summary(sm.open_map("score.npz")), ["score map", "score_map_summary"]),
    "verify_map-none": (lambda sm, ds: sm.verify_map(None, 1), ["verify_map", "None"]),
    "verify_map-score-map": (lambda sm, ds: sm.verify_map(sm.open_map("score.npz"), 2), ["score map"]),
    "compare_maps-score-map": (lambda sm, ds: sm.compare_maps(ds, sm.open_map("score.npz")), ["score map"]),
    "law-option-default-not-a-choice": (lambda sm, ds: sm.Option("shape", "z", ("a", "b")), ["'z'", "a, b"]),
    "controller-lqr-no-switch": (lambda sm, ds: sm.ControllerConfig("lqr", switch=False), ["'lqr'", "no switch"]),
}


@pytest.mark.parametrize("case", list(API))
def test_the_api_refuses_with_one_line_input_error(case, work, ds, monkeypatch):
    import spong_mj as sm
    from spong_mj.core.errors import InputError

    call, words = API[case]
    monkeypatch.chdir(work)
    before = snapshot(work)
    message = raised = None
    try:
        call(sm, ds)
    except InputError as exc:
        message = str(exc)
    except Exception as exc:  # noqa: BLE001  a traceback for the user
        raised = f"{case}: raised {type(exc).__name__}: {' '.join(str(exc).split())}"[:1500]
    if message is None:
        pytest.fail(raised or f"{case}: accepted", pytrace=False)
    assert len(message.strip().splitlines()) == 1, message
    assert all(word in message for word in words), message
    assert snapshot(work) == before, f"{case}: wrote a file"


def test_numpy_float32_times_are_the_numbers_written():
    """np.float32(0.001) is 0.0010000000475 as a double: taken as the 0.001 its user wrote (not refused as a step
    that does not divide 0.2 s), and stored as a Python float."""
    import spong_mj as sm

    traj = sm.simulate("pfl1", duration=np.float64(0.2), dt=np.float32(0.001))
    assert traj.meta["dt"] == 0.001 and type(traj.meta["dt"]) is float and len(traj.t) == 201


@pytest.mark.parametrize("kp", [np.float32(40.0), np.int64(40), np.float64(40.0)])
def test_numpy_scalars_are_accepted_as_gains(kp):
    import spong_mj as sm

    traj = sm.simulate("pfl1", kp=kp, kd=np.float32(8.0), duration=0.05)
    assert traj.x.shape[1] == 4 and np.isfinite(traj.x).all()


# ------------------------------------------------------------------------------------- in a process of its own


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def limited(gib: float = 8.0) -> list:
    """The prefix that limits a child's address space (a case that allocates a huge array fails instead of
    taking the machine's memory): prlimit where there is one."""
    prlimit = shutil.which("prlimit")
    return [prlimit, f"--as={int(gib * 2**30)}"] if prlimit else []


PROCESS = {  # name: (command, args, seconds within which the refusal must come)
    "sweep-dt-1e-9": ("sweep", [*TINY, "--dt", "1e-9"], 45),
    "sweep-unroll-100000": ("sweep", [*TINY, "--unroll", "100000"], 45),
    "tune-profile-foo": ("tune", [*TUNE, "--profile", "foo"], 45),
    "tune-performance-max-time": ("tune", [*[a for a in TUNE if a != "--nominal"], "--objective", "performance",
                                           "--max-time", "3"], 45),
    "tune-vary-memory": ("tune", [*[a for a in TUNE if a != "--nominal"], "--vary", "m2=±10:1000", "--vary",
                                  "I2=±10:1000", "--vary", "lc2=±10:1000"], 45),
    "sweep-dist-timeout-1e9": ("sweep", [*TINY, "--coordinator", "127.0.0.1:{PORT}", "--num-processes", "2",
                                         "--process-id", "0", "--dist-timeout", "1e9"], 45),
    "sweep-missing-peer-abort": ("sweep", [*TINY, "--coordinator", "127.0.0.1:{PORT}", "--num-processes", "2",
                                           "--process-id", "0", "--dist-timeout", "5"], 60),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(PROCESS))
def test_refused_in_time_without_hang_or_abort(case, work):
    command, args, limit = PROCESS[case]
    args = [a.replace("{PORT}", str(free_port())) for a in args]
    before = snapshot(work)
    proc = subprocess.Popen([*limited(), sys.executable, "-m", f"spong_mj.{command}", *args], cwd=work,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"{command} {shlex.join(args)}: no refusal within {limit} s (a hang); it said:"
                    f" {textwrap.shorten(out + err, 500)}")
    what = f"{command} {shlex.join(args)}"
    assert 0 <= proc.returncode < 128, f"{what}: ended by a signal or an abort ({proc.returncode}): {err[-1000:]}"
    check_refused(subprocess.CompletedProcess(args, proc.returncode, out, err), what, before, snapshot(work))


def test_numpy_integers_are_accepted_as_whole_numbers():
    """A NumPy integer where a whole number is declared is taken as a Python int; a float is not whole."""
    import spong_mj as sm
    from spong_mj.studies.tuning.config import TuneConfig

    config = TuneConfig(population=np.int64(8), patience=np.int32(3))
    assert (config.population, config.patience) == (8, 3) and type(config.population) is int
    with pytest.raises(sm.InputError, match=r"^population must be a whole number >= 4, got np.float64\(8.0\)$"):
        TuneConfig(population=np.float64(8))
    with pytest.raises(sm.InputError, match=r"^max_evaluations must be a whole number >= 4 \(one generation"):
        sm.tune("pfl1", max_evaluations=np.int64(2), population=4)
