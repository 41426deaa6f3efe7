"""Density maps (boundary/density_maps.py) against the accurate integral of Eq. 8
(taichi_tube.reference.ground_truth): near a moving sphere, in a box tank's corner, in a small scene.

Tolerances come from the map's spacing dx: cubic Hermite interpolation along the normal of the exact
profile rho_B(d) (computed here from the ground truth, nodes every dx) errs by E_1D(dx); the n^3
quadrature at the nodes adds its own error, measured here against the ground truth at the map's nodes.

Wrong models these tests were run against (a copy of the tree, patched): gamma clamped at 1 inside the
solid fails the sphere and corner tests; rho_B x1.3 fails the sphere, corner and deforming-mesh tests;
contacts at x - phi n (the query's normal) instead of on the gradient's line fails the sphere test's
line-of-action check and the scene's third law for torques (3e-5 against a round-off bound of 7e-13).
"""
import numpy as np
import pytest
import tank_ball

from taichi_tube import config
from taichi_tube.boundary.density_maps import DensityMapsBoundary
from taichi_tube.boundary.planar import PlanarBoundary
from taichi_tube.reference import ground_truth as gt
from taichi_tube.reference.wall_density import eq8_phi
from taichi_tube.geometry import shapes
from taichi_tube.solids.solid_set import SolidSet
from taichi_tube.sph.particles import FluidParticles

R = 0.0125
H = 4 * R
N = 400
NODES = 16                      # quadrature nodes per axis (SPlisHSPlasH: 50; small here: build time)
WALL_OFFSET = 0.8
DELTA = WALL_OFFSET * H / 5.0   # the ramp's shift into the solid (boundary/tube.py), as Tube Maps
BALL_RADIUS = 0.25              # h/R = 0.2
BALL_CENTER = np.array([1.0, 0.0, 0.0])                  # body frame
TANK_CENTER, TANK_HALF = np.array([0.0, 0.0, 0.0]), np.array([0.15, 0.12, 0.1])


def _solid(particle=(0.0, 0.0, 0.0), **kwargs):
    scene = config.Scene.model_validate({"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": list(particle)}]},
                                         "solids": [kwargs]})
    return scene.solids[0]


@pytest.fixture(scope="module")
def maps():
    """A sphere obstacle and a box tank, far apart, in one density-maps boundary (f64)."""
    ball = _solid(name="ball", shape="sphere", center=BALL_CENTER.tolist(), radius=BALL_RADIUS)
    tank = _solid(name="tank", shape="box", center=TANK_CENTER.tolist(), half_extents=TANK_HALF.tolist(),
                  container=True)
    particles = FluidParticles(N, R)
    solids = SolidSet([ball, tank], H)
    boundary = DensityMapsBoundary(particles, solids, H, quadrature_nodes=NODES, wall_offset=WALL_OFFSET)
    return particles, solids, boundary


def _sphere_truth(d):
    """Eq. 8 for the sphere shrunk by delta, at distance d from the real surface."""
    return gt.rho_b_sphere(d + DELTA, BALL_RADIUS - DELTA, H)


def _slope(f, d, eps=1e-6):
    return (f(d + eps) - f(d - eps)) / (2.0 * eps)


def _hermite_1d_error(f, dx, lo, hi):
    """Largest error (value, derivative) of cubic Hermite interpolation of f (and its slope) with nodes
    every dx, over every shift of the nodes: what the map's per-axis cubic can do at this spacing."""
    u = np.linspace(0.0, 1.0, 41)
    worst = np.zeros(2)
    for shift in np.linspace(0.0, 1.0, 8, endpoint=False):
        a = np.arange(lo, hi, dx) + shift * dx
        b = a + dx
        fa, fb, ga, gb = f(a), f(b), _slope(f, a) * dx, _slope(f, b) * dx
        U = u[None, :]
        x = a[:, None] + U * dx
        p = ((2 * U**3 - 3 * U**2 + 1) * fa[:, None] + (-2 * U**3 + 3 * U**2) * fb[:, None]
             + (U**3 - 2 * U**2 + U) * ga[:, None] + (U**3 - U**2) * gb[:, None])
        dp = ((6 * U**2 - 6 * U) * fa[:, None] + (-6 * U**2 + 6 * U) * fb[:, None]
              + (3 * U**2 - 4 * U + 1) * ga[:, None] + (3 * U**2 - 2 * U) * gb[:, None]) / dx
        exact = f(x.ravel()).reshape(x.shape)
        slope = _slope(f, x.ravel()).reshape(x.shape)
        worst = np.maximum(worst, [np.abs(p - exact).max(), np.abs(dp - slope).max()])
    return worst


def _node_errors(boundary, o, distance, truth):
    """Largest |map node - truth| (value, gradient along the normal) over solid o's band nodes;
    ``distance(x)`` -> (d, unit normal, mask of the nodes where ``truth(d)`` is Eq. 8)."""
    shape = boundary.shapes[o]
    lo = boundary.map_lower.to_numpy()[o]
    first = int(boundary.node_begin[o])
    index = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    x = lo + boundary.spacing * index
    d, normal, valid = distance(x)
    band = (d > -boundary.band_inside) & (d < boundary.reach) & valid
    rows = first + np.flatnonzero(band)
    value = boundary.node_rho.to_numpy()[rows]
    grad = boundary.node_grad.to_numpy()[rows]
    return (np.abs(value - truth(d[band])).max(),
            np.abs(grad - _slope(truth, d[band])[:, None] * normal[band]).max())


def _ball_distance(x):
    r = x - BALL_CENTER
    norm = np.linalg.norm(r, axis=1)
    return norm - BALL_RADIUS, r / norm[:, None], np.ones(len(x), dtype=bool)


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_sphere_values_and_gradients_match_eq8_in_the_moving_body_frame(maps, rng, monkeypatch):
    particles, solids, boundary = maps
    node_value, node_grad = _node_errors(boundary, 0, _ball_distance, _sphere_truth)
    assert node_value < 0.012 and node_grad < 0.6       # the n = 16 quadrature alone (n = 32: 1.4e-3, 0.06)
    interp_value, interp_grad = _hermite_1d_error(_sphere_truth, boundary.spacing, -0.5 * H, 1.3 * H)
    tol_value = 1.25 * (interp_value + node_value)      # measured: 0.0104 (E_1D 0.0113, nodes 0.0094)
    tol_grad = 1.25 * (interp_grad + node_grad)         # measured: 1.32 of |grad| <= 70 (E_1D 1.39, nodes 0.43)

    # the ball rotated and moving: queried in its body frame, map never rebuilt
    Rot, c = _rotation([1.0, 2.0, 0.5], 0.7), np.array([0.1, -0.2, 0.3])
    v, w = np.array([0.3, 0.0, -0.2]), np.array([0.0, 1.5, 0.0])
    solids.set_pose(0, Rot, c, v, w)
    center = Rot @ BALL_CENTER + c
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(-0.15, 1.1, N) * H                  # slightly inside (down to -0.15 h) and outside
    particles.from_numpy(center + (BALL_RADIUS + d)[:, None] * directions)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    exact = _sphere_truth(d)
    slope = _slope(_sphere_truth, d)
    assert np.max(np.abs(out["rho_b"] - exact)) < tol_value
    assert np.max(np.linalg.norm(out["grad_rho_b"] - slope[:, None] * directions, axis=1)) < tol_grad
    # a wrong model misses by far more: 30 % off, or gamma clamped at 1 inside the solid
    assert tol_value < 0.1 * np.max(exact)
    monkeypatch.setattr(gt, "gamma", lambda s, h, factor=5.0: np.minimum(
        np.where(np.asarray(s) < h / factor, 1.0 - factor * np.asarray(s) / h, 0.0), 1.0))
    clamped = _sphere_truth(d)
    assert np.max(np.abs(out["rho_b"] - clamped)) > 3.0 * tol_value

    # one contact per particle within reach, on the ball, on the line of action through x
    count = boundary.contact_count.to_numpy()[:N]
    near = d < 0.9 * H                                  # within the reach h (1 + 1/5) - delta = 1.04 h
    assert (count <= 1).all() and (count[near] == 1).all() and (boundary.contact_solid.to_numpy()[:N, 0][near] == 0).all()
    grad = out["grad_rho_b"][near]
    points = boundary.contact_point.to_numpy()[:N, 0][near]
    arm = points - particles.to_numpy(["x"])["x"][near]
    assert np.max(np.linalg.norm(np.cross(arm, grad), axis=1) / np.linalg.norm(grad, axis=1)) < 1e-12
    assert np.linalg.norm(arm, axis=1) == pytest.approx(np.abs(d[near]), abs=1e-10)   # |x - point| = |phi|
    # v_b . grad rho_B with the surface velocity at the closest point
    closest = center + BALL_RADIUS * directions[near]
    velocity = v + np.cross(w, closest - c)
    vb = boundary.vb_dot_grad.to_numpy()[:N][near]
    assert vb == pytest.approx(np.einsum("ij,ij->i", velocity, grad), rel=1e-9, abs=1e-9)


def _tank_distance(x):
    """Distance to the tank's walls (fluid inside), the nearest wall's inward normal, and the nodes that
    see that wall alone (the others beyond the reach: the plane's profile)."""
    tank = shapes.Box(TANK_CENTER, TANK_HALF, container=True)
    q = tank.query(x)
    walls = np.sort(np.concatenate([x - (TANK_CENTER - TANK_HALF), (TANK_CENTER + TANK_HALF) - x], axis=1), axis=1)
    return q.phi, q.normal, walls[:, 1] > 1.1 * H


def test_box_tank_corner_counts_each_wall_once(maps, rng):
    """In the tank's corner the map, built from the box's own SDF, matches Eq. 8 (Monte Carlo): no
    summed-faces over-count, which the six-face sum without Tube Maps' junction correction would have."""
    particles, solids, boundary = maps
    solids.set_pose(0, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))
    corner = TANK_CENTER - TANK_HALF
    depth = np.array([[0.1, 0.1, 0.1], [0.3, 0.2, 0.5], [0.6, 0.4, 0.2], [0.2, 0.9, 0.3], [0.1, 0.15, 1.5]]) * H
    x = corner + depth
    particles.from_numpy(x)
    boundary.update()
    value = particles.to_numpy(["rho_b"])["rho_b"][:len(x)]
    tank = shapes.Box(TANK_CENTER, TANK_HALF, container=True)
    truth, stderr = np.empty(len(x)), np.empty(len(x))
    for k, point in enumerate(x):
        truth[k], stderr[k] = gt.rho_b_monte_carlo(eq8_phi([tank], DELTA), point, H, 400_000, rng)
    plane = lambda d: gt.rho_b_plane(d + DELTA, H)
    node_value, _ = _node_errors(boundary, 1, _tank_distance, plane)        # face nodes: the plane profile
    interp_value, _ = _hermite_1d_error(plane, boundary.spacing, -0.5 * H, 1.3 * H)
    # as the sphere's, plus the Monte Carlo noise: 0.038 (measured errors 0.0006-0.014; Phi + delta for the
    # box instead of the shrunk box's distance, wrong beyond the tank's corner: 0.048 at the corner point)
    tol = 1.25 * (interp_value + node_value) + 4.0 * stderr
    assert np.all(np.abs(value - truth) < tol), (value, truth, tol)
    face_sum = plane(depth.ravel()).reshape(depth.shape).sum(axis=1)
    assert np.abs(face_sum[0] - truth[0]) > 5.0 * tol[0]     # the over-count the map does not have (0.26)


def test_planar_is_tube_maps_order_zero(maps, rng):
    """boundary.method planar: the flat-wall value at each particle's distance, whatever the curvature."""
    particles, solids, _ = maps
    ball = SolidSet([solids.configs[0]], H)              # the ball alone (Tube Maps sees tank faces as half-spaces)
    planar = PlanarBoundary(particles, ball, H, wall_offset=WALL_OFFSET)
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(0.0, 1.1, N) * H
    particles.from_numpy(BALL_CENTER + (BALL_RADIUS + d)[:, None] * directions)
    planar.update()
    assert particles.to_numpy(["rho_b"])["rho_b"] == pytest.approx(gt.rho_b_plane(d + DELTA, H), abs=1e-10)


def test_unbounded_solids_are_refused_naming_the_key():
    floor = _solid(name="floor", shape="plane", point=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="boundary.method.*'floor'.*unbounded"):
        DensityMapsBoundary(FluidParticles(4, R), SolidSet([floor], H), H, quadrature_nodes=2)


def test_scene_with_density_maps_keeps_the_third_law(tmp_path):
    """boundary.method density_maps selected in a scene: each step the forces and torques on the
    tank and the ball are minus the boundary's on the fluid (each contact acts on the line of action
    through its particle), to round-off."""
    sim = tank_ball.simulation(tmp_path, "{method: density_maps, quadrature_nodes: 8}")
    assert isinstance(sim.parts.boundary, DensityMapsBoundary) and sim.parts.boundary.quadrature.n == 8
    assert tank_ball.assert_third_law(sim).all(), "a solid without load"
    assert sim.parts.boundary.builds == [1, 1]          # rigid solids: the maps are never rebuilt


def test_deforming_mesh_map_follows_each_refresh(rng):
    """A pulsating icosphere mesh: after the geometry phase (DeformingMeshes, which calls the
    boundary's solid_refreshed) the map is that of the sphere at its new radius, from the mesh's SDF
    grid. Tolerance: the sphere's as above plus |d rho_B / d d| times the facets' sagitta l^2 / (8 R)
    (the flat mesh lies inside the sphere it samples by at most that)."""
    from taichi_tube.solids.deforming_meshes import DeformingMeshes
    radius, center = 0.25, np.array([0.0, 0.0, 0.0])
    ball = _solid(particle=(9.0, 9.0, 9.0), name="ball", shape="mesh", procedural={"kind": "icosphere", "radius": radius, "subdivisions": 4},
                  deformation=[{"type": "pulsate", "amplitude": 0.2, "law": {"type": "sine", "frequency": 1.0}}])
    particles = FluidParticles(N, R)
    solids = SolidSet([ball], H, end_time=1.0)
    boundary = DensityMapsBoundary(particles, solids, H, quadrature_nodes=NODES, wall_offset=WALL_OFFSET)
    DeformingMeshes(solids, on_refresh=boundary.solid_refreshed).advance(solids, 0.25)   # scale 1 + 0.2 sin(pi/2)
    assert boundary.builds == [2]
    grown = 1.2 * radius
    truth = lambda d: gt.rho_b_sphere(d + DELTA, grown - DELTA, H)
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(0.0, 1.0, N) * H
    particles.from_numpy(center + (grown + d)[:, None] * directions)
    boundary.update()
    value = particles.to_numpy(["rho_b"])["rho_b"]
    edge = np.linalg.norm(np.diff(solids.meshes.vertices(0)[solids.meshes.faces(0)[:, :2]], axis=1), axis=-1).max()
    interp_value, _ = _hermite_1d_error(truth, boundary.spacing, -0.5 * H, 1.3 * H)
    tol = 1.25 * (interp_value + 0.012) + np.abs(_slope(truth, d)).max() * edge ** 2 / (8 * grown)
    assert np.max(np.abs(value - truth(d))) < tol
    stale = gt.rho_b_sphere(d + grown - radius + DELTA, radius - DELTA, H)          # the map before the refresh
    assert np.max(np.abs(value - stale)) > 3 * tol
