"""The boundary interface with Tube Maps on analytic solids: per-particle values against the numpy
closed form, moving solids queried in their body frame, push-out, and box tanks as six faces."""
import numpy as np
import pytest

from taichi_tube import config
from taichi_tube.boundary import tube
from taichi_tube.boundary.tank_faces import box_tank_faces
from taichi_tube.boundary.tube_maps import TubeMapsBoundary
from taichi_tube.config.motion import KeyframeMotionConfig
from taichi_tube.geometry import shapes
from taichi_tube.solids.animated import PrescribedMotion, PrescribedMotions
from taichi_tube.solids.solid_set import SolidSet
from taichi_tube.sph.particles import FluidParticles

R = 0.0125
H = 4 * R
N = 200


def solid(particle=(9.0, 9.0, 9.0), **kwargs):
    scene = config.Scene.model_validate({"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": list(particle)}]}, "solids": [kwargs]})
    return scene.solids[0]


@pytest.fixture(scope="module")
def moving_sphere():
    """A sphere obstacle translating and a particle set around it, one boundary object."""
    sphere = solid(name="ball", shape="sphere", center=[0.0, 0.0, 0.0], radius=0.2,
                   motion={"type": "translate", "velocity": [0.5, 0.0, -0.25]})
    particles = FluidParticles(N, R)
    solids = SolidSet([sphere], H)
    return particles, solids, PrescribedMotions([sphere]), TubeMapsBoundary(particles, solids, H, order=2,
                                                                            curvature_threshold=1.0)


def test_moving_sphere_values_match_the_closed_form_in_the_body_frame(moving_sphere, rng):
    particles, solids, motions, boundary = moving_sphere
    t = 0.3
    center = np.array([0.5, 0.0, -0.25]) * t
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(-0.3, 1.1, N) * H
    particles.from_numpy(center + (0.2 + d)[:, None] * directions)
    motions.advance(solids, t)
    boundary.update()
    rho, slope = tube.rho_b_and_derivative(d, 1 / 0.2, 1 / 0.2 ** 2, H, curvature_threshold=1.0)
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    near = d < 1.2 * H                                 # rho_B reaches h (1 + 1/factor)
    assert np.max(np.abs(out["rho_b"] - np.where(near, rho, 0.0))) < 1e-10
    assert np.max(np.abs(out["grad_rho_b"] - np.where(near, slope, 0.0)[:, None] * directions)) < 1e-8
    # v_b . grad rho_B: the wall velocity seen by every particle within h
    vb = boundary.vb_dot_grad.to_numpy()[:N]
    expected = (np.where(near, slope, 0.0)[:, None] * directions) @ np.array([0.5, 0.0, -0.25])
    assert np.max(np.abs(vb - expected)) < 1e-8
    # one contact per particle within reach, on the sphere, acting at the closest surface point
    count = boundary.contact_count.to_numpy()[:N]
    assert (count == near).all()
    assert (boundary.contact_solid.to_numpy()[:N, 0][near] == 0).all()
    points = boundary.contact_point.to_numpy()[:N, 0][near]
    assert points == pytest.approx(center + 0.2 * directions[near], abs=1e-10)


def test_push_out_moves_particles_inside_a_solid_to_the_fluid_side(moving_sphere):
    particles, solids, motions, boundary = moving_sphere
    motions.advance(solids, 0.0)
    x = np.array([[0.05, 0.0, 0.0], [0.0, 0.19, 0.0], [0.0, 0.0, 0.5]])
    particles.from_numpy(x, np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
    assert boundary.push_out() == 2
    moved = particles.to_numpy(["x", "v"])
    radius = np.linalg.norm(moved["x"], axis=1)
    assert radius[:2] == pytest.approx(0.2 + 0.1 * R, rel=1e-9)
    assert moved["x"][2] == pytest.approx(x[2])
    # the velocity into the wall is removed: normal velocity now equals the wall's (0.5 m/s along x)
    assert moved["v"][0] == pytest.approx([0.5, 0.0, 0.0], abs=1e-12)


def test_leak_counts_count_particles_once_and_moves_per_solid(moving_sphere):
    particles, solids, motions, boundary = moving_sphere
    motions.advance(solids, 0.0)
    boundary.reset_leak_counts()
    particles.from_numpy(np.array([[0.05, 0.0, 0.0], [0.0, 0.19, 0.0], [0.0, 0.0, 0.5]]))
    boundary.push_out()
    inside = np.tile([0.1, 0.0, 0.0], (particles.n_max, 1)).astype(particles.x.to_numpy().dtype)
    particles.x.from_numpy(inside)                  # x alone: from_numpy would zero the flags
    boundary.push_out()                             # all three (and the inactive padding) inside now
    pushed, moves = boundary.leak_counts()
    assert pushed == 3 and moves == [5]
    boundary.reset_leak_counts()
    assert boundary.leak_counts() == (0, [0])


def test_rotation_pose_and_velocity():
    motion = PrescribedMotion(config.Scene.model_validate({
        "name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
        "fluid": {"particles": [{"position": [9, 9, 9]}]},
        "solids": [{"name": "paddle", "shape": "sphere", "center": [1, 0, 0], "radius": 0.1,
                    "motion": {"type": "rotate", "axis": [0, 0, 1], "angular_velocity": np.pi / 2,
                               "center": [0, 0, 0]}}]}).solids[0].motion)
    R_, c = motion.pose(1.0)                      # quarter turn about z through the origin
    assert R_ @ np.array([1.0, 0, 0]) + c == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    v, w = motion.velocity(1.0)
    point = np.array([0.0, 1.0, 0.0])
    assert v + np.cross(w, point - c) == pytest.approx([-np.pi / 2, 0.0, 0.0], abs=1e-12)


def test_keyframe_velocity_matches_finite_differences():
    motion = PrescribedMotion(KeyframeMotionConfig.model_validate({
        "type": "keyframes", "keys": [{"time": 0.0}, {"time": 1.0, "translation": [1, 0, 0],
                                                        "rotation_deg": [0, 0, 90]}]}))
    t, eps = 0.4, 1e-6
    v, w = motion.velocity(t)
    point = np.array([0.3, -0.2, 0.1])
    (R0, c0), (R1, c1) = motion.pose(t - eps), motion.pose(t + eps)
    R_, c = motion.pose(t)
    body = R_.T @ (point - c)
    fd = ((R1 @ body + c1) - (R0 @ body + c0)) / (2 * eps)
    assert v + np.cross(w, point - c) == pytest.approx(fd, abs=1e-6)


def test_box_container_is_six_inward_faces():
    tank = solid(particle=(1.0, 0.5, 0.25), name="tank", shape="box", center=[1.0, 0.5, 0.25], half_extents=[1.0, 0.5, 0.25], container=True)
    box = tank.build_shape()
    faces = box_tank_faces(box)
    assert len(faces) == 6 and all(isinstance(f, shapes.Plane) for f in faces)
    inside = np.array([[0.3, 0.2, 0.1], [1.9, 0.9, 0.2]])
    # every face is a wall with the fluid on the inside; the nearest one is the box's own SDF
    assert np.min([f.phi(inside) for f in faces], axis=0) == pytest.approx(box.phi(inside))
    # Tube Maps' pieces: the tank's six faces; a box obstacle is one piece
    obstacle = solid(name="crate", shape="box", center=[3, 3, 3], half_extents=[0.1, 0.1, 0.1])
    boundary = TubeMapsBoundary(FluidParticles(1, R), SolidSet([tank, obstacle], H), H)
    assert boundary.num_pieces == 7 and boundary.has_junctions
    assert list(boundary.piece_solid.to_numpy()) == [0] * 6 + [1]


def test_box_tank_edges_and_corners_take_the_junction_correction():
    """Near an edge of a box tank: both faces' plane values minus C(a, b, 90 degrees); at a corner the
    three faces minus the three edges' C plus the corner term D (boundary/junction_correction.py)."""
    from taichi_tube.boundary.junction_correction import corner_correction_np, pair_correction_np
    tank = solid(particle=(0.5, 0.5, 0.5), name="tank", shape="box", center=[0.5, 0.5, 0.5],
                 half_extents=[0.5, 0.5, 0.5], container=True)
    particles = FluidParticles(6, R)
    solids = SolidSet([tank], H)
    boundary = TubeMapsBoundary(particles, solids, H)
    a = np.array([0.25, 0.4, 0.6, 0.3, 0.2, 0.3]) * H                   # distance to the x = 0 face
    b = np.array([0.25, 0.3, 0.2, 2.0, 0.3, 0.25]) * H                  # to the y = 0 face (4th: no edge)
    z = np.array([6.0, 6.0, 6.0, 6.0, 0.35, 0.3]) * H                   # to the z = 0 face (last two: corners)
    particles.from_numpy(np.stack([a, b, z], axis=1))
    boundary.update()
    right = np.full(6, np.pi / 2)
    pairs = [pair_correction_np(p, q, right, H) for p, q in ((a, b), (a, z), (b, z))]
    d = corner_correction_np(a, b, z, H)
    planes = [tube.rho_b_and_derivative(x, 0, 0, H) for x in (a, b, z)]
    expected = sum(p[0] for p in planes) - sum(c[0] for c in pairs) + d[0]
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    assert out["rho_b"] == pytest.approx(expected, abs=1e-9)
    slopes = [planes[0][1] - pairs[0][1] - pairs[1][1] + d[1],          # inward normals: +x, +y, +z
              planes[1][1] - pairs[0][2] - pairs[2][1] + d[2],
              planes[2][1] - pairs[1][2] - pairs[2][2] + d[3]]
    for axis in range(3):
        assert out["grad_rho_b"][:, axis] == pytest.approx(slopes[axis], abs=1e-7)
    assert pairs[0][0][3] == 0.0 and np.all(d[0][:4] == 0.0) and np.all(d[0][4:] > 0.0)


def test_every_configurable_method_is_built_by_the_factory():
    from typing import get_args

    from taichi_tube.boundary.factory import METHODS
    assert set(get_args(config.schema.BoundaryConfig.model_fields["method"].annotation)) == set(METHODS)


def test_box_mesh_tank_is_represented_like_the_analytic_box_tank():
    """A container mesh that is a right-angled convex polyhedron (here a procedural box mesh) gets
    the analytic tank's pieces: its faces as half-spaces with the junction corrections between them,
    so its rho_B equals the analytic tank's at faces, edges and corners; a hexagonal tank does not
    (the corner table holds for perpendicular faces only) and stays one mesh piece."""
    center, half = np.array([0.3, 0.2, 0.25]), np.array([0.3, 0.2, 0.25])
    analytic = solid(particle=tuple(center), name="tank", shape="box", center=center.tolist(),
                     half_extents=half.tolist(), container=True)
    mesh = solid(particle=tuple(center), name="tank", shape="mesh", container=True, cache=False,
                 procedural={"kind": "box", "extents": (2 * half).tolist()}, translation=center.tolist())
    points = np.array([[0.3, 0.2, 0.25 - 0.25 + 0.3 * H],              # near the z = 0 face
                       [0.3 * H, 0.25 * H, 0.2],                        # near an edge
                       [0.2 * H, 0.3 * H, 0.35 * H],                    # near a corner
                       [0.6 - 0.25 * H, 0.4 - 0.4 * H, 0.5 - 0.3 * H]])  # the opposite corner
    values = []
    for tank in (analytic, mesh):
        particles = FluidParticles(len(points), R)
        particles.from_numpy(points)
        boundary = TubeMapsBoundary(particles, SolidSet([tank], H), H)
        assert boundary.num_pieces == 6
        boundary.update()
        values.append(particles.to_numpy(["rho_b", "grad_rho_b"]))
    assert values[0]["rho_b"].min() > 0.1                               # every point sees the walls
    assert values[1]["rho_b"] == pytest.approx(values[0]["rho_b"], abs=1e-10)
    assert values[1]["grad_rho_b"] == pytest.approx(values[0]["grad_rho_b"], abs=1e-8)
    from taichi_tube.boundary.tank_faces import right_angled_tank_faces
    from taichi_tube.io.meshes import procedural_mesh
    assert right_angled_tank_faces(*procedural_mesh("cylinder", radius=0.3, height=0.5, sections=6)) is None


def test_cube_mesh_obstacle_matches_the_analytic_box_at_faces_edges_and_corners():
    """A procedural cube mesh as an obstacle (fluid outside) goes through the mesh query: its 12 edges
    are sharp (90 degrees), so points whose closest point is on an edge or corner get the planar
    order at the exact distance, and points over a face the face's distance with H = K = 0, as the
    analytic box gives them. rho_B and its gradient agree within 1e-2 (the issue's bound) everywhere
    within reach, face, edge and corner regions, the edge regions at several angles around the edge."""
    center, half = np.array([0.5, 0.5, 0.5]), np.array([0.1, 0.1, 0.1])
    analytic = solid(name="crate", shape="box", center=center.tolist(), half_extents=half.tolist())
    mesh = solid(name="crate", shape="mesh", cache=False, procedural={"kind": "box", "extents": (2 * half).tolist()},
                 translation=center.tolist())
    d = np.array([0.05, 0.3, 0.6, 0.9]) * H                  # distances to the surface, all within reach
    face = [center + [0.3 * half[0], -0.2 * half[1], half[2] + s] for s in d]
    angles = np.radians([10.0, 45.0, 80.0])                  # around the edge x = y = +half, along z
    edge = [center + [half[0] + s * np.cos(a), half[1] + s * np.sin(a), 0.4 * half[2]] for s in d for a in angles]
    corner = [center + half + s * np.array([0.6, 0.5, 0.62]) / np.linalg.norm([0.6, 0.5, 0.62]) for s in d]
    points = np.array(face + edge + corner)
    values = []
    for body in (analytic, mesh):
        particles = FluidParticles(len(points), R)
        particles.from_numpy(points)
        boundary = TubeMapsBoundary(particles, SolidSet([body], H), H)
        boundary.update()
        values.append(particles.to_numpy(["rho_b", "grad_rho_b"]))
    rho_analytic = values[0]["rho_b"]
    assert rho_analytic.min() > 1e-5 and rho_analytic.max() > 0.3     # the points see the walls
    assert values[1]["rho_b"] == pytest.approx(rho_analytic, abs=1e-10)
    assert values[1]["grad_rho_b"] * H == pytest.approx(values[0]["grad_rho_b"] * H, abs=1e-10)
