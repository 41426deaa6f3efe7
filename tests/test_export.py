"""What a run exports, end to end on one small scene: the surfaces of moving solids per frame with
their velocity and (meshes) the fluid's force per vertex, scene.pvd, and the manifest's summary with
the two leak counts.

The scene (built and run once for the module): a box-mesh tank (Tube Maps takes it as planes), a
mesh ball half in the water rotating about an axis beside its centre, and an analytic box paddle
above the water rotating about a vertical axis. Expected values come from the configured motions
(rotation formulas written out here) and from the boundary's raw contacts, not from the exporter."""
import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.io.meshes import contains, procedural_mesh
from taichi_tube.runner import run
from taichi_tube.sph.kernel import cubic_w_np

STEPS = 6
DT = 0.001
BALL_RADIUS, BALL_CENTER = 0.1, np.array([0.2, 0.15, 0.2])
BALL_W, BALL_PIVOT = 10.0, np.array([0.21, 0.15, 0.2])           # about +z
PADDLE_CENTER, PADDLE_HALF = np.array([0.2, 0.32, 0.2]), np.array([0.05, 0.02, 0.03])
PADDLE_W, PADDLE_PIVOT = -6.0, np.array([0.21, 0.32, 0.2])       # about +y
TANK = 0.4                                                        # the tank: [0, 0.4]^3

SCENE = f"""
simulation:
  particle_radius: 0.01
  end_time: 1.0
  time_step: {{initial: {DT}, max: {DT}, adaptive: false}}
  precision: f64
  relax_steps: 0
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.4, 0.2, 0.4]}}
solids:
  - name: tank
    shape: mesh
    procedural: {{kind: box, extents: [{TANK}, {TANK}, {TANK}]}}
    translation: [0.2, 0.2, 0.2]
    container: true
    cache: false
  - name: ball
    shape: mesh
    procedural: {{kind: icosphere, radius: {BALL_RADIUS}, subdivisions: 2}}
    translation: {BALL_CENTER.tolist()}
    smooth_distance: false
    grid: {{spacing: 0.01, margin: 0.0}}
    cache: false
    motion: {{type: rotate, axis: [0, 0, 1], angular_velocity: {BALL_W}, center: {BALL_PIVOT.tolist()}}}
  - name: paddle
    shape: box
    center: {PADDLE_CENTER.tolist()}
    half_extents: {PADDLE_HALF.tolist()}
    motion: {{type: rotate, axis: [0, 1, 0], angular_velocity: {PADDLE_W}, center: {PADDLE_PIVOT.tolist()}}}
output: {{fps: 500}}
"""
TANK_O, BALL_O, PADDLE_O = 0, 1, 2


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pvd(path):
    root = ET.parse(path).getroot()
    return [d.attrib for d in root.find("Collection").findall("DataSet")]


def series(directory, name):
    """[(time, mesh)] of a series' .pvd."""
    return [(float(d["timestep"]), meshio.read(directory / d["file"])) for d in pvd(directory / f"{name}.pvd")]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    (folder / "scene.yaml").write_text(SCENE)
    lines = []
    res = run(load_scene(folder / "scene.yaml"), out_dir=folder / "out", steps=STEPS, progress=False,
              log=lines.append)
    res.log = lines
    return res


def test_moving_mesh_surface_follows_its_rotation_frame_by_frame(result):
    frames = series(result.directory, "solid_ball")
    times = [t for t, _ in frames]
    assert times == pytest.approx([0.0, 0.002, 0.004, 0.006], abs=1e-12) and len(times) == result.frames
    rest, faces = procedural_mesh("icosphere", radius=BALL_RADIUS, subdivisions=2)
    rest = rest + BALL_CENTER
    for t, mesh in frames:
        expected = (rest - BALL_PIVOT) @ rot_z(BALL_W * t).T + BALL_PIVOT
        np.testing.assert_allclose(mesh.points, expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(mesh.cells_dict["triangle"], faces)
    moved = np.linalg.norm(frames[-1][1].points - frames[0][1].points, axis=1)
    assert moved.max() > 0.05 * BALL_W * times[-1] * BALL_RADIUS       # the frames really differ


@pytest.mark.parametrize("name, w, axis, pivot", [("solid_ball", BALL_W, [0, 0, 1], BALL_PIVOT),
                                                  ("solid_paddle", PADDLE_W, [0, 1, 0], PADDLE_PIVOT)])
def test_surface_velocity_is_the_rotation_at_each_vertex(result, name, w, axis, pivot):
    frames = series(result.directory, name)
    assert len(frames) == result.frames
    omega = w * np.array(axis, dtype=float)
    for _, mesh in frames:
        expected = np.cross(omega, mesh.points - pivot)
        np.testing.assert_allclose(mesh.point_data["velocity"], expected, rtol=0, atol=1e-12)
        assert np.linalg.norm(expected, axis=1).min() > 0.0
    if name == "solid_paddle":             # posed too: the box's centre turns about the pivot
        t, mesh = frames[-1]
        centre = (PADDLE_CENTER - pivot) @ rot_y(w * t).T + pivot
        np.testing.assert_allclose(mesh.points.mean(axis=0), centre, atol=1e-12)
        assert "fluid_force" not in mesh.point_data


def test_mesh_surface_velocity_adds_the_vertex_velocities(result, rng):
    sim = result.simulation
    solids = sim.parts.solids
    m = solids.mesh_of[BALL_O]
    u = rng.normal(size=(len(solids.meshes.vertices(m)), 3))
    R = rot_z(BALL_W * sim.time)
    solids.meshes.set_vertex_velocities(m, u)
    try:
        surface = solids.surface(BALL_O, 1.0)
    finally:
        solids.meshes.set_vertex_velocities(m, np.zeros_like(u))
    expected = np.cross([0.0, 0.0, BALL_W], surface.vertices - BALL_PIVOT) + u @ R.T
    np.testing.assert_allclose(surface.point_data["velocity"], expected, rtol=0, atol=1e-12)


def brute_force_vertex_forces(sim, o):
    """sum over contacts of solid o: pressure_weight * contact_grad spread by the contact's barycentrics."""
    b = sim.parts.boundary
    n = sim.particles.num_active
    count = b.contact_count.to_numpy()[:n]
    k = np.arange(count.max())
    live = k[None, :] < count[:, None]
    solid = b.contact_solid.to_numpy()[:n, :len(k)]
    mine = live & (solid == o)
    tri = b.contact_tri.to_numpy()[:n, :len(k)][mine]
    bary = b.contact_bary.to_numpy()[:n, :len(k)][mine]
    force = (b.pressure_weight.to_numpy()[:n, None, None] * b.contact_grad.to_numpy()[:n, :len(k)])[mine]
    meshes = sim.parts.solids.meshes
    m = sim.parts.solids.mesh_of[o]
    assert np.all(tri >= 0)
    local = meshes.layout.faces.to_numpy()[tri] - meshes.layout.vertex_begin[m]
    out = np.zeros((len(meshes.vertices(m)), 3))
    for j in range(3):
        np.add.at(out, local[:, j], bary[:, j, None] * force)
    return out


def test_fluid_force_per_vertex_spreads_the_contacts_and_sums_to_the_solid_force(result):
    sim = result.simulation
    t, last = series(result.directory, "solid_ball")[-1]
    assert t == pytest.approx(sim.time)
    exported = last.point_data["fluid_force"]
    np.testing.assert_allclose(exported, brute_force_vertex_forces(sim, BALL_O), rtol=1e-10, atol=1e-12)
    force, _ = sim.solid_forces()
    # 6 ms after a lattice start the water is still landing (the lattice starts 2r off the floor
    # and below rest density, and no warm start carries pressure in under-dense particles): the
    # loads are a fraction of hydrostatic; these two only check that the right sign is collected
    assert np.linalg.norm(force[BALL_O]) > 0.1                           # the water pushes the ball up
    np.testing.assert_allclose(exported.sum(axis=0), force[BALL_O], rtol=1e-10, atol=1e-12)
    # the tank's contacts come from its face planes (no triangle): spread by the nearest grid node's
    sim.parts.coupler.spread_to_vertices()
    tank = sim.parts.solids.meshes.vertex_forces(sim.parts.solids.mesh_of[TANK_O])
    weight = sim.particles.num_active * sim.scene.particle_mass * 9.81
    assert -force[TANK_O][1] > 0.1 * weight
    np.testing.assert_allclose(tank.sum(axis=0), force[TANK_O], rtol=1e-10, atol=1e-9)


def test_supplement_d_force_density_is_eq_51_interpolated(result):
    """Supp. D: f_c = F_c / V_eff with V_eff = rho_B,c / W(|x_f - x_b|) (rho_B dimensionless), the
    barycentric-weighted mean at each vertex; recomputed here from the contacts with numpy's W."""
    sim = result.simulation
    b, meshes = sim.parts.boundary, sim.parts.solids.meshes
    n = sim.particles.num_active
    count = b.contact_count.to_numpy()[:n]
    k = np.arange(count.max())
    live = k[None, :] < count[:, None]
    mesh_solid = np.asarray([sim.parts.solids.mesh_of[o] >= 0 for o in range(sim.parts.solids.num_solids)])
    tri = b.contact_tri.to_numpy()[:n, :len(k)]
    rho = b.contact_rho.to_numpy()[:n, :len(k)]
    r = np.linalg.norm(b.evaluated_at.to_numpy()[:n, None] - b.contact_point.to_numpy()[:n, :len(k)], axis=2)
    W = cubic_w_np(r, sim.scene.support_radius)
    on_mesh = live & mesh_solid[b.contact_solid.to_numpy()[:n, :len(k)]]
    used = on_mesh & (tri >= 0) & (W > 1e-6 * cubic_w_np(0.0, sim.scene.support_radius)) & (rho > 0)
    force = b.pressure_weight.to_numpy()[:n, None, None] * b.contact_grad.to_numpy()[:n, :len(k)]
    density = (force * (W / np.where(used, rho, 1.0))[..., None])[used]
    bary = b.contact_bary.to_numpy()[:n, :len(k)][used]
    faces = meshes.layout.faces.to_numpy()[tri[used]]
    num, den = np.zeros((meshes.layout.num_vertices, 3)), np.zeros(meshes.layout.num_vertices)
    for j in range(3):
        np.add.at(num, faces[:, j], bary[:, j, None] * density)
        np.add.at(den, faces[:, j], bary[:, j])
    expected = num / np.where(den > 0, den, 1.0)[:, None]
    dropped = sim.parts.coupler.spread_force_density()
    assert dropped == np.count_nonzero(on_mesh & ~used)
    assert np.count_nonzero(den) > 50                    # the ball's vertices (the tank's face planes have no triangle)
    got = sim.parts.coupler.force_density.to_numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # the shares of rho_B the contacts carry sum to the particle's rho_B (junction corrections included)
    np.testing.assert_allclose(np.where(live, b.contact_rho.to_numpy()[:n, :len(k)], 0).sum(axis=1),
                               sim.particles.rho_b.to_numpy()[:n], rtol=1e-10, atol=1e-12)


def test_scene_pvd_lists_every_series_at_every_fluid_time(result):
    out = result.directory
    fluid_times = [float(d["timestep"]) for d in pvd(out / "fluid.pvd")]
    entries = pvd(out / "scene.pvd")
    parts = {}
    for d in entries:
        parts.setdefault(d["name"], []).append(d)
    assert set(parts) == {"fluid", "solid_tank", "solid_ball", "solid_paddle"}
    assert len({d["part"] for d in entries}) == 4
    for name, listed in parts.items():
        assert [float(d["timestep"]) for d in listed] == fluid_times, name
        assert len({d["part"] for d in listed}) == 1
        own = [d["file"] for d in pvd(out / f"{name}.pvd")]
        if name == "solid_tank":                     # static: its one frame at every time
            assert own == ["solid_tank_00000.vtu"] and {d["file"] for d in listed} == set(own)
        else:
            assert [d["file"] for d in listed] == own
    for file in {d["file"] for d in entries}:
        assert len(meshio.read(out / file).points) > 0


def test_manifest_has_the_summary_leak_counts_and_outputs(result):
    manifest = json.loads((result.directory / "manifest.json").read_text())
    summary = manifest["config"]["summary"]
    assert summary["steps"] == STEPS and summary["frames"] == 4
    assert summary["mean_pressure_iterations"] >= 1 and summary["mean_divergence_iterations"] >= 1
    n = summary["particles"]
    inside = summary["particles_inside_solids_at_end"]
    assert summary["particles_inside_solids_at_end_fraction"] == pytest.approx(inside / n)
    pushed = summary["pushed_out_particles"]
    assert isinstance(pushed, int) and 0 <= pushed <= sum(summary["pushed_out_moves"].values())
    assert summary["pushed_out_particles_fraction"] == pytest.approx(pushed / n)
    assert set(summary["pushed_out_moves"]) == {"tank", "ball", "paddle"}
    assert manifest["outputs"] == {
        "scene": "scene.pvd",
        "series": {"fluid": {"pvd": "fluid.pvd", "frames": 4}, "solid_tank": {"pvd": "solid_tank.pvd", "frames": 1},
                   "solid_ball": {"pvd": "solid_ball.pvd", "frames": 4},
                   "solid_paddle": {"pvd": "solid_paddle.pvd", "frames": 4}},
        "report": "report.png"}
    assert (f"{pushed} particles moved by the push-out, {inside} particles inside "
            f"solids at the end") in result.log[-1]
    # the rotating ball is rigid in its body frame: built once, never rebuilt (and the log says so)
    assert any("mesh 'ball'" in line and "never rebuilt" in line for line in manifest["skipped"])


def independent_inside(x, t):
    """Particles on the far side of a solid at time t, from the geometry: in the posed ball mesh, in
    the posed paddle box, or outside the tank."""
    rest, faces = procedural_mesh("icosphere", radius=BALL_RADIUS, subdivisions=2)
    ball = (rest + BALL_CENTER - BALL_PIVOT) @ rot_z(BALL_W * t).T + BALL_PIVOT
    in_paddle = np.all(np.abs((x - PADDLE_PIVOT) @ rot_y(PADDLE_W * t) + PADDLE_PIVOT - PADDLE_CENTER)
                       < PADDLE_HALF, axis=1)
    outside_tank = np.any((x < 0.0) | (x > TANK), axis=1)
    return contains(ball, faces, x) | in_paddle | outside_tank


def test_count_inside_counts_every_solid_deep_inside_and_off_the_grid(result):
    sim = result.simulation
    p = sim.particles
    x0 = p.x.to_numpy()
    n = p.num_active
    t = sim.time
    assert independent_inside(x0[:n], t).sum() == result.summary["particles_inside_solids_at_end"]
    ball_centre = (BALL_CENTER - BALL_PIVOT) @ rot_z(BALL_W * t).T + BALL_PIVOT
    paddle_centre = (PADDLE_CENTER - PADDLE_PIVOT) @ rot_y(PADDLE_W * t).T + PADDLE_PIVOT
    moved = x0.copy()
    # deep in the ball (beyond its grid's band: no normal), far outside the tank (off its grid), in the paddle
    moved[:3] = [ball_centre, [1.0, 1.0, 1.0], paddle_centre]
    expected = independent_inside(moved[:n], t)
    assert expected[:3].all()
    p.x.from_numpy(moved)
    try:
        assert sim.parts.boundary.count_inside() == expected.sum()
    finally:
        p.x.from_numpy(x0)
