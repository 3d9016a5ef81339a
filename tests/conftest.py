"""Shared fixtures: float64 JAX, the default model, and jitted functions built once per session."""

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from spong_mj.model import load_model  # noqa: E402


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def params(model):
    return model.params


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)
