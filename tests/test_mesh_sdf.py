"""MeshSDF against brute force: the exact point-to-mesh distance by plane projection and
edge segments over all triangles (independent of Ericson's region tests), the sign from the
generalised winding number (Van Oosterom & Strackee solid angles).  Meshes: an icosphere, a
rotated box and a torus (module fixture), a rough noisy icosphere, a spiky star and a fanned
tetrahedron (creases and tips where only the angle-weighted pseudo-normals give the right
sign); then the same object after its vertices move.  The icosphere, box and torus share one
MeshSDF (concatenated fields, a grid each with its own spacing and band), as a scene's meshes do."""
import numpy as np
import pytest
import taichi as ti
import trimesh

from taichi_tube.geometry.mesh_layout import MeshLayout, write_rows
from taichi_tube.geometry.mesh_sdf import BAND, FAR_INSIDE, FAR_OUTSIDE, MeshSDF


# ----------------------------------------------------------------------------- references

def chunks(points, tris, pairs=100_000):
    return np.array_split(points, max(1, len(points) * len(tris) // pairs))


def brute_closest(points, tris):
    """Distance from each point to the triangles ``tris`` (F, 3, 3), and the closest point."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dists, closest = [], []
    for x in chunks(points, tris):
        s = np.einsum("pfd,fd->pf", x[:, None] - a[None], n)
        proj = x[:, None] - s[..., None] * n[None]
        inside = np.ones(s.shape, dtype=bool)
        for p0, p1 in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("pfd,fd->pf", np.cross(p1 - p0, proj - p0[None]), n) >= 0
        best_d = np.where(inside, np.abs(s), np.inf)
        best_c = proj
        for p0, p1 in ((a, b), (b, c), (c, a)):
            e = p1 - p0
            t = np.clip(np.einsum("pfd,fd->pf", x[:, None] - p0[None], e) / np.sum(e * e, axis=1), 0.0, 1.0)
            q = p0[None] + t[..., None] * e[None]
            d = np.linalg.norm(x[:, None] - q, axis=2)
            better = d < best_d
            best_d = np.where(better, d, best_d)
            best_c = np.where(better[..., None], q, best_c)
        k = np.argmin(best_d, axis=1)
        rows = np.arange(len(x))
        dists.append(best_d[rows, k])
        closest.append(best_c[rows, k])
    return np.concatenate(dists), np.concatenate(closest)


def winding_number(points, tris):
    """Generalised winding number: 1 inside a closed outward mesh, 0 outside."""
    out = []
    for x in chunks(points, tris):
        a, b, c = (tris[None, :, k] - x[:, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("pfd,pfd->pf", a, np.cross(b, c))
        dot = lambda u, v: np.einsum("pfd,pfd->pf", u, v)  # noqa: E731
        denom = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
        out.append(np.sum(2.0 * np.arctan2(det, denom), axis=1) / (4.0 * np.pi))
    return np.concatenate(out)


def rotation(axis, angle):
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


@ti.kernel
def _closest_feature(sdf: ti.template(), m: ti.i32, x: ti.types.ndarray(), phi: ti.types.ndarray(),
                     normal: ti.types.ndarray(), closest: ti.types.ndarray(), tri: ti.types.ndarray(),
                     bary: ti.types.ndarray()):
    for i in range(x.shape[0]):
        f, n, c, t, b, _ = sdf.closest_feature(m, ti.Vector([x[i, 0], x[i, 1], x[i, 2]]))
        phi[i] = f
        tri[i] = t
        for d in ti.static(range(3)):
            normal[i, d], closest[i, d], bary[i, d] = n[d], c[d], b[d]


@ti.kernel
def _sample(sdf: ti.template(), m: ti.i32, x: ti.types.ndarray(), phi: ti.types.ndarray(),
            normal: ti.types.ndarray(), in_band: ti.types.ndarray()):
    for i in range(x.shape[0]):
        f, n, inb = sdf.sample(m, ti.Vector([x[i, 0], x[i, 1], x[i, 2]]))
        phi[i] = f
        in_band[i] = inb
        for d in ti.static(range(3)):
            normal[i, d] = n[d]


class Mesh:
    """Mesh m of an SDF and its (vertices, faces): ``grid`` its MeshGrid (lower, shape, band, far, ...)."""

    def __init__(self, sdf, m, v, f):
        self.sdf, self.m, self.v, self.f = sdf, m, v, f
        self.grid = sdf.grids[m]

    def set_vertices(self, v):
        self.sdf.layout.set_vertices(self.m, v)

    def build(self):
        self.sdf.build(self.m)

    def __getattr__(self, name):            # lower, upper, shape, spacing, band, far of its grid
        return getattr(self.grid, name)


def sdf_of(meshes):
    """One MeshSDF over ``meshes = [(v, f, spacing, band, padding or None), ...]``, built; a Mesh each."""
    layout = MeshLayout([(len(v), f) for v, f, _, _, _ in meshes])
    grids = []
    for v, f, spacing, band, padding in meshes:
        pad = band + 2 * spacing if padding is None else padding
        grids.append((v.min(axis=0) - pad, v.max(axis=0) + pad, spacing, band))
    sdf = MeshSDF(layout, grids)
    for m, (v, f, _, _, _) in enumerate(meshes):
        layout.set_vertices(m, v)
        sdf.build(m)
    return [Mesh(sdf, m, v, f) for m, (v, f, _, _, _) in enumerate(meshes)]


def single(v, f, spacing, band):
    return sdf_of([(v, f, spacing, band, None)])[0]


def closest_feature(mesh, x):
    out = dict(phi=np.zeros(len(x)), normal=np.zeros((len(x), 3)), closest=np.zeros((len(x), 3)),
               tri=np.zeros(len(x), dtype=np.int32), bary=np.zeros((len(x), 3)))
    _closest_feature(mesh.sdf, mesh.m, x, out["phi"], out["normal"], out["closest"], out["tri"], out["bary"])
    out["tri"] = np.where(out["tri"] >= 0, out["tri"] - mesh.sdf.layout.face_begin[mesh.m], -1)   # local ids
    return out


def sample(mesh, x):
    phi, normal, in_band = np.zeros(len(x)), np.zeros((len(x), 3)), np.zeros(len(x), dtype=np.int32)
    _sample(mesh.sdf, mesh.m, x, phi, normal, in_band)
    return phi, normal, in_band


def nodes(mesh):
    return mesh.grid.nodes()


def node_fields(mesh):
    """Mesh m's node fields flattened to rows, tri in the mesh's own face numbering."""
    return {name: a.reshape(mesh.grid.num_nodes, *a.shape[3:]) for name, a in mesh.sdf.node_fields(mesh.m).items()}


# ----------------------------------------------------------------------------- meshes

def sphere_mesh():
    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)     # 1280 faces
    return m.vertices + np.array([0.01, -0.02, 0.03]), m.faces


def box_mesh():
    m = trimesh.creation.box(extents=(0.8, 0.6, 0.5))               # 12 faces, sharp edges
    return m.vertices @ rotation([1.0, 2.0, -0.5], 0.7).T + np.array([0.02, 0.0, -0.01]), m.faces


def torus_mesh():
    m = trimesh.creation.torus(0.5, 0.2, major_sections=24, minor_sections=12)   # 576 faces
    return m.vertices @ rotation([0.3, 1.0, 0.2], 0.5).T, m.faces


def rough_mesh():
    """A noisy icosphere: sharp creases (up to 93 degrees), saddles and dimples."""
    m = trimesh.creation.icosphere(subdivisions=2)                    # 320 faces
    noise = np.random.default_rng(7).uniform(-1.0, 1.0, (len(m.vertices), 1))
    return m.vertices * (1.0 + 0.15 * noise), m.faces


def star_mesh():
    """An icosphere with its 12 icosahedron vertices pulled out to spikes: acute tips (face
    normals over 90 degrees apart) and sharp concave valleys, where a face normal in place of
    the pseudo-normal gives the wrong sign."""
    m = trimesh.creation.icosphere(subdivisions=1)        # 80 faces; vertices 0-11: the icosahedron
    v = m.vertices.copy()
    v[:12] *= 2.2
    return v @ rotation([0.2, 1.0, 0.4], 0.3).T, m.faces


def tetrahedron_mesh(splits=5):
    """Regular tetrahedron, face normals 109.5 degrees apart: a face normal in place of an
    edge's or a vertex's pseudo-normal gives the wrong sign beside its edges and tips.  Edge
    1-2 is split into ``splits`` + 1 pieces, fanning faces 012 (from vertex 0) and 132: at
    vertex 0, unweighted face normals would then lean to face 012 enough to flip signs."""
    corners = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]) * 0.4
    s = np.linspace(0.0, 1.0, splits + 2)[1:-1, None]
    v = np.concatenate([corners, (1 - s) * corners[1] + s * corners[2]])
    chain = [1, *range(4, 4 + splits), 2]                             # vertex 1 to vertex 2
    f = [[0, 3, 1], [0, 2, 3]]
    f += [[0, chain[i], chain[i + 1]] for i in range(splits + 1)]
    f += [[3, chain[i + 1], chain[i]] for i in range(splits + 1)]
    return v @ rotation([0.3, -0.5, 1.0], 0.4).T + np.array([0.01, 0.02, 0.0]), np.array(f)


MESHES = {"sphere": (sphere_mesh, 0.06, 0.15), "box": (box_mesh, 0.04, 0.08),
          "torus": (torus_mesh, 0.04, 0.1)}   # make, spacing, band


@pytest.fixture(scope="module")
def grids():
    specs = []
    for make, spacing, band in MESHES.values():
        v, f = make()
        specs.append((v, f, spacing, band, band + 3 * spacing))
    return {name: (mesh, mesh.v, mesh.f) for name, mesh in zip(MESHES, sdf_of(specs))}


def check_nodes(grid, v, f, rng, count, count_anywhere=None):
    """``count`` band nodes: phi = +-exact distance, closest point, barycentrics; ``count_anywhere``
    nodes of the whole grid: state and sign, against brute force and the winding number."""
    tris = v[f]
    x, nf = nodes(grid), node_fields(grid)
    band = np.flatnonzero(nf["state"] == BAND)
    pick = rng.choice(band, size=min(count, band.size), replace=False)
    dist, _ = brute_closest(x[pick], tris)
    inside = winding_number(x[pick], tris) > 0.5
    np.testing.assert_allclose(np.abs(nf["phi"][pick]), dist, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(nf["phi"][pick] < 0, inside & (dist > 1e-12))
    # the closest point (not unique at ties) lies at the exact distance, on the triangle named
    np.testing.assert_allclose(np.linalg.norm(x[pick] - nf["closest"][pick], axis=1), dist,
                               rtol=0, atol=1e-10)
    on_tri = np.einsum("pk,pkd->pd", nf["bary"][pick], tris[nf["tri"][pick]])
    np.testing.assert_allclose(on_tri, nf["closest"][pick], rtol=0, atol=1e-12)
    assert np.all(nf["bary"][pick] >= -1e-12) and np.allclose(nf["bary"][pick].sum(axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(nf["normal"][pick], axis=1), 1.0, atol=1e-12)

    anywhere = rng.choice(x.shape[0], size=count_anywhere or count, replace=False)
    dist, _ = brute_closest(x[anywhere], tris)
    inside = winding_number(x[anywhere], tris) > 0.5
    clear = np.abs(dist - grid.band) > 1e-9                           # no node exactly at the band edge
    expected = np.where(dist <= grid.band, BAND, np.where(inside, FAR_INSIDE, FAR_OUTSIDE))
    np.testing.assert_array_equal(nf["state"][anywhere][clear], expected[clear])
    far = nf["state"][anywhere] != BAND
    np.testing.assert_array_equal(nf["phi"][anywhere][far], np.where(inside[far], -grid.far, grid.far))
    assert np.all(nf["tri"][anywhere][far] == -1)


def points_in_band(grid, v, f, rng, count):
    """Random points with |phi| <= band - spacing sqrt(3)/2 (closest_feature's guaranteed range)."""
    reach = grid.band - grid.spacing * np.sqrt(3) / 2
    tris = v[f]
    pick = rng.integers(0, len(f), size=4 * count)
    w = rng.dirichlet(np.ones(3), size=pick.size)
    on_surface = np.einsum("pk,pkd->pd", w, tris[pick])
    x = on_surface + rng.uniform(-reach, reach, size=(pick.size, 3)) / np.sqrt(3)
    dist, closest = brute_closest(x, tris)
    keep = np.flatnonzero(dist <= reach)[:count]
    return x[keep], dist[keep], closest[keep]


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize("name", list(MESHES))
def test_nodes_match_brute_force(grids, rng, name):
    grid, v, f = grids[name]
    check_nodes(grid, v, f, rng, count=600)


def test_rough_mesh_every_band_node(rng):
    """Every band node against brute force: the scatter's prisms (module docstring) miss no
    closest triangle at creases, saddles and dimples."""
    v, f = rough_mesh()
    grid = single(v, f, 0.06, 0.1)
    check_nodes(grid, v, f, rng, count=grid.num_nodes, count_anywhere=3000)


def test_star_band_nodes(rng):
    """Every band node of the star (and a sample of the rest): distance, state and sign."""
    v, f = star_mesh()
    grid = single(v, f, 0.1, 0.2)
    nf = node_fields(grid)
    state = nf["state"]
    pick = np.union1d(np.flatnonzero(state == BAND), rng.choice(state.size, size=5000, replace=False))
    x, phi, state = nodes(grid)[pick], nf["phi"][pick], state[pick]
    dist, _ = brute_closest(x, v[f])
    inside = winding_number(x, v[f]) > 0.5
    clear = np.abs(dist - grid.band) > 1e-9
    np.testing.assert_array_equal((state == BAND)[clear], (dist <= grid.band)[clear])
    np.testing.assert_allclose(np.abs(phi[state == BAND]), dist[state == BAND], rtol=0, atol=1e-10)
    np.testing.assert_array_equal(phi < 0, inside & (dist > 1e-12))


def test_sphere_state_at_every_node(grids):
    """The icosphere is inscribed in its sphere, within the sagitta of its largest face."""
    grid, v, f = grids["sphere"]
    centre = np.array([0.01, -0.02, 0.03])
    tris = v[f] - centre
    sag = 1.0 - np.min(np.linalg.norm(tris.mean(axis=1), axis=1))     # deepest face centre
    r = np.linalg.norm(nodes(grid) - centre, axis=1)
    state = node_fields(grid)["state"]
    assert np.all(state[r < 1.0 - sag - grid.band - 1e-9] == FAR_INSIDE)
    assert np.all(state[r > 1.0 + grid.band + 1e-9] == FAR_OUTSIDE)
    assert np.all(state[np.abs(r - 1.0) < grid.band - sag - 1e-9] == BAND)


@pytest.mark.parametrize("name", ["box", "aligned box", "tetrahedron"])
def test_sharp_mesh_every_node(grids, name):
    """Sharp edges and corners: distance and pseudo-normal sign at every node.  The aligned
    box has its faces on grid planes (nodes on the surface, face normals along the rows)."""
    if name == "box":
        grid, v, f = grids["box"]
    else:
        m = trimesh.creation.box(extents=(0.8, 0.6, 0.5))
        v, f = tetrahedron_mesh() if name == "tetrahedron" else (m.vertices, m.faces)
        grid = single(v, f, 0.05, 0.1)
    x = nodes(grid)
    inside = winding_number(x, v[f]) > 0.5
    nf = node_fields(grid)
    phi, state = nf["phi"], nf["state"]
    dist, _ = brute_closest(x, v[f])
    off = dist > 1e-12                                                # either sign on the surface
    np.testing.assert_array_equal((phi < 0)[off], inside[off])
    np.testing.assert_allclose(np.abs(phi[state == BAND]), dist[state == BAND], rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", list(MESHES))
def test_closest_feature_exact(grids, rng, name):
    grid, v, f = grids[name]
    x, dist, closest = points_in_band(grid, v, f, rng, 400)
    inside = winding_number(x, v[f]) > 0.5
    out = closest_feature(grid, x)
    assert np.all(out["tri"] >= 0)
    np.testing.assert_allclose(np.abs(out["phi"]), dist, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(out["phi"] < 0, inside)
    np.testing.assert_allclose(out["closest"], closest, rtol=0, atol=1e-9)
    on_tri = np.einsum("pk,pkd->pd", out["bary"], v[f][out["tri"]])
    np.testing.assert_allclose(on_tri, out["closest"], rtol=0, atol=1e-12)
    # the normal is the unit gradient of the mesh SDF: x = x* + phi n
    np.testing.assert_allclose(out["closest"] + out["phi"][:, None] * out["normal"], x, rtol=0, atol=1e-9)


def test_closest_feature_outside_band_and_grid(grids):
    grid = grids["sphere"][0]
    x = np.array([[0.0, 0.0, 0.0], [grid.upper[0] + 1.0, 0.0, 0.0]])    # far inside; outside the grid
    out = closest_feature(grid, x)
    np.testing.assert_array_equal(out["tri"], [-1, -1])
    np.testing.assert_allclose(out["phi"], [-grid.far, grid.far])


def test_sample_sphere(grids, rng):
    """Trilinear phi and the blended normal approach the exact mesh SDF as O(spacing^2 / R)."""
    grid, v, f = grids["sphere"]
    x, _, _ = points_in_band(grid, v, f, rng, 300)
    exact = closest_feature(grid, x)
    phi, normal, in_band = sample(grid, x)
    ok = in_band == 1
    assert ok.mean() > 0.5
    h2 = grid.spacing ** 2
    assert np.max(np.abs(phi[ok] - exact["phi"][ok])) < h2
    # loose: the mesh SDF's gradient turns by a dihedral angle (~0.1 rad here) across a crease
    assert np.max(np.linalg.norm(normal[ok] - exact["normal"][ok], axis=1)) < 0.2
    np.testing.assert_allclose(np.linalg.norm(normal[ok], axis=1), 1.0, atol=1e-12)


@pytest.fixture
def deformable_sphere(grids):
    grid, v, f = grids["sphere"]
    yield grid, v, f
    grid.set_vertices(v)
    grid.build()


def test_deformation_rebuilds_same_object(deformable_sphere, grids, rng):
    """Rebuilding the sphere (mesh 0 of the shared SDF) after its vertices move gives the moved mesh's
    distances and leaves the other meshes' nodes and pseudo-normals as they were."""
    grid, v, f = deformable_sphere
    others = [grids[name][0] for name in ("box", "torus")]
    before = [node_fields(o) for o in others]
    face_normals = grid.sdf.face_normal.to_numpy()[grid.sdf.layout.face_begin[1]:]
    centre = v.mean(axis=0)
    scaled = centre + 1.1 * (v - centre)
    u = v - centre
    bumped = centre + u * (1.0 + 0.06 * np.sin(3.0 * u[:, [0]]) * np.cos(2.0 * u[:, [1]]))
    for moved in (scaled, bumped):
        grid.set_vertices(moved)
        grid.build()
        check_nodes(grid, moved, f, rng, count=300)
        x, dist, _ = points_in_band(grid, moved, f, rng, 200)
        np.testing.assert_allclose(np.abs(closest_feature(grid, x)["phi"]), dist, rtol=0, atol=1e-10)
    for other, fields in zip(others, before):
        for name, values in node_fields(other).items():
            np.testing.assert_array_equal(values, fields[name])
    np.testing.assert_array_equal(grid.sdf.face_normal.to_numpy()[grid.sdf.layout.face_begin[1]:], face_normals)


def test_build_rejects_a_mesh_leaving_the_grid(deformable_sphere):
    grid, v, f = deformable_sphere
    grid.set_vertices(v + np.array([0.0, 2.0 * (grid.band + 3 * grid.spacing), 0.0]))
    with pytest.raises(ValueError, match="strictly inside"):
        grid.build()


def unbuilt(num_vertices, faces, lo, hi, spacing, band):
    return MeshSDF(MeshLayout([(num_vertices, faces)]), [(lo, hi, spacing, band)])


def test_bad_meshes_raise():
    v, f = sphere_mesh()
    lo, hi = v.min(axis=0) - 0.5, v.max(axis=0) + 0.5
    with pytest.raises(ValueError, match="not closed.*single face"):
        unbuilt(len(v), f[1:], lo, hi, 0.1, 0.2)
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match="consistently oriented"):
        unbuilt(len(v), flipped, lo, hi, 0.1, 0.2)
    with pytest.raises(ValueError, match="not manifold"):
        unbuilt(len(v), np.concatenate([f, f[:1]]), lo, hi, 0.1, 0.2)
    with pytest.raises(ValueError, match="band"):
        unbuilt(len(v), f, lo, hi, 0.1, 0.05)
    with pytest.raises(ValueError, match="faces"):
        unbuilt(len(v), f[:, :2], lo, hi, 0.1, 0.2)


def test_inward_mesh_raises():
    """Uploading inward faces is refused, and so is building from them when a solver wrote the
    vertex field directly (the build's own check)."""
    v, f = box_mesh()
    sdf = unbuilt(len(v), f[:, ::-1], v.min(axis=0) - 0.5, v.max(axis=0) + 0.5, 0.2, 0.2)
    with pytest.raises(ValueError, match="inward"):
        sdf.layout.set_vertices(0, v)
    write_rows(sdf.layout.vertices, 0, v)
    with pytest.raises(ValueError, match="inward"):
        sdf.build(0)
