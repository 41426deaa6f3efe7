"""`taichi-tube import` (io/splishsplash_scene.py, io/bgeo.py): a hand-written SPlisHSPlasH scene whose every
converted value is worked out by hand below, and the scenes of the pysplishsplash wheel where it is installed.
No Taichi kernels: conversion and validation only."""
import json
import math
import struct
import sysconfig
from pathlib import Path

import numpy as np
import pytest
import yaml

from taichi_tube.__main__ import main
from taichi_tube.config import load_scene
from taichi_tube.geometry.transforms import rotation_matrix_xyz_deg
from taichi_tube.io.bgeo import read_bgeo
from taichi_tube.io.splishsplash_scene import SceneImportError, axis_angle_matrix, convert, euler_xyz_deg

CUBE = """v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5
v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8
"""
OCTAHEDRON = """v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1
f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6
"""


def write_bgeo(path, positions, velocities):
    """Partio's classic .bgeo (version 5, big-endian) with a vector attribute 'velocity', as io/bgeo.py describes."""
    head = b"BgeoV" + struct.pack(">9i", 5, len(positions), 0, 0, 0, 1, 0, 0, 0)
    attribute = struct.pack(">H", 8) + b"velocity" + struct.pack(">Hi3f", 3, 5, 0, 0, 0)
    points = b"".join(struct.pack(">4f3f", *p, 1.0, *v) for p, v in zip(positions, velocities))
    path.write_bytes(head + attribute + points)


SCENE = {
    "Configuration": {"particleRadius": 0.05, "gravitation": [0, -9.81, 0], "timeStepSize": 0.002, "cflMethod": 1,
                      "cflFactor": 1.0, "cflMaxTimeStepSize": 0.004, "stopAt": 0.5, "boundaryHandlingMethod": 3,
                      "simulationMethod": 4, "cameraPosition": [0, 3, 8],
                      "DFSPH": {"maxError": 0.02, "maxIterations": 50, "enableDivergenceSolver": False,
                                "minIterations": 3}},
    "Materials": [{"id": "Fluid", "density0": 998, "viscosityMethod": 0, "XSPH": {"xsph": 0.05}}],
    "FluidBlocks": [{"start": [-0.5, 0, -0.5], "end": [0.5, 1, 0.5], "translation": [1, 0.05, 0],
                     "scale": [0.4, 0.3, 0.4], "initialVelocity": [0.5, 0, 0], "denseMode": 0}],
    "FluidModels": [{"particleFile": "models/two.bgeo", "translation": [1, 1, 0], "scale": [2, 2, 2],
                     "rotationAxis": [0, 0, 1], "rotationAngle": math.pi / 2}],
    "RigidBodies": [
        {"geometryFile": "models/UnitBox.obj", "translation": [1, 1, 0], "scale": [2, 2, 1], "isWall": True,
         "mapInvert": True, "color": [0.1, 0.4, 0.6, 1], "tubeMapOrder": 1, "isDynamic": False},
        {"geometryFile": "models/octahedron.obj", "translation": [1, 0.6, 0], "scale": [0.1, 0.1, 0.1],
         "rotationAxis": [1, 0, 0], "rotationAngle": math.pi / 2, "isDynamic": True, "density": 500,
         "tubeMapOrder": 1, "mapInvert": False}],
    "Emitters": [{"width": 5}],
}


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    where = tmp_path_factory.mktemp("sps")
    (where / "models").mkdir()
    (where / "models" / "UnitBox.obj").write_text(CUBE)
    (where / "models" / "octahedron.obj").write_text(OCTAHEDRON)
    write_bgeo(where / "models" / "two.bgeo", [(0.1, 0, 0), (0, 0.1, 0)], [(1, 0, 0), (0, 0, 0)])
    (where / "scene.json").write_text(json.dumps(SCENE))
    out = where / "scene.yaml"
    assert main(["import", str(where / "scene.json"), "-o", str(out)]) == 0
    return convert(where / "scene.json", out), out


def test_configuration_with_its_meaning_here(imported):
    result, _ = imported
    sim = result.scene["simulation"]
    assert sim["particle_radius"] == 0.05 and sim["end_time"] == 0.5 and sim["gravity"] == [0, -9.81, 0]
    # SPlisHSPlasH's step is cflFactor 0.4 (2r) / v, ours cfl (2r) / v; min: its default 1e-4 s
    assert sim["time_step"] == {"initial": 0.002, "min": 1e-4, "max": 0.004, "cfl": 0.4, "cfl_wall": 1.0,
                                 "adaptive": True}
    # maxErrorV and maxIterationsV not given: SPlisHSPlasH's defaults 0.1 % and 100
    assert sim["solver"] == {"max_iterations": 50, "max_error": 0.02, "max_iterations_v": 100, "max_error_v": 0.1,
                             "divergence_solver": False}
    assert sim["viscosity"] == {"method": "xsph", "coefficient": 0.05}
    assert sim["auto_settle"] is False          # SPlisHSPlasH starts the fluid as sampled
    # tube maps at the bodies' tubeMapOrder, SPlisHSPlasH's wall placement
    assert result.scene["boundary"] == {"method": "tube_maps", "wall_offset": 0.0, "order": 1}


def test_fluid_block_and_particle_file(imported):
    fluid = imported[0].scene["fluid"]
    assert fluid["density0"] == 998
    # scale * start + translation .. scale * end + translation
    block, = fluid["blocks"]
    np.testing.assert_allclose(block["min"], [0.4 * -0.5 + 1, 0.05, 0.4 * -0.5])
    np.testing.assert_allclose(block["max"], [0.4 * 0.5 + 1, 0.3 + 0.05, 0.4 * 0.5])
    assert block["velocity"] == [0.5, 0, 0]
    # (0.1, 0, 0) -> scaled (0.2, 0, 0) -> 90 deg about z (0, 0.2, 0) -> + (1, 1, 0); its velocity turned with it
    first, second = fluid["particles"]
    np.testing.assert_allclose(first["position"], [1.0, 1.2, 0.0], atol=1e-7)
    np.testing.assert_allclose(first["velocity"], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(second["position"], [0.8, 1.0, 0.0], atol=1e-7)
    assert "velocity" not in second


def test_rigid_bodies(imported):
    tank, body = imported[0].scene["solids"]
    # the cube's 8 corners: an analytic box, half extents scale / 2, centred at the translation
    assert tank == {"name": "UnitBox_0", "shape": "box", "center": [1, 1, 0], "half_extents": [1, 1, 0.5],
                    "container": True}
    assert body["shape"] == "mesh" and body["file"] == str(Path("models") / "octahedron.obj")
    assert body["scale"] == [0.1] * 3 and body["translation"] == [1, 0.6, 0] and body["repair"] is True
    np.testing.assert_allclose(body["rotation_deg"], [90, 0, 0], atol=1e-9)
    assert body["dynamic"] == {"density": 500.0}


def test_every_key_left_behind_has_a_line(imported):
    lines = imported[0].not_carried
    for key in ("Configuration.cameraPosition", "Configuration.DFSPH.minIterations", "RigidBodies[0].color",
                "RigidBodies[0].isWall", "scene.Emitters"):
        assert sum(line.startswith(key + " ") for line in lines) == 1, key
    assert not any("simulationMethod" in line or "boundaryHandlingMethod" in line for line in lines)


def test_written_yaml_is_the_scene_and_validates(imported):
    result, path = imported
    text = path.read_text()
    assert all(f"#   {line}" in text for line in result.not_carried)
    assert yaml.safe_load(text) == result.scene
    scene = load_scene(path)
    assert scene.n_fluid_particles() == 3 * 2 * 3 + 2       # round(0.4/0.1) - 1 = 3, round(0.3/0.1) - 1 = 2
    assert scene.solids[1].dynamic.density == 500


def test_bgeo_reads_back_what_was_written(tmp_path):
    x = np.array([[0.5, -1.25, 3.0], [1e-3, 2.0, -4.5], [0, 0, 0]])
    v = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], dtype=float)
    write_bgeo(tmp_path / "p.bgeo", x, v)
    data = read_bgeo(tmp_path / "p.bgeo")
    np.testing.assert_allclose(data["position"], x, rtol=1e-7)
    np.testing.assert_array_equal(data["velocity"], v)


def test_axis_angle_to_our_euler_angles():
    rng = np.random.default_rng(5)
    cases = [(rng.normal(size=3), rng.uniform(-math.pi, math.pi)) for _ in range(20)]
    cases += [([0, 1, 0], math.pi / 2), ([0, 1, 0], -math.pi / 2)]               # gimbal lock
    for axis, angle in cases:
        rotation = axis_angle_matrix(axis, angle)
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(rotation_matrix_xyz_deg(euler_xyz_deg(rotation)), rotation, atol=1e-7)
    np.testing.assert_allclose(axis_angle_matrix([0, 0, 1], math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_a_2d_scene_is_refused(tmp_path, capsys):
    (tmp_path / "flat.json").write_text(json.dumps({"Configuration": {"sim2D": True}}))
    with pytest.raises(SceneImportError, match="2D"):
        convert(tmp_path / "flat.json")
    assert main(["import", str(tmp_path / "flat.json"), "-o", str(tmp_path / "flat.yaml")]) == 2
    assert "sim2D" in capsys.readouterr().err and not (tmp_path / "flat.yaml").exists()


WHEEL_SCENES = Path(sysconfig.get_path("scripts")) / "data" / "Scenes"


@pytest.mark.skipif(not (WHEEL_SCENES / "DamBreakModel.json").is_file(),
                    reason="pysplishsplash (the bench extra) is not installed")
def test_the_wheels_scenes(tmp_path):
    """Every 3D scene converts; the issue's four validate, with counts worked out from their JSON by hand."""
    converted = 0
    for path in sorted(WHEEL_SCENES.glob("*.json")):
        try:
            result = convert(path, tmp_path / f"{path.stem}.yaml")
        except SceneImportError as err:
            assert "2D" in str(err), path.name
            continue
        (tmp_path / f"{path.stem}.yaml").write_text(result.yaml_text(path.name))
        converted += 1
    assert converted == len([p for p in WHEEL_SCENES.glob("*.json") if '"sim2D": true' not in p.read_text()])
    dam = load_scene(tmp_path / "DamBreakModel.yaml")             # a 1 m cube at r = 0.025: 19^3, volume maps
    assert dam.n_fluid_particles() == 19 ** 3 and dam.boundary.method == "volume_maps"
    assert dam.solids[0].shape == "box" and dam.solids[0].half_extents == (2.0, 1.5, 0.75)   # UnitBox x [4, 3, 1.5]
    grid = load_scene(tmp_path / "GridModel_NoginaSellan2026.yaml")
    assert grid.boundary.method == "tube_maps" and len(grid.fluid.particles) == 400   # particle_grid.bgeo: 20 x 20
    assert load_scene(tmp_path / "DoubleDamBreak.yaml").boundary.method == "volume_maps"
    objects = load_scene(tmp_path / "DamBreakWithObjects.yaml")
    assert [s.dynamic.density for s in objects.solids if s.dynamic is not None] == [200, 700, 100]
