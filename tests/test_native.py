"""The MuJoCo C loop compiled to C (`spong_mj.cloop.compiled_loop`, `spong_mj.scalar.c_function`,
`spong_mj.native`): the same numbers as the Python scalar programs, bit for bit, and the fallback."""

import ctypes
import itertools
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from spong_mj import cloop, native
from spong_mj.controllers import ControllerConfig, compile_controller
from spong_mj.errors import InputError
from spong_mj.metrics import DIVERGED, SuccessRule
from spong_mj.rollout import simulate, steps_for
from spong_mj.scalar import (
    C_FAULTS,
    C_PRELUDE,
    NoCForm,
    c_function,
    external,
    scalar_program,
)
from spong_mj.xp import namespace

sys.path.insert(0, str(Path(__file__).parent))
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


def test_c_functions_fault_where_the_python_program_raises():
    divide = c_callable(lambda a, b: a / b, 0.0, 0.0)
    assert divide(1.0, 0.0)[1] == 1 and divide(1.0, -0.0)[1] == 1 and divide(1.0, 2.0) == ([0.5], 0)
    modulo = c_callable(lambda a, b: a % b, 0.0, 0.0)
    assert modulo(1.0, 0.0)[1] == 1 and modulo(-1.0, 3.0) == ([2.0], 0)
    to_int = c_callable(lambda a: a.astype(np.int32) * 1.5, 0.0)
    assert to_int(-2.7) == ([-3.0], 0) and to_int(math.nan)[1] == 2 and to_int(-math.inf)[1] == 4
    python = {1: (scalar_program(lambda a, b: a / b, 0.0, 0.0), (1.0, 0.0)),
              2: (scalar_program(lambda a: a.astype(np.int32), 0.0), (math.nan,)),
              4: (scalar_program(lambda a: a.astype(np.int32), 0.0), (-math.inf,))}
    assert set(python) == set(C_FAULTS)
    for code, (error, message) in C_FAULTS.items():
        program, args = python[code]
        with pytest.raises(error, match=message):
            program(*args)


def test_c_function_refuses_what_it_cannot_write_with_the_same_numbers():
    with pytest.raises(NoCForm, match="arctan has no C form .*NumPy's arctan"):
        c_function(lambda a: namespace(a).arctan(a) + 1.0, 0.0, name="f", forms=[])
    plain = external(lambda a: [a], [0.0])
    with pytest.raises(NoCForm, match="external call .* has no C form"):
        c_function(lambda a: plain(a)[..., 0] * 2.0, 0.0, name="f", forms=[])


def both_paths(model, config, duration, rule=SuccessRule(), controller_model=None):
    law, gains, nominal = compile_controller(config, (controller_model or model).params, model.torque_range)
    args = (model, law, gains, nominal, X0, steps_for(duration, 1e-3), 1e-3, rule, None, controller_model)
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


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_loop_gives_the_python_programs_run_bit_for_bit(model, tmp_path, case):
    law, feedback, duration, edit = CASES[case]
    plant = model if edit is None else variant(edit, tmp_path / "variant.xml")
    assert_bit_for_bit(*both_paths(plant, ControllerConfig.for_law(law, feedback=feedback), duration))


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


def test_a_diverged_compiled_rollout_stops_where_the_python_one_does(model):
    compiled, python = both_paths(model, ControllerConfig.for_law("pfl1"), 2.0, rule=SuccessRule(max_rate=2.0))
    assert int(compiled[4].status) == DIVERGED and np.isnan(compiled[0][-1]).all()
    assert_bit_for_bit(compiled, python)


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
