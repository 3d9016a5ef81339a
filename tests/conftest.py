"""Shared fixtures: float64 JAX, the default model, jitted functions built once per session, and the
commands run in this process."""

import os
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
# JAX's backends start here, on one CPU device: a map run in this process (gain_map splits the CPU where JAX has
# not started) then sees the same device layout whatever test ran first (the split is tested in fresh processes)
jax.devices()
# the commands' persistent compilation cache: a folder of this test run's (hermetic: empty at the start), shared by
# its processes (pytest-xdist's workers, the commands' subprocesses), so a program compiled once is loaded after
os.environ.setdefault("SPONG_MJ_COMPILE_CACHE", tempfile.mkdtemp(prefix="spong_mj_compile_tests_"))
# the MuJoCo C loop's compiled libraries go to a folder of this run's, not the user's cache
os.environ.setdefault("SPONG_MJ_NATIVE_CACHE", tempfile.mkdtemp(prefix="spong_mj_native_tests_"))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from spong_mj.model.mjcf import load_model  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from commands import run_command  # noqa: E402


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def params(model):
    return model.params


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


@pytest.fixture()
def command():
    """command(NAME, *ARGS, cwd=None): `python -m spong_mj.NAME ARGS...` run in this process (tests/commands.py)."""
    return run_command


@pytest.fixture()
def without_compile_cache(monkeypatch):
    """JAX's persistent compilation cache folder unset while the test runs (a command run in this process
    may have set it) and SPONG_MJ_COMPILE_CACHE=off (so gain_map does not set it again), so no exported
    program is kept or loaded: for tests of what is traced."""
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    monkeypatch.setenv("SPONG_MJ_COMPILE_CACHE", "off")
    yield
    jax.config.update("jax_compilation_cache_dir", old)


def pytest_collection_modifyitems(config, items):
    """The modules with the most `slow` tests first (their order within a module kept): pytest-xdist's
    --dist loadscope hands out whole modules in this order, so the long ones do not start last and leave
    one process working alone at the end."""
    slow: dict[str, int] = {}
    for item in items:
        slow[item.module.__name__] = slow.get(item.module.__name__, 0) + (item.get_closest_marker("slow") is not None)
    rank = {name: i for i, name in enumerate(sorted(slow, key=lambda name: -slow[name]))}
    items.sort(key=lambda item: rank[item.module.__name__])
