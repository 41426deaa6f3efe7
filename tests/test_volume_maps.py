"""Volume maps (boundary/volume_maps.py, Bender et al. 2019 as SPlisHSPlasH implements it) against
values computed here independently: the exact V_B of a sphere (a 1D integral over spherical shells),
a numpy twin of SPlisHSPlasH's n^3 box rule, the boundary point rule x_b = x - max(Phi + r/2, 2r) n,
Newton's third law in a tank + ball scene, and a fluid at rest in a box tank.

Wrong models these tests were run against (boundary/volume_maps.py patched, the file run, then restored):
- V_B without the 0.8 scale: fails the node, boundary-point and tank-corner tests;
- g without its W(Phi)/W(0) ramp (1 inside, 0 outside): fails those three and the rest test;
- x_b at Phi + r (no max(., 2r)): fails the boundary-point, corner and rest tests;
- x_b at Phi + r/2 without the 2r floor: fails the boundary-point and corner tests;
- grad rho_B as the full derivative V_B grad W + W grad V_B: fails the boundary-point and third-law tests;
- grad V_B at the nodes with the wrong sign (the Hermite map then misinterpolates): fails the node,
  boundary-point and corner tests;
- the normal flipped (x_b on the fluid side): fails the boundary-point and rest tests.
"""
import math

import numpy as np
import pytest
import tank_ball
from scipy import integrate

from taichi_tube import config
from taichi_tube.boundary.volume_maps import VolumeMapsBoundary
from taichi_tube.geometry import shapes
from taichi_tube.solids.solid_set import SolidSet
from taichi_tube.sph.kernel import cubic_grad_w_np, cubic_w_np
from taichi_tube.sph.particles import FluidParticles

R = 0.0125
H = 4 * R
N = 300
NODES = 16                      # quadrature nodes per axis (SPlisHSPlasH's: 16)
SCALE = 0.8                     # not the default (1): the scale must be applied
WALL_OFFSET = 0.8
DELTA = WALL_OFFSET * H / 5.0   # the model's shift into the solid (as the other methods)
BALL_RADIUS = 0.25
BALL_CENTER = np.array([1.0, 0.0, 0.0])                  # body frame
TANK_CENTER, TANK_HALF = np.array([0.0, 0.0, 0.0]), np.array([0.15, 0.12, 0.1])
V0 = SCALE * 4.0 / 3.0 * math.pi * H ** 3                # V_B deep inside a solid
# The n = 16 box rule's own error (the ball's indicator integrated on a box): up to 2.5 % of V0 on a plane
# (numpy, against the 1D integral; n = 30: 1.1 %); measured here 2.6 % at the ball's nodes, 1.9 % interpolated
RULE_ERROR = 0.035


def _solid(particle=(0.0, 0.0, 0.0), **kwargs):
    scene = config.Scene.model_validate({"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": list(particle)}]},
                                         "solids": [kwargs]})
    return scene.solids[0]


@pytest.fixture(scope="module")
def maps():
    """A sphere obstacle and a box tank, far apart, in one volume-maps boundary (f64)."""
    ball = _solid(name="ball", shape="sphere", center=BALL_CENTER.tolist(), radius=BALL_RADIUS)
    tank = _solid(name="tank", shape="box", center=TANK_CENTER.tolist(), half_extents=TANK_HALF.tolist(),
                  container=True)
    particles = FluidParticles(N, R)
    solids = SolidSet([ball, tank], H)
    boundary = VolumeMapsBoundary(particles, solids, H, quadrature_nodes=NODES, scale=SCALE, wall_offset=WALL_OFFSET)
    return particles, solids, boundary


def _fill(phi):
    """g(Phi) = 1 in the solid, W(Phi) / W(0) over the first h outside (numpy)."""
    phi = np.asarray(phi, dtype=np.float64)
    return np.where(phi <= 0.0, 1.0, cubic_w_np(np.clip(phi, 0.0, None), H) / cubic_w_np(0.0, H))


def _sphere_volume(d, radius=BALL_RADIUS - DELTA):
    """Exact V_B at distance d from a solid sphere: scale * int g(rho - radius) A(rho) d rho over the shells
    rho about the sphere's centre, A the area of the shell inside the ball B(x, h)."""
    def one(d):
        D = radius + d
        def area(rho):
            c = np.clip((D * D + rho * rho - H * H) / (2.0 * D * rho), -1.0, 1.0)
            return 2.0 * math.pi * rho * rho * (1.0 - c)
        lo, hi = max(D - H, 0.0), D + H
        cuts = sorted({p for p in (radius, radius + H, H - D) if lo < p < hi})
        return SCALE * integrate.quad(lambda rho: _fill(rho - radius) * area(rho), lo, hi, points=cuts or None,
                                      limit=200, epsabs=1e-16, epsrel=1e-11)[0]
    return np.vectorize(one)(d)


def _box_rule(phi_fn, x, n):
    """SPlisHSPlasH's V_B at points x (m, 3): n^3 Gauss-Legendre nodes on [-h, h]^3, those outside the ball
    dropped (numpy twin, written from its SimulatorBase::initVolumeMap)."""
    t, w = np.polynomial.legendre.leggauss(n)
    offsets = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3) * H
    weights = np.einsum("i,j,k->ijk", w, w, w).ravel()
    keep = np.einsum("ij,ij->i", offsets, offsets) <= H * H
    offsets, weights = offsets[keep], weights[keep]
    return np.array([SCALE * H ** 3 * np.sum(weights * _fill(phi_fn(p + offsets))) for p in np.atleast_2d(x)])


def _ball_phi(x):
    return np.linalg.norm(x - BALL_CENTER, axis=-1) - (BALL_RADIUS - DELTA)


def _slope(f, d, eps=1e-6):
    return (f(d + eps) - f(d - eps)) / (2.0 * eps)


def _band_nodes(boundary, o, distance):
    shape = boundary.shapes[o]
    lo = boundary.map_lower.to_numpy()[o]
    index = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    x = lo + boundary.spacing * index
    d = distance(x)
    band = (d > -boundary.band_inside) & (d < boundary.reach)
    return x[band], d[band], int(boundary.node_begin[o]) + np.flatnonzero(band)


def test_node_volumes_are_the_box_rule_near_the_exact_integral(maps, rng):
    """At the ball's band nodes: V_B is SPlisHSPlasH's box rule (numpy twin, to round-off), within the rule's
    own error of the exact sphere integral; grad V_B (the ball's surface integral) is the exact profile's
    slope along the normal."""
    _, _, boundary = maps
    x, d, rows = _band_nodes(boundary, 0, lambda x: np.linalg.norm(x - BALL_CENTER, axis=1) - BALL_RADIUS)
    pick = rng.choice(len(x), 60, replace=False)
    x, d, rows = x[pick], d[pick], rows[pick]
    value = boundary.node_volume.to_numpy()[rows]
    grad = boundary.node_grad.to_numpy()[rows]
    assert value == pytest.approx(_box_rule(_ball_phi, x, NODES), rel=1e-10, abs=1e-12 * V0)
    exact = _sphere_volume(d + DELTA)
    assert np.abs(value - exact).max() < RULE_ERROR * V0
    normal = (x - BALL_CENTER) / np.linalg.norm(x - BALL_CENTER, axis=1)[:, None]
    slope = _slope(_sphere_volume, d + DELTA)
    assert np.abs(grad - slope[:, None] * normal).max() < 1e-3 * V0 / H


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_boundary_point_rule_on_a_moving_ball(maps, rng):
    """Per particle near the rotated, moving ball: rho_B = V_B W(d_b), grad rho_B = V_B grad W(d_b n) with
    d_b = max(Phi + r/2, 2r) (Phi of the shrunk ball) for 0 < Phi < h, zero otherwise; the contact at
    x_b = x - d_b n; v_b . grad rho_B with the surface velocity; V_B within the node error of the exact one."""
    particles, solids, boundary = maps
    Rot, c = _rotation([1.0, 2.0, 0.5], 0.7), np.array([0.1, -0.2, 0.3])
    v, w = np.array([0.3, 0.0, -0.2]), np.array([0.0, 1.5, 0.0])
    solids.set_pose(0, Rot, c, v, w)
    center = Rot @ BALL_CENTER + c
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(-0.3, 1.2, N) * H                   # from the real surface
    x = center + (BALL_RADIUS + d)[:, None] * directions
    particles.from_numpy(x)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    phi = d + DELTA                                     # the shrunk ball's distance
    d_b = np.maximum(phi + 0.5 * R, 2.0 * R)
    active = (phi > 0.0) & (phi < H) & (d_b < H)
    assert active.sum() > 100 and (~active).sum() > 30
    assert np.all(out["rho_b"][~active] == 0.0) and np.all(out["grad_rho_b"][~active] == 0.0)
    count = boundary.contact_count.to_numpy()[:N]
    assert np.all(count[active] == 1) and np.all(count[~active] == 0)
    volume = out["rho_b"][active] / cubic_w_np(d_b[active], H)      # the V_B the method used
    expected_grad = volume[:, None] * cubic_grad_w_np(d_b[active, None] * directions[active], H)
    assert np.abs(out["grad_rho_b"][active] - expected_grad).max() < 1e-9 * np.abs(expected_grad).max()
    points = boundary.contact_point.to_numpy()[:N, 0][active]
    assert np.abs(points - (x[active] - d_b[active, None] * directions[active])).max() < 1e-10
    assert np.abs(volume - _sphere_volume(phi[active])).max() < RULE_ERROR * V0
    closest = center + BALL_RADIUS * directions[active]
    velocity = v + np.cross(w, closest - c)
    vb = boundary.vb_dot_grad.to_numpy()[:N][active]
    assert vb == pytest.approx(np.einsum("ij,ij->i", velocity, out["grad_rho_b"][active]), rel=1e-9, abs=1e-9)


def test_box_tank_corner_is_counted_once(maps):
    """In the tank's corner V_B comes from the (shrunk) box's own SDF: the fine box rule's value (n = 60,
    numpy), not the sum of the three walls' half-space values."""
    particles, solids, boundary = maps
    corner = TANK_CENTER - TANK_HALF
    depth = np.array([[0.1, 0.1, 0.1], [0.3, 0.2, 0.5], [0.6, 0.4, 0.2], [0.2, 0.7, 0.3], [0.1, 0.15, 0.8]]) * H
    x = corner + depth
    particles.from_numpy(x)
    boundary.update()
    tank = shapes.Box(TANK_CENTER, TANK_HALF + DELTA, container=True)          # shrunk: the fluid's box grows
    phi = tank.phi(x)
    d_b = np.maximum(phi + 0.5 * R, 2.0 * R)
    volume = particles.to_numpy(["rho_b"])["rho_b"][:len(x)] / cubic_w_np(d_b, H)
    truth = _box_rule(tank.phi, x, 60)
    assert np.abs(volume - truth).max() < RULE_ERROR * V0, (volume / V0, truth / V0)
    plane = lambda s: _box_rule(lambda y: y[:, 2] - s, np.zeros((1, 3)), 60)[0]   # a half-space at distance s
    walls = np.array([[plane(s) for s in row] for row in depth + DELTA]).sum(axis=1)
    assert np.abs(walls[0] - truth[0]) > 5.0 * RULE_ERROR * V0           # the over-count a face sum would have


def test_unbounded_solids_are_refused_naming_the_key():
    floor = _solid(name="floor", shape="plane", point=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="boundary.method.*volume_maps.*'floor'.*unbounded"):
        VolumeMapsBoundary(FluidParticles(4, R), SolidSet([floor], H), H, quadrature_nodes=2)


def test_volume_maps_keys_belong_to_it():
    """volume_scale is volume_maps' own key; quadrature_nodes and map_spacing are shared with density_maps;
    quadrature_nodes left out: the method's own default (volume maps 16, density maps 50)."""
    from taichi_tube.config.schema import BoundaryConfig
    with pytest.raises(ValueError, match="volume_scale.*a volume_maps setting"):
        BoundaryConfig.model_validate({"method": "density_maps", "volume_scale": 0.5})
    with pytest.raises(ValueError, match="map_spacing.*a density_maps setting and a volume_maps setting"):
        BoundaryConfig.model_validate({"method": "tube_maps", "map_spacing": 0.01})
    b = BoundaryConfig.model_validate({"method": "volume_maps", "map_spacing": 0.01, "volume_scale": 0.7})
    assert b.quadrature_nodes is None and b.volume_scale == 0.7


REST_STEPS = 100                 # 0.2 s at dt 0.002


@pytest.fixture(scope="module")
def scene_sim(tmp_path_factory):
    return tank_ball.simulation(tmp_path_factory.mktemp("volume_maps"), "{method: volume_maps, quadrature_nodes: 8}")


def test_scene_with_volume_maps_keeps_the_third_law(scene_sim):
    """boundary.method volume_maps selected in a scene: each step the forces and torques on the tank and
    the ball are minus the boundary's on the fluid (each contact at x_b, on the line of action), to round-off."""
    sim = scene_sim
    assert isinstance(sim.parts.boundary, VolumeMapsBoundary) and sim.parts.boundary.n == 8
    assert sim.parts.boundary.scale == 1.0 and sim.parts.boundary.delta == pytest.approx(0.8 * 0.08 / 5)
    loaded = tank_ball.assert_third_law(sim)
    assert loaded.all(), "a solid without load"
    assert sim.parts.boundary.builds == [1, 1]          # rigid solids: the maps are never rebuilt


def test_fluid_at_rest_in_the_tank_stays(scene_sim):
    """The block in the box tank (around the fixed ball) settles and stays: over REST_STEPS no particle gets
    into a wall or the ball (none pushed out), the mean density stays near rho0 and the fluid's centre of
    mass sinks by less than a particle radius (the lattice's settling)."""
    sim = scene_sim
    boundary = sim.parts.boundary
    boundary.reset_leak_counts()
    start = sim.particles.to_numpy(["x"])["x"].mean(axis=0)
    for _ in range(REST_STEPS):
        sim.step()
    out = sim.particles.to_numpy(["x", "rho"])
    assert boundary.count_inside() == 0 and boundary.leak_counts()[0] == 0
    rho = out["rho"] / sim.particles.rho0
    sink = start[1] - out["x"].mean(axis=0)[1]
    # measured: mean 0.969, max 1.19, sink 0.50 r (the tank's edges hold the densest particles: one boundary
    # particle per solid carries the corner's whole V_B along one face's normal)
    assert abs(rho.mean() - 1.0) < 0.05 and rho.max() < 1.5
    assert abs(sink) < sim.particles.particle_radius
