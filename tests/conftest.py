"""Taichi is initialised once per test session (ti.init once per process: taichi_tube/runtime.py)."""
import pytest

from taichi_tube import runtime


def pytest_configure(config):
    runtime.init(arch="cpu", precision="f64")


@pytest.fixture(scope="session")
def rng():
    import numpy as np
    return np.random.default_rng(12345)
