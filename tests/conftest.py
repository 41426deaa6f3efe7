"""Taichi is initialised once per test session (ti.init once per process: taichi_tube/runtime.py).

The suite is bound by Taichi's kernel compiles, one module at a time per xdist worker (``--dist loadfile``
hands whole modules out, so a module's fixtures compile once). Modules are handed out in the order
collected (``--no-loadscope-reorder``; xdist would otherwise sort them by their number of tests, which
sent the few-test, compile-heavy modules last, to run while the other worker idled): the costliest first
(SLOWEST_FIRST, ranked from the suite's --durations on 2 cores; a rough order is enough), the rest after
them, so that both workers finish together.
"""
import pytest

from taichi_tube import runtime

# Test modules in decreasing order of their seconds on one worker (the others follow in file order).
SLOWEST_FIRST = [
    "test_rigid.py", "test_mesh_solid.py", "test_softbody.py", "test_volume_maps.py", "test_deformation.py",
    "test_checkpoint.py", "test_boundary.py", "test_bad_input.py", "test_mesh_sdf.py", "test_boundary_physics.py",
    "test_export.py", "test_soft_coupling.py", "test_density_maps.py", "test_tube.py", "test_sweep.py",
    "test_splishsplash.py", "test_cubic_lagrange.py", "test_junction_settling.py", "test_ground_truth.py",
]


def pytest_configure(config):
    runtime.init(arch="cpu", precision="f64")


def pytest_collection_modifyitems(items):
    rank = {name: k for k, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))     # stable: file order within


@pytest.fixture(scope="session")
def rng():
    import numpy as np
    return np.random.default_rng(12345)
