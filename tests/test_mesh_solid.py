"""Mesh solids (one MeshSet for all meshes) behind the boundary interface: distance to the smooth surface,
curvature at the closest point, grid-cached Tube Map values, containers, several meshes in shared fields
(each answers as it would alone; refreshing one leaves the others untouched), grid mode in the boundary,
rigid motion in the body frame, the disk cache, and a mesh scene end to end."""

import numpy as np
import pytest
import taichi as ti

from taichi_tube import config
from taichi_tube.boundary import tube
from taichi_tube.io.meshes import procedural_mesh
from taichi_tube.reference import ground_truth as gt
from taichi_tube.solids.mesh_set import MeshSet, MeshSpec

H = 0.1                                     # h / R = 0.1 on the unit sphere
D = np.linspace(0.0, 1.0, 11) * H
ORDER2 = tube.tube_func(2, 5.0, 1.0)


def directions(n=6, seed=3):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@ti.kernel
def _probe(meshes: ti.template(), m: ti.i32, x: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in range(x.shape[0]):
        p = ti.Vector([x[i, 0], x[i, 1], x[i, 2]])
        phi, normal, closest, Hc, Kc, sharp, tri, bary = meshes.query(m, p)
        value, _ = ORDER2(phi, Hc, Kc, meshes.h)
        found, cached, grad = meshes.cached_value(m, p)
        phi_s, normal_s = meshes.sample(m, p)
        row = [value, cached, phi, Hc, Kc, ti.cast(tri, ti.f64), ti.cast(found, ti.f64), phi_s]
        for k in ti.static(range(len(row))):
            out[i, k] = row[k]
        for d in ti.static(range(3)):
            out[i, 8 + d] = normal[d]
            out[i, 11 + d] = closest[d]
            out[i, 14 + d] = bary[d]
            out[i, 17 + d] = grad[d]
            out[i, 20 + d] = normal_s[d]


def probe(meshes, m, points):
    """Everything the MeshSet answers for mesh m at points: a dict of arrays; tri in mesh m's numbering."""
    out = np.zeros((len(points), 23))
    _probe(meshes, m, np.ascontiguousarray(points, dtype=np.float64), out)
    tri = out[:, 5].astype(np.int64)
    return dict(rho=out[:, 0], cached=out[:, 1], phi=out[:, 2], H=out[:, 3], K=out[:, 4],
                tri=np.where(tri >= 0, tri - meshes.layout.face_begin[m], -1), found=out[:, 6], sample_phi=out[:, 7],
                normal=out[:, 8:11], closest=out[:, 11:14], bary=out[:, 14:17], grad=out[:, 17:20],
                sample_normal=out[:, 20:23])


@pytest.fixture(scope="module")
def spheres():
    """Mesh 0: the unit icosphere (subdivision 4) with grid values; mesh 1: the same as a container."""
    vertices, faces = procedural_mesh("icosphere", radius=1.0, subdivisions=4)
    meshes = MeshSet([MeshSpec("ball", vertices, faces, boundary_values="grid"),
                      MeshSpec("bowl", vertices, faces, container=True)], H, evaluate=ORDER2)
    for m in range(meshes.num_meshes):
        meshes.refresh(m)
    return meshes


def test_interface_and_reach(spheres):
    assert spheres.num_meshes == 2 and spheres.names == ["ball", "bowl"]
    assert spheres.grid_values == [True, False] and spheres.has_grid_values
    assert spheres.reach == pytest.approx(1.2 * H) and spheres.refreshes == [1, 1]
    assert all(f"mesh '{n}': 5120 triangles" in line and "built" in line for n, line in zip(spheres.names, spheres.log))
    ball = procedural_mesh("icosphere", radius=1.0, subdivisions=1)
    other = MeshSet([MeshSpec("ball", *ball), MeshSpec("cached", *ball, boundary_values="grid")], H, factor=2.0,
                    evaluate=ORDER2)
    assert other.reach == pytest.approx(1.5 * H)          # rho_B vanishes beyond h (1 + 1/factor)
    # band = reach + margin + spacing; the margin is a spacing where Hermite cells read grid values
    assert other.bands == pytest.approx([1.5 * H + 0.5 * H, 1.5 * H + 2 * 0.5 * H])


def test_per_particle_band_without_margin_answers_as_with_one(spheres):
    """The per-particle default band (no margin) gives every point within the reach of rho_B the same
    closest triangle, distance, curvature and value as a band one spacing wider."""
    vertices, faces = procedural_mesh("icosphere", radius=1.0, subdivisions=4)
    meshes = MeshSet([MeshSpec(name, vertices, faces, margin=margin, cache=False)
                      for name, margin in (("default", None), ("wider", 0.5 * H))], H, evaluate=ORDER2)
    assert meshes.bands[1] - meshes.bands[0] == pytest.approx(0.5 * H)
    for m in range(2):
        meshes.refresh(m)
    rng = np.random.default_rng(5)
    d = rng.uniform(-0.3, 1.0, 400) * meshes.reach                 # both sides of the surface, up to the reach
    points = directions(400, seed=8) * (1.0 + d)[:, None]
    a, b = probe(meshes, 0, points), probe(meshes, 1, points)
    assert np.all(a["tri"] >= 0)
    # the same closest point (its triangle may differ where two tie: a point closest to a shared edge)
    assert np.max(np.abs(a["closest"] - b["closest"])) < 1e-12
    assert np.mean(a["tri"] == b["tri"]) > 0.9
    for key in ("phi", "H", "K", "rho"):
        assert np.max(np.abs(a[key] - b[key])) < 1e-10, key
    assert meshes.sdf.band_list(0).size < 0.85 * meshes.sdf.band_list(1).size   # the point: fewer band nodes


def test_smooth_distance_matches_the_true_sphere(spheres):
    points = np.concatenate([directions() * (1.0 + d) for d in D])
    d_true = np.repeat(D, len(directions()))
    exact = gt.rho_b_sphere(d_true, 1.0, H)
    out = probe(spheres, 0, points)
    spheres.smooth[0] = 0
    flat = probe(spheres, 0, points)
    spheres.smooth[0] = 1
    # The facets of subdivision 4 sit up to 1.1e-3 R inside the sphere; the correction removes most of it.
    assert np.max(np.abs(flat["phi"] - d_true)) > 5e-4
    assert np.max(np.abs(out["phi"] - d_true)) < 1e-4
    assert np.max(np.abs(out["H"] - 1.0)) < 0.01 and np.max(np.abs(out["K"] - 1.0)) < 0.02
    assert np.max(np.abs(out["rho"] - exact)) < 2e-3
    assert np.max(np.abs(flat["rho"] - exact)) > 5 * np.max(np.abs(out["rho"] - exact))
    # the cheap sample: the flat mesh's distance, trilinear (O(spacing^2 / R))
    assert np.max(np.abs(out["sample_phi"] - flat["phi"])) < (0.5 * H) ** 2
    radial = points / np.linalg.norm(points, axis=1, keepdims=True)
    assert np.max(np.linalg.norm(out["sample_normal"] - radial, axis=1)) < 0.05


def test_grid_cached_values_equal_the_closed_form_at_nodes(spheres):
    grid = spheres.sdf.grids[0]
    phi_nodes = spheres.sdf.node_fields(0)["phi"]
    idx = np.argwhere((phi_nodes > 0.05 * H) & (phi_nodes < 0.9 * H))[:40]
    nodes = grid.lower + grid.spacing * idx
    out = probe(spheres, 0, nodes + 1e-12)
    assert np.all(out["found"] == 1)
    assert np.max(np.abs(out["cached"] - out["rho"])) < 1e-9
    # between nodes: cubic Hermite of a steep profile on cells of h / 2 (tools/mesh_accuracy.py reports it)
    points = np.concatenate([directions() * (1.0 + d) for d in D])
    out = probe(spheres, 0, points)
    assert np.max(np.abs(out["cached"] - out["rho"])) < 0.03
    # deep inside (far nodes, phi = -far): the value per particle mode gives there, not 0
    inside = probe(spheres, 0, np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]]))
    assert np.all(inside["rho"] > 1.0)
    np.testing.assert_allclose(inside["cached"], inside["rho"], rtol=1e-9)
    # a per-particle mesh has no cache
    assert np.all(probe(spheres, 1, points * 0.95)["found"] == 0)


def test_grid_cached_gradient_is_the_derivative_of_the_cached_value(spheres):
    x0 = directions(4) * (1.0 + 0.37 * H)
    step = 1e-6
    shifts = np.concatenate([np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)])
    out = probe(spheres, 0, (x0[None, :, :] + shifts[:, None, :]).reshape(-1, 3))
    rho = out["cached"].reshape(7, len(x0))
    grad = out["grad"].reshape(7, len(x0), 3)[0]
    fd = (rho[1:4] - rho[4:7]).T / (2 * step)
    assert np.max(np.abs(fd - grad)) < 1e-5 * np.max(np.abs(grad))


def test_container_mesh_sees_the_sphere_from_inside(spheres):
    points = np.concatenate([directions() * (1.0 - d) for d in D])
    d_true = np.repeat(D, len(directions()))
    out = probe(spheres, 1, points)
    assert np.max(np.abs(out["phi"] - d_true)) < 1e-4
    assert np.allclose(out["H"], -1.0, atol=0.01) and np.allclose(out["K"], 1.0, atol=0.02)
    assert np.max(np.abs(out["rho"] - gt.rho_b_sphere(d_true, 1.0, H, container=True))) < 2e-3
    np.testing.assert_allclose(np.einsum("ij,ij->i", out["normal"], points), -np.linalg.norm(points, axis=1),
                               atol=1e-2)


# ----------------------------------------------------------------------------- several meshes, one set

def three_specs():
    """Three meshes of different sizes, grids and modes (a small icosphere with grid values, a large
    torus, a capsule container at a finer spacing), placed apart."""
    ico_v, ico_f = procedural_mesh("icosphere", radius=0.3, subdivisions=2)
    tor_v, tor_f = procedural_mesh("torus", major_radius=0.8, minor_radius=0.25, sections=(48, 24))
    cap_v, cap_f = procedural_mesh("capsule", radius=0.4, height=0.5, count=(16, 16))
    return [MeshSpec("ico", ico_v + [2.0, 0.0, 0.0], ico_f, boundary_values="grid"),
            MeshSpec("torus", tor_v, tor_f, spacing=0.06),
            MeshSpec("capsule", cap_v - [0.0, 0.0, 3.0], cap_f, spacing=0.04, container=True)]


def near_surface(spec, rng, count=300, reach=1.3 * H):
    """Points within reach of the mesh's vertices, both sides."""
    v = np.asarray(spec.vertices)
    pick = rng.integers(0, len(v), count)
    return v[pick] + rng.uniform(-reach, reach, (count, 3)) / np.sqrt(3)


@pytest.fixture(scope="module")
def three():
    meshes = MeshSet(three_specs(), H, evaluate=ORDER2)
    for m in range(meshes.num_meshes):
        meshes.refresh(m)
    return meshes


def test_meshes_in_one_set_answer_as_each_alone(three, rng):
    assert three.layout.face_count(0) < three.layout.face_count(2) < three.layout.face_count(1)
    assert len({g.shape for g in three.sdf.grids}) == 3
    for m, spec in enumerate(three_specs()):
        alone = MeshSet([spec], H, evaluate=ORDER2)
        alone.refresh(0)
        points = near_surface(spec, rng)
        together, single = probe(three, m, points), probe(alone, 0, points)
        assert np.count_nonzero(single["tri"] >= 0) > 0.9 * len(points)
        # the same arithmetic on the same data: equal to the last bit, ties (closest points on shared
        # edges or vertices, symmetric nodes) broken alike
        for name in ("tri", "found", "phi", "H", "K", "normal", "closest", "bary", "sample_phi", "sample_normal",
                     "cached", "grad"):
            np.testing.assert_array_equal(together[name], single[name], err_msg=f"mesh {m}: {name}")
        for name, values in alone.sdf.node_fields(0).items():
            np.testing.assert_array_equal(three.sdf.node_fields(m)[name], values, err_msg=f"mesh {m}: node {name}")


def test_refreshing_one_mesh_leaves_the_others_untouched(three, rng):
    def snapshot(m):
        out = dict(three.sdf.node_fields(m))
        out.update(zip(("H", "K", "normal"), three.curvature.to_numpy(m)))
        rows = slice(three.value_begin[m], three.value_begin[m + 1])
        out.update(rho=three.node_rho.to_numpy()[rows], grad=three.node_grad.to_numpy()[rows])
        return out

    spec = three.specs[1]
    before = [snapshot(m) for m in range(3)]
    refreshes = list(three.refreshes)
    points = near_surface(spec, rng, 100)
    try:
        three.set_vertices(1, 1.05 * spec.vertices)       # the torus grows by 5%, inside its grid
        three.refresh(1)
        after = [snapshot(m) for m in range(3)]
        moved = probe(three, 1, points)
    finally:
        three.set_vertices(1, spec.vertices)
        three.refresh(1)
    assert three.refreshes == [refreshes[0], refreshes[1] + 2, refreshes[2]]
    for m in (0, 2):
        for name, values in before[m].items():
            np.testing.assert_array_equal(after[m][name], values, err_msg=f"mesh {m}: {name}")
    assert not np.array_equal(after[1]["phi"], before[1]["phi"])
    # the refreshed torus is the grown one: its distance matches a fresh set built from the grown mesh
    grown = MeshSpec("torus", 1.05 * spec.vertices, spec.faces, spacing=spec.spacing)
    fresh = MeshSet([grown], H)
    fresh.refresh(0)
    np.testing.assert_allclose(moved["phi"], probe(fresh, 0, points)["phi"], rtol=0, atol=1e-12)


def test_surface_velocity_interpolates_vertex_velocities(three):
    spec = three.specs[0]
    v = np.asarray(spec.vertices)
    velocities = np.column_stack([v[:, 0], 2 * v[:, 1], np.zeros(len(v))])   # linear in x: exact on faces
    three.set_vertex_velocities(0, velocities)
    x = ti.Vector.field(3, ti.f64, 3)
    out = ti.Vector.field(3, ti.f64, 3)
    x.from_numpy(np.array([[2.0, 0.0, 0.35], [2.0, 0.33, 0.0], [9.0, 9.0, 9.0]]))

    @ti.kernel
    def run():
        for i in x:
            _, _, closest, _, _, _, tri, bary = three.query(0, x[i])
            out[i] = three.surface_velocity(tri, bary) - ti.Vector([closest[0], 2 * closest[1], 0.0]) * (tri >= 0)

    try:
        run()
    finally:
        three.set_vertex_velocities(0, np.zeros_like(v))
    np.testing.assert_allclose(out.to_numpy(), 0.0, atol=1e-12)


def test_bad_specs_raise():
    v, f = procedural_mesh("icosphere", radius=1.0, subdivisions=1)
    with pytest.raises(ValueError, match="boundary_values"):
        MeshSet([MeshSpec("a", v, f, boundary_values="nodes")], H)
    with pytest.raises(ValueError, match="evaluate"):
        MeshSet([MeshSpec("a", v, f, boundary_values="grid")], H)
    with pytest.raises(ValueError, match=r"not closed.*1 = 'open'"):
        MeshSet([MeshSpec("a", v, f), MeshSpec("open", v, f[1:])], H)


# ----------------------------------------------------------------------------- sharp features

def box_distance(x, half):
    """Signed distance to an axis-aligned box centred at 0 (> 0 outside): numpy."""
    q = np.abs(x) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def test_box_mesh_container_is_flat_with_sharp_edges_and_corners(rng):
    """A procedural box mesh as a tank: its faces are flat (distance to the face, H = K = 0; the
    smooth-distance correction and the quadric fit at its 8 averaged corner normals gave phi = 0.34
    where the truth is 0.05, with H = -2.6, K = 6.75), and points whose closest point is on an edge or
    a corner are sharp, at the exact distance."""
    half = np.array([0.5, 0.4, 0.3])
    v, f = procedural_mesh("box", extents=list(2 * half))
    box = MeshSet([MeshSpec("tank", v, f, container=True, boundary_values="grid")], H, evaluate=ORDER2)
    box.refresh(0)
    assert box.sharp_edges == [12] and "12 sharp edges" in box.log[0]
    inside = rng.uniform(-half + 0.01, half - 0.01, (400, 3))
    inside = inside[box_distance(inside, half) > -1.1 * H]                 # within reach of a wall
    out = probe(box, 0, inside)
    np.testing.assert_allclose(out["phi"], -box_distance(inside, half), rtol=0, atol=1e-12)
    assert np.all(out["H"] == 0.0) and np.all(out["K"] == 0.0)
    # the normal points into the tank, along the nearest face's axis
    axis = np.argmax(np.abs(inside) - half, axis=1)
    rows = np.arange(len(inside))
    np.testing.assert_allclose(out["normal"][rows, axis], -np.sign(inside[rows, axis]), atol=1e-12)
    expected, _ = tube.rho_b_and_derivative(out["phi"], 0.0, 0.0, H, curvature_threshold=1.0)
    np.testing.assert_allclose(out["rho"], expected, rtol=0, atol=1e-9)
    # cached values: Hermite-accurate where one face is nearest by two cells or more; near the bisector of
    # a concave edge the nearest face's value has a kink that cells of h/2 smear (up to ~0.26 here), as
    # the mesh answers for its nearest face only (a tank of planar patches wants the analytic box's
    # faces-plus-edge-correction treatment: geometry/mesh_features.py, convex_polyhedron_planes)
    gaps = np.sort(half - np.abs(inside), axis=1)
    one_face = gaps[:, 1] - gaps[:, 0] > 2 * box.spacings[0]
    assert one_face.sum() > 50
    assert np.max(np.abs(out["cached"] - expected)[one_face]) < 0.03
    # outside the tank (in the solid) near an edge and a corner: the closest point is the feature itself
    x = np.array([[0.55, 0.45, 0.0], [0.52, 0.42, 0.32], [0.55, 0.0, 0.0]])
    out = probe(box, 0, x)
    np.testing.assert_allclose(out["phi"], -box_distance(x, half), rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["closest"], [[0.5, 0.4, 0.0], [0.5, 0.4, 0.3], [0.5, 0.0, 0.0]], atol=1e-12)
    sharp = ti.field(ti.i32, len(x))
    points = ti.Vector.field(3, ti.f64, len(x))
    points.from_numpy(x)

    @ti.kernel
    def flags():
        for i in points:
            _, _, _, _, _, s, _, _ = box.query(0, points[i])
            sharp[i] = s

    flags()
    np.testing.assert_array_equal(sharp.to_numpy(), [1, 1, 0])


# ----------------------------------------------------------------------------- scenes

def mesh_scene(tmp_path, motion=None, extra=""):
    text = f"""
simulation: {{particle_radius: 0.025, end_time: 0.1, precision: f64}}
fluid:
  blocks: [{{min: [-0.4, 0.3, -0.2], max: [0.4, 0.6, 0.2]}}]
solids:
  - name: tank
    shape: box
    center: [0.0, 0.3, 0.0]
    half_extents: [0.5, 0.4, 0.3]
    container: true
  - name: ball
    shape: mesh
    procedural: {{kind: icosphere, radius: 0.15, subdivisions: 3}}
    translation: [0.0, 0.0, 0.0]
{motion or ""}
{extra}
output: {{fps: 200}}
"""
    path = tmp_path / "mesh_scene.yaml"
    path.write_text(text)
    return path


def test_moving_mesh_is_queried_in_its_body_frame_and_cached_on_disk(tmp_path):
    from taichi_tube.solids.animated import PrescribedMotions
    from taichi_tube.solids.solid_set import SolidSet
    motion = "    motion: {type: translate, velocity: [0.5, 0.0, 0.0]}"
    scene = config.load_scene(mesh_scene(tmp_path, motion))
    cache = tmp_path / "cache"
    solids = SolidSet(scene.solids, 4 * 0.025, mesh_cache_dir=cache)
    assert "built" in solids.mesh_log[0] and len(list(cache.glob("*.npz"))) == 1
    again = SolidSet(scene.solids, 4 * 0.025, mesh_cache_dir=cache)
    assert "loaded from the disk cache" in again.mesh_log[0]
    for name, values in solids.meshes.sdf.node_fields(0).items():
        np.testing.assert_array_equal(again.meshes.sdf.node_fields(0)[name], values)
    np.testing.assert_array_equal(again.meshes.curvature.H.to_numpy(), solids.meshes.curvature.H.to_numpy())
    t = 0.4
    PrescribedMotions(scene.solids).advance(again, t)
    x = np.array([[0.2 + 0.17, 0.0, 0.0], [0.2, 0.18, 0.0]])      # the ball's centre moved to x = 0.2
    field = ti.Vector.field(3, ti.f64, 2)
    out = ti.Vector.field(5, ti.f64, 2)
    field.from_numpy(x)

    @ti.kernel
    def run():
        for i in field:
            s = again.query(1, field[i])                       # solid 1: the ball
            out[i] = ti.Vector([s.phi, s.normal[0], s.normal[1], s.H, s.velocity[0]])

    run()
    o = out.to_numpy()
    assert o[:, 0] == pytest.approx([0.02, 0.03], abs=2e-4)           # distance to the radius-0.15 sphere
    assert o[0, 1] == pytest.approx(1.0, abs=1e-2) and o[1, 2] == pytest.approx(1.0, abs=1e-2)
    assert o[:, 3] == pytest.approx(1 / 0.15, rel=0.05)
    assert o[:, 4] == pytest.approx(0.5)


def test_unwritable_mesh_cache_builds_without_it(tmp_path):
    """A cache folder that cannot be made (an unwritable HOME: here under a file): built, said so, no error."""
    from taichi_tube.solids.solid_set import SolidSet
    scene = config.load_scene(mesh_scene(tmp_path))
    (tmp_path / "home").write_text("a file, not a folder")
    solids = SolidSet(scene.solids, 4 * 0.025, mesh_cache_dir=tmp_path / "home" / "cache")
    assert "built, not kept in the disk cache (cannot write" in solids.mesh_log[0]
    assert solids.meshes.sdf.node_fields(0)["phi"].size > 0


def test_grid_mode_in_the_boundary_matches_per_particle_values():
    """Two equal moving balls, one per particle and one with grid values (no closest-triangle search),
    seen by the same particles relative to each: rho_B, its gradient, the closest point, the owner and
    v_b . grad rho_B agree to the grid's interpolation error."""
    from taichi_tube.boundary.tube_maps import TubeMapsBoundary
    from taichi_tube.solids.animated import PrescribedMotions
    from taichi_tube.solids.solid_set import SolidSet
    from taichi_tube.sph.particles import FluidParticles
    r, h, radius = 0.025, 0.1, 0.15
    ball = dict(shape="mesh", procedural={"kind": "icosphere", "radius": radius, "subdivisions": 4}, cache=False,
                motion={"type": "translate", "velocity": [0.5, 0.0, 0.0]})
    scene = config.Scene.model_validate({
        "name": "t", "simulation": {"particle_radius": r, "end_time": 1.0},
        "fluid": {"particles": [{"position": [9.0, 9.0, 9.0]}]},
        "solids": [dict(ball, name="direct", translation=[-0.5, 0.0, 0.0]),
                   dict(ball, name="cached", translation=[0.5, 0.0, 0.0], boundary_values="grid")]})
    solids = SolidSet(scene.solids, h, evaluate=tube.tube_func(2, 5.0, 1.0))
    PrescribedMotions(scene.solids).advance(solids, 0.0)
    assert solids.has_grid_values and solids.meshes.grid_values == [False, True]
    count = 200
    rng = np.random.default_rng(5)           # its own: the session's generator's state depends on test order
    offsets = directions(count, seed=5) * (radius + rng.uniform(0.0, 1.1 * h, (count, 1)))
    particles = FluidParticles(2 * count, r)
    particles.from_numpy(np.concatenate([offsets - [0.5, 0.0, 0.0], offsets + [0.5, 0.0, 0.0]]))
    boundary = TubeMapsBoundary(particles, solids, h, order=2, curvature_threshold=1.0)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    direct, cached = slice(0, count), slice(count, 2 * count)
    rho, grad = out["rho_b"], out["grad_rho_b"]
    assert np.max(rho[direct]) > 0.5
    assert np.max(np.abs(rho[cached] - rho[direct])) < 0.03
    scale = np.max(np.linalg.norm(grad[direct], axis=1))
    assert np.max(np.linalg.norm(grad[cached] - grad[direct], axis=1)) < 0.15 * scale
    contacts = boundary.contact_count.to_numpy()[:2 * count]
    owner = np.where(contacts > 0, boundary.contact_solid.to_numpy()[:2 * count, 0], -1)
    closest = boundary.contact_point.to_numpy()[:2 * count, 0]      # x - phi n, on the surface
    # the owner wherever rho_B exceeds twice the interpolation error (< 0.025 here; the interpolant may
    # dip below 0 near the reach, and a particle then has no owner)
    clear = rho[direct] > 0.05
    assert clear.sum() > 50                   # 103 of these 200 by the closed form (rho_B > 0.05 out to d ~ 0.5 h)
    assert np.all(owner[direct][clear] == 0) and np.all(owner[cached][clear] == 1)
    # the grid's contact point x - phi n (trilinear phi, blended normals) vs the exact one: O(spacing^2 / R)
    np.testing.assert_allclose(closest[cached][clear] - [1.0, 0.0, 0.0], closest[direct][clear], atol=5e-3)
    vb = boundary.vb_dot_grad.to_numpy()[:2 * count]
    np.testing.assert_allclose(vb, 0.5 * grad[:, 0], rtol=1e-9, atol=1e-12)
