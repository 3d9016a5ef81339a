"""One delay, in seconds, everywhere: sweep_config, the sweep's --delay, rank_robustness and the robustness
command take seconds (a whole number of steps); maps written when sweep's delay was steps still open.  A map's
observation noise and delay are `Disturbances` (one delay system in the rollout); a map written through the
rollout's former sensing path reproduces bit for bit."""

from pathlib import Path

import numpy as np
import pytest
from commands import run_fresh_python

from spong_mj.core.errors import InputError
from spong_mj.maps.config import config_from_meta, sweep_config
from spong_mj.maps.gain_map import gain_map


def test_a_delay_in_seconds_is_the_whole_number_of_steps_it_must_be():
    config = sweep_config("pfl1", delay=0.003, dt=0.001, feedback="zoh")
    assert config.delay == 0.003 and config.delay_steps() == 3
    with pytest.raises(InputError) as info:
        sweep_config("pfl1", delay=0.0015, feedback="zoh")
    assert str(info.value) == "delay 0.0015 s must be a whole number of steps of dt 0.001 s"
    assert info.value.flagged() == "--delay 0.0015 s must be a whole number of steps of dt 0.001 s"
    with pytest.raises(InputError, match=r"^delay 30 s must be shorter than the run \(duration 20 s\)$"):
        sweep_config("pfl1", delay=30.0, feedback="zoh")


def test_a_map_written_with_the_delay_in_steps_opens_with_it_in_seconds():
    old = sweep_config("pfl1", kd=[6.0, 8.0], delay=0.002, feedback="zoh").as_dict()
    old["delay"] = 2  # how maps stored it before: steps, an int in their JSON
    assert config_from_meta({"config": old}).delay == 0.002
    new = sweep_config("pfl1", kd=[6.0, 8.0]).as_dict()
    assert new["delay"] == 0.0 and config_from_meta({"config": new}).fingerprint() == \
        sweep_config("pfl1", kd=[6.0, 8.0]).fingerprint()


def test_a_delayed_map_equals_the_delay_in_steps_of_the_engine(tmp_path):
    """The map's delay reaches the rollout as the Disturbances' delay: 5 ms at dt 1 ms, five steps."""
    from spong_mj.control.disturbances import Disturbances
    from spong_mj.engines.batch import BatchRunner, CellSpec
    from spong_mj.model.mjcf import load_model

    ds = gain_map("pfl1", kp=[30.0, 44.0], kd=[9.0], duration=3.0, window=0.5, delay=0.005, feedback="zoh",
                  engine="analytic", dtype="float64")
    config = sweep_config("pfl1", kp=[30.0, 44.0], kd=[9.0], duration=3.0, window=0.5, delay=0.005, feedback="zoh",
                          engine="analytic", dtype="float64")
    runner = BatchRunner(load_model(), config.controller_config(), CellSpec(gains=("kp", "kd")), duration=3.0,
                         x0=config.x0, engine="analytic", dtype="float64", rule=config.rule(),
                         disturbances=Disturbances(delay=0.005))
    import jax

    with jax.enable_x64(True):
        v = runner({"kp": np.array([30.0, 44.0]), "kd": np.array([9.0, 9.0])})
    np.testing.assert_array_equal(ds["t_capture"].values[:, 0], v["t_capture"])
    np.testing.assert_array_equal(ds["captured"].values[:, 0], v["captured"])


def test_rank_robustness_takes_the_delay_in_seconds_and_refuses_a_fraction_of_a_step_before_any_work():
    from spong_mj.studies.robustness import rank_robustness

    with pytest.raises(InputError, match=r"delay 0.0015 s must be a whole number of steps of dt 0.001 s"):
        rank_robustness(delay=0.0015)
    with pytest.raises(InputError, match=r"^rank_robustness: delay must be a finite number >= 0, got -1"):
        rank_robustness(delay=-1)


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_a_noisy_delayed_map_written_through_the_former_sensing_path_is_reproduced_bit_for_bit():
    """sweeps/reference/noisy_delayed_pfl1.npz was written by the rollout's former sensing path (commit c290642:
    jax.random noise in its own branch, a delay as a static history): 3 x 2 gains x 2 plants x 2 noise seeds,
    zoh, obs_noise 0.02, delay 4 ms, 8 s, analytic float32.  Computed anew from its metadata (a fresh process,
    the command's devices), every field of every cell is the same."""
    script = """
import sys, numpy as np, spong_mj as sm
ref = sm.open_map(sys.argv[1])
config = sm.config_from_meta(ref.attrs)
assert config.obs_noise == 0.02 and config.delay == 0.004 and config.noise_samples == 2, config
ds = sm.gain_map(config, compile_cache=False)
for name in ref.data_vars:
    np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)
print("cells", ds["captured"].size, "captured", int(ds["captured"].sum()))
"""
    proc = run_fresh_python(script, ROOT / "sweeps" / "reference" / "noisy_delayed_pfl1.npz")
    assert proc.returncode == 0, proc.stderr
    assert "cells 24 captured 7" in proc.stdout


def test_a_delayed_map_is_verified_on_mujoco_c_with_the_same_delay():
    """MuJoCo C runs the map's delay (the Disturbances' delay): a float64 map of a 5 ms delay agrees with it on
    every cell; its observation noise (jax.random) it does not draw, and says so."""
    from spong_mj.maps.analysis import simulate_cell, verify_map

    ds = gain_map("pfl1", kp=[24.0, 36.0, 48.0], kd=[6.0, 9.0], duration=4.0, window=0.5, delay=0.005, feedback="zoh",
                  engine="analytic", dtype="float64")
    report = verify_map(ds, 6)
    assert report.n == 6 and report.agree == 6, report
    assert ds["captured"].values.any() and not ds["captured"].values.all()  # both verdicts checked
    noisy = sweep_config("pfl1", kp=[24.0], obs_noise=0.01, feedback="zoh")
    with pytest.raises(InputError, match="^re-simulating on MuJoCo C: a map's observation noise is drawn by jax.random"):
        simulate_cell(noisy, {"kp": 24.0})


def test_the_jax_noise_generator_is_the_jax_engines_measurement_noise_only():
    import spong_mj as sm
    from spong_mj.control.disturbances import Disturbances, observation_disturbances

    d = observation_disturbances(0.02, 0.004)
    assert (d.position_noise, d.velocity_noise, d.delay, d.noise_generator) == (0.02, 0.02, 0.004, "jax")
    assert observation_disturbances(0.0, 0.004).noise_generator == "counter"
    with pytest.raises(InputError, match="^noise_generator 'jax' draws the measurement noise only"):
        Disturbances(torque_noise=0.1, noise_generator="jax")
    with pytest.raises(InputError, match=r"^noise_generator 'numpy': allowed counter, jax$"):
        Disturbances(noise_generator="numpy")
    with pytest.raises(InputError, match="^noise_generator 'jax' .* runs on the JAX engines"):
        sm.simulate("pfl1", duration=0.1, feedback="zoh", disturbances=d)
    with pytest.raises(InputError, match="not with --obs-noise"):
        gain_map("pfl1", kp=[24.0], kd=[6.0], duration=1.0, window=0.5, obs_noise=0.01, feedback="zoh", kernel="pallas",
                 engine="analytic")


@pytest.mark.slow
def test_a_delayed_map_in_the_fused_kernel_equals_the_xla_map():
    """A map's delay is the Disturbances' delay, which the fused kernel runs too (it refused a map's --delay
    before the sensing path was folded in): interpreted on the CPU, float64, every field of every cell agrees."""
    kw = dict(kp=[24.0, 36.0, 48.0], kd=[6.0, 9.0], duration=3.0, window=0.5, delay=0.005, feedback="zoh",
              engine="analytic", dtype="float64")
    xla, fused = gain_map("pfl1", kernel="xla", **kw), gain_map("pfl1", kernel="pallas", **kw)
    assert fused.attrs["kernel"] == "pallas"
    for name in xla.data_vars:
        np.testing.assert_allclose(fused[name].values, xla[name].values, rtol=1e-9, atol=1e-12, err_msg=name)
