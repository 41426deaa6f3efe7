"""YAML scene -> Scene: defaults, derived values, overrides, and one ConfigError per bad input."""
import json
import math

import numpy as np
import pytest

from taichi_tube import config
from taichi_tube.config import ConfigError, Scene, load_scene, validate
from taichi_tube.geometry.transforms import rotation_matrix_xyz_deg

# A dam break in a rotated box tank with a ball and a spinning capsule.
DAM_BREAK = """
simulation:
  particle_radius: 0.025
  end_time: 2.0
  time_step: {initial: 1.0e-3, cfl: 0.5}
fluid:
  blocks:
    - {min: [-0.9, 0.0, -0.4], max: [-0.4, 0.5, 0.4]}
solids:
  - {name: tank, shape: box, center: [0, 0.5, 0], half_extents: [1.0, 0.6, 0.5],
     rotation_deg: [0, 10, 0], container: true}
  - {name: ball, shape: sphere, center: [0.3, 0.2, 0.0], radius: 0.15}
  - name: paddle
    shape: capsule
    a: [0.6, 0.1, -0.2]
    b: [0.6, 0.1, 0.2]
    radius: 0.05
    motion: {type: rotate, axis: [0, 0, 1], angular_velocity: 3.0, center: [0.6, 0.3, 0.0]}
"""

# Fluid poured onto a torus and a cylinder above an open floor; keyed and translating solids.
TORUS_POUR = """
name: pour
simulation:
  particle_radius: 0.02
  end_time: 1.0
  gravity: [0, 0, -9.81]
  precision: f64
  viscosity: {method: xsph, coefficient: 0.02}
fluid:
  density0: 998.2
  blocks:
    - {min: [-0.2, -0.2, 0.6], max: [0.2, 0.2, 0.8], velocity: [0, 0, -1.0]}
solids:
  - {name: floor, shape: plane, point: [0, 0, -0.5], normal: [0, 0, 1]}
  - name: ring
    shape: torus
    center: [0, 0, 0]
    axis: [0, 0, 1]
    major_radius: 0.3
    minor_radius: 0.08
    motion:
      type: keyframes
      keys:
        - {time: 0.0}
        - {time: 0.5, translation: [0, 0, 0.1], rotation_deg: [0, 0, 90]}
  - name: rod
    shape: cylinder
    center: [0, 0, 0.3]
    axis: [1, 0, 0]
    radius: 0.03
    motion: {type: translate, velocity: [0, 0.1, 0]}
boundary: {order: 1, curvature_threshold: 0.5}
output: {fps: 50, fields: [velocity, rho_b, grad_rho_b], directory: runs/pour}
"""

# The rolling-particle scene: single particles only, inside a spherical container.
ROLLING_PARTICLE = """
simulation:
  particle_radius: 0.01
  end_time: 0.5
  domain: {min: [-1, -1, -1], max: [1, 1, 1]}
fluid:
  particles:
    - {position: [0.5, -0.6, 0.0], velocity: [0.2, 0, 0]}
solids:
  - {name: bowl, shape: sphere, center: [0, 0, 0], radius: 0.9, container: true}
"""


def write(tmp_path, text, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def config_error(path, overrides=None) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_scene(path, overrides)
    assert str(path) in str(info.value), "every message names the file"
    return info.value


# ----------------------------------------------------------------------------- valid scenes

def test_defaults_of_a_minimal_scene(tmp_path):
    s = load_scene(write(tmp_path, DAM_BREAK, "dam.yaml"))
    sim = s.simulation
    assert s.name == "dam"                                   # file stem
    assert sim.time_step.initial == 1e-3 and sim.time_step.cfl == 0.5   # "1.0e-3" as written
    assert (sim.time_step.min, sim.time_step.max, sim.time_step.adaptive) == (1e-5, 5e-3, True)
    assert sim.gravity == (0.0, -9.81, 0.0)
    assert (sim.precision, sim.arch, sim.domain, sim.sort_every) == ("f32", "cpu", None, 100)
    sv = sim.solver
    assert (sv.method, sv.max_iterations, sv.max_error, sv.max_iterations_v, sv.max_error_v,
            sv.divergence_solver, sv.warm_start) == ("dfsph", 100, 0.05, 100, 0.1, True, True)
    assert (sim.viscosity.method, sim.viscosity.coefficient) == ("xsph", 0.01)
    assert s.fluid.density0 == 1000.0 and s.fluid.blocks[0].velocity == (0.0, 0.0, 0.0)
    assert s.fluid.particles == []
    b = s.boundary
    assert (b.method, b.order, b.curvature_threshold, b.factor) == ("tube_maps", 2, 1.0, 5.0)
    o = s.output
    assert (o.fps, o.fields, o.write_solids) == (25.0, ["velocity", "density", "pressure", "rho_b"], True)
    assert str(s.output_directory) == "outputs/dam"
    assert [x.shape for x in s.solids] == ["box", "sphere", "capsule"]
    assert s.solids[0].motion is None and s.solids[2].motion.type == "rotate"
    assert s.source == str(tmp_path / "dam.yaml")


def test_other_scenes_parse(tmp_path):
    s = load_scene(write(tmp_path, TORUS_POUR))
    assert s.name == "pour" and str(s.output_directory) == "runs/pour"
    assert s.solids[1].motion.keys[1].rotation_deg == (0.0, 0.0, 90.0)
    assert s.solids[1].motion.keys[0].translation == (0.0, 0.0, 0.0)
    r = load_scene(write(tmp_path, ROLLING_PARTICLE, "roll.yaml"))
    assert r.fluid.blocks == [] and r.n_fluid_particles() == 1
    assert r.domain_bounds() == ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


def test_particle_counts_match_brute_force_lattice(tmp_path):
    s = load_scene(write(tmp_path, TORUS_POUR))
    d = s.particle_diameter
    for block, counts in zip(s.fluid.blocks, s.block_particle_counts()):
        for lo, hi, n in zip(block.min, block.max, counts):
            # SPlisHSPlasH's lattice: centres lo + d (1 + i) at least half a diameter inside hi
            brute = sum(1 for i in range(10_000) if lo + d * (1 + i) <= hi - 0.5 * d + 1e-9 * d)
            assert n == brute
    # each lattice particle carries PARTICLE_VOLUME_FACTOR of its lattice cell's rest mass
    assert s.particle_mass == pytest.approx(config.PARTICLE_VOLUME_FACTOR * s.fluid.density0 * d ** 3, rel=1e-12)
    assert s.support_radius == pytest.approx(2.0 * s.particle_diameter)


def test_derived_domain_holds_fluid_and_solid_surfaces(tmp_path):
    s = load_scene(write(tmp_path, TORUS_POUR))
    lo, hi = (np.array(v) for v in s.domain_bounds())
    b = s.fluid.blocks[0]
    assert np.all(lo < b.min) and np.all(hi > b.max)
    for solid in s.solids:
        if solid.shape in ("plane", "cylinder"):
            continue
        verts, _ = solid.build_shape().surface_mesh()
        assert np.all(verts >= lo) and np.all(verts <= hi), solid.name
    # the floor point under the fluid is in the domain
    centre = 0.5 * (np.array(b.min) + np.array(b.max))
    assert lo[2] <= -0.5 <= hi[2] and np.all(lo[:2] <= centre[:2]) and np.all(centre[:2] <= hi[:2])


def test_solid_bounds_are_tight_against_surface_meshes(tmp_path):
    s = load_scene(write(tmp_path, DAM_BREAK))
    t = load_scene(write(tmp_path, TORUS_POUR, "pour.yaml"))
    for solid in [*s.solids, t.solids[1]]:
        verts, _ = solid.build_shape().surface_mesh()
        blo, bhi = solid.bounds(None, None)
        size = float(np.max(bhi - blo))
        assert np.all(verts.min(axis=0) >= blo - 1e-9) and np.all(verts.max(axis=0) <= bhi + 1e-9), solid.name
        np.testing.assert_allclose(verts.min(axis=0), blo, atol=0.01 * size)
        np.testing.assert_allclose(verts.max(axis=0), bhi, atol=0.01 * size)


def test_build_shape_signs(tmp_path):
    s = load_scene(write(tmp_path, DAM_BREAK))
    tank, ball, paddle = (x.build_shape() for x in s.solids)
    assert tank.phi(np.array([[0.0, 0.5, 0.0]]))[0] == pytest.approx(0.5)       # fluid inside: Phi > 0
    assert ball.phi(np.array([[0.3, 0.2, 0.0]]))[0] == pytest.approx(-0.15)     # centre of the ball
    assert paddle.phi(np.array([[0.6, 0.1, 0.0]]))[0] == pytest.approx(-0.05)
    # the box's rotation reaches the shape: its local x axis is rotated by 10 deg about y
    a = math.radians(10.0)
    corner_dir = np.array([math.cos(a), 0.0, -math.sin(a)])
    assert tank.phi(np.array([[0.0, 0.5, 0.0]]) + 1.0 * corner_dir)[0] == pytest.approx(0.0, abs=1e-12)


def test_time_step_estimate_respects_cfl(tmp_path):
    s = load_scene(write(tmp_path, TORUS_POUR))
    ts = s.simulation.time_step
    dt = s.time_step_estimate()
    assert ts.min <= dt <= ts.max
    assert dt <= ts.cfl * s.particle_diameter / 1.0 + 1e-15        # the block starts at 1 m/s
    still = load_scene(write(tmp_path, DAM_BREAK), ["simulation.gravity=[0, 0, 0]"])
    assert still.time_step_estimate() == still.simulation.time_step.max


def test_resolved_dict_is_json_and_round_trips(tmp_path):
    s = load_scene(write(tmp_path, TORUS_POUR))
    d = json.loads(json.dumps(s.resolved_dict(), allow_nan=False))
    derived = d.pop("derived")
    assert d.pop("source") == s.source
    assert Scene.model_validate(d).model_dump() == s.model_dump()
    assert derived["n_fluid_particles"] == s.n_fluid_particles()
    assert derived["domain"]["derived"] is True
    assert derived["particle_mass"] == s.particle_mass


def test_validate_summary(tmp_path):
    text = validate(write(tmp_path, DAM_BREAK), ["fluid.density0=1200"])
    assert "'scene' is valid" in text and "paddle" in text and "1200" in text
    counts = load_scene(write(tmp_path, DAM_BREAK)).block_particle_counts()[0]
    assert f"{counts[0]}x{counts[1]}x{counts[2]}" in text


@pytest.mark.parametrize("overrides, shown, absent", [
    ([], "boundary: tube_maps, order 2,", "quadrature"),
    (["boundary.method=tube_maps", "boundary.order=1"], "boundary: tube_maps, order 1,", "quadrature"),
    (["boundary.method=density_maps", "boundary.quadrature_nodes=8"], "quadrature nodes 8", "order"),
    (["boundary.method=akinci"], "boundary: akinci, sample spacing", "order"),
])
def test_validate_summary_shows_the_boundary_methods_own_settings(tmp_path, overrides, shown, absent):
    line = next(l for l in validate(write(tmp_path, DAM_BREAK), overrides).splitlines() if "boundary:" in l)
    assert shown in line and absent not in line


# ----------------------------------------------------------------------------- overrides

def test_overrides(tmp_path):
    path = write(tmp_path, DAM_BREAK)
    s = load_scene(path, ["simulation.end_time=0.5", "boundary.order=1", "solids[1].radius=0.2",
                          "solids.2.motion.angular_velocity=-1", "simulation.gravity=[0, 0, -9.81]",
                          "simulation.domain={min: [-2, -2, -2], max: [2, 2, 2]}", "name=dam2",
                          "output.fields=[velocity]"])
    assert s.simulation.end_time == 0.5 and s.boundary.order == 1 and s.solids[1].radius == 0.2
    assert s.solids[2].motion.angular_velocity == -1.0 and s.simulation.gravity == (0.0, 0.0, -9.81)
    assert s.simulation.domain.max == (2.0, 2.0, 2.0) and s.name == "dam2" and s.output.fields == ["velocity"]
    # nested mappings missing from the file are created
    s = load_scene(path, ["simulation.solver.max_iterations=7"])
    assert s.simulation.solver.max_iterations == 7


@pytest.mark.parametrize("override, where, fix", [
    ("simulation.end_time", "override 'simulation.end_time'", "key.path=value"),
    ("=3", "override '=3'", "key.path=value"),
    ("solids[7].radius=1", "override 'solids[7].radius=1'", "out of range"),
    ("simulation.end_time.x=1", "override 'simulation.end_time.x=1'", "not a mapping"),
    ("simulation..end_time=1", "override 'simulation..end_time=1'", "bad key path"),
    ("simulation.end_time=[1, 2", "override 'simulation.end_time=[1, 2'", "not valid YAML"),
])
def test_bad_override(tmp_path, override, where, fix):
    err = config_error(write(tmp_path, DAM_BREAK), [override])
    assert err.problems[0][0] == where and fix in err.problems[0][1]


def test_override_value_errors_name_the_override(tmp_path):
    err = config_error(write(tmp_path, DAM_BREAK), ["simulation.end_time=-1"])
    assert err.problems == [("simulation.end_time",
                             "must be > 0.0 (got -1) (set by override 'simulation.end_time=-1')")]
    err = config_error(write(tmp_path, DAM_BREAK), ["simulation.end_tme=1"])
    assert err.problems[0][0] == "simulation.end_tme" and "did you mean 'end_time'" in err.problems[0][1]
    err = config_error(write(tmp_path, DAM_BREAK), ["simulation.time_step.cfl_wall=0"])
    assert err.problems[0][0] == "simulation.time_step.cfl_wall" and "must be > 0" in err.problems[0][1]


# ----------------------------------------------------------------------------- bad input

def edit(text, old, new):
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize("old, new, where, fix", [
    ("end_time: 2.0", "end_tme: 2.0", "simulation.end_tme", "did you mean 'end_time'"),
    ("radius: 0.15}", "raduis: 0.15}", "solids[1].raduis", "did you mean 'radius'"),
    ("particle_radius: 0.025", "particle_radius: abc", "simulation.particle_radius", "expected a number"),
    ("radius: 0.15}", "radius: -0.15}", "solids[1].radius", "must be > 0"),
    ("radius: 0.15}", "}", "solids[1].radius", "missing"),
    ("shape: sphere", "shape: sphrere", "solids[1].shape", "did you mean 'sphere'"),
    ("{name: ball, shape: sphere,", "{name: ball,", "solids[1].shape", "missing; choose one of"),
    ("time_step: {initial: 1.0e-3", "gravity: [0, -9.81]\n  time_step: {initial: 1.0e-3", "simulation.gravity",
     "3 numbers"),
    ("time_step: {initial: 1.0e-3", "time_step: {initial: 1.0", "simulation.time_step.initial",
     "min <= initial <= max"),
    ("end_time: 2.0", "end_time: 2.0\n  precision: f16", "simulation.precision", "use one of f32, f64"),
    ("end_time: 2.0", "end_time: 2.0\n  sort_every: 2.5", "simulation.sort_every", "whole number"),
    ("max: [-0.4, 0.5, 0.4]", "max: [-0.4, -0.5, 0.4]", "fluid.blocks[0].max", "y: 0.0 >= -0.5"),
    ("max: [-0.4, 0.5, 0.4]", "max: [-0.4, 0.04, 0.4]", "fluid.blocks[0]", "empty fluid block"),
    ("name: paddle", "name: ball", "solids[2].name", "duplicate solid name 'ball'"),
    ("name: paddle", "name: my paddle", "solids[2].name", "letters, digits"),
    ("angular_velocity: 3.0, ", "", "solids[2].motion.angular_velocity", "missing"),
    ("axis: [0, 0, 1]", "axis: [0, 0, 0]", "solids[2].motion.axis", "zero vector"),
    ("type: rotate", "type: spin", "solids[2].motion.type", "use one of static, translate, rotate, keyframes"),
    ("b: [0.6, 0.1, 0.2]", "b: [0.6, 0.1, -0.2]", "solids[2].b", "must differ from a"),
    ("half_extents: [1.0, 0.6, 0.5]", "half_extents: [1.0, 0.0, 0.5]", "solids[0].half_extents", "> 0"),
    ("solids:", "boundary: {method: tube_map}\nsolids:", "boundary.method", "did you mean 'tube_maps'"),
    ("solids:", "boundary: {method: planar, order: 1}\nsolids:", "boundary.order", "tube_maps setting"),
    ("solids:", "boundary: {quadrature_nodes: 8}\nsolids:", "boundary.quadrature_nodes", "density_maps setting"),
    ("solids:", "boundary: {method: density_maps, quadrature_nodes: 0}\nsolids:", "boundary.quadrature_nodes", ">= 1"),
    ("solids:", "output: {fields: [velocity, velocity]}\nsolids:", "output.fields", "more than once"),
    ("fluid:\n  blocks:", "fluid:\n  density0: 0\n  blocks:", "fluid.density0", "must be >= 0.01"),
    ("end_time: 2.0", "end_time: .nan", "simulation.end_time", "finite"),
])
def test_bad_values_name_the_key_path(tmp_path, old, new, where, fix):
    err = config_error(write(tmp_path, edit(DAM_BREAK, old, new)))
    matches = [m for w, m in err.problems if w == where]
    assert matches, f"no problem at {where}: {err.problems}"
    assert fix in matches[0], matches[0]
    assert where in str(err)


@pytest.mark.parametrize("old, new, where, fix", [
    ("{time: 0.5,", "{time: 0.0,", "solids[1].motion.keys[1].time", "key times must increase (0.0 <= 0.0 at keys[0])"),
    ("minor_radius: 0.08", "minor_radius: 0.3", "solids[1].minor_radius", "must be < major_radius (0.3 >= 0.3)"),
    ("normal: [0, 0, 1]", "normal: [0, 0]", "solids[0].normal", "3 numbers"),
    ("{type: translate, velocity: [0, 0.1, 0]}", "{type: translate}", "solids[2].motion.velocity", "missing"),
    ("fields: [velocity, rho_b", "fields: [speed, rho_b", "output.fields[0]", "use one of velocity, density"),
])
def test_bad_values_in_other_shapes_and_motions(tmp_path, old, new, where, fix):
    err = config_error(write(tmp_path, edit(TORUS_POUR, old, new)))
    assert len(err.problems) == 1 and err.problems[0][0] == where and fix in err.problems[0][1], err.problems


def test_block_inside_solid(tmp_path):
    # the block sits inside the ball
    text = edit(DAM_BREAK, "{min: [-0.9, 0.0, -0.4], max: [-0.4, 0.5, 0.4]}",
                "{min: [0.25, 0.15, -0.05], max: [0.35, 0.25, 0.05]}")
    err = config_error(write(tmp_path, text))
    assert err.problems == [("fluid.blocks[0]", "the fluid block lies entirely inside solid 'ball' (solids[1]); "
                                                "move the block or the solid")]
    # a block partly inside is fine; one outside the container is not
    load_scene(write(tmp_path, text), ["fluid.blocks[0].max=[0.6, 0.25, 0.05]"])
    err = config_error(write(tmp_path, text), ["fluid.blocks[0]={min: [3, 0, 0], max: [3.2, 0.2, 0.2]}"])
    assert err.problems[0][0] == "fluid.blocks[0]" and "outside container 'tank' (solids[0])" in err.problems[0][1]
    err = config_error(write(tmp_path, ROLLING_PARTICLE), ["fluid.particles[0].position=[0.9, 0.9, 0]"])
    assert err.problems[0][0] == "fluid.particles[0]" and "outside container 'bowl'" in err.problems[0][1]


def test_fluid_outside_given_domain(tmp_path):
    err = config_error(write(tmp_path, DAM_BREAK), ["simulation.domain={min: [-0.5, -1, -1], max: [1, 1, 1]}"])
    assert err.problems[0][0] == "fluid.blocks[0]" and "outside simulation.domain" in err.problems[0][1]


def test_missing_tags_list_the_choices(tmp_path):
    text = edit(edit(DAM_BREAK, "motion: {type: rotate, ", "motion: {"), "{name: ball, shape: sphere,", "{name: ball,")
    err = config_error(write(tmp_path, text))
    assert dict(err.problems) == {
        "solids[1].shape": "missing; choose one of plane, sphere, cylinder, torus, capsule, box, mesh, soft",
        "solids[2].motion.type": "missing; choose one of static, translate, rotate, keyframes"}


def test_no_fluid(tmp_path):
    err = config_error(write(tmp_path, ROLLING_PARTICLE), ["fluid.particles=[]"])
    assert err.problems[0][0] == "fluid.blocks" and "no fluid" in err.problems[0][1]


def test_several_problems_in_one_error(tmp_path):
    text = edit(edit(DAM_BREAK, "end_time: 2.0", "end_tme: 2.0"), "radius: 0.15}", "radius: -0.15}")
    err = config_error(write(tmp_path, text))
    assert {w for w, _ in err.problems} == {"simulation.end_tme", "simulation.end_time", "solids[1].radius"}
    assert "3 problems" in str(err)


def test_missing_file(tmp_path):
    err = config_error(tmp_path / "nope.yaml")
    assert "file not found" in str(err)


def test_yaml_syntax_error_gives_the_line(tmp_path):
    text = DAM_BREAK.replace("  end_time: 2.0", "  end_time: [2.0")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "end_time" in s)
    err = config_error(write(tmp_path, text))
    where, what = err.problems[0]
    assert where.startswith("line ") and "YAML syntax error" in what
    assert int(where.split()[1].rstrip(",")) >= line


def test_duplicate_yaml_key(tmp_path):
    text = edit(DAM_BREAK, "end_time: 2.0", "end_time: 2.0\n  end_time: 3.0")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "end_time" in s)
    err = config_error(write(tmp_path, text))
    assert err.problems[0][0].startswith(f"line {line + 1},")
    assert f"duplicate key 'end_time' (first given on line {line})" in err.problems[0][1]


@pytest.mark.parametrize("text, fix", [("", "empty file"), ("- 1\n- 2\n", "a list")])
def test_not_a_mapping(tmp_path, text, fix):
    assert fix in str(config_error(write(tmp_path, text)))


# ----------------------------------------------------------------------------- mesh solids

# A ball mesh under a block of fluid, in a procedural box tank; the ball's file is relative.
MESH_SCENE = """
simulation:
  particle_radius: 0.02
  end_time: 1.0
fluid:
  blocks:
    - {min: [-0.2, 0.5, -0.2], max: [0.2, 0.8, 0.2]}
solids:
  - {name: ball, shape: mesh, file: ../meshes/ball.obj, translation: [0, 0.1, 0]}
  - name: tank
    shape: mesh
    procedural: {kind: box, extents: [2.0, 2.0, 2.0]}
    scale: [1.0, 1.5, 1.0]
    rotation_deg: [0, 30, 0]
    container: true
"""


def write_obj(path, vertices, faces):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(vertices).tolist())
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(faces).tolist()))
    return path


@pytest.fixture
def mesh_scene(tmp_path, monkeypatch):
    """scenes/mesh.yaml with meshes/ball.obj (an icosphere of radius 0.3) beside its folder; the
    working directory is elsewhere, so only resolution against the scene's folder finds the ball."""
    from taichi_tube.io.meshes import procedural_mesh
    write_obj(tmp_path / "meshes" / "ball.obj", *procedural_mesh("icosphere", radius=0.3, subdivisions=2))
    (tmp_path / "scenes").mkdir()
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    return write(tmp_path / "scenes", MESH_SCENE, "mesh.yaml")


def test_mesh_solid_defaults_and_relative_file(mesh_scene, tmp_path):
    s = load_scene(mesh_scene)
    ball, tank = s.solids
    assert ball.file == (tmp_path / "meshes" / "ball.obj").resolve() and ball.procedural is None
    assert (ball.scale, ball.rotation_deg, ball.repair, ball.container, ball.motion) == ((1.0,) * 3, None, False,
                                                                                        False, None)
    assert (ball.boundary_values, ball.smooth_distance, ball.cache) == ("per_particle", True, True)
    assert (ball.grid.spacing, ball.grid.margin) == (None, None)
    assert load_scene(mesh_scene, ["solids[0].grid={spacing: 0.01, margin: 0}"]).solids[0].grid.margin == 0.0
    with pytest.raises(TypeError, match="use its load"):
        ball.build_shape()
    # the loaded ball is the file's icosphere moved by translation
    v, f = ball.load()
    assert v.dtype == np.float64 and f.dtype == np.int32 and not v.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(v - [0, 0.1, 0], axis=1), 0.3)
    assert load_scene(mesh_scene) == s, "configs compare by their keys, not by the loaded arrays"
    assert "mesh " + str(ball.file) in validate(mesh_scene) and f"({len(f)} triangles)" in validate(mesh_scene)


def test_procedural_mesh_solid_is_placed_and_bounded(mesh_scene):
    s = load_scene(mesh_scene)
    tank = s.solids[1]
    assert tank.procedural.kind == "box" and tank.procedural.extents == (2.0, 2.0, 2.0)
    v, _ = tank.load()
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1.5, 1.5) for z in (-1, 1)])
    expected = corners @ rotation_matrix_xyz_deg([0, 30, 0]).T         # scale, then rotate
    assert sorted(map(tuple, np.round(v, 12))) == sorted(map(tuple, np.round(expected, 12)))
    lo, hi = tank.bounds(None, None)
    np.testing.assert_allclose(lo, expected.min(axis=0))
    np.testing.assert_allclose(hi, expected.max(axis=0))
    dlo, dhi = s.domain_bounds()
    assert np.all(np.array(dlo) < lo) and np.all(np.array(dhi) > hi)


def test_fluid_inside_a_mesh_solid(mesh_scene):
    err = config_error(mesh_scene, ["fluid.blocks[0]={min: [-0.1, 0.0, -0.1], max: [0.1, 0.2, 0.1]}"])
    assert err.problems[0][0] == "fluid.blocks[0]" and "inside solid 'ball' (solids[0])" in err.problems[0][1]
    err = config_error(mesh_scene, ["fluid.blocks[0]={min: [1.5, 0, 0], max: [1.7, 0.2, 0.2]}"])
    assert err.problems[0][0] == "fluid.blocks[0]" and "outside container 'tank' (solids[1])" in err.problems[0][1]


def test_mesh_solid_round_trips_through_resolved_dict(mesh_scene):
    s = load_scene(mesh_scene)
    d = json.loads(json.dumps(s.resolved_dict(), allow_nan=False))
    d.pop("derived"), d.pop("source")
    assert d["solids"][0]["file"] == str(s.solids[0].file)
    assert Scene.model_validate(d).model_dump() == s.model_dump()


def test_missing_mesh_file(mesh_scene, tmp_path):
    err = config_error(mesh_scene, ["solids[0].file=ball2.obj"])
    assert err.problems[0][0] == "solids[0].file"
    assert f"mesh file not found: {tmp_path / 'scenes' / 'ball2.obj'}" in err.problems[0][1]


def test_broken_mesh_file_names_the_key_and_the_problem(mesh_scene, tmp_path):
    from taichi_tube.io.meshes import procedural_mesh
    v, f = procedural_mesh("icosphere", radius=0.3, subdivisions=2)
    path = write_obj(tmp_path / "meshes" / "ball.obj", v, f[1:])          # one face missing
    err = config_error(mesh_scene)
    assert len(err.problems) == 1 and err.problems[0][0] == "solids[0].file"
    assert str(path.resolve()) in err.problems[0][1] and "not watertight: 3 open" in err.problems[0][1]
    assert load_scene(mesh_scene, ["solids[0].repair=true"]).solids[0].load()[1].shape == f.shape


@pytest.mark.parametrize("override, where, fix", [
    ("solids[0].procedural={kind: icosphere, radius: 0.3}", "solids[0].procedural", "exactly one of file"),
    ("solids[1].procedural=null", "solids[1].file", "exactly one of file"),
    ("solids[1].procedural.kind=cone", "solids[1].procedural.kind", "use one of icosphere, uv_sphere, capsule"),
    ("solids[1].procedural.extents=[1, 0, 1]", "solids[1].procedural.extents", "> 0"),
    ("solids[1].procedural={kind: torus, major_radius: 0.5, minor_radius: 0.6}", "solids[1].procedural.minor_radius",
     "must be < major_radius"),
    ("solids[1].procedural={kind: cylinder, radius: 1, height: 1, sections: 2}", "solids[1].procedural.sections",
     "must be >= 3"),
    ("solids[1].procedural={kind: uv_sphere, radius: 2, count: [8, 2]}", "solids[1].procedural.count[1]",
     "must be >= 3"),
    ("solids[1].procedural.radius=1", "solids[1].procedural.radius", "unknown key"),
    ("solids[0].scale=[1, 2]", "solids[0].scale", "a number or a list of 3 numbers"),
    ("solids[0].scale=-1", "solids[0].scale", "> 0"),
    ("solids[0].grid.spacing=0", "solids[0].grid.spacing", "must be > 0"),
    ("solids[0].grid.margn=0.1", "solids[0].grid.margn", "did you mean 'margin'"),
    ("solids[0].boundary_values=nodes", "solids[0].boundary_values", "use one of per_particle, grid"),
])
def test_bad_mesh_solid_values(mesh_scene, override, where, fix):
    err = config_error(mesh_scene, [override])
    assert len(err.problems) == 1 and err.problems[0][0] == where and fix in err.problems[0][1], err.problems


def test_procedural_mesh_kinds_parse(mesh_scene):
    for spec in ["{kind: icosphere, radius: 0.3, subdivisions: 1}", "{kind: uv_sphere, radius: 0.3, count: 8}",
                 "{kind: capsule, radius: 0.1, height: 0.3}", "{kind: cylinder, radius: 0.2, height: 0.2}",
                 "{kind: torus, major_radius: 0.3, minor_radius: 0.05, sections: [16, 8]}"]:
        s = load_scene(mesh_scene, ["solids[0].file=null", f"solids[0].procedural={spec}"])
        v, f = s.solids[0].load()
        assert len(f) > 0 and np.all(np.isfinite(v))
    s = load_scene(mesh_scene, ["solids[0].file=null", "solids[0].procedural={kind: uv_sphere, radius: 0.3, count: 8}"])
    assert s.solids[0].procedural.count == (8, 8)
