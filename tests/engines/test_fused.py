"""The Vec layout (`spong_mj.core.namespace`) and the fused Pallas kernel (`spong_mj.engines.fused`, interpreted on CPU)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from commands import run_fresh_python

from spong_mj.cli.sweep import main
from spong_mj.control import metrics
from spong_mj.control import supervisor as controllers
from spong_mj.control.disturbances import DisturbanceSpec
from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import ControllerConfig, compile_controller
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import VEC, Vec, as_vec, namespace
from spong_mj.engines.batch import BatchRunner, CellSpec, choose_kernel
from spong_mj.model import analytic

X0 = [-np.pi / 2 + 0.1, 0.0, 0.0, 0.0]


def test_vec_indexing_arithmetic_and_namespace():
    v = as_vec(jnp.arange(4.0))
    assert isinstance(v, Vec) and namespace(v).backend is VEC and namespace(jnp.ones(2)).backend is jnp
    assert namespace(1.0).backend is np
    assert float(v[..., 2]) == 2.0 and isinstance(v[..., 2:], Vec) and len(v[..., 2:]) == 2
    np.testing.assert_array_equal((2.0 * v + v / 2 - 1.0).stacked(), 2.5 * np.arange(4.0) - 1.0)
    m = VEC.stack([VEC.stack([v[..., 0], v[..., 1]], -1), VEC.stack([v[..., 2], v[..., 3]], -1)], -2)
    assert float(m[..., 1, 0]) == 2.0
    np.testing.assert_array_equal(VEC.concatenate([v[..., :1], v[..., 1:]], -1).stacked(), np.arange(4.0))
    np.testing.assert_array_equal(VEC.where(jnp.array(True), v, -v).stacked(), np.arange(4.0))
    with pytest.raises(TypeError):
        v[0]
    with pytest.raises(TypeError):
        v + jnp.ones(4)  # an unstacked vector must not broadcast silently against the components
    with pytest.raises(ValueError):
        VEC.stack([v[..., 0]], 0)
    assert jax.tree_util.tree_map(lambda a: a + 1, v).stacked().tolist() == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize("law", ["pfl1", "pfl2", "energy"])
def test_model_controller_and_metrics_agree_on_vec_and_arrays(params, rng, law):
    """The same functions on a Vec of (n,) components and on (n, 4) arrays: the same numbers."""
    c = params.lumped()
    x = jnp.asarray(rng.uniform(-3, 3, (50, 4)))
    xv = as_vec(x)
    law_, gains, nominal = compile_controller(ControllerConfig.for_law(law), params)
    M, b = analytic.mass_matrix(c, x), analytic.bias(c, x)
    Mv, bv = analytic.mass_matrix(c, xv), analytic.bias(c, xv)
    np.testing.assert_array_equal(analytic.forward_dynamics(c, xv, 1.5).stacked(), analytic.forward_dynamics(c, x, 1.5))
    np.testing.assert_array_equal(analytic.total_energy(c, xv), analytic.total_energy(c, x))
    for mode in (controllers.SWING, controllers.BALANCE):
        np.testing.assert_array_equal(controllers.torque(Mv, bv, xv, mode, law_, gains, nominal),
                                      controllers.torque(M, b, x, mode, law_, gains, nominal))
    np.testing.assert_array_equal(controllers.next_mode(0, xv, law_, gains, nominal),
                                  controllers.next_mode(0, x, law_, gains, nominal))
    np.testing.assert_array_equal(metrics.is_runaway(xv, SuccessRule()), metrics.is_runaway(x, SuccessRule()))


@pytest.fixture(scope="module")
def capture_inputs():
    """Gains around the documented Sigma1 setting: some cells captured within 4 s, some not."""
    kp, kd = np.meshgrid(np.linspace(30, 48, 6), np.linspace(6, 10, 5), indexing="ij")
    return {"kp": kp.ravel(), "kd": kd.ravel()}


@pytest.mark.slow
@pytest.mark.parametrize("engine,feedback", [("analytic", "continuous"), ("analytic", "zoh"), ("mjx", "continuous")])
def test_pallas_kernel_equals_the_vmapped_rollout(model, capture_inputs, engine, feedback):
    """Every verdict field of every cell: the fused kernel (Pallas interpreter) = jit(vmap(rollout)); for
    MJX its terms run in the kernel as their flat program, the model's constants folded in."""
    config = ControllerConfig.for_law("pfl1", feedback=feedback)
    rule = SuccessRule(window=0.5)
    results = {}
    for kernel in ("xla", "pallas"):
        runner = BatchRunner(model, config, CellSpec(gains=("kp", "kd")), duration=4.0, x0=X0, engine=engine,
                             dtype="float64", rule=rule, kernel=kernel)
        assert runner.kernel == kernel
        results[kernel] = runner(capture_inputs)
    assert 0 < results["xla"]["captured"].sum() < len(capture_inputs["kp"])
    for name, value in results["xla"].items():
        np.testing.assert_array_equal(results["pallas"][name], value, err_msg=name)


@pytest.mark.slow
def test_pallas_kernel_with_varied_plants(model):
    """Plant parameters mapped per cell (the robustness batches) run in the kernel too."""
    config = ControllerConfig.for_law("pfl1")
    inputs = {"kp": np.full(6, 40.0), "m2": np.linspace(0.9, 1.1, 6)}
    out = [BatchRunner(model, config, CellSpec(gains=("kp",), plant=("m2",)), duration=2.0, x0=X0,
                       engine="analytic", dtype="float64", kernel=kernel)(inputs) for kernel in ("xla", "pallas")]
    np.testing.assert_array_equal(out[0]["peak_torque"], out[1]["peak_torque"])
    assert len(set(out[1]["peak_torque"].tolist())) == 6, "each cell must see its own plant"


@pytest.mark.slow
def test_pallas_kernel_runs_mjx_with_varied_plants(model):
    """Plant parameters mapped per cell on MJX in the kernel (each cell's model fields as inputs of MJX's
    flat program): the same cells as jit(vmap) of MJX's rollout, each cell with its own plant (float64;
    under vmap the varied fields are inputs whole, in the kernel only their varied components, so the
    other components are folded and the last bits differ: 2e-12 relative after 2 s)."""
    names = ("m1", "m2", "l1", "lc2", "I2", "g")
    nominal = model.params.as_dict()
    values = {name: nominal[name] * np.linspace(0.9, 1.1, 6)[np.r_[k:6, 0:k]] for k, name in enumerate(names)}
    cells = CellSpec(gains=("kp",), plant=names)
    inputs = {"kp": np.full(6, 40.0), **values}
    out = [BatchRunner(model, ControllerConfig.for_law("pfl1"), cells, duration=2.0, x0=X0, engine="mjx",
                       dtype="float64", kernel=kernel)(inputs) for kernel in ("xla", "pallas")]
    for name, value in out[0].items():
        np.testing.assert_allclose(out[1][name], value, rtol=1e-9, atol=1e-12, err_msg=name)
    assert len(set(out[1]["peak_torque"].tolist())) == 6, "each cell must see its own plant"


def test_kernel_choice():
    from spong_mj.control.disturbances import Disturbances, observation_disturbances

    gains, none = CellSpec(gains=("kp",)), DisturbanceSpec()
    delayed = Disturbances(delay=0.002).spec(1e-3)
    noisy = observation_disturbances(0.01, 0.0).spec(1e-3)  # a map's obs_noise: jax.random, one cell at a time
    assert choose_kernel("auto", "analytic", gains, none, "gpu") == "pallas"
    assert choose_kernel("auto", "analytic", gains, none, "cpu") == "xla"
    assert choose_kernel("auto", "analytic", gains, delayed, "gpu") == "pallas"
    assert choose_kernel("auto", "analytic", gains, noisy, "gpu") == "xla"
    assert choose_kernel("auto", "mjx", gains, none, "gpu") == "pallas"
    assert choose_kernel("auto", "mjx", gains, none, "cpu") == "xla"
    assert choose_kernel("pallas", "mjx", CellSpec(gains=("kp",), plant=("m2",)), none, "gpu") == "pallas"
    with pytest.raises(InputError, match="a mapped x0"):
        choose_kernel("pallas", "analytic", CellSpec(x0=True), none, "gpu")
    with pytest.raises(InputError, match="not with --obs-noise"):
        choose_kernel("pallas", "analytic", gains, noisy, "gpu")
    with pytest.raises(InputError, match="unknown"):
        choose_kernel("cuda", "analytic", gains, none, "gpu")


@pytest.mark.slow
def test_sweep_cli_kernel_option(tmp_path, capsys):
    out = tmp_path / "fused.npz"
    args = ["--engine", "analytic", "--kp", "36:44:2", "--kd", "8", "--duration", "3", "--window", "0.5",
            "--no-progress", "--kernel", "pallas", "--out", str(out)]
    assert main(args) == 0
    assert "(pallas kernel)" in capsys.readouterr().out
    from spong_mj.maps.files import map_parts, open_map

    _, arrays, meta = map_parts(open_map(out))
    assert meta["kernel"] == "pallas" and arrays["captured"].shape == (2, 1)
    with pytest.raises(InputError, match="pallas kernel"):
        main(["--kernel", "pallas", "--feedback", "zoh", "--obs-noise", "0.01", "--kp", "40", "--kd", "8", "--duration", "1",
              "--window", "0.5", "--out", str(tmp_path / "m.npz")])
    assert not (tmp_path / "m.npz").exists()


def lower_for_cuda_and_verify(monkeypatch, runner, shapes):
    """Lower the runner's kernel for CUDA on this CPU, each Triton module checked by MLIR's verifier;
    returns how many modules were verified."""
    from jax._src.pallas.triton import lowering

    from spong_mj.engines.fused import fused_cells

    verified = []
    lower = lowering.lower_jaxpr_to_triton_module

    def lower_and_verify(*args, **kwargs):
        result = lower(*args, **kwargs)
        result.module.operation.verify()  # raises on an invalid module
        verified.append(True)
        return result

    monkeypatch.setattr(lowering, "lower_jaxpr_to_triton_module", lower_and_verify)
    jax.jit(lambda v: fused_cells(runner.cell, v)).trace(shapes).lower(lowering_platforms=("cuda",))
    return len(verified)


@pytest.mark.slow
@pytest.mark.parametrize("law,feedback,cells,engine", [
    ("pfl1", "continuous", CellSpec(gains=("kp", "kd")), "analytic"),
    ("pfl1", "zoh", CellSpec(gains=("kp", "kd")), "analytic"),
    ("pfl2", "continuous", CellSpec(gains=("kp", "alpha")), "analytic"),
    ("energy", "continuous", CellSpec(gains=("k1", "k3")), "analytic"),
    ("pfl1", "continuous", CellSpec(gains=("kp",), plant=("m2", "I2")), "analytic"),
    ("pfl1", "continuous", CellSpec(gains=("kp", "kd")), "mjx"),
    ("pfl2", "zoh", CellSpec(gains=("kp", "alpha")), "mjx"),
    ("pfl1", "continuous", CellSpec(gains=("kp",), plant=("m2", "l1", "g")), "mjx"),
])
def test_kernel_lowers_to_a_valid_triton_module(model, monkeypatch, law, feedback, cells, engine):
    """The kernel lowered for CUDA on this CPU and checked by MLIR's verifier, so that a kernel which
    only the GPU's compiler would reject fails here (one did: a select of two integer literals
    under a scalar predicate was typed i1)."""
    with jax.enable_x64(False):  # as the sweeps run it (the conftest turns x64 on; the bug hid under it)
        runner = BatchRunner(model, ControllerConfig.for_law(law, feedback=feedback), cells, duration=0.01, x0=X0,
                             engine=engine, kernel="pallas")
        shapes = {n: jax.ShapeDtypeStruct((256,), jnp.float32) for n in cells.names()}
        assert lower_for_cuda_and_verify(monkeypatch, runner, shapes) == 1


def score_runner(model, kernel, duration, dtype="float32"):
    """A BatchRunner of the leaderboard plan's cells (every disturbance path, the running costs)."""
    from spong_mj.control import leaderboard
    from spong_mj.studies.scores import scoring

    st = leaderboard.settings("spong", model.params.as_dict(), tuple(X0))
    plan = scoring.plan(st, model.params.as_dict())
    n = round(duration / st.dt)
    costs = leaderboard.CostSpec(n_samples=n, dt=st.dt, l1=1.0, l2=2.0, height=2.7)
    cells = CellSpec(gains=("k3",), plant=scoring.PLANT_INPUTS, seed=True, disturb=scoring.DISTURB_INPUTS)
    runner = BatchRunner(model, ControllerConfig.for_law("energy", feedback="zoh", torque_limit=st.torque_limit),
                         cells, duration=n * st.dt, dt=st.dt, x0=X0, engine="analytic", kernel=kernel, dtype=dtype,
                         controller_params=model.params, disturbance=plan.disturbance, costs=costs)
    return runner, plan


@pytest.mark.slow
def test_pallas_kernel_with_every_disturbance_and_the_costs_equals_xla(model):
    """The score plan's cells (model, noise, torque response, delay, pulses) for 0.3 s: the same
    verdicts and costs from the interpreted kernel as from jit(vmap), in float64 (in float32, XLA's
    vectorized log/exp/cos round some last bits differently in a block, and the energy law's
    switching grows them)."""
    outs = {}
    with jax.enable_x64(True):
        for kernel in ("xla", "pallas"):
            runner, plan = score_runner(model, kernel, 0.3, "float64")
            pick = np.r_[0:25, 240:260, 450:470, 660:723]  # some cells of every criterion: 128, one block
            inputs = {k: v[pick] for k, v in plan.inputs.items()}
            inputs["k3"] = np.full(len(pick), 30.0)
            outs[kernel] = runner(inputs)
    for k, v in outs["xla"].items():
        if v.dtype.kind == "f":
            np.testing.assert_allclose(v, outs["pallas"][k], rtol=1e-9, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_array_equal(v, outs["pallas"][k], err_msg=k)
    assert len(set(np.round(outs["xla"]["energy"], 3))) > 20  # the cells differ


@pytest.mark.slow
def test_the_disturbed_kernel_lowers_to_a_valid_triton_module(model, monkeypatch):
    from spong_mj.engines.batch import input_dtype

    with jax.enable_x64(False):
        runner, _ = score_runner(model, "pallas", 0.01)
        shapes = {n: jax.ShapeDtypeStruct((256,), input_dtype(n, jnp.float32)) for n in runner.cells.names()}
        assert lower_for_cuda_and_verify(monkeypatch, runner, shapes) == 1


THREADS_MAKE_VECS = """
import concurrent.futures, threading, time
from spong_mj.core.namespace import Vec
import jax
import jax.numpy as jnp
register = jax.tree_util.register_pytree_node

def slow_register(*args, **kwargs):  # a registration long enough for every other thread to arrive meanwhile
    time.sleep(0.3)
    return register(*args, **kwargs)

jax.tree_util.register_pytree_node = slow_register
barrier = threading.Barrier(8)

def make(i):
    barrier.wait()  # every thread makes its first Vec at once, the first ones since JAX's import
    return jax.vmap(lambda a: Vec((a, a + i)))(jnp.arange(2.0))[..., 1].tolist()

with concurrent.futures.ThreadPoolExecutor(8) as pool:
    print(list(pool.map(make, range(8))))
"""


def test_vecs_first_made_on_several_threads_at_once_register_once():
    """Vec becomes a pytree once, whichever thread makes the first Vec after JAX's import (the score's groups
    are traced on threads)."""
    proc = run_fresh_python(THREADS_MAKE_VECS)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == str([[float(i), 1.0 + i] for i in range(8)])
