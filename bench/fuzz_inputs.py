"""A fuzz of bad inputs over every command, the Python API and laws of one's own (issue 31, item 11).

    python bench/fuzz_inputs.py [--only PATTERN] [--jobs N] [--timeout S] [--out FILE.json] [--list]

Each case runs as its own process (`python -m spong_mj.COMMAND ARGS...`, or `python -c` for the API: an
InputError there is printed as one line and exits 2, as the commands do), in a fresh temporary working
directory holding the same fixture files (a tiny gain map, a score map, a trajectory, a text file named
.npz, a folder, TOML configs, law modules of one's own with the mistakes a user makes, ...), at most
--jobs at a time, each with a wall-clock limit.  A case is classified as

    refused      exit 2, exactly one line on stderr, no "Traceback", no file of its folder added or changed
    wrote-files  refused so, but a file of its folder was added, changed or removed
    multi-line   exit 2 with more (or fewer) than one line on stderr, no traceback
    traceback    "Traceback" on stderr or stdout
    hang         still running at the limit (killed): a refusal must come within seconds
    abort        killed by a signal, or an exit status >= 128
    accepted     exit 0
    other-exit   any other exit status, without a traceback

and judged against what it should do: most cases should be refused; a few (NumPy scalars as gains, a
working law of one's own, the baseline of each command, a law whose torque is NaN everywhere, whose run
must END with a verdict that says so) should be accepted, a handful may be either.  The tally (by class,
and by command / API / law) is printed and every case's result written to --out (JSON).  At the end the
repository's `git status --porcelain` is compared with the one at the start (other engineers may edit
files meanwhile: the difference is shown, with the result folders apart).

The fixtures are made once, by the commands themselves, under --fixtures (default /tmp/fuzz_fixtures;
removed and made again with --new-fixtures).  Each process gets an address-space limit (--mem-gib,
default 8 GiB) so that a case that tries to allocate a huge array fails instead of swapping the machine,
and the compilation caches of a run are shared by its cases (under the fixtures folder).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
RESULT_DIRS = ("scores", "sweeps", "renders", "runs", "models")

# --------------------------------------------------------------------------------------------- the cases


@dataclasses.dataclass
class Case:
    id: str
    group: str  # a command (sweep, simulate, ...), "main" (python -m spong_mj), "api" or "law"
    argv: list  # after `python`: ["-m", "spong_mj.sweep", ...] or ["-c", SCRIPT]
    expect: str = "refuse"  # refuse | accept | verdict (accepted, and `words` in its output) | either
    words: str = ""  # a regular expression the output must hold (expect == "verdict")
    note: str = ""  # what the case is about
    timeout: float | None = None  # a longer limit for a case that should be accepted (its work)
    show: str = ""  # the command line shown in the report

    def line(self) -> str:
        return self.show or "python " + shlex.join(self.argv)


CASES: list[Case] = []
_counts: Counter = Counter()


def add(group: str, argv: list, expect: str = "refuse", *, words: str = "", note: str = "",
        timeout: float | None = None, show: str = "") -> None:
    _counts[group] += 1
    CASES.append(Case(f"{group}-{_counts[group]:03d}", group, [str(a) for a in argv], expect, words, note,
                      timeout, show))


def cmd(command: str, *args, expect: str = "refuse", **kw) -> None:
    add(command, ["-m", f"spong_mj.{command}", *args], expect, **kw)


def accept_time(command: str) -> float:
    """The limit of a case that should do (tiny) work."""
    return {"robustness": 240, "score": 180, "validate": 150, "figures": 240}.get(command, 150)


# tiny work where a case is accepted: the commands' arguments that keep a run to seconds
SWEEP = ["--kp", "40", "--kd", "8", "--duration", "1", "--window", "0.5", "--engine", "analytic", "--no-progress",
         "--out", "m.npz"]
SIM = ["--duration", "0.3"]
SCOREMAP = ["--kp", "40", "--kd", "8", "--engine", "analytic", "--no-progress", "--out", "m.npz"]
RENDER = ["--duration", "0.2", "--width", "64", "--height", "48", "--no-progress", "--out", "v.png"]  # a PNG: no --fps
SCORE = ["--criteria", "delay", "--engine", "analytic", "--out", "s"]
TUNE = ["--nominal", "--duration", "2.5", "--max-evaluations", "4", "--population", "4", "--no-verify", "--quiet",
        "--engine", "analytic", "--out", "t"]
VALIDATE = ["--states", "10", "--duration", "0.5"]
BASIN = ["--grid", "3", "--samples", "10", "--level-samples", "10", "--check", "5", "--duration", "0.5", "--window", "0.2",
         "--engine", "analytic", "--slice", "q1,q2", "--out", "b.npz"]
ROBUST = ["--vary", "m2=±10:2", "--engine", "analytic", "--out", "r.json"]

NOT_NUMBERS = ["abc", "nan", "inf", "-inf", "1e400", "", "1..2", "pi/0", "2**10", "__import__('os').getcwd()"]
BAD_POSITIVE = ["0", "-1", "-0.0", *NOT_NUMBERS[:6]]
BAD_INT = ["0", "-1", "1.5", "abc", "", "nan", "9" * 30]


def with_value(args: list, flag: str, value: str) -> list:
    """args with flag's value replaced (or the flag and value appended)."""
    args = list(args)
    if flag in args:
        args[args.index(flag) + 1] = value
        return args
    return [*args, flag, value]


def drop(args: list, *switches: str) -> list:
    """args without the on/off flags `switches` (flags without a value)."""
    return [a for a in args if a not in switches]


def without(args: list, *flags: str) -> list:
    """args without `flags` and their values."""
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
            continue
        if a in flags:
            skip = True
            continue
        out.append(a)
    return out


def sweep_cases() -> None:
    c = "sweep"
    cmd(c, *SWEEP, expect="accept", note="baseline: one cell", timeout=accept_time(c))
    cmd(c, *with_value(SWEEP, "--kp", "38,42"), expect="accept", note="baseline: a list axis", timeout=accept_time(c))
    for v in ["abc", "nan", "1:2:0", "", "1,,2", "40,40", "-5:5:3", "0", "1e308,1e308"]:
        cmd(c, *with_value(SWEEP, "--kp", v), note=f"--kp {v!r}")
    cmd(c, *with_value(with_value(SWEEP, "--kp", "1e308,1e308"), "--kd", "1e308"), note="issue: huge gains")
    cmd(c, *SWEEP, "--k3", "1:2:3", note="energy's gain on pfl1")
    for v in ["kp", "nosuch=1"]:
        cmd(c, *without(SWEEP, "--kp"), "--gain", v, note=f"--gain {v!r}")
    cmd(c, *SWEEP, "--gain", "kp=44", note="--kp and --gain kp both given")
    cmd(c, *SWEEP, "--rho", "0")
    for v in ["abc", "box:1", "foo:1"]:
        cmd(c, *SWEEP, "--capture", v, note=f"--capture {v!r}")
    cmd(c, *SWEEP, "--release", "-1")
    cmd(c, *SWEEP, "--torque-limit", "0")
    cmd(c, *SWEEP, "--feedback", "foo")
    for v in ["0", "nan"]:
        cmd(c, *with_value(SWEEP, "--duration", v), note=f"--duration {v!r}")
    cmd(c, *with_value(SWEEP, "--duration", "1e12"), note="issue: JAX traceback")
    for v in ["0", "2"]:
        cmd(c, *SWEEP, "--dt", v, note=f"--dt {v!r}")
    cmd(c, *SWEEP, "--dt", "1e-9", note="issue: no output for over a minute")
    for v in ["a,b,c,d", "nan,0,0,0", "__import__('os').system('touch pwned'),0,0,0",
              "+".join(["1"] * 20000) + ",0,0,0"]:
        cmd(c, *SWEEP, "--x0", v, note=f"--x0 {v[:40]!r}")
    cmd(c, *with_value(SWEEP, "--window", "0"), note="issue: --window 0 accepted")
    cmd(c, *SWEEP, "--tol", "0")
    cmd(c, *SWEEP, "--hold-tol", "-1")
    cmd(c, *with_value(SWEEP, "--engine", "mujoco"), note="MuJoCo C does not map")
    cmd(c, *with_value(SWEEP, "--engine", "foo"))
    cmd(c, *SWEEP, "--kernel", "pallas", expect="either", note="pallas asked for on a CPU", timeout=accept_time(c))
    cmd(c, *SWEEP, "--dtype", "float16")
    cmd(c, *SWEEP, "--chunk", "0")
    cmd(c, *SWEEP, "--unroll", "0")
    cmd(c, *SWEEP, "--unroll", "100000", note="issue: no output for over a minute")
    for v in ["missing.xml", "broken.xml"]:
        cmd(c, *SWEEP, "--model", v, note=f"--model {v}")
    for v in ["m1=1e308", "g=1e-300", "m1=0", "foo=1"]:
        cmd(c, *SWEEP, "--set", v, note=f"--set {v}")
    cmd(c, *SWEEP, "--plant-set", "m1=-1")
    for v in ["m2=±10:0", "foo=±10:3", "m2=±200:3"]:
        cmd(c, *SWEEP, "--vary", v, note=f"--vary {v}")
    cmd(c, *SWEEP, "--vary", "m2=±10:2", "--vary", "m2=±20:2", note="--vary of one name twice")
    cmd(c, *SWEEP, "--vary", "m2=±10:1000", "--vary", "I2=±10:1000", "--vary", "lc2=±10:1000",
        note="issue: MemoryError for 22.4 GiB")
    cmd(c, *SWEEP, "--obs-noise", "-1")
    cmd(c, *SWEEP, "--delay", "0.0005")
    cmd(c, *SWEEP, "--obs-noise", "0.01", "--noise-samples", "0")
    cmd(c, *SWEEP, "--noise-samples", "5", note="does nothing without --obs-noise")
    for v in ["folder", "m.txt"]:
        cmd(c, *with_value(SWEEP, "--out", v), note=f"--out {v!r}")
    cmd(c, *SWEEP, "--verify", "-1")
    for v in ["abc"]:
        cmd(c, *SWEEP, "--coordinator", v, "--num-processes", "2", "--process-id", "0", "--dist-timeout", "3")
    cmd(c, *SWEEP, "--coordinator", "127.0.0.1:{PORT}", note="alone, does nothing")
    cmd(c, *SWEEP, "--num-processes", "0")
    cmd(c, *SWEEP, "--num-processes", "2", note="without --coordinator")
    cmd(c, *SWEEP, "--coordinator", "127.0.0.1:{PORT}", "--num-processes", "2", "--process-id", "5")
    for v in ["0", "1e9"]:
        cmd(c, *SWEEP, "--coordinator", "127.0.0.1:{PORT}", "--num-processes", "2", "--process-id", "0",
            "--dist-timeout", v, note=f"--dist-timeout {v} (issue: 1e9 waits without a word)")
    cmd(c, *SWEEP, "--coordinator", "127.0.0.1:{PORT}", "--num-processes", "2", "--process-id", "0",
        "--dist-timeout", "5", note="issue: no second process: abort (exit 134)")
    cmd(c, *SWEEP, "--heartbeat-timeout", "0")
    cmd(c, *SWEEP, "--distributed", expect="either", note="no cluster to join", timeout=accept_time(c))
    cmd(c, *SCOREMAP, "--score", "foo")
    cmd(c, *SWEEP, "--profile", "spong", note="does nothing without --score")
    cmd(c, *SWEEP, "--criteria", "delay", note="does nothing without --score")
    cmd(c, *SWEEP, "--seed", "3", note="does nothing without --score")
    cmd(c, *SCOREMAP, "--score", "performance", "--criteria", "delay", note="--criteria does nothing for performance")
    for v in ["", "model,,delay", "delay,delay"]:
        cmd(c, *SCOREMAP, "--score", "robustness", "--criteria", v, note=f"--criteria {v!r}")
    cmd(c, *SCOREMAP, "--score", "robustness", "--seed", "-1")
    cmd(c, *SCOREMAP, "--score", "performance", "--duration", "3", note="the leaderboard fixes the duration")
    for v in ["missing.npz", "text.npz", "traj.npz", "empty.npz"]:
        cmd(c, "--show", v, note=f"--show {v}")
    cmd(c, "--show", "score.npz", expect="either", note="issue: KeyError 'captured'", timeout=accept_time(c))
    cmd(c, "--show", "nanaxis.npz", note="issue: a map with a NaN axis (pcolormesh ValueError)")
    cmd(c, "--show", "map.npz", "--out", "x.npz", note="--out does nothing with --show")
    cmd(c, "--show", "map.npz", "--duration", "3", note="--duration does nothing with --show")
    cmd(c, "--show", "map.npz", expect="accept", timeout=accept_time(c))
    for a, b in [("map.npz", "missing.npz"), ("map.npz", "traj.npz"), ("text.npz", "map.npz"),
                 ("map.npz", "folder")]:
        cmd(c, "--compare", a, b, note=f"--compare {a} {b}")
    cmd(c, "--compare", "map.npz", "score.npz", expect="either", note="a gain map and a score map",
        timeout=accept_time(c))
    cmd(c, "--compare", "map.npz", note="one file")
    cmd(c, "--compare", "map.npz", "map.npz", expect="accept", timeout=accept_time(c))
    cmd(c, "--compare", "map.npz", "map.npz", "--kp", "3", note="--kp does nothing with --compare")
    for v in ["missing.toml", "conf_unknown.toml", "conf_type.toml", "conf_empty_kp.toml"]:
        cmd(c, "--config", v, "--no-progress", "--out", "m.npz", note=f"--config {v}")
    cmd(c, "--config", "conf.toml", "--no-progress", "--out", "m.npz", expect="accept", timeout=accept_time(c))
    cmd(c, *SWEEP, "--preset", "foo")
    for v in ["foo", ":", "nosuchmod_fz:X", "fzlaws:NOSUCH", "os:path", "lqr"]:
        cmd(c, *SWEEP, "--controller", v, note=f"--controller {v!r}")
    cmd(c, *SWEEP, "--reference", "sat", note="pfl2's option on pfl1")
    cmd(c, *SWEEP, "--nosuch", "1")
    cmd(c, *SWEEP, "--kp", note="no value")
    cmd(c, *SWEEP, "--force", "--show", "map.npz", note="--force does nothing with --show")


def simulate_cases() -> None:
    c = "simulate"
    cmd(c, *SIM, expect="accept", note="baseline", timeout=accept_time(c))
    cmd(c, *SIM, "--kp", "40", "--kd", "8", "--engine", "analytic", expect="accept", timeout=accept_time(c))
    for flag, values in [("--kp", ["abc", "nan", "inf", "-1", "0", "", "1,2"]), ("--kd", ["nan", "-1"])]:
        for v in values:
            cmd(c, *SIM, flag, v, note=f"{flag} {v!r}")
    cmd(c, *SIM, "--kp", "1e308", "--kd", "1e308", expect="verdict", words=NONFINITE,
        note="huge gains: finite, but the torque overflows: a non-finite-torque verdict")
    cmd(c, *SIM, "--controller", "pfl2", "--alpha", "nan")
    cmd(c, *SIM, "--controller", "energy", "--k3", "-1")
    cmd(c, *SIM, "--controller", "lqr", "--kp", "40", note="lqr has no kp")
    for v in ["foo", "fzlaws:NOSUCH"]:
        cmd(c, *SIM, "--controller", v)
    for v in ["kp", "nosuch=1"]:
        cmd(c, *SIM, "--gain", v)
    cmd(c, *SIM, "--kp", "40", "--gain", "kp=41", note="kp given twice")
    for v in ["abc", "box:1"]:
        cmd(c, *SIM, "--capture", v)
    cmd(c, *SIM, "--release", "-1")
    cmd(c, *SIM, "--controller", "lqr", "--no-switch", note="lqr without the switch to itself")
    cmd(c, *SIM, "--no-switch", "--release", "50", note="--release does nothing with --no-switch")
    cmd(c, *SIM, "--torque-limit", "0")
    cmd(c, *SIM, "--feedback", "foo")
    for v in ["0", "-1", "nan"]:
        cmd(c, *with_value(SIM, "--duration", v))
    for v in ["0", "nan", "1"]:
        cmd(c, *SIM, "--dt", v)
    cmd(c, *SIM, "--engine", "mjx", "--dt", "1e-7", note="issue: no output for over a minute")
    cmd(c, *SIM, "--dt", "1e-9", note="3e8 steps on MuJoCo C")
    for v in ["1,2,3", "a,b,c,d", "nan,0,0,0"]:
        cmd(c, *SIM, "--x0", v)
    for v in ["missing.xml", "broken.xml", "map.npz"]:
        cmd(c, *SIM, "--model", v)
    for v in ["m1=1e308", "g=1e-300", "m1=-1", "foo=1", "g=0", "I1=nan"]:
        cmd(c, *SIM, "--set", v, note=f"--set {v} (issue: LQR design)")
    cmd(c, *SIM, "--plant-set", "m2=-1")
    for flag, v in [("--damping", "1"), ("--damping", "a,b"), ("--damping", "-1,0"), ("--coulomb", "nan,0"),
                    ("--coulomb", "1,2,3")]:
        cmd(c, *SIM, flag, v)
    for flag in ["--motor-inertia", "--position-noise", "--velocity-noise", "--torque-noise"]:
        cmd(c, *SIM, "--feedback", "zoh", flag, "-1")
    cmd(c, *SIM, "--feedback", "zoh", "--position-noise", "nan")
    cmd(c, *SIM, "--position-noise", "0.01", note="noise with continuous feedback")
    cmd(c, *SIM, "--feedback", "zoh", "--torque-response", "0")
    cmd(c, *SIM, "--feedback", "zoh", "--torque-response", "2", expect="accept", timeout=accept_time(c),
        note="k = 2 overshoots, and is a level of the leaderboard's own torque-response criterion (0.1..2)")
    for v in ["-1", "0.0005", "1e9"]:
        cmd(c, *SIM, "--feedback", "zoh", "--delay", v)
    cmd(c, *SIM, "--seed", "5", note="--seed does nothing without noise or pulses")
    cmd(c, *SIM, "--pulses", "--seed", "-1")
    cmd(c, *SIM, "--engine", "foo")
    for v in ["folder", "x.txt", "notes.txt/x.npz", "x.png"]:
        cmd(c, *SIM, "--out", v, note=f"--out {v!r}")
    cmd(c, *SIM, "--out", "traj.npz", expect="either", note="over an existing trajectory", timeout=accept_time(c))


def render_cases() -> None:
    c = "render"
    cmd(c, *RENDER, expect="accept", note="baseline: one PNG frame", timeout=accept_time(c))
    for v in ["missing.npz", "text.npz", "traj.npz"]:
        cmd(c, "--from-sweep", v, "--cell", "40,8", "--out", "v.png", "--no-progress")
    cmd(c, "--from-sweep", "score.npz", "--cell", "40,8", "--out", "v.png", "--no-progress", expect="either",
        note="issue: KeyError 'config'", timeout=accept_time(c))
    for v in ["abc", "1,2,3", "nan,8"]:
        cmd(c, "--from-sweep", "map.npz", "--cell", v, "--out", "v.png", "--no-progress", note=f"--cell {v!r}")
    cmd(c, "--from-sweep", "map.npz", "--cell", "1.2,0.05", "--out", "v.png", "--no-progress", expect="either",
        note="far outside the grid: snapped?", timeout=accept_time(c))
    cmd(c, "--from-sweep", "map.npz", "--out", "v.png", "--no-progress", note="no --cell")
    cmd(c, "--from-sweep", "map.npz", "--cell", "20,5", "--kp", "40", "--out", "v.png", "--no-progress",
        note="--kp does nothing with --from-sweep")
    cmd(c, *RENDER, "--cell", "40,8", note="--cell without --from-sweep")
    for v in ["map.npz", "text.npz"]:
        cmd(c, "--trajectory", v, "--out", "v.png", "--no-progress")
    cmd(c, "--trajectory", "traj.npz", "--from-sweep", "map.npz", "--out", "v.png")
    cmd(c, "--trajectory", "traj.npz", "--kp", "40", "--out", "v.png", "--no-progress",
        note="--kp does nothing with --trajectory")
    for v in ["abc", "1"]:
        cmd(c, *RENDER, "--compare", v)
    for v in ["-1", "nan"]:
        cmd(c, *RENDER, "--start", v, note=f"--start {v}")
    for flag, vals in [("--width", ["0", "100000"]), ("--height", ["-1"]), ("--fps", ["0", "1e9"])]:
        for v in vals:
            cmd(c, *with_value(RENDER, flag, v), note=f"{flag} {v}")
    cmd(c, *RENDER, "--camera", "foo")
    for v in ["x.txt", "x.avi", "folder", "x"]:
        cmd(c, *with_value(RENDER, "--out", v), note=f"--out {v!r}")
    cmd(c, *RENDER, "--gif", note="issue: --gif with --out x.png writes x.gif")
    cmd(c, *with_value(RENDER, "--duration", "0"))
    cmd(c, *RENDER, "--dt", "0")
    cmd(c, *RENDER, "--kp", "-1")
    cmd(c, *RENDER, "--model", "missing.xml")


def score_cases() -> None:
    c = "score"
    cmd(c, *SCORE, expect="accept", note="baseline: one criterion", timeout=accept_time(c))
    cmd(c, *SCORE, "--profile", "foo")
    for v in ["foo", "", "fzlaws:NOSUCH"]:
        cmd(c, *SCORE, "--controller", v)
    for v in ["abc", "-1", "nan"]:
        cmd(c, *SCORE, "--controller", "pfl1", "--kp", v)
    cmd(c, *SCORE, "--kp", "41", note="--kp without --controller")
    for v in ["", "model,,delay", "delay,delay", "foo", ",", "Delay"]:
        cmd(c, *with_value(SCORE, "--criteria", v), note=f"--criteria {v!r} (issue: '' writes nan cards)")
    for v in ["0", "nan"]:
        cmd(c, *SCORE, "--torque-limit", v)
    for v in ["-1", "abc"]:
        cmd(c, *SCORE, "--seed", v)
    for v in ["notes.txt", "/proc/x", "text.npz"]:
        cmd(c, *with_value(SCORE, "--out", v), note=f"--out {v}")
    for v in ["mujoco", "foo"]:
        cmd(c, *with_value(SCORE, "--engine", v))
    cmd(c, *SCORE, "--dtype", "foo")
    cmd(c, *SCORE, "--model", "missing.xml")
    cmd(c, *SCORE, "--set", "m1=-1")
    cmd(c, *SCORE, "--controller", "pfl1", "--gain", "nosuch=1")
    cmd(c, *SCORE, "--controller", "lqr", note="balance only: no swing-up to score")
    cmd(c, *SCORE, "--controller", "pfl1", "--alpha", "1", note="pfl2's gain on pfl1")


def tune_cases() -> None:
    c = "tune"
    cmd(c, *TUNE, expect="accept", note="baseline", timeout=accept_time(c))
    cmd(c, *TUNE, "--controller", "pfl1", "--kd", "8", expect="accept",
        note="issue: a fixed gain crashes after the work", timeout=accept_time(c))
    cmd(c, *TUNE, "--profile", "foo", note="issue: not validated")
    for v in ["kp=1e-300:1e300", "kp=5:1", "kp=abc", "nosuch=1:2", "kp=-1:5", "kp=1:1"]:
        cmd(c, *TUNE, "--range", v, note=f"--range {v} (issue: OverflowError)")
    cmd(c, *TUNE, "--kp", "8", "--range", "kp=1:50", note="a fixed gain given a range")
    cmd(c, *TUNE, "--kp", "8", "--kd", "2", "--q1-des", "1.5", note="every gain fixed: nothing to tune")
    cmd(c, *TUNE, "--objective", "foo")
    cmd(c, *drop(TUNE, "--nominal"), "--objective", "performance", "--max-time", "3",
        note="issue: no output for over a minute")
    cmd(c, *drop(TUNE, "--nominal"), "--vary", "m2=±10:1000", "--vary", "I2=±10:1000", "--vary",
        "lc2=±10:1000", note="issue: MemoryError")
    for v in ["-1", "0"]:
        cmd(c, *TUNE, "--torque-limit", v)
    cmd(c, *TUNE, "--max-time", "-1")
    for v in ["2", "nan"]:
        cmd(c, *TUNE, "--min-capture-rate", v)
    cmd(c, *TUNE, "--criteria", "delay", note="does nothing for capture_rate")
    for v in ["", "foo", "delay,delay"]:
        cmd(c, *TUNE, "--objective", "robustness", "--criteria", v)
    cmd(c, *TUNE, "--vary", "m2=±10:3", note="--nominal with --vary")
    for v in ["0", "1e12"]:
        cmd(c, *with_value(TUNE, "--duration", v))
    for v in ["0", "1e-9"]:
        cmd(c, *TUNE, "--dt", v)
    cmd(c, *TUNE, "--x0", "1,2")
    cmd(c, *TUNE, "--capture", "box:1")
    cmd(c, *TUNE, "--feedback", "foo")
    for v in ["0", "1", "1e9"]:
        cmd(c, *with_value(TUNE, "--population", v), note=f"--population {v}")
    for v in ["0", "10"]:
        cmd(c, *TUNE, "--sigma0", v)
    cmd(c, *TUNE, "--patience", "0")
    cmd(c, *TUNE, "--seed", "-1")
    for v in ["0", "1e12"]:
        cmd(c, *with_value(TUNE, "--max-evaluations", v))
    cmd(c, *TUNE, "--max-generations", "0")
    cmd(c, *TUNE, "--max-restarts", "-1")
    for v in ["notes.txt", "/proc/x", "x.json"]:
        cmd(c, *with_value(TUNE, "--out", v), note=f"--out {v}")
    for v in ["missing.npz", "text.npz", "score.npz", "traj.npz", "folder"]:
        cmd(c, *TUNE, "--map", v, note=f"--map {v}")
    cmd(c, *with_value(TUNE, "--engine", "mujoco"))
    cmd(c, *TUNE, "--dtype", "foo")
    cmd(c, *TUNE, "--model", "missing.xml")
    cmd(c, *TUNE, "--set", "m1=-1")
    cmd(c, *TUNE, "--gain", "nosuch=1")


def validate_cases() -> None:
    c = "validate"
    cmd(c, *VALIDATE, expect="accept", note="baseline", timeout=accept_time(c))
    for v in ["0", "-1", "abc", "1.5", ""]:
        cmd(c, *with_value(VALIDATE, "--states", v))
    for v in ["-5", "abc", "1.5", "99999999999999999999999"]:
        cmd(c, *VALIDATE, "--seed", v, note=f"--seed {v} (issue: ValueError)")
    for v in ["0", "-1", "nan", "inf", "1e12"]:
        cmd(c, *with_value(VALIDATE, "--duration", v))
    for v in ["missing.xml", "folder", "broken.xml"]:
        cmd(c, *VALIDATE, "--model", v)
    for v in ["m1=1e308", "foo=1", "m1=-1", "g=0"]:
        cmd(c, *VALIDATE, "--set", v)


def basin_cases() -> None:
    c = "basin"
    cmd(c, *BASIN, expect="accept", note="baseline", timeout=accept_time(c))
    for v in ["abc", "q1=0", "nosuch=1", "q1=0.3,q1=0.4"]:
        cmd(c, *BASIN, "--box", v, note=f"--box {v!r}")
    for v in ["q1", "q1,q1", "q1,foo"]:
        cmd(c, *with_value(BASIN, "--slice", v), note=f"--slice {v!r}")
    cmd(c, *BASIN, "--slice", "q1,q2", note="one slice twice")
    for flag, v in [("--grid", "0"), ("--grid", "1"), ("--samples", "-1"), ("--level-samples", "abc")]:
        cmd(c, *with_value(BASIN, flag, v))
    for v in ["5:1", "0:10", "1:nan"]:
        cmd(c, *BASIN, "--levels", v, note=f"--levels {v}")
    cmd(c, *BASIN, "--seed", "-1", note="issue: ValueError")
    cmd(c, *with_value(BASIN, "--duration", "0"))
    for v in ["0", "2"]:
        cmd(c, *BASIN, "--window", v, note=f"--window {v}")
    cmd(c, *BASIN, "--tol", "0")
    cmd(c, *BASIN, "--hold-tol", "-1")
    cmd(c, *BASIN, "--torque-limit", "0")
    cmd(c, *BASIN, "--capture", "-1")
    cmd(c, *with_value(BASIN, "--check", "-1"))
    for v in ["abc", "-1,2", "", "1,,2", "5,5"]:
        cmd(c, *BASIN, "--rho-sweep", v, note=f"--rho-sweep {v!r}")
    for v in ["abc", "1:2:3", "8:48:11,2:14:0"]:
        cmd(c, *BASIN, "--rho-sweep", "10,30", "--rho-sweep-grid", v, note=f"--rho-sweep-grid {v} (issue: ignored)")
    cmd(c, *BASIN, "--rho-sweep-grid", "abc", note="issue: ignored; does nothing without --rho-sweep")
    for v in ["notes.txt", "x.txt", "folder"]:
        cmd(c, *with_value(BASIN, "--out", v), note=f"--out {v}")
    cmd(c, *BASIN, "--chunk", "0")
    cmd(c, *BASIN, "--model", "missing.xml")
    cmd(c, *BASIN, "--set", "m1=-1")
    cmd(c, *with_value(BASIN, "--engine", "mujoco"))
    cmd(c, *BASIN, "--dtype", "foo")


def robustness_cases() -> None:
    c = "robustness"
    for v in ["m2=±10:0", "foo=±10:3", "m2=±200:3"]:
        cmd(c, *with_value(ROBUST, "--vary", v), note=f"--vary {v}")
    for v in ["m2=-1", "foo=1"]:
        cmd(c, *ROBUST, "--plant-set", v)
    for v in ["-1", "nan"]:
        cmd(c, *ROBUST, "--obs-noise", v)
    for v in ["-1", "0.0005"]:
        cmd(c, *ROBUST, "--delay", v)
    cmd(c, *ROBUST, "--torque-limit", "-1")
    cmd(c, *ROBUST, "--feedback", "foo")
    cmd(c, *ROBUST, "--feedback", "continuous", "--delay", "0.01", note="a delay needs zoh")
    for v in ["missing.npz", "text.npz", "traj.npz", "folder", "map.npz", "score.npz"]:
        cmd(c, *ROBUST, "--map", v, note=f"--map {v} (a robustness map expected)")
    for v in ["foo", "fzlaws:NOSUCH", "fz_zero:X"]:
        cmd(c, *ROBUST, "--controller", v)
    cmd(c, *ROBUST, "--gain", "kp=40", note="--gain without --controller")
    cmd(c, *ROBUST, "--controller", "pfl1", "--gain", "nosuch=1")
    cmd(c, *ROBUST, "--controller", "pfl1", "--gain", "kp=abc")
    cmd(c, *ROBUST, "--controller", "pfl1", "--duration", "0")
    cmd(c, *ROBUST, "--duration", "5", note="--duration without --controller")
    for v in ["x.txt", "folder", "notes.txt/x.json", "/proc/x.json"]:
        cmd(c, *with_value(ROBUST, "--out", v), note=f"--out {v}")
    cmd(c, *ROBUST, "--model", "missing.xml")
    cmd(c, *ROBUST, "--set", "m1=-1")
    cmd(c, *with_value(ROBUST, "--engine", "mujoco"))
    cmd(c, *ROBUST, "--dtype", "foo")


def figures_cases() -> None:
    c = "figures"
    for v in ["foo", "fig2,fig2", ",", "fig2,", "FIG2", "fig2,,fig3"]:
        cmd(c, "--only", v, "--out", "f", note=f"--only {v!r} (issue: fig2,fig2 accepted)")
    for v in ["notes.txt", "/proc/x", "notes.txt/f", "x.png"]:
        cmd(c, "--only", "fig2", "--out", v, note=f"--out {v}")
    for v in ["missing.xml", "folder", "broken.xml"]:
        cmd(c, "--only", "fig2", "--out", "f", "--model", v)
    cmd(c, "--only", "fig2", "--out", "f", "--nosuch")


def main_cases() -> None:
    add("main", ["-m", "spong_mj"], expect="either", note="issue: 'No module named spong_mj.__main__'")
    add("main", ["-m", "spong_mj", "--version"], expect="accept")
    add("main", ["-m", "spong_mj", "nosuch"])
    add("main", ["-m", "spong_mj", "sweep", "--kp", "abc"])
    add("main", ["-m", "spong_mj", "--nosuch"])
    add("main", ["-m", "spong_mj", ""])


# ------------------------------------------------------------------------------------------------ the API

API_PRELUDE = """\
import sys
import numpy as np
import spong_mj as sm


def case():
{body}


try:
    case()
except sm.InputError as exc:
    sys.stderr.write(f"InputError: {{exc}}\\n")
    sys.exit(2)
"""


def api(code: str, expect: str = "refuse", **kw) -> None:
    code = textwrap.dedent(code).strip()
    script = API_PRELUDE.format(body=textwrap.indent(code, "    "))
    add("api", ["-c", script], expect, show=f"python -c {code!r}", **kw)


def api_cases() -> None:
    T = 150
    S = "duration=0.2"
    # sm.simulate
    api(f"sm.simulate('pfl1', kp=40, kd=8, {S})", "accept", timeout=T, note="baseline")
    for v in ["'40'", "np.nan", "None", "[40]", "-1"]:
        api(f"sm.simulate('pfl1', kp={v}, {S})", note=f"kp={v}")
    for v in ["np.float32(40)", "np.int64(40)", "np.float64(40)", "np.array(40.0)"]:
        api(f"sm.simulate('pfl1', kp={v}, kd=np.float32(8), {S})", "accept", timeout=T, note=f"NumPy scalar kp={v}")
    api("sm.simulate('pfl1', duration=np.float64(0.2), dt=np.float32(0.001))", "accept", timeout=T)
    api("sm.simulate('pfl1', duration='4')")
    api(f"sm.simulate('pfl1', engine='foo', {S})")
    api(f"sm.simulate('pfl1', x0=(1, 2, 3), {S})")
    api(f"sm.simulate('pfl1', x0=(np.nan, 0, 0, 0), {S})")
    api(f"sm.simulate('pfl1', model='missing.xml', {S})")
    api(f"sm.simulate('pfl1', set={{'m1': -1}}, {S})")
    api(f"sm.simulate('pfl1', set={{'foo': 1}}, {S})")
    api(f"sm.simulate('pfl1', torque_limit=-1, {S})")
    api(f"sm.simulate('pfl1', feedback='foo', {S})")
    api(f"sm.simulate('pfl1', nosuch=1, {S})")
    api(f"sm.simulate(42, {S})")
    api(f"sm.simulate('pfl1', disturbances='abc', {S})")
    api(f"sm.simulate('pfl1', capture='abc', {S})")
    api(f"sm.simulate('pfl1', capture=30, {S})", "either", timeout=T, note="a number for capture")
    api(f"sm.simulate('pfl1', window=-1, {S})")
    # sm.gain_map
    G = "duration=1.0, window=0.5, engine='analytic'"
    api(f"sm.gain_map('pfl1', kp=[], kd=[8], {G})", note="an empty axis")
    api(f"sm.gain_map('pfl1', kp=[40, 40], kd=[8], {G})", note="a repeated value")
    api(f"sm.gain_map('pfl1', kp='abc', kd=[8], {G})")
    api(f"sm.gain_map('pfl1', kp=[np.nan], kd=[8], {G})")
    api(f"sm.gain_map('pfl1', kp=np.array([40.0, 44.0]), kd=[np.float32(8)], {G})", "accept", timeout=T)
    api(f"sm.gain_map('pfl1', kp=[40], kd=[8], {G}, out='x.txt')")
    api(f"sm.gain_map('pfl1', kp=[40], kd=[8], {G}, out='folder')")
    api(f"sm.gain_map('pfl1', kp=[40], kd=[8], {G}, out='/proc/x.npz')")
    api("sm.gain_map('pfl1', kp=[40], kd=[8], duration=-1, engine='analytic')")
    api("sm.gain_map('pfl1', kp=[40], kd=[8], duration=1, window=0.5, engine='mujoco')")
    api(f"sm.gain_map('pfl1', kp=[40], kd=[8], {G}, nosuch=1)")
    api(f"sm.gain_map(42, kp=[40], kd=[8], {G})")
    api(f"sm.gain_map('pfl1', kp=[[40, 41], [42, 43]], kd=[8], {G})", note="a 2-D axis")
    # sm.sweep_config
    api("sm.sweep_config('pfl1', kp='abc')")
    api("sm.sweep_config('pfl1', nosuch=1)")
    api("sm.sweep_config(3)")
    api("sm.sweep_config('pfl1', duration=np.float64(1.0), window=np.float32(0.5), kp=[np.int32(40)])", "accept")
    api("sm.sweep_config('pfl1', chunk=0)")
    # sm.tune_config / sm.tune
    api("sm.tune_config('pfl1', objective='foo')")
    api("sm.tune_config('pfl1', range={'kp': (5, 1)})")
    api("sm.tune_config('pfl1', population=0)")
    api("sm.tune_config('pfl1', profile='foo')")
    api("sm.tune_config('pfl1', population=np.int64(8), sigma0=np.float32(0.3))", "accept")
    api("sm.tune('pfl1', max_evaluations=0)")
    api("sm.tune('pfl1', objective='foo')")
    api("sm.tune('pfl1', out='notes.txt', max_evaluations=4)")
    api("sm.tune('pfl1', fixed={'kd': np.float64(8)}, vary=(), duration=2.5, population=4,"
        " max_evaluations=np.int64(4), verify=False, engine='analytic', out='t')", "accept", timeout=T,
        note="a fixed NumPy gain")
    api("sm.tune('pfl1', kd=8, vary=(), duration=2.5, population=4, max_evaluations=4, verify=False,"
        " engine='analytic', out='t')", note="a gain as a keyword (the API takes fixed=)")
    # sm.score / sm.score_cards
    api("sm.score('foo')")
    api("sm.score('pfl1', kp='x')")
    api("sm.score('pfl1', profile='foo')")
    api("sm.score('pfl1', criteria=[])")
    api("sm.score('pfl1', criteria='')")
    api("sm.score('pfl1', criteria=('delay', 'delay'))")
    api("sm.score('pfl1', torque_limit=-1)")
    api("sm.score('pfl1', kp=np.float64(40), criteria=('delay',), engine='analytic')", "accept", timeout=180)
    api("sm.score_cards(settings=[('a',)])")
    api("sm.score_cards(settings='abc')")
    api("sm.score_cards(settings=[])")
    # sm.basin_of_attraction
    B = "grid=3, samples=10, level_samples=10, check=5, duration=0.5, window=0.2, engine='analytic', slice=['q1,q2']"
    api("sm.basin_of_attraction(samples=-1, grid=3, engine='analytic')")
    api("sm.basin_of_attraction(grid=0)")
    api("sm.basin_of_attraction(box='abc')")
    api("sm.basin_of_attraction(seed=-1, grid=3, samples=10)")
    api("sm.basin_of_attraction(slice=['q1,q1'])")
    api("sm.basin_of_attraction(out='x.txt', grid=3, samples=10)")
    api("sm.basin_of_attraction(nosuch=1)")
    api(f"sm.basin_of_attraction({B.replace('samples=10,', 'samples=np.int64(10),', 1)})", "accept", timeout=T)
    # sm.rank_robustness
    api("sm.rank_robustness(plants={'m2': []})")
    api("sm.rank_robustness(obs_noise=-1)")
    api("sm.rank_robustness(delay=-1)")
    api("sm.rank_robustness(map='missing.npz')")
    api("sm.rank_robustness(map='map.npz')", note="a gain map, not a robustness map")
    api("sm.rank_robustness(controller='foo')")
    api("sm.rank_robustness(controller='pfl1', gain={'nosuch': 1})")
    api("sm.rank_robustness(vary='abc')")
    api("sm.rank_robustness(out='x.txt')")
    # sm.validation_report
    api("sm.validation_report(states=0)")
    api("sm.validation_report(states='abc')")
    api("sm.validation_report(states=10, seed=-1)")
    api("sm.validation_report(states=10, duration=-1)")
    api("sm.validation_report(model='missing.xml')")
    api("sm.validation_report(states=np.int64(10), duration=np.float64(0.5))", "accept", timeout=T)
    # maps: plot_map, save_map, open_map, compare, verify, summary
    D = "ds = sm.open_map('map.npz')\n"
    api(D + "sm.plot_map(ds, 'x.txt')")
    api(D + "sm.plot_map(ds, 'folder')")
    api("sm.plot_map(None, 'x.png')")
    api("sm.plot_map('map.npz', 'x.png')", "either", timeout=T, note="a path for the map")
    api(D + "sm.plot_map(ds, '/proc/x.png')")
    api(D + "p = sm.plot_map(ds, 'x.pdf')\nif open(p, 'rb').read(4) != b'%PDF':\n    raise SystemExit('not a PDF')",
        "either", timeout=T, note="issue: plot_map(ds, 'x.pdf') writes a PDF or refuses")
    api(D + "sm.plot_map(ds, 'x.png')", "accept", timeout=T)
    api(D + "sm.save_map('m.npz', ds)", "either", note="issue: the order (path, ds); refused or deprecated")
    api(D + "sm.save_map(ds, 'x.txt')")
    api(D + "sm.save_map(ds, 'folder')")
    api(D + "sm.save_map(ds, '/proc/x.npz')")
    api(D + "sm.save_map(ds, 'notes.txt/x.npz')")
    api("sm.save_map({'a': 1}, 'x.npz')")
    api(D + "sm.save_map(ds, 'map.npz')", "either", note="over itself")
    api(D + "sm.save_map(ds, 'copy.npz')", "accept")
    for v in ["'missing.npz'", "'text.npz'", "'folder'", "'traj.npz'", "42", "'empty.npz'"]:
        api(f"sm.open_map({v})", note=f"open_map({v})")
    api("sm.open_map('score.npz')", "accept")
    api("import pathlib\nsm.open_map(pathlib.Path('map.npz'))", "accept")
    api("sm.open_map(np.str_('map.npz'))", "accept", note="a NumPy string")
    R = "traj = sm.simulate('pfl1', duration=0.1)\n"
    api(R + "sm.render(traj, out='x.txt')")
    api("sm.render('abc')")
    api("sm.render([])")
    api(R + "sm.render(traj, width=0, out='x.png')")
    api(R + "sm.render(traj, fps=-1, out='x.mp4')")
    api(R + "sm.render(traj, camera='foo', out='x.png')")
    api(R + "sm.render(traj, out='/proc/x.mp4')")
    api(R + "sm.render(traj, start=5, out='x.png')", note="start after the run's end")
    api("sm.use_offscreen_gl()\n" + R + "sm.render(traj, width=np.int64(64), height=np.int32(48), out='x.png')",
        "accept", timeout=T, note="NumPy integers as sizes (off-screen GL chosen first, as docs/simulate.md says)")
    S2 = "ds = sm.open_map('map.npz')\nsds = sm.open_map('score.npz')\n"
    api(S2 + "print(sm.compare_maps(ds, sds))", "either", timeout=T, note="a gain map with a score map")
    api(D + "sm.compare_maps(ds, ds.isel(kp=[0]))")
    api("sm.compare_maps(1, 2)")
    api(D + "sm.compare_maps(ds, None)")
    api(D + "sm.compare(ds, 'map.npz')", "either", timeout=T, note="a path for the second map")
    api(D + "sm.verify_map(ds, -1)")
    api(D + "sm.verify_map(ds, '3')")
    api(S2 + "sm.verify_map(sds, 2)", "either", timeout=T, note="verify a score map")
    api(D + "sm.verify(ds, np.int64(1))", "accept", timeout=T)
    api("sm.verify_map(None, 1)")
    api(D + "sm.verify_map(ds, 1.5)")
    api("sm.summary(None)")
    api("print(sm.summary(sm.open_map('score.npz')))", "either", timeout=T)
    # the model and laws as objects
    api("sm.load_model('missing.xml')")
    api("sm.load_model(overrides={'m1': -1})")
    api("sm.load_model(overrides={'foo': 1})")
    api("sm.load_model('folder')")
    api("sm.Law(name='x', torque=42, gains=(sm.Gain('kp', 1.0),))")
    api("sm.Gain('kp', -1.0)", note="default outside its range")
    api("sm.Gain('kp', 'abc')")
    api("sm.Option('shape', 'z', ('a', 'b'))", note="default not a choice")
    api("sm.Law(name='', torque=lambda M, b, x, g, n: 0 * x[..., 0])")
    api("sm.Law(name='x', torque=lambda M, b, x, g, n: 0 * x[..., 0], gains=(sm.Gain('kp', 1.0), sm.Gain('kp', 2.0)))",
        note="two gains of one name")
    api("sm.Law(name='x', torque=lambda M, b, x, g, n: 0 * x[..., 0], gains=(sm.Gain('not valid', 1.0),))")
    api("sm.simulate('fzlaws:VECTOR', duration=0.2)")
    api("import fzlaws\nsm.simulate(fzlaws.PYIF, duration=0.2)")
    api("import fzlaws\nsm.gain_map(fzlaws.NPSIN, kp=[1, 2], duration=1, window=0.5, engine='analytic')")
    api("import fzlaws\nsm.score(fzlaws.RAISES, criteria=('delay',), engine='analytic')")
    api("import fzlaws\nsm.simulate(fzlaws.GOOD, kp=np.float32(2.0), duration=0.2)", "accept", timeout=T)
    api("import fzlaws\nfrom spong_mj.control.metrics import STATUS_NAMES\nt = sm.simulate(fzlaws.NAN, duration=0.2)\n"
        "print(STATUS_NAMES[int(t.verdict.status)])", "verdict",
        words=NONFINITE, timeout=T, note="NaN torque: a verdict that says so")


# ------------------------------------------------------------------------------------------ laws of one's own

NONFINITE = r"(?i)non-?finite|not finite"

LAWS_MODULE = '''\
"""Laws with the mistakes a user makes (bench/fuzz_inputs.py)."""
import math
import sys

import numpy as np

from spong_mj import Gain, Law, Option, collocated_torque, namespace


def _law(name, torque, gains=None, **more):
    return Law(name=name, torque=torque, gains=gains or (Gain("kp", 2.0, "a gain"),), **more)


def good_torque(M, b, x, g, nominal):
    return collocated_torque(M, b, -g.kp * x[..., 1] - x[..., 3])


def vector_torque(M, b, x, g, nominal):
    return g.kp * b


def state_torque(M, b, x, g, nominal):
    return g.kp * x


def string_torque(M, b, x, g, nominal):
    return "tau"


def none_torque(M, b, x, g, nominal):
    g.kp * x[..., 0]


def pyif_torque(M, b, x, g, nominal):
    if x[..., 2] > 0:
        return g.kp * x[..., 1]
    return -g.kp * x[..., 1]


def npsin_torque(M, b, x, g, nominal):
    return g.kp * np.sin(x[..., 1])


def mathsin_torque(M, b, x, g, nominal):
    return g.kp * math.sin(x[..., 1])


def raises_torque(M, b, x, g, nominal):
    raise RuntimeError("my law is not finished")


def four_torque(M, b, x, g):
    return g.kp * x[..., 1]


def six_torque(M, b, x, g, nominal, extra):
    return g.kp * x[..., 1]


def kwonly_torque(M, b, x, *, g, nominal):
    return g.kp * x[..., 1]


def list_torque(M, b, x, g, nominal):
    return [g.kp * x[..., 1]]


def tuple_torque(M, b, x, g, nominal):
    return g.kp * x[..., 1], g.kp * x[..., 0]


def complex_torque(M, b, x, g, nominal):
    return g.kp * x[..., 1] * 1j


def integer_torque(M, b, x, g, nominal):
    return (x[..., 1] > 0).astype(np.int32)


def bool_torque(M, b, x, g, nominal):
    return x[..., 1] > 0


def nan_torque(M, b, x, g, nominal):
    return 0.0 * x[..., 0] + math.nan


def inf_torque(M, b, x, g, nominal):
    return 0.0 * x[..., 0] + math.inf


def undeclared_torque(M, b, x, g, nominal):
    return g.kp * x[..., 1] + g.kd * x[..., 3]


def recursion_torque(M, b, x, g, nominal):
    return recursion_torque(M, b, x, g, nominal)


def exit_torque(M, b, x, g, nominal):
    sys.exit(0)


def jnp_torque(M, b, x, g, nominal):
    import jax.numpy as jnp
    return g.kp * jnp.sin(x[..., 1])


def shape1_torque(M, b, x, g, nominal):
    return np.zeros(1) + g.kp


def runtime_torque(M, b, x, g, nominal):
    if g.kp > 5:
        raise ValueError(f"kp = {g.kp} is too high for this law")
    return g.kp * x[..., 1]


def option_torque(M, b, x, g, nominal, shape):
    if shape == "cube":
        raise NotImplementedError("the cube shape is not written yet")
    return g.kp * x[..., 1]


def gain_torque(name):
    return lambda M, b, x, g, nominal: getattr(g, name) * x[..., 1]


GOOD = _law("good", good_torque)
VECTOR = _law("vector", vector_torque)
STATE = _law("state", state_torque)
STRING = _law("string", string_torque)
NONE = _law("none", none_torque)
PYIF = _law("pyif", pyif_torque)
NPSIN = _law("npsin", npsin_torque)
MATHSIN = _law("mathsin", mathsin_torque)
RAISES = _law("raises", raises_torque)
FOUR = _law("four", four_torque)
SIX = _law("six", six_torque)
KWONLY = _law("kwonly", kwonly_torque)
LIST = _law("list", list_torque)
TUPLE = _law("tuple", tuple_torque)
COMPLEX = _law("complex", complex_torque)
INTEGER = _law("integer", integer_torque)
BOOL = _law("bool", bool_torque)
NAN = _law("nan", nan_torque)
INF = _law("inf", inf_torque)
UNDECLARED = _law("undeclared", undeclared_torque)
RECURSION = _law("recursion", recursion_torque)
EXIT = _law("exit", exit_torque)
JNP = _law("jnp", jnp_torque)
SHAPE1 = _law("shape1", shape1_torque)
RUNTIME = _law("runtime", runtime_torque, paths=("numpy",))
NUMPY_ONLY = _law("numpy_only", good_torque, paths=("numpy",))
OPTION = _law("option", option_torque, options=(Option("shape", "line", ("line", "cube")),))
DURATION = Law(name="duration_gain", torque=gain_torque("duration"), gains=(Gain("duration", 2.0, "like an option"),))
FEEDBACK = Law(name="feedback_gain", torque=gain_torque("feedback"), gains=(Gain("feedback", 2.0, "like an option"),))
CAPTURE = Law(name="capture_gain", torque=gain_torque("capture"), gains=(Gain("capture", 2.0, "like an option"),))
DT = Law(name="dt_gain", torque=gain_torque("dt"), gains=(Gain("dt", 2.0, "like an option"),))
ENGINE = Law(name="engine_gain", torque=gain_torque("engine"), gains=(Gain("engine", 2.0, "like an option"),))
X0 = Law(name="x0_gain", torque=gain_torque("x0"), gains=(Gain("x0", 2.0, "like an option"),))
NOT_A_LAW = 42
'''

IMPORT_FAILURES = {  # module: (source, what it does)
    "fz_zero": ("x = 1 / 0\n", "ZeroDivisionError at import"),
    "fz_syntax": ("def broken(:\n    pass\n", "SyntaxError"),
    "fz_nodep": ("import nosuchpackage_fz  # noqa\n", "a missing dependency"),
    "fz_name": ("from spong_mj import Law\nX = Law(name='x', torque=undefined_torque)\n", "NameError"),
    "fz_dupgain": ("from spong_mj import Gain, Law\nX = Law(name='x', torque=lambda M, b, x, g, n: 0 * x[..., 0],"
                   " gains=(Gain('kp', 1.0), Gain('kp', 2.0)))\n", "two gains of one name"),
    "fz_badgain": ("from spong_mj import Gain, Law\nX = Law(name='x', torque=lambda M, b, x, g, n: 0 * x[..., 0],"
                   " gains=(Gain('kp', -1.0),))\n", "a gain's default outside its range"),
    "fz_exit": ("import sys\nsys.exit(0)\n", "sys.exit(0) at import"),
    "fz_recursion": ("def f():\n    return f()\n\n\nf()\n", "RecursionError at import"),
}


def law_command(command: str, law: str, engine: str = "") -> list:
    spec = law if ":" in law else f"fzlaws:{law}"
    if command == "sweep":
        args = [*without(SWEEP, "--kp", "--kd", "--engine"), "--engine", engine or "analytic"]
        return ["-m", "spong_mj.sweep", "--controller", spec, *args]
    if command == "sweep-verify":
        return ["-m", "spong_mj.sweep", "--controller", spec, *without(SWEEP, "--kp", "--kd"), "--verify", "1"]
    if command == "simulate":
        return ["-m", "spong_mj.simulate", "--controller", spec, *SIM, "--engine", engine or "mujoco"]
    if command == "score":
        return ["-m", "spong_mj.score", "--controller", spec, *SCORE]
    if command == "tune":
        return ["-m", "spong_mj.tune", "--controller", spec, *TUNE]
    if command == "render":
        return ["-m", "spong_mj.render", "--controller", spec, *RENDER]
    if command == "robustness":
        return ["-m", "spong_mj.robustness", "--controller", spec, *ROBUST, "--duration", "1"]
    raise ValueError(command)


def law_cases() -> None:
    T = 180
    everywhere = [("sweep", ""), ("sweep", "mjx"), ("simulate", "mujoco"), ("simulate", "mjx"),
                  ("simulate", "analytic"), ("score", ""), ("tune", ""), ("render", "")]
    for module, (_, what) in IMPORT_FAILURES.items():
        commands = ("sweep", "simulate", "score", "tune", "render", "robustness") if module in ("fz_zero", "fz_syntax") \
            else ("sweep", "simulate")
        for command in commands:
            add("law", law_command(command, f"{module}:X"), note=f"{module}: {what}")
    add("law", law_command("simulate", "GOOD"), "accept", timeout=T, note="a working law (baseline)")
    add("law", law_command("sweep", "GOOD"), "accept", timeout=T, note="a working law (baseline)")
    add("law", [*law_command("simulate", "GOOD"), "--kp", "3"], note="--kp is not the way to a law's gain? "
        "(either)", expect="either", timeout=T)
    bad = ["VECTOR", "STATE", "STRING", "NONE", "PYIF", "NPSIN", "MATHSIN", "RAISES", "FOUR", "SIX", "KWONLY", "LIST",
           "TUPLE", "COMPLEX", "INTEGER", "BOOL", "UNDECLARED", "RECURSION", "EXIT", "JNP", "SHAPE1"]
    more = ["VECTOR", "STATE", "STRING", "NONE", "PYIF", "NPSIN", "RAISES", "FOUR", "INTEGER", "EXIT"]
    for law in bad:
        for command, engine in [("sweep", ""), ("simulate", "mujoco"), ("simulate", "mjx"), ("score", "")]:
            if engine == "mujoco" or law in more:
                add("law", law_command(command, law, engine), note=f"{law} on {command} {engine}".strip())
    for law in ["VECTOR", "PYIF", "RAISES"]:
        for command, engine in [("simulate", "analytic"), ("sweep", "mjx"), ("sweep-verify", ""), ("tune", ""),
                                ("render", "")]:
            add("law", law_command(command, law, engine), note=f"{law} on {command} {engine}".strip())
    for law in ["DURATION", "FEEDBACK", "CAPTURE", "DT", "ENGINE", "X0"]:
        for command, engine in [("sweep", ""), ("simulate", "mujoco"), ("tune", ""), ("score", "")]:
            if law in ("DT", "ENGINE", "X0") and (command != "simulate" or law == "ENGINE"):
                continue
            if law == "DURATION" and command == "score":  # score has no duration: the profile fixes the run
                add("law", law_command(command, law, engine), "accept", timeout=T,
                    note="a gain named duration: not an option of score (its profile fixes the run's length)")
                continue
            add("law", law_command(command, law, engine), note=f"a gain named like an option ({law.lower()})")
    for command, engine in everywhere:
        add("law", law_command(command, "NAN", engine), "verdict", words=NONFINITE, timeout=T,
            note=f"NaN torque everywhere on {command} {engine}: a verdict that says so".strip())
    for command, engine in [("sweep", ""), ("simulate", "mujoco"), ("simulate", "mjx")]:
        add("law", law_command(command, "INF", engine), "verdict", words=NONFINITE, timeout=T,
            note=f"inf torque everywhere on {command} {engine}".strip())
    add("law", [*law_command("simulate", "RUNTIME"), "--gain", "kp=10"], note="raises during the run (kp > 5)")
    add("law", law_command("sweep", "NUMPY_ONLY"), note="declares paths=('numpy',), run on JAX")
    add("law", law_command("simulate", "NUMPY_ONLY", "mjx"), note="declares paths=('numpy',), run on MJX")
    add("law", [*law_command("simulate", "OPTION"), "--gain", "shape=cube"], note="raises NotImplementedError")
    add("law", [*law_command("simulate", "OPTION"), "--gain", "shape=sphere"], note="not a choice of the option")
    add("law", [*law_command("sweep", "GOOD"), "--gain", "kp=1:3:0"], note="a law's gain axis of 0 values")
    add("law", [*law_command("sweep", "GOOD"), "--gain", "kp=-1:3:2"], note="a law's gain below its range")
    add("law", [*law_command("simulate", "GOOD"), "--gain", "kp=nan"])
    add("law", [*law_command("simulate", "GOOD"), "--gain", "kd=1"], note="not a gain of the law")
    add("law", [*law_command("tune", "GOOD"), "--range", "kp=1:1e400"])
    add("law", law_command("simulate", "fzlaws:NOT_A_LAW"))
    add("law", law_command("simulate", "fzlaws:good_torque"), note="a function, not a Law")
    add("law", law_command("simulate", "fzlaws.py:GOOD"), note="a file name for the module")
    add("law", law_command("simulate", "./fzlaws:GOOD"), note="a path for the module")


def build_cases() -> list[Case]:
    if not CASES:
        for make in (sweep_cases, simulate_cases, render_cases, score_cases, tune_cases, validate_cases,
                     basin_cases, robustness_cases, figures_cases, main_cases, api_cases, law_cases):
            make()
    return CASES


# -------------------------------------------------------------------------------------------- the fixtures

TEXT_FIXTURES = {
    "text.npz": "not an archive\n",
    "notes.txt": "a text file\n",
    "broken.xml": "<mujoco><worldbody><body>\n",
    "conf.toml": 'kp = "40"\nkd = "8"\nduration = 1.0\nwindow = 0.5\nengine = "analytic"\n',
    "conf_unknown.toml": 'nosuch = 1\nduration = 1.0\n',
    "conf_type.toml": 'duration = "long"\n',
    "conf_nan.toml": 'kp = "40"\nkd = "8"\nduration = nan\n',
    "conf_empty_kp.toml": 'kp = []\nkd = "8"\nduration = 1.0\nwindow = 0.5\nengine = "analytic"\n',
    "conf_list.toml": 'kp = [40, "x"]\nkd = "8"\nduration = 1.0\n',
    "fzlaws.py": LAWS_MODULE,
    **{f"{m}.py": src for m, (src, _) in IMPORT_FAILURES.items()},
}
MADE = {  # fixture: the command that makes it (in the fixtures folder)
    "map.npz": ["sweep", "--kp", "20:44:2", "--kd", "5:11:2", "--duration", "1", "--window", "0.5",
                "--engine", "analytic", "--no-progress", "--out", "map.npz"],
    "score.npz": ["sweep", "--score", "performance", "--kp", "38,42", "--kd", "8", "--engine", "analytic",
                  "--no-progress", "--out", "score.npz"],
    "traj.npz": ["simulate", "--duration", "0.3", "--out", "traj.npz"],
}


def make_fixtures(folder: Path, env: dict, fresh: bool) -> Path:
    files = folder / "files"
    if fresh and folder.exists():
        shutil.rmtree(folder)
    files.mkdir(parents=True, exist_ok=True)
    for name, text in TEXT_FIXTURES.items():
        (files / name).write_text(text)
    (files / "empty.npz").write_bytes(b"")
    (files / "folder").mkdir(exist_ok=True)
    missing = {name: argv for name, argv in MADE.items() if not (files / name).exists()}
    (folder / "work").mkdir(exist_ok=True)
    procs = {name: subprocess.Popen([PY, "-m", f"spong_mj.{argv[0]}", *argv[1:]], cwd=folder / "work",
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name, argv in missing.items()}
    for name, proc in procs.items():
        out, _ = proc.communicate()
        if proc.returncode != 0:
            raise SystemExit(f"fixture {name}: {MADE[name]} failed:\n{out}")
        shutil.move(folder / "work" / name, files / name)
    if not (files / "nanaxis.npz").exists():  # a map with a NaN on its kp axis
        code = ("import numpy as np, spong_mj as sm\nds = sm.open_map('map.npz')\n"
                "ds = ds.assign_coords(kp=np.array([np.nan, *ds.kp.values[1:]]))\n"
                "from spong_mj.maps.files import save_map\nsave_map(ds, 'nanaxis.npz')\n")
        proc = subprocess.run([PY, "-c", code], cwd=files, env=env, capture_output=True, text=True)
        if proc.returncode != 0:  # the library refuses to write it: the bytes of the map with the axis edited
            import numpy as np

            with np.load(files / "map.npz", allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            for k in arrays:
                if k in ("kp", "coord_kp", "coords/kp") or k.endswith("kp"):
                    a = arrays[k].astype(float).copy()
                    a[0] = np.nan
                    arrays[k] = a
            np.savez(files / "nanaxis.npz", **arrays)
    for p in (folder / "work").glob("*"):
        p.unlink() if p.is_file() else shutil.rmtree(p)
    return files


# ----------------------------------------------------------------------------------------------- running


def snapshot(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if "__pycache__" in p.parts:
            continue
        if p.is_symlink():
            out[rel] = "link"
        elif p.is_file():
            st = p.stat()
            out[rel] = (hashlib.sha256(p.read_bytes()).hexdigest(), st.st_mtime_ns)
        else:
            out[rel] = "folder"
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def limited(gib: float) -> list:
    """The prefix that limits a case's address space (prlimit; none where there is no prlimit or gib is 0)."""
    prlimit = shutil.which("prlimit")
    return [prlimit, f"--as={int(gib * 2**30)}"] if prlimit and gib > 0 else []


def classify(rc: int | None, out: str, err: str, timed_out: bool, changed: bool) -> str:
    if timed_out:
        return "hang"
    if rc is None or rc < 0 or rc >= 128:
        return "abort"
    if "Traceback" in err or "Traceback" in out:
        return "traceback"
    if rc == 0:
        return "accepted"
    if rc == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        if len(lines) != 1:
            return "multi-line"
        return "wrote-files" if changed else "refused"
    return "other-exit"


def judge(case: Case, cls: str, out: str, err: str) -> bool:
    if case.expect == "refuse":
        return cls == "refused"
    if case.expect == "accept":
        return cls == "accepted"
    if case.expect == "verdict":
        return cls == "accepted" and re.search(case.words, out + err) is not None
    return cls in ("refused", "accepted")  # either


def first_line(text: str) -> str:
    for line in text.splitlines():
        if line.strip():
            return line.strip()[:300]
    return ""


def said(cls: str, out: str, err: str) -> str:
    """What a case printed, in a line: a traceback's last line (the exception), else stderr's first line (or
    stdout's), with how many lines stderr had."""
    lines = [line.strip() for line in err.splitlines() if line.strip()]
    if cls == "traceback":
        tb = [line for line in lines if not line.startswith(("File ", "^", "~"))]
        return (tb[-1] if tb else first_line(out))[:300]
    if not lines:
        return "stdout: " + first_line(out)
    if len(lines) == 1:
        return lines[0][:300]
    return f"{lines[0][:200]}  [... {len(lines) - 2} more lines ...]  {lines[-1][:200]}"


def run_case(case: Case, fixtures: Path, env: dict, timeout: float, mem_gib: float, keep: bool) -> dict:
    work = Path(tempfile.mkdtemp(prefix=f"fuzz_{case.id}_"))
    shutil.copytree(fixtures, work, dirs_exist_ok=True)
    before = snapshot(work)
    argv = [a.replace("{PORT}", str(free_port())) for a in case.argv]
    limit = max(timeout, case.timeout or 0)
    t0 = time.monotonic()
    proc = subprocess.Popen([*limited(mem_gib), PY, *argv], cwd=work, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace",
                            start_new_session=True)
    timed_out = False
    try:
        out, err = proc.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        timed_out = True
        with contextlib_suppress():
            os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
    wall = time.monotonic() - t0
    with contextlib_suppress():  # whatever it left running in its session
        os.killpg(proc.pid, signal.SIGKILL)
    after = snapshot(work)
    added = sorted(set(after) - set(before))
    removed = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    cls = classify(proc.returncode, out, err, timed_out, bool(added or removed or changed))
    ok = judge(case, cls, out, err)
    if not keep or ok:
        shutil.rmtree(work, ignore_errors=True)
    return {"id": case.id, "group": case.group, "command": case.line(), "expect": case.expect, "note": case.note,
            "class": cls, "ok": ok, "rc": proc.returncode, "wall_s": round(wall, 2), "limit_s": limit,
            "stderr_lines": len([x for x in err.splitlines() if x.strip()]),
            "first_stderr": first_line(err), "first_stdout": first_line(out),
            "last_stderr": err.strip().splitlines()[-1][:300] if err.strip() else "",
            "said": said(cls, out, err),
            "added": added[:20], "removed": removed[:20], "changed": changed[:20],
            "work": str(work) if keep and not ok else None}


class contextlib_suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], (ProcessLookupError, PermissionError, OSError))


def git_status() -> list[str]:
    proc = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                          text=True)
    return proc.stdout.splitlines()


def tally(results: list[dict]) -> str:
    classes = ["refused", "accepted-ok", "accepted", "wrote-files", "multi-line", "traceback", "hang", "abort",
               "other-exit"]

    def label(r):
        if r["class"] == "accepted" and r["expect"] in ("accept", "verdict", "either"):
            return "accepted-ok" if r["ok"] else "accepted"  # a verdict missing its words: accepted, not ok
        return r["class"]

    by_group = defaultdict(Counter)
    for r in results:
        by_group[r["group"]][label(r)] += 1
        by_group["ALL"][label(r)] += 1
    groups = [g for g in dict.fromkeys(r["group"] for r in results)] + ["ALL"]
    cols = [c for c in classes if by_group["ALL"][c]]
    head = ["group", *cols, "total", "not ok"]
    rows = []
    for g in groups:
        n_bad = sum(1 for r in results if (g == "ALL" or r["group"] == g) and not r["ok"])
        rows.append([g, *(str(by_group[g][c] or "") for c in cols), str(sum(by_group[g].values())), str(n_bad)])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(head, widths)))]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))))
    lines.append("(accepted-ok: accepted where acceptance is expected or allowed; accepted: accepted where a refusal"
                 " was expected, or a verdict without its words)")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="a regular expression: the cases whose id, group or command line match it")
    parser.add_argument("--jobs", type=int, default=2, help="cases at a time (default 2)")
    parser.add_argument("--timeout", type=float, default=60.0,
                        help="seconds a case may run before it counts as a hang (default 60; cases that should be"
                             " accepted get their work's time, up to 240 s)")
    parser.add_argument("--out", default="/tmp/fuzz.json", help="per-case results (default /tmp/fuzz.json)")
    parser.add_argument("--fixtures", default="/tmp/fuzz_fixtures", help="the fixtures' folder")
    parser.add_argument("--new-fixtures", action="store_true", help="make the fixtures again")
    parser.add_argument("--mem-gib", type=float, default=8.0, help="address-space limit per case (0: none)")
    parser.add_argument("--keep", action="store_true", help="keep the folders of the cases that are not ok")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    args = parser.parse_args(argv)

    cases = build_cases()
    if args.only:
        pattern = re.compile(args.only)
        cases = [c for c in cases if pattern.search(f"{c.id} {c.group} {c.line()} {c.note}")]
    if args.list:
        for c in cases:
            print(f"{c.id:16s} {c.expect:8s} {c.line()[:200]}")
        print(f"{len(cases)} cases", file=sys.stderr)
        return 0
    fixtures_root = Path(args.fixtures)
    env = dict(os.environ)
    env.update(PYTHONDONTWRITEBYTECODE="1", SPONG_MJ_COMPILE_CACHE=str(fixtures_root / "jax_cache"),
               SPONG_MJ_NATIVE_CACHE=str(fixtures_root / "native_cache"), MPLCONFIGDIR=str(fixtures_root / "mpl"),
               PYTHONUNBUFFERED="1")
    # A PYTHONPATH of the caller's is kept: `PYTHONPATH=CLONE/src python bench/fuzz_inputs.py` fuzzes a clone's code.
    t0 = time.monotonic()
    git_before = git_status()
    fixtures = make_fixtures(fixtures_root, env, args.new_fixtures)
    print(f"fixtures ready in {time.monotonic() - t0:.0f} s; {len(cases)} cases, {args.jobs} at a time", flush=True)
    t1 = time.monotonic()
    results: list[dict] = []
    lock = threading.Lock()

    def one(case):
        r = run_case(case, fixtures, env, args.timeout, args.mem_gib, args.keep)
        with lock:
            results.append(r)
            mark = "ok " if r["ok"] else "BAD"
            print(f"[{len(results):3d}/{len(cases)}] {mark} {r['class']:11s} {r['wall_s']:6.1f}s {case.id:14s} "
                  f"{case.line()[:110]}" + ("" if r["ok"] else f"\n      -> {r['said'][:200]}"), flush=True)
        return r

    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(one, cases))
    wall = time.monotonic() - t1
    order = {c.id: i for i, c in enumerate(cases)}
    results.sort(key=lambda r: order[r["id"]])
    git_after = git_status()
    appeared = sorted(set(git_after) - set(git_before))
    gone = sorted(set(git_before) - set(git_after))
    in_results = [line for line in appeared + gone if line[3:].split("/")[0] in RESULT_DIRS]
    print()
    print(tally(results))
    print(f"\n{len(results)} cases in {wall:.0f} s ({wall / 60:.1f} min, {args.jobs} at a time; fixtures"
          f" {t1 - t0:.0f} s)")
    slow = [r for r in results if r["class"] == "refused" and r["wall_s"] > 15]
    if slow:
        print(f"{len(slow)} refusals took more than 15 s: " + ", ".join(f"{r['id']} ({r['wall_s']:.0f} s)"
                                                                      for r in slow))
    print(f"git status: {len(appeared)} lines new, {len(gone)} gone since the start (other engineers edit too);"
          f" in {', '.join(RESULT_DIRS)}: {in_results or 'none'}")
    bad = [r for r in results if not r["ok"]]
    if bad:
        print(f"\n{len(bad)} cases not as expected:")
        for r in bad:
            print(f"  {r['id']} [{r['class']}, expected {r['expect']}] {r['command'][:220]}\n"
                  f"      {r['said']}")
    Path(args.out).write_text(json.dumps({
        "cases": len(results), "wall_s": round(wall, 1), "jobs": args.jobs, "timeout_s": args.timeout,
        "git_status_new": appeared, "git_status_gone": gone, "tally": tally(results).splitlines(),
        "results": results}, indent=1, ensure_ascii=False))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
