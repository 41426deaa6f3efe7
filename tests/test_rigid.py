"""Dynamic rigid bodies: mass properties, the integrator (free fall, torque-free rotation), contact
(resting, bouncing), the config's checks, a floating box against Archimedes and the trajectory CSV."""
import csv

import meshio
import numpy as np
import pytest
import trimesh

from taichi_tube import load_scene
from taichi_tube.config import ConfigError
from taichi_tube.config.schema import Scene
from taichi_tube.geometry import shapes
from taichi_tube.solids import mass_properties
from taichi_tube.solids.rigid import CSV_COLUMNS, RigidBodies
from taichi_tube.solids.solid_set import SolidSet

G = np.array([0.0, -9.81, 0.0])


# ----------------------------------------------------------------------------- mass properties
def _mesh_properties(mesh):
    p = mesh.mass_properties
    return p.volume, p.center_mass, p.inertia


@pytest.mark.parametrize("shape, mesh, rtol", [
    (shapes.Sphere([0.1, 0.2, 0.3], 0.15),
     trimesh.creation.icosphere(6, 0.15).apply_translation([0.1, 0.2, 0.3]), 5e-4),
    (shapes.Box([0.1, -0.2, 0.3], [0.2, 0.1, 0.05], rotation=trimesh.transformations.rotation_matrix(
        0.7, [1, 2, 3])[:3, :3]), None, 1e-12),
    (shapes.Capsule([0.0, 0.0, 0.0], [0.3, 0.1, -0.2], 0.08), None, 2e-3),
    (shapes.Torus([0.2, 0.0, 0.1], [1.0, 1.0, 0.0], 0.3, 0.1), None, 2e-3),
])
def test_analytic_mass_properties_match_a_fine_mesh(shape, mesh, rtol):
    """Closed forms against trimesh's mass properties of a fine triangulation of the same solid."""
    if mesh is None:
        if isinstance(shape, shapes.Box):
            mesh = trimesh.Trimesh(*shape.surface_mesh())
        elif isinstance(shape, shapes.Capsule):
            length = np.linalg.norm(shape.b - shape.a)
            t = trimesh.geometry.align_vectors([0, 0, 1], (shape.b - shape.a) / length)
            t[:3, 3] = 0.5 * (shape.a + shape.b)
            mesh = trimesh.creation.capsule(height=length, radius=shape.radius, count=[256, 256], transform=t)
        else:
            t = trimesh.geometry.align_vectors([0, 0, 1], shape.axis)
            t[:3, 3] = shape.center
            mesh = trimesh.creation.torus(shape.major_radius, shape.minor_radius, major_sections=512,
                                          minor_sections=256, transform=t)
    props = mass_properties.of_shape(shape)
    volume, center, inertia = _mesh_properties(mesh)
    assert props.volume == pytest.approx(volume, rel=rtol)
    np.testing.assert_allclose(props.center, center, atol=rtol * 0.1)
    np.testing.assert_allclose(props.inertia, inertia, atol=rtol * np.abs(inertia).max())


def test_mesh_mass_properties_are_the_box_closed_form():
    """A placed box mesh (procedural, rotated and moved) has the rotated box's mass properties."""
    scene = _scene([dict(name="block", shape="mesh", procedural=dict(kind="box", extents=[0.4, 0.2, 0.1]),
                         rotation_deg=[30, 0, 45], translation=[0.1, 0.5, -0.2], dynamic=dict(density=700))],
                   tank=False)
    props = scene.solids[0].mass_properties()
    box = shapes.Box([0.1, 0.5, -0.2], [0.2, 0.1, 0.05], rotation=_rot_xyz([30, 0, 45]))
    exact = mass_properties.of_shape(box)
    assert props.volume == pytest.approx(0.008, rel=1e-12)
    np.testing.assert_allclose(props.center, exact.center, atol=1e-12)
    np.testing.assert_allclose(props.inertia, exact.inertia, atol=1e-12 * np.abs(exact.inertia).max())
    assert scene.solids[0].body_density() == 700


def _rot_xyz(deg):
    from taichi_tube.geometry.transforms import rotation_matrix_xyz_deg
    return rotation_matrix_xyz_deg(deg)


# ----------------------------------------------------------------------------- scenes without fluid
def _scene(solids, tank=True, **dynamic_defaults):
    box_tank = dict(name="tank", shape="box", center=[0.5, 0.5, 0.5], half_extents=[0.5, 0.5, 0.5], container=True)
    return Scene.model_validate(dict(name="rigid", simulation=dict(particle_radius=0.01, end_time=1.0),
                                     fluid=dict(particles=[dict(position=[0.95, 0.95, 0.95])]),
                                     solids=([box_tank] if tank else []) + solids))


def _bodies(scene, gravity=G, spacing=0.02, slop=5e-4):
    solids = SolidSet(scene.solids, scene.support_radius)
    return RigidBodies(solids, gravity, contact_spacing=spacing, contact_slop=slop)


def test_free_fall_is_the_discrete_parabola():
    """Symplectic Euler under gravity: x_n = x0 + v0 t + g t (t + dt) / 2, within g t dt / 2 of the parabola."""
    scene = _scene([dict(name="ball", shape="sphere", center=[0.0, 0.0, 0.0], radius=0.1,
                         dynamic=dict(density=300, velocity=[1.0, 2.0, -0.5]))], tank=False)
    bodies = _bodies(scene)
    dt, n = 1e-3, 400
    for _ in range(n):
        bodies.advance(dt)
    t = n * dt
    v0 = np.array([1.0, 2.0, -0.5])
    np.testing.assert_allclose(bodies.x[0], v0 * t + G * t * (t + dt) / 2, atol=1e-12)
    assert np.linalg.norm(bodies.x[0] - (v0 * t + G * t * t / 2)) <= 9.81 * t * dt / 2 + 1e-12
    np.testing.assert_allclose(bodies.v[0], v0 + G * t, atol=1e-12)
    np.testing.assert_allclose(bodies.orientation(0), [1, 0, 0, 0], atol=1e-15)   # no torque, no spin


def test_torque_free_rotation_keeps_energy_and_precesses_at_the_right_rate():
    """A free asymmetric box keeps its kinetic energy (bounded error) and angular momentum; a free
    symmetric top's axis precesses about L at |L| / I_perp (the space cone)."""
    asym = _scene([dict(name="brick", shape="box", center=[0, 0, 0], half_extents=[0.3, 0.2, 0.1],
                        dynamic=dict(density=1000, angular_velocity=[0.3, 4.0, 0.5]))], tank=False)
    bodies = _bodies(asym, gravity=np.zeros(3))
    e0, L0 = bodies.kinetic_energy()[0], bodies.L[0].copy()
    energies = []
    for _ in range(3000):
        bodies.advance(2e-3)
        energies.append(bodies.kinetic_energy()[0])
    assert np.max(np.abs(np.array(energies) / e0 - 1.0)) < 2e-3
    np.testing.assert_allclose(bodies.L[0], L0, rtol=1e-12)
    np.testing.assert_allclose(bodies.x[0], 0.0, atol=1e-15)

    top = _scene([dict(name="top", shape="box", center=[0, 0, 0], half_extents=[0.1, 0.1, 0.3],
                       dynamic=dict(density=1000, angular_velocity=[1.0, 0.0, 5.0]))], tank=False)
    bodies = _bodies(top, gravity=np.zeros(3))
    L = bodies.L[0].copy()
    i_perp = bodies.mass[0] * (0.2 ** 2 + 0.6 ** 2) / 12
    e_L = L / np.linalg.norm(L)
    u = np.cross(e_L, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(e_L, u)
    dt, angles = 1e-3, []
    for _ in range(1500):
        bodies.advance(dt)
        axis = bodies.rotation(0)[:, 2]
        angles.append(np.arctan2(axis @ v, axis @ u))
    rate = np.polyfit(dt * np.arange(1, 1501), np.unwrap(angles), 1)[0]
    assert rate == pytest.approx(np.linalg.norm(L) / i_perp, rel=1e-3)


def test_box_rests_on_the_floor_without_sinking_or_jitter():
    scene = _scene([dict(name="crate", shape="box", center=[0.5, 0.1, 0.5], half_extents=[0.2, 0.1, 0.15],
                         dynamic=dict(density=500, restitution=0.5, friction=0.5))])
    bodies = _bodies(scene)
    heights, speeds, tilts = [], [], []
    for _ in range(1000):
        bodies.advance(2e-3)
        heights.append(bodies.x[0, 1])
        speeds.append(np.linalg.norm(bodies.v[0]) + np.linalg.norm(bodies.angular_velocity(0)))
        tilts.append(np.degrees(np.arccos(np.clip(bodies.rotation(0)[1, 1], -1, 1))))
    heights = np.array(heights[100:])
    assert np.all(np.abs(heights - 0.1) <= 5e-4 + 1e-9)          # at most the slop deep
    assert np.ptp(heights) < 1e-6                                  # no jitter
    assert max(speeds[100:]) < 1e-6 and max(tilts) < 1e-3
    np.testing.assert_allclose(bodies.x[0, [0, 2]], [0.5, 0.5], atol=1e-9)
    assert bodies.last_contacts == 1


def test_dropped_sphere_bounces_to_restitution_squared():
    """Dropped from 0.2 m above the floor, the sphere's apexes after 1 and 2 bounces are e^2 h, e^4 h."""
    e, h0 = 0.8, 0.2
    scene = _scene([dict(name="ball", shape="sphere", center=[0.5, 0.1 + h0, 0.5], radius=0.1,
                         dynamic=dict(density=500, restitution=e))])
    bodies = _bodies(scene)
    apexes, rising = [], False
    for _ in range(1600):
        bodies.advance(5e-4)
        if rising and bodies.v[0, 1] <= 0.0:
            apexes.append(bodies.x[0, 1] - 0.1)
        rising = bodies.v[0, 1] > 0.0
    assert apexes[0] == pytest.approx(e ** 2 * h0, rel=0.03)
    assert apexes[1] == pytest.approx(e ** 4 * h0, rel=0.05)
    np.testing.assert_allclose(bodies.x[0, [0, 2]], [0.5, 0.5], atol=1e-9)     # straight up and down


def test_sliding_box_stops_by_coulomb_friction():
    """A box sliding at v0 on the floor stops after v0^2 / (2 mu g)."""
    mu, v0 = 0.5, 1.0
    scene = _scene([dict(name="crate", shape="box", center=[0.3, 0.1, 0.5], half_extents=[0.1, 0.1, 0.1],
                         dynamic=dict(density=500, restitution=0.0, friction=mu, velocity=[v0, 0, 0]))])
    bodies = _bodies(scene)
    for _ in range(300):
        bodies.advance(2e-3)
    assert bodies.x[0, 0] - 0.3 == pytest.approx(v0 ** 2 / (2 * mu * 9.81), rel=0.03)
    assert abs(bodies.v[0, 0]) < 1e-9


# ----------------------------------------------------------------------------- config checks
@pytest.mark.parametrize("solid, where, fix", [
    ("{name: floor, shape: plane, point: [0, 0, 0], normal: [0, 1, 0], dynamic: {density: 500}}",
     "solids[1].dynamic", "unbounded"),
    ("{name: pipe, shape: cylinder, center: [0, 0, 0], axis: [0, 1, 0], radius: 0.1, dynamic: {density: 500}}",
     "solids[1].dynamic", "unbounded"),
    ("{name: cup, shape: sphere, center: [0.2, 0.3, 0.2], radius: 0.1, container: true, dynamic: {mass: 2}}",
     "solids[1].dynamic", "container"),
    ("{name: ball, shape: sphere, center: [0.2, 0.3, 0.2], radius: 0.05, dynamic: {density: 500, mass: 2}}",
     "solids[1].dynamic.mass", "exactly one of density"),
    ("{name: ball, shape: sphere, center: [0.2, 0.3, 0.2], radius: 0.05, dynamic: {}}",
     "solids[1].dynamic.density", "exactly one of density"),
    ("{name: ball, shape: sphere, center: [0.2, 0.3, 0.2], radius: 0.05, dynamic: {density: 500},"
     " motion: {type: translate, velocity: [0, 1, 0]}}", "solids[1].dynamic", "one of motion and dynamic"),
    ("{name: ball, shape: sphere, center: [0.2, 0.3, 0.2], radius: 0.05, dynamic: {density: 500, restitution: 2}}",
     "solids[1].dynamic.restitution", "1"),
])
def test_bad_dynamic_solids_are_named(tmp_path, solid, where, fix):
    path = tmp_path / "bad.yaml"
    path.write_text(_TANK_YAML + f"  - {solid}\n")
    with pytest.raises(ConfigError) as info:
        load_scene(path)
    problems = dict(info.value.problems)
    assert where in problems and fix in problems[where], problems


_TANK_YAML = """
simulation: {particle_radius: 0.02, end_time: 0.1, precision: f64}
fluid:
  blocks: [{min: [0.0, 0.0, 0.0], max: [0.4, 0.2, 0.4]}]
solids:
  - {name: tank, shape: box, center: [0.2, 0.3, 0.2], half_extents: [0.2, 0.3, 0.2], container: true}
"""


# ----------------------------------------------------------------------------- with fluid
def test_run_writes_the_trajectory_csv_and_frames(tmp_path):
    """The rigid-sphere scene, coarse and short: the CSV has one row per frame and body whose last
    row is the body's final state; the sphere's surface frames load in meshio; the manifest reports
    push-outs and particles inside solids."""
    import json
    from taichi_tube.__main__ import main
    out = tmp_path / "run"
    settings = ["simulation.particle_radius=0.025", "simulation.precision=f64", "simulation.relax_steps=20",
                "output.fps=100"]
    args = ["run", str(CONFIGS / "rigid_sphere_block.yaml"), "--steps", "40", "--out", str(out), "--no-progress"]
    assert main(args + sum((["--set", s] for s in settings), [])) == 0
    with open(out / "rigid_bodies.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    manifest = json.loads((out / "manifest.json").read_text())
    summary = manifest["config"]["summary"]
    assert len(rows) - 1 == summary["frames"] and {r[1] for r in rows[1:]} == {"ball"}
    values = np.array([[float(v) for k, v in enumerate(r) if k != 1] for r in rows[1:]])
    assert np.all(np.isfinite(values))
    times = values[:, 0]
    assert np.all(np.diff(times) > 0) and times[0] == 0.0
    assert values[0, 1:4] == pytest.approx([0.3, 0.6, 0.3])              # the configured centre
    assert values[-1, 2] < 0.6 and values[-1, 9] < 0.0                      # it falls: y down, vy < 0
    np.testing.assert_allclose(np.linalg.norm(values[:, 4:8], axis=1), 1.0, atol=1e-9)   # unit quaternions
    assert summary["pushed_out_particles"] >= 0 and summary["particles_inside_solids_at_end"] == 0
    assert summary["dynamic_bodies"] == 1
    assert manifest["outputs"]["rigid_bodies"] == "rigid_bodies.csv"
    assert manifest["outputs"]["series"]["solid_ball"]["frames"] == summary["frames"]
    ball_frames = sorted(out.glob("solid_ball_*.vtu"))
    assert len(ball_frames) == summary["frames"]                           # a dynamic solid is exported every frame
    first, last = (meshio.read(p).points for p in (ball_frames[0], ball_frames[-1]))
    assert (last - first)[:, 1].mean() == pytest.approx(values[-1, 2] - 0.6, abs=1e-6)
    assert len(list(out.glob("solid_tank_*.vtu"))) == 1


CONFIGS = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs"
