"""The MuJoCo C loop compiled to C (`spong_mj.engines.mujoco_c.compiled_loop`, `spong_mj.engines._compile.tracer.c_function`,
`spong_mj.engines._compile.c_compiler`): the same numbers as the Python scalar programs, bit for bit, and the fallback."""

import ctypes
import itertools
import math
import os
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

from spong_mj import Gain, Law
from spong_mj.control.metrics import DIVERGED, SuccessRule
from spong_mj.control.supervisor import ControllerConfig, compile_controller
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import namespace
from spong_mj.core.steps import steps_for
from spong_mj.engines import mujoco_c as cloop
from spong_mj.engines._compile import c_compiler as native
from spong_mj.engines._compile.c_emitter import C_FAULTS, C_PRELUDE, NoCForm, c_function
from spong_mj.engines._compile.tracer import external, scalar_program
from spong_mj.engines.trajectory import simulate

sys.path.insert(0, str(Path(__file__).parents[1]))
from model_edits import odd_motor, springs_and_dampers, variant  # noqa: E402

X0 = np.array([-np.pi / 2 + 0.1, 0.0, 0.0, 0.0])
SPECIAL = [0.0, -0.0, 1.5, -2.25, 7.0, -7.0, 3.0, 1e308, -1e-310, math.inf, -math.inf, math.nan]


def every_operation(a, b):
    """Each operation of the scalar programs but arctan (no C form) and int() (faults: below)."""
    xp = namespace(a, b)
    pos_a, pos_b = a > 0.0, b > 0.0
    return (a + b, a - b, a * b, -a, abs(a), a < b, a <= b, a > b, a >= b, a == b, a != b,
            pos_a & pos_b, pos_a | pos_b, ~pos_a, (a > b).astype(np.float64), xp.cos(a), xp.sin(a), xp.sign(a),
            xp.isfinite(a), xp.maximum(a, b), xp.minimum(a, b), xp.where(a > b, a, b), xp.clip(a, -1.0, b),
            a * 2.5 - 0.75, 1.0 - a)


def dividing(a, b):
    return a / b, a % b, (b > 1.0).astype(np.int32) + a * 0.0


def c_callable(fn, *example):
    """fn as c_function writes it, compiled, as a Python function of numbers: (results, fault)."""
    function = c_function(fn, *example, name="f", forms=[])
    source = "\n".join([C_PRELUDE, function.text,
                        "int evaluate(const double *p, double *r) { return f(p, r, (void *const *)0); }"])
    evaluate = native.library(source).evaluate
    n_out = len(function.result_kinds)

    def run(*args):
        p, r = (ctypes.c_double * len(args))(*args), (ctypes.c_double * n_out)()
        fault = evaluate(p, r)
        return list(r), fault

    return run


def same_number(a, b) -> bool:
    """Equal with the sign of a zero, or both NaN."""
    a, b = float(a), float(b)
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def test_c_functions_compute_the_python_programs_numbers_bit_for_bit():
    python, c = scalar_program(every_operation, 0.0, 0.0), c_callable(every_operation, 0.0, 0.0)
    for a, b in itertools.product(SPECIAL, SPECIAL):
        got, fault = c(a, b)
        assert fault == 0
        want = python(a, b)
        assert all(same_number(w, g) for w, g in zip(want, got)), (a, b, want, got)
    python, c = scalar_program(dividing, 0.0, 0.0), c_callable(dividing, 0.0, 0.0)
    for a, b in itertools.product(SPECIAL, [x for x in SPECIAL if x != 0.0 and not math.isnan(x)]):
        got, fault = c(a, b)
        assert fault == 0 and all(same_number(w, g) for w, g in zip(python(a, b), got)), (a, b)


FAULTS = {  # name: (function, example, arguments where Python raises, the fault code)
    "float / 0": (lambda a, b: a / b, (0.0, 0.0), (1.0, -0.0), 1),
    "float % 0": (lambda a, b: a % b, (0.0, 0.0), (1.0, 0.0), 4),
    "int / 0": (lambda a, b: a / b, (0, 0), (1, 0), 5),
    "int % 0": (lambda a, b: a % b, (0, 0), (-3, 0), 6),
    "int(nan)": (lambda a, b: a.astype(np.int32) + b, (0.0, 0), (math.nan, 1), 2),
    "int(-inf)": (lambda a, b: a.astype(np.int32) + b, (0.0, 0), (-math.inf, 1), 3),
    "the first of two": (lambda a, b: (a.astype(np.int32) * 2, 1.0 / b), (0.0, 0.0), (math.inf, 0.0), 3),
}


@pytest.mark.parametrize("name", FAULTS)
def test_c_functions_fault_where_the_python_program_raises_and_as_it_raises(name):
    fn, example, args, code = FAULTS[name]
    error, message = C_FAULTS[code]
    with pytest.raises(error, match=f"^{message}$"):
        scalar_program(fn, *example)(*args)
    assert c_callable(fn, *example)(*args)[1] == code
    assert set(C_FAULTS) == {case[3] for case in FAULTS.values()}


def test_c_functions_compute_python_ints_exactly():
    """Python's int 0 has no sign (-0.0 in doubles: + 0.0 makes it +0.0); ints beyond 2**53 have no C form."""
    fn = lambda a, k: (-(a > 1.0) * 1.5, (k * -1) * 1.0, (k % -4) * 1.0, a.astype(np.int32) * 1.0)  # noqa: E731
    python, c = scalar_program(fn, 0.0, 0), c_callable(fn, 0.0, 0)
    for a, k in [(0.5, 0), (-0.5, 4), (2.0, 8), (-2.5, -3)]:
        got, fault = c(a, k)
        assert fault == 0 and all(same_number(w, g) for w, g in zip(python(a, k), got)), (a, k)
    with pytest.raises(NoCForm):
        c_function(lambda k: (k + (2 ** 53 + 1)) * 1.0, 0, name="f", forms=[])


def test_c_function_refuses_what_it_cannot_write_with_the_same_numbers():
    with pytest.raises(NoCForm, match="arctan has no C form .*NumPy's arctan"):
        c_function(lambda a: namespace(a).arctan(a) + 1.0, 0.0, name="f", forms=[])
    plain = external(lambda a: [a], [0.0])
    with pytest.raises(NoCForm, match="external call .* has no C form"):
        c_function(lambda a: plain(a)[..., 0] * 2.0, 0.0, name="f", forms=[])


def both_paths(model, config, duration, rule=SuccessRule(), controller_model=None, x0=X0):
    law, gains, nominal = compile_controller(config, (controller_model or model).params, model.torque_range)
    args = (model, law, gains, nominal, x0, steps_for(duration, 1e-3), 1e-3, rule, None, controller_model)
    return cloop.simulate_mujoco(*args, native=True), cloop.simulate_mujoco(*args, native=False)


def assert_bit_for_bit(compiled, python):
    for got, want in zip(compiled[:4], python[:4]):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    for got, want in zip(compiled[4], python[4]):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    assert "the loop compiled to C" in compiled[5] and "traced scalar program per step" in python[5]


CASES = {
    "pfl1 continuous 20 s": ("pfl1", "continuous", 20.0, None),
    "pfl1 zoh": ("pfl1", "zoh", 5.0, None),
    "energy continuous": ("energy", "continuous", 5.0, None),
    "lqr zoh": ("lqr", "zoh", 1.0, None),
    "pfl1 damped": ("pfl1", "continuous", 3.0, springs_and_dampers),
    "pfl1 damped zoh": ("pfl1", "zoh", 3.0, springs_and_dampers),
    "pfl1 odd motor": ("pfl1", "continuous", 3.0, odd_motor),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_the_compiled_loop_gives_the_python_programs_run_bit_for_bit(model, tmp_path, case):
    law, feedback, duration, edit = CASES[case]
    plant = model if edit is None else variant(edit, tmp_path / "variant.xml")
    assert_bit_for_bit(*both_paths(plant, ControllerConfig.for_law(law, feedback=feedback), duration))


@pytest.mark.slow
def test_the_compiled_loop_with_a_controller_model_and_mujocos_acceleration_stages(model, tmp_path, monkeypatch):
    """The controller's M and bias from its own MjData (a second pair of pointers), and qacc by
    MuJoCo's acceleration stages (the accelerate call in C)."""
    controller = variant(springs_and_dampers, tmp_path / "damped.xml")
    config = ControllerConfig.for_law("pfl1")
    assert_bit_for_bit(*both_paths(model, config, 3.0, controller_model=controller))
    monkeypatch.setattr(cloop, "accelerations_from_terms", lambda mj: False)
    compiled, python = both_paths(model, config, 3.0)
    assert_bit_for_bit(compiled, python)
    assert compiled[5].endswith("qacc by MuJoCo's acceleration stages")


@pytest.mark.parametrize("chunk", [50_000, 77])
def test_a_diverged_compiled_rollout_stops_where_the_python_one_does(model, monkeypatch, chunk):
    """Also where the C loop runs in calls of 77 steps (the divergence inside one of them)."""
    monkeypatch.setattr(cloop, "_CHUNK", chunk)
    compiled, python = both_paths(model, ControllerConfig.for_law("pfl1"), 2.0, rule=SuccessRule(max_rate=2.0))
    assert int(compiled[4].status) == DIVERGED and np.isnan(compiled[0][-1]).all()
    assert_bit_for_bit(compiled, python)
    short = both_paths(model, ControllerConfig.for_law("pfl1"), 0.5)
    assert_bit_for_bit(*short)


def test_a_run_into_nans_gives_the_same_nans(model):
    """Which NaN an operation on two NaNs gives depends on its operands' order, which the C compiler
    may swap: the loop's outputs hold NumPy's own NaN on either path."""
    x0 = np.array([0.3, 0.2, 1e150, -1e150])
    compiled, python = both_paths(model, ControllerConfig.for_law("pfl1"), 0.01, SuccessRule(max_rate=1e308), x0=x0)
    assert np.isnan(compiled[0][1:]).all()
    assert_bit_for_bit(compiled, python)


def gain_in_a_python_branch(M, b, x, gains, nominal):
    """A law that branches in Python on a gain: it traces with the gain as a constant only."""
    return (gains.k if gains.k > 0 else -gains.k) * x[..., 1]


PYTHON_BRANCH = Law(name="python_branch", title="a Python if on a gain", torque=gain_in_a_python_branch,
                    gains=(Gain("k", 1.0, "gain [N m / rad]"),))


def test_what_cannot_be_compiled_runs_the_python_programs_and_says_why(model, monkeypatch):
    config = ControllerConfig.for_law("pfl1")
    law, gains, nominal = compile_controller(config, model.params, model.torque_range)
    args = (model, law, gains, nominal, X0, 100, 1e-3, SuccessRule())
    monkeypatch.setattr(mujoco, "get_mjcb_control", lambda: print)
    assert cloop.simulate_mujoco(*args)[5].endswith(
        "(not compiled: a MuJoCo callback is set (mjcb_control); an error it raised could not stop the C loop)")
    monkeypatch.undo()
    single = nominal._replace(K=np.asarray(nominal.K, np.float32))
    assert "(not compiled: the gains or the nominal model are not float64" in cloop.simulate_mujoco(
        model, law, gains, single, *args[4:])[5]
    branch = simulate(model, ControllerConfig(PYTHON_BRANCH, k=2.0), X0, 0.1).meta["path"]
    assert branch.endswith("(not compiled: the law does not trace with its gains as parameters (TypeError:"
                           " a traced number has no truth value: write the branch with xp.where))")


def test_simulate_compiles_where_it_can_and_says_which_path_ran(model):
    assert simulate(model, ControllerConfig.for_law("pfl1"), X0, 0.1).meta["path"] == (
        "MuJoCo C, the loop compiled to C, qacc solved from MuJoCo's M and bias as MuJoCo solves it")
    path = simulate(model, ControllerConfig.for_law("pfl2"), X0, 0.1).meta["path"]
    assert path.startswith("MuJoCo C, traced scalar program per step, qacc solved") and path.endswith(
        "(not compiled: arctan has no C form with the same numbers (NumPy's arctan differs from the C library's"
        " in the last digit))")
    with pytest.raises(InputError, match="native=True, but this loop cannot be compiled: arctan"):
        both_paths(model, ControllerConfig.for_law("pfl2"), 0.1)


@pytest.mark.parametrize("cc, why", [("no-such-cc", "no C compiler: no-such-cc is not on PATH"),
                                     ("false", "false failed: exit status 1")])
def test_without_a_working_compiler_the_python_programs_run_and_the_path_says_why(model, monkeypatch, cc, why):
    config = ControllerConfig.for_law("pfl1")
    compiled = simulate(model, config, X0, 1.0)
    monkeypatch.setenv("CC", cc)
    python = simulate(model, config, X0, 1.0)
    assert python.meta["path"] == compiled.meta["path"].replace(
        "the loop compiled to C", "traced scalar program per step") + f" (not compiled: {why})"
    for name in ("x", "tau", "mode", "energy"):
        assert getattr(python, name).tobytes() == getattr(compiled, name).tobytes()
    with pytest.raises(InputError, match=f"cannot be compiled: {why}"):
        both_paths(model, config, 0.1)


def test_a_library_that_does_not_load_is_compiled_again(tmp_path, monkeypatch):
    """A damaged file in the cache (written by something else: the package writes whole files only)."""
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "cache"))
    compile_for_real, calls = native._compile, []

    def damaged_first(cc, source, path, *args):
        calls.append(path)
        if len(calls) == 1:
            Path(path).write_bytes(b"\x7fELF truncated")
        else:
            compile_for_real(cc, source, path, *args)

    monkeypatch.setattr(native, "_compile", damaged_first)
    source = f"int answer(void) {{ return 42; }} /* {tmp_path} */"
    assert native.library(source).answer() == 42 and len(calls) == 2 and calls[0] == calls[1]


def test_a_cache_folder_that_cannot_be_made_is_passed_by(model, tmp_path, monkeypatch):
    config = ControllerConfig.for_law("pfl1")
    want = simulate(model, config, X0, 0.5)
    (tmp_path / "a_file").write_text("")
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "a_file" / "cache"))  # below a file
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    monkeypatch.setattr(native, "_loaded", {})
    (tmp_path / "tmp").mkdir()
    elsewhere = simulate(model, config, X0, 0.5)
    assert "compiled to C" in elsewhere.meta["path"] and elsewhere.x.tobytes() == want.x.tobytes()
    assert len(list((tmp_path / "tmp").glob("spong_mj_native_*/*.so"))) == 1


def test_a_compiled_loop_is_kept_in_the_cache_folder_and_loaded_from_it(model, tmp_path, monkeypatch):
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(native, "_loaded", {})
    config = ControllerConfig.for_law("pfl1")
    first = simulate(model, config, X0, 0.5)
    kept = os.listdir(tmp_path / "cache")
    assert len(kept) == 1 and kept[0].endswith(".so")
    monkeypatch.setattr(native, "_loaded", {})  # as in a new process

    def no_compiling(*args):
        raise AssertionError("compiled again")

    monkeypatch.setattr(native, "_compile", no_compiling)
    again = simulate(model, config.replace(kp=30.0), X0, 0.5)  # other gains: the same library
    assert "compiled to C" in again.meta["path"] and os.listdir(tmp_path / "cache") == kept
    assert not np.array_equal(again.x, first.x)
