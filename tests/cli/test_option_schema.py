"""The option schema: each map option declared once (spong_mj.maps.config.SweepConfig), and the API keyword,
the sweep flag, its help, its choices, the TOML key and the error wording all derived from it."""

import argparse
import subprocess
import sys

import pytest

from spong_mj.cli import sweep as sweep_cli
from spong_mj.core.errors import InputError
from spong_mj.core.options import check_declared, declared, flag
from spong_mj.maps.config import SweepConfig, sweep_config
from spong_mj.maps.gain_map import gain_map

DECLARED = {name: (spec, default) for name, spec, default in declared(SweepConfig)}
# the command's own flags, beyond the map's options: what it does with the map, the law's gains, processes
COMMAND_FLAGS = {"--help", "--preset", "--config", "--controller", "--rho", "--out", "--force", "--verify",
                 "--no-progress", "--show", "--compare", "--score", "--profile", "--criteria", "--seed",
                 "--coordinator", "--num-processes", "--process-id", "--distributed", "--dist-timeout",
                 "--heartbeat-timeout", "--no-compile-cache", "--compile-cache"}


def _actions():
    return {max(a.option_strings, key=len): a for a in sweep_cli.build_parser()._actions if a.option_strings}


def test_every_declared_option_is_a_flag_with_its_declared_help_and_choices():
    actions = _actions()
    for name, (spec, _) in DECLARED.items():
        if not spec.cli:
            continue
        action = actions[flag(name)]
        assert action.help == spec.help, name
        assert tuple(action.choices or ()) == spec.choices, name


def test_every_flag_is_a_declared_option_a_gain_or_one_of_the_commands_own():
    from spong_mj.control.laws import builtin_numbers

    gains = {flag(n) for n in builtin_numbers()} | {"--reference", "--gain"}  # --gain NAME=AXIS: a law's own
    declared_flags = {flag(n) for n, (spec, _) in DECLARED.items() if spec.cli}
    extra = set(_actions()) - declared_flags - gains - COMMAND_FLAGS
    assert not extra, f"flags declared only on the command line: {sorted(extra)}"


def test_every_keyword_is_accepted_with_its_default_and_changes_nothing():
    base = sweep_config("pfl1")
    for name, (spec, default) in DECLARED.items():
        if name == "controller":
            continue
        assert sweep_config("pfl1", **{name: default}).fingerprint() == base.fingerprint(), name
        assert getattr(base, name) == default, name


def test_every_toml_key_is_a_keyword(tmp_path):
    """A TOML file may name every declared option (as text, the flags' syntax); the map's config is the default."""
    text = {"controller": '"pfl1"', "capture": '"30"', "release": '"inf"', "torque_limit": '"inf"',
            "feedback": '"continuous"', "duration": "20.0", "dt": "0.001", "x0": '"-pi/2+0.1,0,0,0"',
            "window": "2.0", "tol": "0.05", "hold_tol": '"pi/2"', "engine": '"mjx"', "kernel": '"auto"',
            "dtype": '"float32"', "chunk": "256", "unroll": "1", "model": '"models/acrobot.xml"', "set": "[]",
            "plant_set": "[]", "vary": "[]", "obs_noise": "0.0", "delay": "0", "noise_samples": "1"}
    assert set(text) == set(DECLARED), "the TOML example must cover every declared option"
    import tomllib

    values = tomllib.loads("\n".join(f"{k} = {v}" for k, v in text.items()))
    config = sweep_cli.config_from_mapping(values, "test.toml")
    assert config.fingerprint() == sweep_config("pfl1", model="models/acrobot.xml").fingerprint()


@pytest.mark.parametrize("keywords, api, cli", [
    ({"window": 30.0}, "window 30 s is longer than the run (duration 20 s)",
     "--window 30 s is longer than the run (--duration 20 s)"),
    ({"torque_limit": -1.0}, "torque_limit must be > 0 (inf for none), got -1.0",
     "--torque-limit must be > 0 (inf for none), got -1.0"),
    ({"delay": -2.0}, "delay must be a finite number >= 0, got -2.0", "--delay must be a finite number >= 0, got -2.0"),
    ({"engine": "gpu"}, "engine 'gpu': allowed mjx, analytic", "--engine 'gpu': allowed mjx, analytic"),
    ({"noise_samples": 3}, "noise_samples > 1 needs obs_noise > 0", "--noise-samples > 1 needs --obs-noise > 0"),
])
def test_library_errors_name_the_keyword_and_the_command_line_shows_the_flag(keywords, api, cli):
    with pytest.raises(InputError) as info:
        sweep_config("pfl1", **keywords)
    assert api in str(info.value) and "--" not in str(info.value)
    assert cli in info.value.flagged()


def test_the_command_line_prints_the_flag(tmp_path, capsys):
    code = sweep_cli.run("spong_mj.sweep", sweep_cli.main, ["--window", "30", "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.endswith("--window 30 s is longer than the run (--duration 20 s): no cell could be captured")
    assert not list(tmp_path.iterdir())


def test_number_types_follow_the_declaration():
    """A flag's argparse type refuses what the declaration refuses (duration > 0, window >= 0, unroll whole > 0)."""
    actions = _actions()
    for name, text in [("duration", "0"), ("window", "-1"), ("unroll", "0"), ("tol", "nan")]:
        with pytest.raises(argparse.ArgumentTypeError):
            actions[flag(name)].type(text)
        spec = DECLARED[name][0]
        with pytest.raises(InputError, match=name):
            check_declared(name, spec, float(text) if spec.kind == "number" else int(text))


SMALL = dict(kp=[10.0, 20.0], kd=[5.0], duration=0.5, window=0.2, engine="analytic", dtype="float64")


def test_gain_map_reuses_an_out_of_the_same_configuration_and_refuses_another(tmp_path, monkeypatch):
    out = tmp_path / "m.npz"
    first = gain_map("pfl1", out=out, **SMALL)
    lines = []

    def no_batches(*args, **kwargs):
        raise AssertionError("a reused map runs no cells")

    monkeypatch.setattr("spong_mj.maps.gain_map.BatchRunner", no_batches)
    again = gain_map("pfl1", out=out, log=lines.append, **SMALL)
    assert (again["captured"].values == first["captured"].values).all()
    assert lines == [f"{out} holds the map of this configuration already: reused, no cells run"]
    with pytest.raises(InputError, match="holds the map of another configuration or model: choose another out,"
                                         " or give force=True to overwrite it"):
        gain_map("pfl1", out=out, **{**SMALL, "kd": [6.0]})
    monkeypatch.undo()
    other = gain_map("pfl1", out=out, force=True, **{**SMALL, "kd": [6.0]})
    assert other.coords["kd"].values.tolist() == [6.0]


@pytest.mark.slow
def test_gain_map_from_python_splits_the_cpu_as_the_command_does(tmp_path):
    """A fresh Python that calls gain_map runs on 2 x cores CPU devices, as `python -m spong_mj.sweep` does."""
    code = ("import os, jax, spong_mj as sm\n"
            "sm.gain_map('pfl1', kp=[10.0], kd=[5.0], duration=0.1, window=0.05, engine='analytic')\n"
            "print(len(jax.devices()), min(16, 2 * os.cpu_count()))\n")
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("XLA_FLAGS", "SPONG_MJ_HOST_DEVICES")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                         check=True).stdout.split()
    assert out[0] == out[1]


@pytest.mark.slow
def test_gain_map_from_python_uses_the_compile_cache_as_the_command_does(tmp_path):
    """gain_map turns on JAX's persistent compilation cache where the commands do ($SPONG_MJ_COMPILE_CACHE), and
    writes the map's programs into it; compile_cache=False leaves JAX's setting as it is (unset here)."""
    code = ("import sys, jax, spong_mj as sm\n"
            "sm.gain_map('pfl1', kp=[10.0], kd=[5.0], duration=0.1, window=0.05, engine='analytic',"
            " compile_cache=sys.argv[1] == 'on')\n"
            "print(jax.config.jax_compilation_cache_dir)\n")
    env = {**__import__("os").environ, "SPONG_MJ_COMPILE_CACHE": str(tmp_path / "cache")}
    for switch, want in (("on", str(tmp_path / "cache")), ("off", "None")):
        out = subprocess.run([sys.executable, "-c", code, switch], capture_output=True, text=True, env=env,
                             cwd=tmp_path, check=True).stdout.split()
        assert out[-1] == want, switch
    assert any((tmp_path / "cache").iterdir())  # the map's compiled programs were kept


def _tune_actions():
    """tune's parser, as its main builds it (argparse stops at --help before any work)."""
    import contextlib
    import io

    from spong_mj.cli import tune as tune_cli

    seen = {}
    original = tune_cli.Parser.parse_args

    def capture(self, args=None, namespace=None):
        seen.update({max(a.option_strings, key=len): a for a in self._actions if a.option_strings})
        raise SystemExit(0)

    tune_cli.Parser.parse_args = capture
    try:
        with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):
            tune_cli.main([])
    finally:
        tune_cli.Parser.parse_args = original
    return seen


def test_tune_flags_are_the_declared_options_of_a_tuning_run():
    from spong_mj.control.laws import builtin_numbers
    from spong_mj.studies.tuning.config import TuneConfig

    actions = _tune_actions()
    declared_flags = set()
    for name, spec, _ in declared(TuneConfig):
        if spec.cli:
            declared_flags.add(flag(name))
            shown = spec.help + (f" (default {spec.default_text})" if spec.default_text else "")
            assert actions[flag(name)].help == shown, name
            assert tuple(actions[flag(name)].choices or ()) == (spec.choices if spec.kind == "choice" else ()), name
    own = {"--help", "--controller", "--range", "--nominal", "--max-evaluations", "--max-generations", "--max-restarts",
           "--out", "--force", "--map", "--no-verify", "--quiet", "--model", "--set", "--no-compile-cache",
           "--compile-cache", "--gain", "--reference"} | {flag(n) for n in builtin_numbers()}
    assert not set(actions) - declared_flags - own, sorted(set(actions) - declared_flags - own)


def test_tune_config_errors_name_the_keyword():
    from spong_mj.studies.tuning.config import tune_config

    with pytest.raises(InputError) as info:
        tune_config("pfl1", max_time=0.0001, dt=0.001)
    assert str(info.value) == "max_time 0.0001 s is shorter than one step (dt 0.001 s)"
    assert info.value.flagged() == "--max-time 0.0001 s is shorter than one step (--dt 0.001 s)"


def test_a_preset_from_python_is_the_commands_preset():
    from spong_mj.maps.config import PRESETS

    for preset in PRESETS:
        for law in ("pfl1", "pfl2", "energy"):
            cli = sweep_cli.config_from_mapping({"controller": law, **PRESETS[preset][law]}, "options")
            assert sweep_config(law, preset=preset).fingerprint() == cli.fingerprint(), (preset, law)
    assert sweep_config("pfl1", preset="default", kd=[8.0]).gain_axes()["kd"] == (8.0,)
    with pytest.raises(InputError, match="preset 'huge': allowed default, large"):
        sweep_config("pfl1", preset="huge")


@pytest.mark.parametrize("keywords, message", [
    ({"unroll": 100000}, "unroll must be a whole number in 1..64, got 100000"),
    ({"dt": 1e-9}, "duration 20 s at dt 1e-09 s is 2e+10 steps per rollout: at most 100,000,000"),
    ({"duration": 1e12}, "duration 1e+12 s at dt 0.001 s is 1e+15 steps per rollout"),
    ({"window": 0.0}, "window must be a finite number > 0, got 0.0"),
])
def test_work_that_cannot_end_in_bounded_time_is_refused_up_front(keywords, message):
    with pytest.raises(InputError) as info:
        sweep_config("pfl1", **keywords)
    assert message in str(info.value)


def test_a_state_may_repeat_values_an_axis_may_not():
    """x0 is a state (the default holds 0 three times); an axis holds each value once."""
    from spong_mj.studies.tuning.config import tune_config

    assert sweep_config("pfl1", x0=[0.1, 0.0, 0.0, 0.0]).x0 == (0.1, 0.0, 0.0, 0.0)
    assert tune_config("pfl1").x0 == sweep_config("pfl1").x0
    with pytest.raises(InputError, match="kp: the value 40 is given twice"):
        sweep_config("pfl1", kp=[40.0, 40.0])
