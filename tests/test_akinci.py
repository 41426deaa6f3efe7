"""Boundary particles (boundary/akinci.py, geometry/surface_sampling.py): sampling, pseudo-volumes, the
flat-wall density against Eq. 8, rigid and deforming carriers, and a scene's third law and tightness.

Akinci's rho_B near a flat wall is not Eq. 8: with samples of area density n on the plane and
V_b = 1 / (n A0(0)) (A0(z) the kernel integrated over a plane at distance z, reference/ground_truth.py:
slice_moment), its continuum limit is rho_B(d) = A0(d + delta) / A0(0) (d from the surface, the samples delta below
it: boundary.wall_offset), while Eq. 8 integrates gamma W over the solid (shifted by delta, as Tube Maps'
wall). The difference A0(d + delta) / A0(0) - Eq8(d + delta) is the error the method has by construction (up to 0.26
here); the tolerance against Eq. 8 is that difference plus the sampling's own noise, measured here
against the continuum limit (0.045 near the wall with Poisson-disk samples at spacing r, 4.5 % of rho_B).

Wrong models these tests were run against (the code patched, then restored), each failing the tests
named: trimesh's remove_close for the greedy thinning (0.2 points per s^2, gaps 2.8 s): the coverage
and the plane-patch tests; V_b without the W(0) self term: the lattice test (V_b 25 % high) and the
flat-wall test; W with h doubled (x 8, same normalisation): the flat-wall test; analytic samples on the
surface itself (no wall_offset shift): the flat-wall test; boundary positions not transformed by the
pose, or moving without w x (x - c): the rigid test; the cell search's stencil one cell short in x:
the brute-force test; mesh samples left where they were drawn (no barycentric carry), no re-sampling on
stretch, or the mesh offset along the wrong normal: the deforming test; contact points shifted off the line
of action by 0.3 s sideways: the scene's third law (torques); rho_B and its gradient x 0.3 (too soft a
wall): the fluid-at-rest test (particles pushed out of the walls).
"""
import numpy as np
import pytest
import tank_ball
from scipy.spatial import cKDTree

from taichi_tube import config
from taichi_tube.boundary.akinci import AkinciBoundary
from taichi_tube.geometry import shapes
from taichi_tube.geometry.surface_sampling import sample_shape
from taichi_tube.reference import ground_truth as gt
from taichi_tube.solids.solid_set import SolidSet
from taichi_tube.sph.kernel import cubic_w_np
from taichi_tube.sph.particles import FluidParticles

R = 0.0125
H = 4 * R
N = 300
DOMAIN = (np.array([-0.2, -0.2, -0.15]), np.array([0.2, 0.2, 0.15]))
TANK_HALF = np.array([0.15, 0.15, 0.1])
BALL_RADIUS = 0.04
WALL_OFFSET = 0.8
DELTA = WALL_OFFSET * H / 5.0   # the samples' depth below the surface (as Tube Maps' and density maps' wall)
BALL_CENTER = np.array([0.05, 0.05, 0.0])            # more than h from every wall, body frame


def _solid(particle=(0.0, -0.1, 0.0), **kwargs):
    scene = config.Scene.model_validate({"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": list(particle)}]},
                                         "solids": [kwargs]})
    return scene.solids[0]


@pytest.fixture(scope="module")
def tank_and_ball():
    """A box tank and a ball inside it, more than h from its walls (f64)."""
    tank = _solid(name="tank", shape="box", center=[0.0, 0.0, 0.0], half_extents=TANK_HALF.tolist(), container=True)
    ball = _solid(name="ball", shape="sphere", center=BALL_CENTER.tolist(), radius=BALL_RADIUS)
    particles = FluidParticles(N, R)
    solids = SolidSet([tank, ball], H, domain=DOMAIN)
    return particles, solids, AkinciBoundary(particles, solids, H, wall_offset=WALL_OFFSET)


def test_samples_cover_sphere_and_box_at_the_spacing():
    """Every sample on the surface, none closer than s, no surface point farther than 1.3 s from one
    (measured 1.17-1.22 s): a jammed Poisson-disk set, 0.6 points per s^2 (random sequential adsorption
    jams at 0.70; no set with gaps below g has fewer than 1 / (pi g^2); none with spacing s more than
    the hexagonal 2 / (sqrt 3 s^2))."""
    s = R
    for shape in (shapes.Sphere([0.0, 0.0, 0.0], 0.1), shapes.Box([0.0, 0.0, 0.0], TANK_HALF, container=True)):
        points = sample_shape(shape, s)
        vertices, faces = shape.surface_mesh()
        area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                             vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1).sum()
        if isinstance(shape, shapes.Sphere):
            area = 4.0 * np.pi * 0.1 ** 2
        assert np.abs(shape.phi(points)).max() < 1e-12
        tree = cKDTree(points)
        assert tree.query(points, k=2)[0][:, 1].min() > (1.0 - 1e-3) * s      # projection onto a sphere: 1e-4
        probes = shape.query(np.random.default_rng(3).normal(size=(100_000, 3)) * 0.2).closest
        assert tree.query(probes)[0].max() < 1.3 * s
        density = len(points) * s * s / area
        assert 1.0 / (np.pi * 1.3 ** 2) < 0.55 < density < 0.70 < 2.0 / np.sqrt(3.0)


def test_unbounded_plane_is_sampled_inside_the_domain_only():
    plane = shapes.Plane([0.0, 0.01, 0.0], [0.0, 1.0, 0.0])
    points = sample_shape(plane, R, box=DOMAIN)
    lo, hi = DOMAIN
    assert np.all(points > lo - R) and np.all(points < hi + R) and np.abs(points[:, 1] - 0.01).max() < 1e-12
    assert len(points) * R * R / np.prod((hi - lo + 2 * R)[[0, 2]]) > 0.55      # the whole patch, covered
    floor = _solid(particle=(0.0, 0.1, 0.0), name="floor", shape="plane", point=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="boundary.method: akinci.*'floor'"):
        AkinciBoundary(FluidParticles(4, R), SolidSet([floor], H), H)


def test_pseudo_volume_of_a_regular_plane_lattice():
    """V_b on a square lattice (spacing r) laid on a plane: 1 / sum_k W(|x_b - x_k|) over the lattice,
    k = b included, brute force in numpy; inside the patch it is the infinite lattice's value."""
    floor = _solid(particle=(0.0, 0.1, 0.0), name="floor", shape="plane", point=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0])
    particles = FluidParticles(4, R)
    solids = SolidSet([floor], H, domain=DOMAIN)
    boundary = AkinciBoundary(particles, solids, H)
    axis = np.arange(-8, 9) * R
    u, w = np.meshgrid(axis, axis, indexing="ij")
    lattice = np.stack([u.ravel(), np.zeros(u.size), w.ravel()], axis=1)
    boundary.replace_samples(0, {"body": lattice, "tri": np.full(len(lattice), -1), "bary": np.zeros_like(lattice)})
    boundary.update()
    volume = boundary.volume.to_numpy()[:len(lattice)]
    distances = np.linalg.norm(lattice[:, None] - lattice[None], axis=-1)
    expected = 1.0 / cubic_w_np(distances, H).sum(axis=1)
    assert volume == pytest.approx(expected, rel=1e-12)
    offsets = np.arange(-4, 5) * R
    du, dw = np.meshgrid(offsets, offsets, indexing="ij")
    infinite = 1.0 / cubic_w_np(np.hypot(du, dw), H).sum()
    middle = np.abs(lattice).max(axis=1) <= 4 * R
    assert volume[middle] == pytest.approx(infinite, rel=1e-12)


def test_flat_wall_density_against_eq8(tank_and_ball, rng):
    """rho_B and its gradient above the tank's floor, far from its other walls and the ball: within the
    sampling noise of the continuum limit A0(d) / A0(0), and so within that limit's own distance to Eq. 8
    plus the noise of Eq. 8's value (module docstring)."""
    particles, solids, boundary = tank_and_ball
    d = np.linspace(0.0, 1.05, N) * H
    x = np.stack([rng.uniform(-0.08, -0.03, N), -TANK_HALF[1] + d, rng.uniform(-0.03, 0.03, N)], axis=1)
    particles.from_numpy(x)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    limit = gt.slice_moment(d + DELTA, H) / gt.slice_moment(0.0, H)
    noise = np.abs(out["rho_b"] - limit).max()
    assert noise < 0.06           # measured 0.045 within 0.2 h of the wall, 0.036 at 0.2-0.4 h, 0.008 beyond 0.6 h
    eq8 = gt.rho_b_plane(d + DELTA, H)                                     # the wall shifted by delta
    assert np.all(np.abs(out["rho_b"] - eq8) <= np.abs(limit - eq8) + noise)
    assert np.abs(limit - eq8).max() > 4 * noise                           # Akinci is not Eq. 8 (0.26)
    slope = (gt.slice_moment(d + DELTA + 1e-7, H) - gt.slice_moment(d + DELTA - 1e-7, H)) / (2e-7 * gt.slice_moment(0.0, H))
    assert np.abs(out["grad_rho_b"][:, 1] - slope).max() < 0.15 * np.abs(slope).max()
    assert np.abs(out["grad_rho_b"][:, [0, 2]]).max() < 0.15 * np.abs(slope).max()
    count = boundary.contact_count.to_numpy()[:N]
    near = d + DELTA < 0.95 * H
    assert np.all(count[near] == 1) and np.all(boundary.contact_solid.to_numpy()[:N, 0][near] == 0)


def test_per_particle_sums_match_brute_force(tank_and_ball, rng):
    """rho_B, grad rho_B and v_b . grad rho_B from the boundary grid's cell search (NeighborGrid.for_all_near)
    are the sums over every boundary particle, in numpy, for particles anywhere in the domain and beyond it
    (cells clamped at its edges)."""
    from taichi_tube.sph.kernel import cubic_grad_w_np
    particles, solids, boundary = tank_and_ball
    solids.set_pose(1, np.eye(3), np.zeros(3), np.array([0.2, -0.1, 0.3]), np.array([1.0, 0.0, 2.0]))
    lo, hi = DOMAIN
    x = rng.uniform(lo - 0.3 * H, hi + 0.3 * H, size=(N, 3))
    x[: N // 2, 1] = rng.uniform(-TANK_HALF[1] - 0.3 * H, -TANK_HALF[1] + H, N // 2)    # half near the floor
    particles.from_numpy(x)
    boundary.update()
    n = boundary.count[None]
    xb, vb, volume = boundary.b_x.to_numpy()[:n], boundary.b_v.to_numpy()[:n], boundary.volume.to_numpy()[:n]
    d = x[:, None] - xb[None]
    w = volume * cubic_w_np(np.linalg.norm(d, axis=-1), H)
    g = volume[None, :, None] * cubic_grad_w_np(d, H)
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    assert (w.sum(axis=1) > 0).sum() > N // 3
    assert out["rho_b"] == pytest.approx(w.sum(axis=1), rel=1e-12, abs=1e-14)
    assert out["grad_rho_b"] == pytest.approx(g.sum(axis=1), rel=1e-12, abs=1e-10)
    assert boundary.vb_dot_grad.to_numpy()[:N] == pytest.approx(np.einsum("bd,nbd->n", vb, g), rel=1e-12, abs=1e-10)
    solids.set_pose(1, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _ball_share(boundary):
    """Per particle, the ball's contact share of rho_B (0 without one)."""
    solid = boundary.contact_solid.to_numpy()[:N]
    on_ball = (np.arange(solid.shape[1]) < boundary.contact_count.to_numpy()[:N, None]) & (solid == 1)
    return np.where(on_ball, boundary.contact_rho.to_numpy()[:N], 0.0).sum(axis=1)


def test_moving_ball_particles_follow_its_pose(tank_and_ball, rng):
    """The ball's particles are its body-frame samples under the pose, moving with v + w x (x - c); its
    share of rho_B around it is the same seen from its body frame (no tank particle within h of its
    own, before or after: V_b unchanged); V_b is recomputed only when a pose changes."""
    particles, solids, boundary = tank_and_ball
    count = boundary.counts()
    ball = slice(count[0], count[0] + count[1])
    body = boundary.b_body.to_numpy()[ball]
    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    around = BALL_CENTER + (BALL_RADIUS + rng.uniform(0.0, 0.7, N) * H)[:, None] * directions   # reach: h - delta - gaps
    particles.from_numpy(around)
    boundary.update()
    at_rest = _ball_share(boundary)
    assert np.all(at_rest > 0)

    Rot, v, w = _rotation([1.0, 2.0, 0.5], 0.7), np.array([0.3, 0.0, -0.2]), np.array([0.0, 1.5, 0.0])
    c = np.array([-0.05, -0.03, 0.0]) - Rot @ BALL_CENTER       # the ball's centre moves there
    solids.set_pose(1, Rot, c, v, w)
    refreshes = boundary.refreshes
    particles.from_numpy(around @ Rot.T + c)
    boundary.update()
    boundary.update()
    assert boundary.refreshes == refreshes + 1                   # the pose changed once
    x, vel = boundary.b_x.to_numpy()[ball], boundary.b_v.to_numpy()[ball]
    assert x == pytest.approx(body @ Rot.T + c, abs=1e-14)
    assert vel == pytest.approx(v + np.cross(w, x - c), abs=1e-14)
    assert _ball_share(boundary) == pytest.approx(at_rest, rel=1e-9)
    solids.set_pose(1, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))


def test_deforming_mesh_particles_follow_vertices_and_resample():
    """A pulsating icosphere: after each geometry refresh its particles sit where their barycentrics put
    them on the new triangles (delta below, along the triangle's outward normal), with the interpolated
    vertex velocity; once a triangle's area has grown by
    more than stretch_ratio they are drawn again, about as many more as the area grew."""
    from taichi_tube.solids.deforming_meshes import DeformingMeshes
    ball = _solid(name="ball", shape="mesh", procedural={"kind": "icosphere", "radius": 0.05, "subdivisions": 2},
                  deformation=[{"type": "pulsate", "amplitude": 0.3, "law": {"type": "sine", "frequency": 1.0}}])
    particles = FluidParticles(4, R)
    solids = SolidSet([ball], H, end_time=1.0)
    boundary = AkinciBoundary(particles, solids, H, sample_spacing=0.5, stretch_ratio=1.4, wall_offset=WALL_OFFSET)
    deforming = DeformingMeshes(solids, on_refresh=boundary.solid_refreshed)
    first = boundary.counts()[0]
    faces = solids.meshes.faces(0)

    def check():
        boundary.update()
        n = boundary.counts()[0]
        tri, bary = boundary.b_tri.to_numpy()[:n], boundary.b_bary.to_numpy()[:n]
        corners = solids.meshes.vertices(0)[faces[tri]]
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        expected = np.einsum("nk,nkd->nd", bary, corners) - DELTA * normal / np.linalg.norm(normal, axis=1)[:, None]
        assert boundary.b_x.to_numpy()[:n] == pytest.approx(expected, abs=1e-14)
        speeds = solids.meshes.vertex_velocities(0)[faces[tri]]
        assert boundary.b_v.to_numpy()[:n] == pytest.approx(np.einsum("nk,nkd->nd", bary, speeds), abs=1e-14)
        return n

    assert check() == first                        # at rest
    deforming.advance(solids, 1.0 / 12.0)          # scale 1 + 0.3 sin(pi / 6) = 1.15: area x 1.32
    assert boundary.resamples == [0] and check() == first
    deforming.advance(solids, 0.25)                # scale 1.3: area x 1.69 > 1.4
    assert boundary.resamples == [1]
    assert check() == pytest.approx(1.69 * first, rel=0.05)


REST_STEPS = 60


@pytest.fixture(scope="module")
def scene_sim(tmp_path_factory):
    return tank_ball.simulation(tmp_path_factory.mktemp("akinci"), "{method: akinci}")


def test_scene_with_akinci_keeps_the_third_law(scene_sim):
    """boundary.method akinci in a scene: each step the forces and torques on the tank and the ball are
    minus the boundary's on the fluid, to round-off."""
    sim = scene_sim
    assert isinstance(sim.parts.boundary, AkinciBoundary)
    loaded = tank_ball.assert_third_law(sim)
    assert loaded.all(), "a solid without load"


def test_fluid_at_rest_in_the_tank_stays_inside(scene_sim):
    """The block settles under gravity in the tank around the ball: no particle crosses a wall (the
    push-out never had to act, none ends inside a solid), and the boundary holds the fluid up."""
    sim = scene_sim
    for _ in range(REST_STEPS):
        sim.step()
    summary = sim.summary()
    assert sim.parts.boundary.count_inside() == 0
    assert sim.parts.boundary.leak_counts()[0] == 0, summary
    force, _ = sim.solid_forces()
    assert force[0, 1] < 0                        # the fluid's weight on the tank's floor


def test_akinci_keys_belong_to_akinci():
    base = {"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
            "fluid": {"particles": [{"position": [0.0, 0.0, 0.0]}]}}
    assert config.Scene.model_validate({**base, "boundary": {"method": "akinci", "sample_spacing": 1.5}})
    with pytest.raises(Exception, match="sample_spacing.*akinci"):
        config.Scene.model_validate({**base, "boundary": {"method": "tube_maps", "sample_spacing": 1.5}})
