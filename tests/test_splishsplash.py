"""tools/splishsplash.py: SPlisHSPlasH 2.19.0 runs headless in a child process on tiny scenes.

Skipped without pysplishsplash (a benchmark-only dependency). Each scene is run once per module.
"""
import importlib.util
import math
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "tools" / "splishsplash.py"
_SPEC = importlib.util.spec_from_file_location("splishsplash", _PATH)
sps = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(sps)

pytestmark = pytest.mark.skipif(not sps.available(), reason="pysplishsplash is not installed "
                                "(pip install pysplishsplash==2.19.0, a benchmark-only dependency)")

R, DT, STEPS = 0.025, 0.002, 3
TANK = ([0.0, 0.0, 0.0], [0.6, 0.5, 0.4])
BLOCK = ([0.0, 0.0, 0.0], [0.45, 0.35, 0.3])     # 8 x 6 x 5 = 240 particles


def _scene(method, **kw):
    return sps.dam_break_scene(particle_radius=R, tank_min=TANK[0], tank_max=TANK[1], block_min=BLOCK[0],
                               block_max=BLOCK[1], boundary_method=method, time_step=DT, max_error=0.1,
                               map_cell=2.0, z_sort=False, **kw)


@pytest.fixture(scope="module", params=[0, 1, 3], ids=["akinci", "density_map", "tube_map"])
def run(request):
    return request.param, sps.run_scene(_scene(request.param), STEPS, positions=True)


def test_tiny_dam_break_runs(run):
    method, res = run
    expected = int(np.prod(sps.fluid_block_counts(*BLOCK, R)))
    assert res["n_fluid_particles"] == expected > 0
    assert res["steps"] == STEPS and res["timers"]["SimStep"]["calls"] == STEPS
    for t in (res["loop_s"], res["ms_per_step"], res["step_ms_min"], *res["init_s"].values()):
        assert math.isfinite(t) and t >= 0
    assert res["loop_s"] > 0
    assert res["sim_time"] == pytest.approx(STEPS * DT, rel=1e-5)       # fixed dt, single precision
    assert np.all(np.isfinite(res["x"])) and res["x"].shape == (expected, 3)
    if method == 0:
        assert res["n_boundary_particles"] > 0


def test_scene_keys_take_effect(run):
    """Every key we write is read back from SPlisHSPlasH, so none is silently ignored."""
    method, res = run
    eff = res["effective"]
    assert eff["boundaryHandlingMethod"] == method and eff["simulationMethod"] == sps.DFSPH
    assert eff["cflMethod"] == 0 and res["time_step"] == pytest.approx(DT, rel=1e-6)
    assert eff["viscosityMethod"] == sps.NO_VISCOSITY and eff["enableZSort"] is False
    assert eff["xsph"] == pytest.approx(0.01, rel=1e-6) and eff["xsphBoundary"] == 0.0
    assert eff["maxError"] == pytest.approx(0.1, rel=1e-6) and eff["maxErrorV"] == pytest.approx(0.1, rel=1e-6)
    assert res["support_radius"] == pytest.approx(4 * R, rel=1e-6)


def test_initial_particles_match_block_sampling(run):
    """Our twin of SPlisHSPlasH's FluidBlocks sampling reproduces its particles, volume and mass."""
    _, res = run
    np.testing.assert_allclose(res["x0"], sps.fluid_block_positions(*BLOCK, R), atol=1e-6)
    assert res["particle_volume"] == pytest.approx((2 * R) ** 3, rel=1e-6)
    assert res["particle_mass"] == pytest.approx(res["density0"] * (2 * R) ** 3, rel=1e-6)


def test_map_construction_is_reported_apart_from_the_loop(run):
    method, res = run
    name = {1: "Density Map Construction", 3: "Tube Map Construction"}.get(method)
    if name is None:
        pytest.skip("Akinci 2012 builds no map")
    assert res["logged_ms"][name] >= 0
    assert name not in res["timers"]


def test_block_is_clipped_to_the_tank():
    scene = sps.dam_break_scene(particle_radius=R, tank_min=[0, 0, 0], tank_max=[1, 1, 1],
                                block_min=[-1, -1, 0.2], block_max=[0.5, 2, 3], boundary_method=3, time_step=DT)
    block = scene["FluidBlocks"][0]
    assert block["start"] == [0, 0, 0.2] and block["end"] == [0.5, 1, 1]


def test_sphere_obstacle_scene_runs():
    center, radius = [0.5, 0.1, 0.2], 0.06      # clear of the block (x <= 0.40) and the walls
    scene = _scene(3, sphere=(center, radius))
    sphere = scene["RigidBodies"][1]
    assert sphere["translation"] == center and sphere["scale"] == [radius] * 3 and not sphere["isWall"]
    res = sps.run_scene(scene, 1)
    assert res["n_fluid_particles"] == int(np.prod(sps.fluid_block_counts(*BLOCK, R)))
    assert math.isfinite(res["ms_per_step"])


@pytest.mark.parametrize("kw, word", [({"boundary_method": 5}, "boundary_method"),
                                      ({"time_step": 0.0}, "time_step"),
                                      ({"block_min": [2, 2, 2], "block_max": [3, 3, 3]}, "fluid block"),
                                      ({"block_max": [0.05, 0.3, 0.3]}, "too thin"),
                                      ({"tube_map_order": 3}, "tube_map_order")])
def test_bad_scene_input_names_the_parameter(kw, word):
    args = dict(particle_radius=R, tank_min=TANK[0], tank_max=TANK[1], block_min=BLOCK[0],
                block_max=BLOCK[1], boundary_method=3, time_step=DT)
    args.update(kw)
    with pytest.raises(ValueError, match=word):
        sps.dam_break_scene(**args)


def test_child_failure_is_an_error_not_a_crash():
    scene = _scene(3)
    scene["RigidBodies"][0]["geometryFile"] = str(_PATH.parent / "no_such_mesh.obj")
    with pytest.raises(RuntimeError, match="SPlisHSPlasH child exited with"):
        sps.run_scene(scene, 1)
    with pytest.raises(ValueError, match="steps"):
        sps.run_scene(scene, 0)
