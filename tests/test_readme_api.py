"""The README's Python API as written (issue 2/5, item 3): the first example's run against the command's,
save_map's order, a law's namespace on every engine, the studies' keywords as the commands' long options,
NumPy scalars as numbers, and render --cell on a map with axes of one value."""

import ctypes
import json
import math
import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import spong_mj as sm
from spong_mj.cli.parsing import parse_state
from spong_mj.control.metrics import SuccessRule, angle_error, verdict_of_trajectory
from spong_mj.control.supervisor import ControllerConfig, compile_controller
from spong_mj.core.errors import InputError, UnsupportedName
from spong_mj.core.namespace import JAX_NUMPY, NUMPY, SUPPORTED, VEC, Vec, as_vec, namespace
from spong_mj.engines._compile import c_compiler as native
from spong_mj.engines._compile.c_emitter import C_PRELUDE, NoCForm, c_function
from spong_mj.engines._compile.tracer import TRACE, scalar_program
from spong_mj.engines.simulation import DEFAULT_X0
from spong_mj.engines.trajectory import simulate as run_loop

# --- item 1: simulate("pfl1", kp=40, kd=8, duration=4.0) is the command's run --------------------------


def test_the_readme_run_is_the_commands_and_4_s_are_too_short_for_its_success_window(model):
    """The API's run equals the one `python -m spong_mj.simulate --kp 40 --kd 8 --duration 4` makes (the
    same loop, bit for bit); it is not captured because the LQR, which takes over at its switch, brings
    the angle error within tol only after the last `window` seconds of a 4 s run have begun."""
    import argparse

    from spong_mj.cli import add_controller_args, controller_from_args

    traj = sm.simulate("pfl1", kp=40, kd=8, duration=4.0)
    parser = argparse.ArgumentParser()  # the command's controller options, as simulate's main reads them
    add_controller_args(parser)
    config = controller_from_args(parser.parse_args(["--kp", "40", "--kd", "8"]))
    cli = run_loop(model, config, parse_state("-pi/2+0.1,0,0,0"), 4.0, 1e-3, rule=SuccessRule())
    assert traj.x.tobytes() == cli.x.tobytes() and traj.tau.tobytes() == cli.tau.tobytes()
    assert bool(traj.verdict.captured) == bool(cli.verdict.captured)

    rule = SuccessRule()
    switch = traj.switch_times()
    assert len(switch) == 1 and traj.mode[-1] == 1  # the LQR took over once and kept the state
    error = angle_error(traj.x)
    last_bad = traj.t[np.nonzero(error > rule.tol)[0][-1]]
    assert last_bad > traj.t[-1] - rule.window  # still settling inside the success window
    assert not traj.captured and math.isnan(float(traj.verdict.t_capture))
    offline = verdict_of_trajectory(traj.x, traj.mode, traj.tau, traj.energy, 1e-3, rule)
    assert bool(offline.captured) == traj.captured

    needed = last_bad + rule.window  # the shortest run whose window starts after the last bad sample
    longer = sm.simulate("pfl1", kp=40, kd=8, duration=math.ceil(needed))
    assert longer.captured and float(longer.verdict.t_capture) == pytest.approx(switch[0], abs=1e-12)
    np.testing.assert_array_equal(longer.x[: len(traj.x)], traj.x)  # the same run, only longer


# --- item 2: save_map(ds, path), the order of plot_map(ds, path) -----------------------------------------


@pytest.fixture(scope="module")
def small_map():
    """Also the reference of test_numpy_numbers_as_map_axes_and_settings and the kp.npz of one_value_maps."""
    return sm.gain_map("pfl1", kp=[30.0, 40.0], kd=8.0, duration=0.25, window=0.1, torque_limit=500.0,
                       engine="analytic")


def test_save_map_takes_the_data_first_and_the_old_order_with_a_warning(small_map, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new order warns of nothing
        new = sm.save_map(small_map, tmp_path / "new.npz")
    with pytest.warns(DeprecationWarning, match=r"save_map\(path, ds\) is deprecated: write save_map\(ds, path\)"):
        old = sm.save_map(str(tmp_path / "old.npz"), small_map)
    assert new == tmp_path / "new.npz" and old == tmp_path / "old.npz"
    a, b = sm.open_map(new), sm.open_map(old)
    for name in ("captured", "final_error", "peak_torque", "kp", "kd"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert a.attrs["config"] == b.attrs["config"] == small_map.attrs["config"]
    with pytest.raises(InputError, match="ds must be a gain map .*got str"):
        sm.save_map(str(tmp_path / "x.npz"), str(tmp_path / "y.npz"))
    with pytest.raises(InputError, match="path must be a file path .*got int"):
        sm.save_map(small_map, 3)
    assert not (tmp_path / "x.npz").exists() and not (tmp_path / "y.npz").exists()


# --- item 3: the names of a law's namespace on every engine ---------------------------------------------


def every_name(M, b, x, gains, nominal):
    """A torque that uses every function and constant of SUPPORTED (within their domains)."""
    xp = sm.namespace(x, M)
    q1, q2, dq1, dq2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    angles = xp.stack([q1, q2], -1)
    rates = xp.concatenate([xp.stack([dq1], -1), xp.stack([dq2], -1)], -1)
    s = (0.3 * xp.sin(angles[..., 0]) + 0.2 * xp.cos(angles[..., 1]) + 0.1 * xp.tan(0.3 * xp.sin(q2))
         + 0.2 * xp.arcsin(0.5 * xp.sin(q2)) + 0.2 * xp.arccos(0.5 * xp.cos(q1)) + xp.arctan(rates[..., 0])
         + 0.3 * xp.arctan2(rates[..., 1], 1.0 + xp.abs(dq1)) + 0.1 * xp.sinh(0.2 * dq1) + 0.1 * xp.cosh(0.2 * dq2)
         + xp.tanh(dq2) + 0.2 * xp.exp(-q2 * q2) + 0.1 * xp.log(1.0 + dq1 * dq1) + 0.2 * xp.sqrt(1.0 + q1 * q1)
         + 0.1 * xp.sign(dq2) + 0.05 * (q2 > 0.0).astype(xp.int32) + 0.01 * xp.pi)
    s = xp.clip(s, -4.0, 4.0) + xp.minimum(q2, 0.0) + 0.5 * xp.maximum(q2, 0.0)
    s = xp.where(xp.isfinite(dq1) & (xp.abs(q2) < xp.inf), s, 0.0) + 0.0 * xp.asarray(q1)
    return sm.collocated_torque(M, b, -gains.k1 * q2 - gains.k2 * dq2 + gains.k3 * s)


EVERY_NAME = sm.Law(name="every_name", torque=every_name,
                    gains=(sm.Gain("k1", 2.0), sm.Gain("k2", 2.0), sm.Gain("k3", 10.0, closed_lo=True)))


def test_every_supported_name_is_used_by_the_test_law():
    import inspect

    source = inspect.getsource(every_name)
    assert [n for n in SUPPORTED if f"xp.{n}" not in source] == []


@pytest.fixture(scope="module")
def states_and_terms(params):
    from spong_mj.model import analytic

    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-np.pi, np.pi, (16, 2)), rng.uniform(-6, 6, (16, 2))], axis=1)
    c = params.lumped()
    _, g, nominal = compile_controller(ControllerConfig(EVERY_NAME, k3=12.0), params)
    return x, analytic.mass_matrix(c, x), analytic.bias(c, x), g.law, nominal


def test_a_law_of_every_name_gives_the_same_torque_on_every_namespace(states_and_terms):
    """NumPy (the reference), jax.numpy under jit, a fused kernel's Vec components and the MuJoCo C
    loop's traced scalar programs: the same torque (the scalar programs' NumPy functions: bit for bit)."""
    x, M, b, gains, nominal = states_and_terms
    want = every_name(M, b, x, gains, nominal)
    assert want.shape == (16,) and np.all(np.isfinite(want))
    jax_gains = type(gains)(*(jnp.asarray(v) for v in gains))
    got_jax = jax.jit(lambda M, b, x: every_name(M, b, x, jax_gains, nominal))(M, b, x)
    np.testing.assert_allclose(np.asarray(got_jax), want, rtol=1e-12, atol=1e-12)
    rows = lambda m: Vec([Vec([jnp.asarray(m[:, i, j]) for j in range(2)]) for i in range(2)])  # noqa: E731
    got_vec = every_name(rows(M), as_vec(jnp.asarray(b)), as_vec(jnp.asarray(x)), jax_gains, nominal)
    np.testing.assert_allclose(np.asarray(got_vec), want, rtol=1e-12, atol=1e-12)
    program = scalar_program(lambda M, b, x, g: every_name(M, b, x, g, nominal), [[0.0, 0.0], [0.0, 0.0]],
                             [0.0, 0.0], [0.0] * 4, gains)
    for i in range(len(x)):
        got = program(M[i].tolist(), b[i].tolist(), x[i].tolist(), gains)
        assert got == want[i], (i, got, want[i])


@pytest.mark.slow
def test_a_law_of_every_name_runs_on_every_engine_and_kernel():
    """simulate on MuJoCo C (the scalar programs in Python: tan, tanh, ... have no C form) and on JAX (the
    analytic model; MJX's engine calls the law on the same jax.numpy arrays), and a gain map with the XLA
    and the Pallas kernel (Vec components): the same torques and verdicts."""
    runs = {engine: sm.simulate(EVERY_NAME, k3=12.0, duration=0.3, window=0.1, engine=engine, dtype="float64")
            for engine in ("mujoco", "analytic")}
    assert "traced scalar program per step" in runs["mujoco"].meta["path"]  # tan, tanh, ...: no C form
    np.testing.assert_allclose(runs["analytic"].tau, runs["mujoco"].tau, rtol=1e-8, atol=1e-9)
    assert np.ptp(runs["mujoco"].tau) > 1.0  # the torque moves: the comparison is not of constants
    maps = {kernel: sm.gain_map(EVERY_NAME, k3=[12.0, 20.0], duration=0.3, window=0.1, engine="analytic",
                                dtype="float64", kernel=kernel) for kernel in ("xla", "pallas")}
    for name in ("peak_torque", "final_error", "peak_energy"):
        np.testing.assert_allclose(maps["pallas"][name].values, maps["xla"][name].values, rtol=1e-12, err_msg=name)
    assert float(maps["xla"]["peak_torque"].values.ravel()[0]) == pytest.approx(
        float(runs["analytic"].verdict.peak_torque), rel=1e-9)


@pytest.mark.slow
def test_the_kernel_of_every_name_lowers_to_a_valid_triton_module(model, monkeypatch):
    """The fused kernel of the law lowered for CUDA on this CPU, each Triton module checked by MLIR's
    verifier: every function of the namespace has a GPU lowering."""
    from jax._src.pallas.triton import lowering

    from spong_mj.engines.batch import BatchRunner, CellSpec
    from spong_mj.engines.fused import fused_cells

    verified = []
    lower = lowering.lower_jaxpr_to_triton_module

    def lower_and_verify(*args, **kwargs):
        result = lower(*args, **kwargs)
        result.module.operation.verify()
        verified.append(True)
        return result

    monkeypatch.setattr(lowering, "lower_jaxpr_to_triton_module", lower_and_verify)
    with jax.enable_x64(False):
        runner = BatchRunner(model, ControllerConfig(EVERY_NAME), CellSpec(gains=("k3",)), duration=0.01,
                             x0=DEFAULT_X0, engine="analytic", kernel="pallas")
        shapes = {"k3": jax.ShapeDtypeStruct((256,), jnp.float32)}
        jax.jit(lambda v: fused_cells(runner.cell, v)).trace(shapes).lower(lowering_platforms=("cuda",))
    assert verified == [True]


FUNCTIONS_OF_ONE = ["sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh", "exp", "log", "sqrt",
                    "abs", "sign", "isfinite"]
NUMBERS = [0.0, -0.0, 0.4, -0.7, 1.5, -2.25, 30.0, 1e-300, math.inf, -math.inf, math.nan]


@pytest.mark.parametrize("name", FUNCTIONS_OF_ONE)
def test_scalar_program_functions_equal_numpys(name):
    program = scalar_program(lambda a: getattr(TRACE, name)(a), 0.0)
    with np.errstate(all="ignore"):
        for a in NUMBERS:
            got, want = program(a), getattr(np, name)(np.float64(a))
            assert (math.isnan(got) and math.isnan(want)) or (got == want and math.copysign(1, got) == math.copysign(
                1, want)), (name, a, got, want)


def test_scalar_program_arctan2_equals_numpys_and_functions_act_on_vec_components():
    program = scalar_program(lambda a, b: TRACE.arctan2(a, b), 0.0, 0.0)
    for a in NUMBERS:
        for b in NUMBERS:
            got, want = program(a, b), np.arctan2(a, b)
            assert (math.isnan(got) and math.isnan(want)) or got == want, (a, b)
    program = scalar_program(lambda v: TRACE.tanh(v) + TRACE.abs(v), [0.0, 0.0])
    assert program([0.5, -2.0]) == (np.tanh(0.5) + 0.5, np.tanh(-2.0) + 2.0)


def c_callable(fn, *example):
    function = c_function(fn, *example, name="f", forms=[])
    source = "\n".join([C_PRELUDE, function.text,
                        "int evaluate(const double *p, double *r) { return f(p, r, (void *const *)0); }"])
    evaluate = native.library(source).evaluate

    def run(*args):
        p, r = (ctypes.c_double * len(args))(*args), (ctypes.c_double * len(function.result_kinds))()
        fault = evaluate(p, r)
        return list(r), fault

    return run


def test_sqrt_has_a_c_form_with_the_python_programs_numbers_and_the_others_say_why_not():
    c = c_callable(lambda a: namespace(a).sqrt(a) * 2.0, 0.0)  # the C loop's tests need a C compiler here too
    python = scalar_program(lambda a: namespace(a).sqrt(a) * 2.0, 0.0)
    for a in [0.0, -0.0, 2.0, 0.7, 1e300, math.inf]:
        (got,), fault = c(a)
        assert fault == 0 and got == python(a) and math.copysign(1, got) == math.copysign(1, python(a)), a
    (got,), _ = c(-1.0)
    assert math.isnan(got) and math.isnan(python(-1.0))
    for name in ("tan", "arcsin", "arccos", "sinh", "cosh", "tanh", "exp", "log"):
        with pytest.raises(NoCForm, match=f"{name} has no C form .*NumPy's {name} differs"):
            c_function(lambda a: getattr(namespace(a), name)(a) + 1.0, 0.0, name="f", forms=[])
    with pytest.raises(NoCForm, match="arctan2 has no C form"):
        c_function(lambda a, b: namespace(a).arctan2(a, b), 0.0, 0.0, name="f", forms=[])


def uses_fft(M, b, x, gains, nominal):
    xp = sm.namespace(x, M)
    return sm.collocated_torque(M, b, xp.fft(x[..., 1]))


FFT = sm.Law(name="fft", torque=uses_fft, gains=(sm.Gain("k", 1.0),))


@pytest.mark.parametrize("kind", ["numpy", "jax", "vec", "trace"])
def test_an_unsupported_name_is_refused_in_one_line_on_every_namespace(kind):
    arrays = {"numpy": lambda: np.zeros(4), "jax": lambda: jnp.zeros(4), "vec": lambda: as_vec(jnp.zeros(4))}
    if kind == "trace":
        seen = []
        scalar_program(lambda x: seen.append(namespace(x)) or x[..., 0], [0.0, 0.0])
        xp = seen[0]
    else:
        xp = namespace(arrays[kind]())
    with pytest.raises(UnsupportedName) as caught:
        xp.fft
    message = str(caught.value)
    assert isinstance(caught.value, InputError) and "\n" not in message
    assert message.startswith("xp.fft is not in the array namespace of a law") and message.endswith(
        "supported: " + ", ".join(SUPPORTED))
    assert not hasattr(xp, "fft") and getattr(xp, "fft", None) is None  # an AttributeError to hasattr
    assert all(hasattr(xp, n) for n in SUPPORTED)


def test_an_unsupported_name_in_a_law_is_one_line_on_the_command_line(tmp_path, command, monkeypatch):
    (tmp_path / "fftlaw.py").write_text("import sys\nsys.path.insert(0, %r)\nfrom test_readme_api import FFT\n"
                                        % str(__import__("pathlib").Path(__file__).parent))
    monkeypatch.syspath_prepend(tmp_path)  # as PYTHONPATH puts it for a process
    proc = command("simulate", "--controller", "fftlaw:FFT", "--duration", "0.01", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"spong_mj.simulate: error: law 'fft' (test_readme_api.py:{uses_fft.__code__.co_firstlineno + 2}): xp.fft is"
        " not in the array namespace of a law (spong_mj.namespace, the same on every engine); supported: "
        + ", ".join(SUPPORTED)]


def test_namespace_returns_the_views_of_each_kind():
    assert namespace(1.0) is NUMPY and NUMPY.backend is np and namespace(jnp.zeros(4)) is JAX_NUMPY
    assert namespace(as_vec(jnp.zeros(4))).backend is VEC
    assert NUMPY.tanh is np.tanh and JAX_NUMPY.tanh is jnp.tanh and NUMPY.pi == math.pi == JAX_NUMPY.pi


# --- item 4: the studies take their commands' long options ----------------------------------------------


def long_options(command: str, monkeypatch) -> set[str]:
    """The long options of `python -m spong_mj.COMMAND` (its parser, as main builds it), with '_' for '-'."""
    import importlib

    from spong_mj.cli import Parser

    captured = {}

    def parse_args(self, args=None, namespace=None):
        captured["parser"] = self
        raise SystemExit(0)

    monkeypatch.setattr(Parser, "parse_args", parse_args)
    with pytest.raises(SystemExit):
        importlib.import_module(f"spong_mj.cli.{command}").main([])
    monkeypatch.undo()
    return {s[2:].replace("-", "_") for a in captured["parser"]._actions for s in a.option_strings
            if s.startswith("--")}


COMMAND_ONLY = {"help", "no_compile_cache"}  # the commands' switches of their own process
STUDIES = {"basin": "basin_of_attraction", "robustness": "rank_robustness", "validate": "validation_report"}


@pytest.mark.parametrize("command", STUDIES)
def test_every_long_option_of_the_command_is_a_keyword_of_its_function(command, monkeypatch):
    import inspect

    keywords = set(inspect.signature(getattr(sm, STUDIES[command])).parameters)
    options = long_options(command, monkeypatch) - COMMAND_ONLY - ({"json"} if command == "validate" else set())
    assert len(options) >= 5 and sorted(options - keywords) == []


def recording(monkeypatch, module, name, result=None):
    """Replace module.name by a function that records its arguments (and returns `result`)."""
    calls = []

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return result(*args, **kwargs) if callable(result) else result

    monkeypatch.setattr(module, name, record)
    return calls


def test_basin_of_attraction_passes_the_commands_options_to_compute_basin(model, monkeypatch):
    from spong_mj.studies import basin, basin_study

    calls = recording(monkeypatch, basin_study, "compute_basin", "result")
    monkeypatch.setattr(basin_study.dataclasses, "replace", lambda r, **kw: (r, kw))
    result = sm.basin_of_attraction(model=model, slice="q1,dq1", levels=(2.0, 500.0), window=0.5, tol=0.1, check=0,
                                    torque_limit=100.0, box={"q1": np.float32(0.25)}, grid=3, samples=16,
                                    level_samples=8, seed=3, duration=1.0, engine="analytic", capture=20.0)
    (args, kw), = calls
    assert args == (model,) and kw == dict(
        box={**basin.DEFAULT_BOX, "q1": 0.25}, slices=[("q1", "dq1")], grid=3, samples=16, level_samples=8,
        level_range=(2.0, 500.0), seed=3, duration=1.0, torque_limit=100.0, engine="analytic", dtype="float32",
        rule=SuccessRule(window=0.5, tol=0.1), chunk=4096)
    assert result == ("result", {"capture_level": 20.0, "check": None, "rho_sweep": None})
    sm.basin_of_attraction(model=model, check=0)  # the command's defaults
    assert calls[1][1] == dict(box=basin.DEFAULT_BOX, slices=[tuple(s.split(",")) for s in basin.DEFAULT_SLICES],
                               grid=31, samples=2000, level_samples=2000, level_range=(1.0, 3000.0), seed=0,
                               duration=6.0, torque_limit=math.inf, engine="mjx", dtype="float32", rule=SuccessRule(),
                               chunk=4096)
    with pytest.warns(DeprecationWarning, match=r"basin_of_attraction\(slices=\.\.\.\) is deprecated: write"
                                                r" slice=\.\.\. \(the command's --slice\)"):
        sm.basin_of_attraction(model=model, slices=[("q1", "q2")], check=0)
    with pytest.warns(DeprecationWarning, match=r"level_range=\.\.\.\) is deprecated: write levels="):
        sm.basin_of_attraction(model=model, level_range=(1.0, 100.0), check=0)
    with pytest.warns(DeprecationWarning, match=r"rule=\.\.\.\) is deprecated: write window=, tol=, hold_tol="):
        sm.basin_of_attraction(model=model, rule=SuccessRule(window=0.3), check=0)
    assert calls[2][1]["slices"] == [("q1", "q2")] and calls[3][1]["level_range"] == (1.0, 100.0)
    assert calls[4][1]["rule"] == SuccessRule(window=0.3)
    with pytest.raises(InputError, match="give slice= or its old name slices=, not both"), \
            pytest.warns(DeprecationWarning):
        sm.basin_of_attraction(model=model, slice="q1,q2", slices=["q1,q2"])
    assert len(calls) == 5
    monkeypatch.setattr("spong_mj.core.deprecation._WARNED", set())  # each old spelling warns once per process
    with pytest.warns(DeprecationWarning, match=r"basin_of_attraction\(model\) by position is deprecated: write model="):
        sm.basin_of_attraction(model, check=0)  # the old call: the model by position
    assert len(calls) == 6 and calls[5][0] == (model,)


@pytest.mark.slow
def test_basin_of_attraction_runs_and_writes_the_commands_files(tmp_path, monkeypatch):
    from spong_mj.studies import basin

    common = dict(grid=4, samples=16, level_samples=16, check=16, seed=1, duration=0.5, window=0.2, engine="analytic")
    result = sm.basin_of_attraction(slice=[("q1", "q2")], out=tmp_path / "b.npz", **common)
    assert list(result.slices) == ["q1,q2"] and result.slices["q1,q2"]["captured"].shape == (4, 4)
    assert result.captured.shape == (16,) and result.levels.shape == (16,)
    assert result.rho_star == basin.largest_clean_level(result.levels, result.level_captured)
    assert result.check["n"] == 16 and 0.0 <= result.check["captured_fraction"] <= 1.0
    assert result.capture_level == 30.0 and [p.name for p in result.files] == ["b.npz", "b_slices.png"]
    with np.load(tmp_path / "b.npz") as f:
        meta = json.loads(str(f["meta"]))
        np.testing.assert_array_equal(f["captured"], result.captured)
        np.testing.assert_array_equal(f["slice_q1_q2"], result.slices["q1,q2"]["captured"])
    assert meta["rho_star"] == result.rho_star and meta["sublevel_check"] == result.check
    assert meta["success_rule"]["window"] == 0.2 and meta["capture_level"] == 30.0
    assert (tmp_path / "b_slices.png").stat().st_size > 0
    with pytest.raises(InputError, match=r"out .*b.npz exists: choose another out, or give force=True"):
        sm.basin_of_attraction(out=tmp_path / "b.npz", **common)
    monkeypatch.setattr(basin, "compute_basin", lambda *a, **kw: result)  # force: written again, from this result
    again = sm.basin_of_attraction(out=tmp_path / "b.npz", force=True, **{**common, "check": 0})
    assert again.files[0] == tmp_path / "b.npz" and again.check is None


@pytest.mark.parametrize("kw, message", [
    (dict(slice="q1,q9"), "slice 'q1,q9': expected two different names of q1, q2, dq1, dq2"),
    (dict(box={"x": 1.0}), "box 'x' is not a state; allowed: q1, q2, dq1, dq2"),
    (dict(levels=(5.0, 1.0)), r"levels must be \(LO, HI\) with 0 < LO < HI < inf, got \(5.0, 1.0\)"),
    (dict(samples=0), "samples must be a whole number >= 1, got 0"),
    (dict(engine="mujoco"), "engine 'mujoco': allowed mjx, analytic"),
    (dict(rho_sweep_grid=([1.0], [2.0])), "rho_sweep_grid is the grid of rho_sweep: give rho_sweep too"),
    (dict(sample=3), "unknown keyword 'sample'; allowed: model, box, slice, grid, samples"),
])
def test_basin_of_attraction_refuses_bad_keywords_in_one_line(kw, message):
    with pytest.raises(InputError, match=message):
        sm.basin_of_attraction(**kw)


def test_rank_robustness_passes_the_commands_options_to_rank(model, monkeypatch, tmp_path):
    from spong_mj.studies import robustness

    calls = recording(monkeypatch, robustness, "rank", [])
    monkeypatch.setattr(robustness, "candidates", lambda map_path: [])  # its map is checked up front: none here
    sm.rank_robustness(model=model, vary=[("m2", 10.0, 2)], plant_set={"I2": 0.09}, obs_noise=0.01, delay=2,
                       torque_limit=50.0, map=tmp_path / "m.npz", controller="pfl1", gain={"kp": np.float32(40.0)},
                       duration=5.0, engine="analytic", dtype="float32")
    (args, kw), = calls
    want_plants = robustness.plant_set_values(model, [("m2", 10.0, 2)], {"I2": 0.09})
    assert args[0] is model and args[1].keys() == want_plants.keys()
    for name in want_plants:
        np.testing.assert_array_equal(args[1][name], want_plants[name])
    assert kw == dict(map_path=str(tmp_path / "m.npz"), extra=[("pfl1 (kp 40)", ControllerConfig("pfl1").law,
                                                               {"kp": 40.0})],
                      feedback="zoh", torque_limit=50.0, obs_noise=0.01, delay=2, engine="analytic", dtype="float32",
                      rule=SuccessRule(), duration=5.0, progress=None)
    sm.rank_robustness(model=model)  # the command's defaults
    assert calls[1][1]["feedback"] == "continuous" and calls[1][1]["engine"] == "mjx"
    np.testing.assert_array_equal(calls[1][0][1]["I2"],
                                  robustness.plant_set_values(model, robustness.DEFAULT_VARY, {})["I2"])
    monkeypatch.setattr("spong_mj.core.deprecation._WARNED", set())  # each old spelling warns once per process
    with pytest.warns(DeprecationWarning) as warned:
        sm.rank_robustness(model, want_plants, map_path="x.npz")  # the old call: model, plants by position
    assert sorted(str(w.message).split(" is deprecated")[0] for w in warned) == [
        "rank_robustness(map_path=...)", "rank_robustness(model, plants) by position"]
    assert calls[2][0][1] is not None and calls[2][1]["map_path"] == "x.npz"


@pytest.mark.slow
def test_rank_robustness_runs_and_writes_the_commands_report(tmp_path):
    kw = dict(vary=[("m2", 10.0, 1)], engine="analytic", dtype="float32")
    rows = sm.rank_robustness(controller="pfl1", gain={"kp": 40.0, "kd": 8.0},
                              out=tmp_path / "r.json", **kw)
    assert rows[0].captured_fraction >= rows[-1].captured_fraction and all(r.n_plants == 1 for r in rows)
    assert "pfl1 (kp 40, kd 8)" in [r.candidate for r in rows]
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["vary"] == [["m2", 10.0, 1]] and report["feedback"] == "continuous"
    assert [(r["candidate"], r["captured_fraction"]) for r in report["rows"]] == [
        (r.candidate, r.captured_fraction) for r in rows]
    with pytest.raises(InputError, match=r"out .*r.json exists: choose another out, or give force=True"):
        sm.rank_robustness(out=tmp_path / "r.json", **kw)


@pytest.mark.parametrize("kw, message", [
    (dict(vary=[("m2", 10.0)]), r"vary: expected \(NAME, PCT, N\) triples"),
    (dict(feedback="pwm"), "feedback 'pwm': allowed continuous, zoh"),
    (dict(gain={"kp": 3.0}), "gain gives the gains of controller's candidate: give controller too"),
    (dict(controller="pfl1", gain={"zz": 3.0}), "zz is not a gain of pfl1"),
    (dict(delay=-1), "delay must be a finite number >= 0, got -1"),
    (dict(plants={"m2": [1.0]}, vary=[("m2", 10.0, 2)]), "give the plants or vary / plant_set, not both"),
    (dict(map_file="m.npz"), "unknown keyword 'map_file'; allowed: model, plants, vary, plant_set"),
])
def test_rank_robustness_refuses_bad_keywords_in_one_line(kw, message):
    with pytest.raises(InputError, match=message):
        sm.rank_robustness(**kw)


def test_validation_report_passes_the_commands_options_to_report(model, monkeypatch):
    from spong_mj.studies import validation as validate

    calls = recording(monkeypatch, validate, "report", lambda *a: jax.config.jax_enable_x64)
    with jax.enable_x64(False):
        assert sm.validation_report(model=model, states=4, seed=2, duration=0.2) is True  # report ran under x64
        assert not jax.config.jax_enable_x64
    sm.validation_report()  # the command's defaults
    with pytest.warns(DeprecationWarning, match=r"validation_report\(n_states=\.\.\.\) is deprecated: write states="):
        sm.validation_report(model=model, n_states=5)
    monkeypatch.setattr("spong_mj.core.deprecation._WARNED", set())
    with pytest.warns(DeprecationWarning, match=r"validation_report\(model, states, seed, duration\) by position is"
                                                r" deprecated: write model=\.\.\., states=\.\.\., seed=\.\.\., duration="):
        sm.validation_report(model, 6, 1, 0.5)  # the old positional order
    with pytest.raises(sm.InputError, match="validation_report: seed given by position and as a keyword"):
        sm.validation_report(model, 6, 1, seed=2)
    assert [a[1:] for a, _ in calls] == [(4, 2, 0.2), (1000, 0, 10.0), (5, 0, 10.0), (6, 1, 0.5)]
    assert calls[0][0][0] is model and calls[1][0][0].params == sm.load_model().params
    sm.validation_report(set={"I1": 0.09})
    assert calls[-1][0][0].params.I1 == 0.09
    with pytest.raises(InputError, match="states must be a whole number >= 1, got 0"):
        sm.validation_report(states=0)
    with pytest.raises(InputError, match="json is the command's choice of printing"):
        sm.validation_report(json=True)
    with pytest.raises(InputError, match="give states= or its old name n_states=, not both"), \
            pytest.warns(DeprecationWarning):
        sm.validation_report(states=3, n_states=4)


@pytest.mark.slow
def test_validation_report_runs_without_the_global_x64_flag():
    with jax.enable_x64(False):  # the conftest turns it on; a user's session has it off
        r = sm.validation_report(states=3, duration=0.05, set={"I1": 0.09})
        assert not jax.config.jax_enable_x64
    assert r.n_states == 3 and r.params["I1"] == 0.09 and r.passive["duration"] == 0.05
    assert r.mass_matrix_max_rel_error < 1e-12 and r.mjx_bias_max_rel_error < 1e-12


# --- item 5: NumPy scalars and 0-d arrays are numbers -------------------------------------------------


REALS = [np.float32(40.0), np.float64(40.0), np.int64(40), np.array(40.0), jnp.float32(40.0), 40, 40.0]


@pytest.mark.parametrize("kp", REALS, ids=lambda v: type(v).__name__ + repr(np.asarray(v).dtype))
def test_a_real_number_of_any_type_is_a_gain(kp):
    traj = sm.simulate("pfl1", kp=kp, kd=np.float32(8.0), duration=0.05, torque_limit=np.float32(500.0))
    ref = sm.simulate("pfl1", kp=40.0, kd=8.0, duration=0.05, torque_limit=500.0)
    assert traj.tau.tobytes() == ref.tau.tobytes()
    assert traj.meta["controller"] == ref.meta["controller"]
    assert type(traj.meta["controller"]["kp"]) is float


@pytest.mark.parametrize("bad, shown", [("40", "'40'"), (math.nan, "nan"), (np.float32(np.inf), "np.float32(inf)"),
                                        (True, "True"), (np.bool_(True), "np.True_"), (1 + 2j, "(1+2j)"),
                                        (np.array([40.0, 41.0]), "array([40., 41.])")])
def test_what_is_not_a_finite_real_is_refused_in_one_line(bad, shown):
    with pytest.raises(InputError) as caught:
        sm.simulate("pfl1", kp=bad, duration=0.05)
    assert str(caught.value) == f"kp must be a finite number, got {shown}"


def test_numpy_numbers_as_map_axes_and_settings(small_map):
    ds = sm.gain_map("pfl1", kp=[np.float32(30.0), np.array(40.0)], kd=np.int64(8), duration=np.float32(0.25),
                     window=np.float64(0.1), torque_limit=np.float32(500.0), engine="analytic")
    ref = small_map  # gain_map("pfl1", kp=[30.0, 40.0], kd=8.0, duration=0.25, window=0.1, torque_limit=500.0, ...)
    np.testing.assert_array_equal(ds["final_error"].values, ref["final_error"].values)
    assert ds.attrs["config"] == ref.attrs["config"]
    assert sm.sweep_config("pfl1", kp=[40.0], duration=np.float32(0.5), window=0.1).fingerprint() == \
        sm.sweep_config("pfl1", kp=[40.0], duration=0.5, window=0.1).fingerprint()
    with pytest.raises(InputError, match="kp: 'a' is not a finite number"):
        sm.gain_map("pfl1", kp=[30.0, "a"], duration=0.2, window=0.1, engine="analytic")
    with pytest.raises(InputError, match=r"kp: np.float32\(nan\) is not a finite number"):
        sm.gain_map("pfl1", kp=[np.float32(np.nan)], duration=0.2, window=0.1, engine="analytic")


def test_numpy_numbers_as_score_and_tune_gains():
    config = sm.tune_config("pfl1", fixed={"kd": np.float32(8.0)}, duration=np.float32(2.0))
    assert dict(config.fixed) == {"kd": 8.0} and config.controller_config({"kp": np.float32(40.0)}).kp == 40.0
    with pytest.raises(InputError, match="kp must be a finite number, got np.float32\\(nan\\)"):
        config.controller_config({"kp": np.float32(np.nan)})
    # score() builds its ControllerConfig from the gains, the check every law's gains go through
    assert ControllerConfig("pfl1", kp=np.float32(40.0), kd=np.array(8)).values == \
        ControllerConfig("pfl1", kp=40.0, kd=8.0).values
    with pytest.raises(InputError, match="kd must be a finite number, got '8'"):
        sm.score("pfl1", kp=np.float32(40.0), kd="8")


# --- item 6: render --cell on a map with axes of one value -----------------------------------------------


@pytest.fixture(scope="module")
def one_value_maps(small_map, tmp_path_factory):
    folder = tmp_path_factory.mktemp("one_value_maps")
    common = dict(duration=0.2, window=0.1, engine="analytic")
    sm.save_map(small_map, folder / "kp.npz")  # pfl1 over kp = 30, 40; kd = 8
    sm.save_map(sm.gain_map("pfl2", kp=[40.0], kd=[1.0, 2.0], alpha=[0.4, 0.5], **common), folder / "kd_alpha.npz")
    return folder


def render(folder, *args):
    return subprocess.run([sys.executable, "-m", "spong_mj.render", *map(str, args), "--width", "64", "--height",
                           "48", "--no-progress"], capture_output=True, text=True, cwd=folder)


@pytest.mark.slow
@pytest.mark.parametrize("name, cell, shown", [
    ("kp.npz", "31", "kp = 30, kd = 8"),  # kd: the map's one value
    ("kp.npz", "39,8", "kp = 40, kd = 8"),  # every axis, as before
    ("kd_alpha.npz", "1.2,0.45", "kp = 40, kd = 1, alpha = 0.4"),
])
def test_render_cell_needs_values_only_for_the_axes_of_more_than_one_value(one_value_maps, name, cell, shown):
    proc = render(one_value_maps, "--from-sweep", name, "--cell", cell, "--out", "f.png")
    assert proc.returncode == 0, proc.stderr
    assert f"--cell {cell}: grid cell {shown} of {name}" in proc.stdout.splitlines()
    assert (one_value_maps / "f.png").is_file()


@pytest.mark.parametrize("name, cell, message", [
    ("kp.npz", "30,8,1", "--cell expects 1 comma-separated value (KP), one per axis of more than one value (the"
                         " map's axes of one value are taken as given: kd = 8), got '30,8,1'"),
    ("kd_alpha.npz", "1.2", "--cell expects 2 comma-separated values (KD,ALPHA), one per axis of more than one"
                            " value (the map's axes of one value are taken as given: kp = 40), got '1.2'"),
])
def test_render_cell_of_a_wrong_count_names_the_axes_that_need_a_value(one_value_maps, name, cell, message, command):
    proc = command("render", "--from-sweep", name, "--cell", cell, "--out", "g.png", "--width", "64", "--height", "48",
                   "--no-progress", cwd=one_value_maps)  # refused before any rendering: in this process
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"spong_mj.render: error: {message}"]
    assert not (one_value_maps / "g.png").exists()
