"""`python -m spong_mj.NAME ARGS...` run in this process: for the commands' refusals and small runs, where
the process itself is not what is tested (tests/cli/test_main.py and the tests that run a subprocess on
purpose test the entry points, the interrupts and the resumes)."""

import contextlib
import importlib
import io
import os
import subprocess
import sys
import warnings

# the warnings a plain `python -m ...` prints (Python's default filters, outside __main__)
PYTHON_DEFAULT_WARNINGS = [("ignore", DeprecationWarning), ("ignore", PendingDeprecationWarning), ("ignore", ImportWarning),
                           ("ignore", ResourceWarning), ("default", Warning)]


def run_command(name: str, *args, cwd=None) -> subprocess.CompletedProcess:
    """The command's main through `spong_mj.cli.run`, as its entry point runs it (argparse's --help and
    refusals: their SystemExit's status), in `cwd`: a CompletedProcess of the status, stdout and stderr, with
    the warnings that the process would print appended to stderr.  The CPU is not split into devices
    (SPONG_MJ_HOST_DEVICES=off, as the tests that call a main do), and what the command set in os.environ
    (run()'s settings, render's MUJOCO_GL) is undone."""
    from spong_mj.cli import run

    main = importlib.import_module(f"spong_mj.cli.{name}").main
    argv = [str(a) for a in args]
    environ = dict(os.environ)
    out, err = io.StringIO(), io.StringIO()
    try:
        os.environ["SPONG_MJ_HOST_DEVICES"] = "off"
        with contextlib.chdir(cwd or os.getcwd()), warnings.catch_warnings(record=True) as caught, \
                contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            warnings.resetwarnings()
            for action, category in PYTHON_DEFAULT_WARNINGS:
                warnings.simplefilter(action, category, append=True)
            try:
                status = run(f"spong_mj.{name}", main, argv)
            except SystemExit as exc:  # argparse (spong_mj.cli.Parser: a refusal in one line, status 2)
                status = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        os.environ.clear()
        os.environ.update(environ)
    shown = "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line) for w in caught)
    return subprocess.CompletedProcess([f"spong_mj.{name}", *argv], status, out.getvalue(), err.getvalue() + shown)


def run_fresh_python(script: str, *args) -> subprocess.CompletedProcess:
    """`python -c SCRIPT ARGS...` in a fresh process as `make map` runs (JAX's x64 mode off, the test run's other
    settings kept), its output captured."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True, env=env)

