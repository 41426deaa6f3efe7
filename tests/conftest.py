"""Taichi is initialised once per test session (ti.init once per process: taichi_tube/runtime.py)."""
import os

import pytest

# The suite's time is Taichi's kernel compiles, not their running: without Taichi's own IR optimisation
# passes (LLVM still optimises the code) a mesh boundary kernel compiles in a quarter of the CPU time
# (82 s -> 20 s for test_mesh_solid's grid-mode test); results agree to round-off. Set in the environment,
# so it holds for every ti.init of the session (runner.run re-initialises for a scene's precision) and for
# the subprocesses tests start.
os.environ.setdefault("TI_ADVANCED_OPTIMIZATION", "0")

from taichi_tube import runtime  # noqa: E402


def pytest_configure(config):
    runtime.init(arch="cpu", precision="f64")


@pytest.fixture(scope="session")
def rng():
    import numpy as np
    return np.random.default_rng(12345)
