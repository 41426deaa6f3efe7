"""tools/bench_scenes.py and tools/bench_suite.py's pure-Python parts: our YAML and SPlisHSPlasH's JSON describe
the same tank, fluid block, particle count, time stepping and obstacle; the equal-error search's next tolerance.
No Taichi kernel is compiled and SPlisHSPlasH is not needed (its data folder is replaced by a cube of our own)."""
import importlib.util
import math
import pathlib

import numpy as np
import pytest

from taichi_tube import load_scene

TOOLS = pathlib.Path(__file__).resolve().parents[1] / "tools"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bs = _load("bench_scenes")
suite = _load("bench_suite")


@pytest.fixture
def their_models(tmp_path, monkeypatch):
    """A data folder with models/UnitBox.obj (the unit cube [-0.5, 0.5]^3), where tools/splishsplash.py looks."""
    models = tmp_path / "data" / "models"
    models.mkdir(parents=True)
    corners = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    models.joinpath("UnitBox.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners))
    monkeypatch.setattr(bs.sps, "data_dir", lambda: tmp_path / "data")
    return tmp_path


def _ours(scene, tmp_path):
    path = tmp_path / f"{scene.name}.yaml"
    path.write_text(bs.our_yaml(scene, steps=10))
    return load_scene(path)


def _obj_vertices(path):
    return np.array([[float(c) for c in line.split()[1:]] for line in pathlib.Path(path).read_text().splitlines()
                     if line.startswith("v ")])


def test_particle_counts_are_the_lattice_of_the_block(tmp_path):
    # slab: 0.255 / 0.005 = 51 lattice cells -> 50, 0.205 -> 40, 0.025 -> 4; bulk: 1.2 / 0.03 = 40 -> 39, 1.0 -> 32
    assert bs.SUITE["slab_8k"].particles() == 50 * 40 * 4
    assert bs.SUITE["bulk_49k"].particles() == 39 * 39 * 32
    for scene in [*bs.SUITE.values(), *bs.SKIP_SCENES.values()]:
        assert _ours(scene, tmp_path).n_fluid_particles() == scene.particles(), scene.name
    for target in bs.SCALE_POINTS:
        assert abs(bs.BULK.with_particles(target).particles() / target - 1) < 0.1


@pytest.mark.parametrize("name", list(bs.SUITE))
def test_both_scenes_have_the_same_tank_block_and_steps(name, tmp_path, their_models):
    scene = bs.SUITE[name]
    ours = _ours(scene, tmp_path)
    theirs = bs.their_scene(scene, 3, 2, tmp_path)
    tank, block, config = theirs["RigidBodies"][0], theirs["FluidBlocks"][0], theirs["Configuration"]
    ours_tank = ours.solids[0]
    assert tank["isWall"] and tank["mapInvert"] and ours_tank.container
    np.testing.assert_allclose(tank["translation"], ours_tank.center)
    np.testing.assert_allclose(tank["scale"], 2 * np.asarray(ours_tank.half_extents))    # of the unit cube
    np.testing.assert_allclose([block["start"], block["end"]], [ours.fluid.blocks[0].min, ours.fluid.blocks[0].max])
    assert config["particleRadius"] == ours.simulation.particle_radius
    assert all(b["tubeMapOrder"] == 2 for b in theirs["RigidBodies"])
    ts = ours.simulation.time_step
    if scene.adaptive:
        assert ts.adaptive and config["cflMethod"] == 1 and config["cflMaxTimeStepSize"] == ts.max
        assert 0.4 * config["cflFactor"] == ts.cfl           # theirs: cflFactor 0.4 2r / v; ours: cfl 2r / v
    else:
        assert not ts.adaptive and config["cflMethod"] == 0 and config["timeStepSize"] == ts.initial == ts.max
    assert config["DFSPH"]["maxError"] == ours.simulation.solver.max_error
    assert config["DFSPH"]["maxErrorV"] == ours.simulation.solver.max_error_v
    assert len(theirs["RigidBodies"]) == len(ours.solids)


def test_their_obstacles_are_our_solids(tmp_path, their_models):
    sphere = bs.SUITE["sphere_49k"]
    v = _obj_vertices(bs.their_scene(sphere, 3, 2, tmp_path)["RigidBodies"][1]["geometryFile"])
    ours = _ours(sphere, tmp_path).solids[1]
    np.testing.assert_allclose(np.linalg.norm(v - ours.center, axis=1), ours.radius, rtol=1e-7)   # icosphere vertices (OBJ: 9 digits)
    np.testing.assert_allclose(v.mean(axis=0), ours.center, atol=1e-7)

    cylinder = bs.SUITE["cylinder_49k"]
    v = _obj_vertices(bs.their_scene(cylinder, 3, 2, tmp_path)["RigidBodies"][1]["geometryFile"])
    ours = _ours(cylinder, tmp_path)
    pillar, tank = ours.solids[1], ours.solids[0]
    axis = np.asarray(pillar.axis) / np.linalg.norm(pillar.axis)
    off_axis = (v - pillar.center) - np.outer((v - pillar.center) @ axis, axis)
    rim = np.linalg.norm(off_axis, axis=1) > 1e-6                     # the caps' centre vertices excepted
    np.testing.assert_allclose(np.linalg.norm(off_axis[rim], axis=1), pillar.radius, rtol=1e-7)
    floor, ceiling = tank.center[1] - tank.half_extents[1], tank.center[1] + tank.half_extents[1]
    assert v[:, 1].min() < floor and v[:, 1].max() > ceiling          # floor to ceiling, ends in the walls

    mesh = bs.SUITE["mesh_55k"]
    v = _obj_vertices(bs.their_scene(mesh, 1, 0, tmp_path)["RigidBodies"][1]["geometryFile"])
    ours_vertices, _ = _ours(mesh, tmp_path).solids[1].load()
    np.testing.assert_allclose(v, ours_vertices, atol=1e-7)


def test_variants_parse_and_bad_ones_say_how():
    assert bs.parse_variant("3:1") == (3, 1) and bs.parse_variant("1") == (1, 0)
    for bad in ("3:4", "7", "tube"):
        with pytest.raises(ValueError, match="METHOD|method one of"):
            bs.parse_variant(bad)


def test_equal_error_step_follows_a_power_law():
    # reached error = 0.4 * max_error (slope 1): the target 0.005 % needs max_error 0.0125 %
    points = {0.05: {"error_mean_pct": 0.02}, 0.025: {"error_mean_pct": 0.01}}
    assert math.isclose(suite._next_max_error(points, 0.005), 0.0125, rel_tol=1e-12)
    # error ~ max_error^2 through the nearest two points: 0.02 * (e / 0.05)^2 = 0.045 -> e = 0.075
    points = {0.05: {"error_mean_pct": 0.02}, 0.1: {"error_mean_pct": 0.08}}
    assert math.isclose(suite._next_max_error(points, 0.045), 0.075, rel_tol=1e-12)
    # a fluid at rest reaches 0: one point, proportional step, at most 8 x up
    assert suite._next_max_error({0.05: {"error_mean_pct": 0.0}}, 0.01) == 0.4
