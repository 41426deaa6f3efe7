"""Mesh curvature by local quadric fitting against analytic spheres, cylinders and tori,
the container flag, interpolation, deformation, and libigl's principal_curvature.

Reference values are the textbook curvatures of the smooth surfaces the meshes sample
(vertices lie on them exactly); libigl is a cross-check of the same method, not the truth.
All meshes (and the icosphere again as a container) share one MeshCurvature over one layout,
as a scene's meshes do.  Run with ``-s`` to see the measured deviations."""
import numpy as np
import pytest
import taichi as ti
import trimesh

from taichi_tube.geometry import curvature as C
from taichi_tube.geometry.curvature import MeshCurvature
from taichi_tube.geometry.mesh_layout import MeshLayout

RADIUS = 0.7
TORUS_MINOR = 0.25                     # torus major radius 3 * TORUS_MINOR


class Fit:
    """Mesh m of a shared MeshCurvature."""

    def __init__(self, solver, m):
        self.solver, self.m = solver, m
        self.rings = solver.rings

    def to_numpy(self):
        return self.solver.to_numpy(self.m)


def curvature_solver(meshes, **kwargs):
    """One MeshCurvature over one layout of the (num_vertices, faces) pairs ``meshes``, unbuilt."""
    return MeshCurvature(MeshLayout(meshes), **kwargs)


def report(name, deviation):
    print(f"\n[curvature] {name}: " + ", ".join(f"{k} {v:.2e}" for k, v in deviation.items()))


def cylinder_mesh(radius, height, sections):
    """Closed cylinder with its side refined into near-square rows (trimesh.creation.cylinder
    puts every side vertex on a cap rim); built with revolve, as trimesh's cylinder is."""
    rows = int(round(height / (2 * np.pi * radius / sections)))
    z = np.linspace(-height / 2, height / 2, rows + 1)
    profile = np.vstack([[0.0, -height / 2], np.column_stack([np.full(rows + 1, radius), z]),
                         [0.0, height / 2]])
    return trimesh.creation.revolve(profile, sections=sections)


@pytest.fixture(scope="module")
def solved():
    """name -> (trimesh, Fit) of every test mesh in one MeshCurvature, the icosphere twice (obstacle
    and container)."""
    meshes = {"sphere": trimesh.creation.icosphere(subdivisions=5, radius=RADIUS),     # 20480 faces
              "uv_sphere": trimesh.creation.uv_sphere(RADIUS, count=[64, 64]),
              "cylinder": cylinder_mesh(RADIUS, 3 * RADIUS, 96),
              "torus": trimesh.creation.torus(3 * TORUS_MINOR, TORUS_MINOR, major_sections=192, minor_sections=64)}
    meshes["sphere container"] = meshes["sphere"]
    solver = curvature_solver([(len(m.vertices), m.faces) for m in meshes.values()],
                              containers=[name.endswith("container") for name in meshes])
    for k, mesh in enumerate(meshes.values()):
        solver.layout.set_vertices(k, mesh.vertices)
        solver.compute(k)
    return {name: (mesh, Fit(solver, k)) for k, (name, mesh) in enumerate(meshes.items())}


@pytest.fixture(scope="module")
def sphere(solved):
    return solved["sphere"]


@pytest.fixture(scope="module")
def uv_sphere(solved):
    return solved["uv_sphere"]


@pytest.fixture(scope="module")
def cylinder(solved):
    return solved["cylinder"]


@pytest.fixture(scope="module")
def torus(solved):
    return solved["torus"]


def cylinder_side(mesh):
    """Vertices off the cap planes (cap centres and rims sit on sharp edges, no curvature)."""
    return np.abs(np.abs(mesh.vertices[:, 2]) - 1.5 * RADIUS) > 1e-9


# ----------------------------------------------------------------------------- shared math

def test_graph_curvature_matches_fundamental_forms(rng):
    """With S = I^-1 II the graph's shape operator (unit normal towards +w): H = -tr(S)/2
    (curvature seen from the fluid on the +w side, module doc of curvature.py), K = det(S)."""
    a, b, c, d, e = rng.normal(size=(5, 50))
    h, k = C.graph_curvature_np(a, b, c, d, e)
    for i in range(50):
        first = np.array([[1 + d[i] ** 2, d[i] * e[i]], [d[i] * e[i], 1 + e[i] ** 2]])
        second = np.array([[2 * a[i], b[i]], [b[i], 2 * c[i]]]) / np.sqrt(1 + d[i] ** 2 + e[i] ** 2)
        shape = np.linalg.solve(first, second)
        assert h[i] == pytest.approx(-0.5 * np.trace(shape), rel=1e-12, abs=1e-12)
        assert k[i] == pytest.approx(np.linalg.det(shape), rel=1e-12, abs=1e-12)


def test_taichi_funcs_match_numpy(rng):
    coeff = rng.normal(size=(20, 5))
    mats = rng.normal(size=(20, 5, 5))
    spd = np.einsum("nij,nkj->nik", mats, mats) + 0.1 * np.eye(5)
    rhs = rng.normal(size=(20, 5))
    out = np.zeros((20, 7))

    @ti.kernel
    def run(coeff: ti.types.ndarray(), spd: ti.types.ndarray(), rhs: ti.types.ndarray(),
            out: ti.types.ndarray()):
        for q in range(coeff.shape[0]):
            h, k = C.graph_curvature(coeff[q, 0], coeff[q, 1], coeff[q, 2], coeff[q, 3], coeff[q, 4])
            m = ti.Matrix.zero(ti.f64, 5, 5)
            r = ti.Vector.zero(ti.f64, 5)
            for i, j in ti.static(ti.ndrange(5, 5)):
                m[i, j] = spd[q, i, j]
            for i in ti.static(range(5)):
                r[i] = rhs[q, i]
            x = C.solve_spd(m, r)
            out[q, 0], out[q, 1] = h, k
            for i in ti.static(range(5)):
                out[q, 2 + i] = x[i]

    run(coeff, spd, rhs, out)
    h, k = C.graph_curvature_np(*coeff.T)
    np.testing.assert_allclose(out[:, 0], h, rtol=1e-12)
    np.testing.assert_allclose(out[:, 1], k, rtol=1e-12)
    np.testing.assert_allclose(out[:, 2:], np.linalg.solve(spd, rhs[..., None])[..., 0], rtol=1e-9)


def test_k_ring_matches_breadth_first_search():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    faces = np.asarray(mesh.faces)
    nv = len(mesh.vertices)
    ptr, idx = C.k_ring(faces, nv, 2)
    edges = mesh.edges_unique
    neighbours = [set() for _ in range(nv)]
    for p, q in edges:
        neighbours[p].add(q)
        neighbours[q].add(p)
    for v in range(nv):
        ring = set(neighbours[v])
        for w in neighbours[v]:
            ring |= neighbours[w]
        assert sorted(ring - {v}) == list(idx[ptr[v]:ptr[v + 1]])


# ----------------------------------------------------------------------------- analytic shapes

def test_icosphere(sphere):
    mesh, solver = sphere
    h, k, normal = solver.to_numpy()
    report("icosphere sub5, 20480 faces", {
        "mean H rel": h.mean() * RADIUS - 1, "mean K rel": k.mean() * RADIUS ** 2 - 1,
        "max |H R - 1|": np.abs(h * RADIUS - 1).max(), "max |K R^2 - 1|": np.abs(k * RADIUS ** 2 - 1).max()})
    assert h.mean() == pytest.approx(1 / RADIUS, rel=0.01)
    assert k.mean() == pytest.approx(1 / RADIUS ** 2, rel=0.01)
    assert np.abs(h * RADIUS - 1).max() < 0.01
    assert np.abs(k * RADIUS ** 2 - 1).max() < 0.02
    outward = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1)[:, None]
    assert np.abs(np.einsum("ij,ij->i", normal, outward) - 1).max() < 1e-5


def test_uv_sphere(uv_sphere):
    mesh, solver = uv_sphere
    h, k, _ = solver.to_numpy()
    report("uv sphere 64x64 (poles: valence 64, slivers)", {
        "mean H rel": h.mean() * RADIUS - 1, "mean K rel": k.mean() * RADIUS ** 2 - 1,
        "max |H R - 1|": np.abs(h * RADIUS - 1).max(), "max |K R^2 - 1|": np.abs(k * RADIUS ** 2 - 1).max()})
    assert h.mean() == pytest.approx(1 / RADIUS, rel=0.01)
    assert k.mean() == pytest.approx(1 / RADIUS ** 2, rel=0.01)
    assert np.abs(h * RADIUS - 1).max() < 0.02
    assert np.abs(k * RADIUS ** 2 - 1).max() < 0.04


def test_cylinder_side(cylinder):
    """All side vertices, the row next to each rim included: its 2-ring reaches the cap centre,
    which the fit leaves out (normal facing away), as libigl does."""
    mesh, solver = cylinder
    h, k, normal = solver.to_numpy()
    side = cylinder_side(mesh)
    assert side.sum() == 96 * 45
    report("cylinder side, 96 sections", {"max |2 R H - 1|": np.abs(2 * RADIUS * h[side] - 1).max(),
                                          "max |K| R^2": np.abs(k[side]).max() * RADIUS ** 2})
    assert np.abs(2 * RADIUS * h[side] - 1).max() < 0.005
    assert np.abs(k[side]).max() * RADIUS ** 2 < 0.005
    v = mesh.vertices[side]
    radial = np.column_stack([v[:, 0], v[:, 1], 0 * v[:, 2]]) / np.hypot(v[:, 0], v[:, 1])[:, None]
    assert np.abs(np.einsum("ij,ij->i", normal[side], radial) - 1).max() < 1e-9


def test_torus_equators(torus):
    mesh, solver = torus
    h, k, _ = solver.to_numpy()
    r, big = TORUS_MINOR, 3 * TORUS_MINOR
    v = mesh.vertices
    theta = np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]) - big)
    k1, k2 = 1 / r, np.cos(theta) / (big + r * np.cos(theta))     # minor circle, parallel
    h_exact, k_exact = (k1 + k2) / 2, k1 * k2
    deviation = {}
    for name, ring, sign in (("outer", np.abs(theta) < 1e-9, 1), ("inner", np.abs(np.abs(theta) - np.pi) < 1e-9, -1)):
        assert ring.sum() == 192
        assert np.all(np.sign(k[ring]) == sign)
        deviation[f"{name} H rel"] = np.abs(h[ring] / h_exact[ring] - 1).max()
        deviation[f"{name} K rel"] = np.abs(k[ring] / k_exact[ring] - 1).max()
    deviation["all max |dH| r"] = np.abs(h - h_exact).max() * r
    deviation["all max |dK| r^2"] = np.abs(k - k_exact).max() * r * r
    report("torus R = 3r, 192x64", deviation)
    assert max(deviation[f"{n} H rel"] for n in ("outer", "inner")) < 0.02
    assert max(deviation[f"{n} K rel"] for n in ("outer", "inner")) < 0.02


# ----------------------------------------------------------------------------- options and queries

def test_container_flips_h_and_normal(sphere, solved):
    mesh, obstacle = sphere
    _, container = solved["sphere container"]
    h, k, normal = container.to_numpy()
    h0, k0, normal0 = obstacle.to_numpy()
    np.testing.assert_allclose(h, -h0, rtol=1e-9)
    np.testing.assert_allclose(k, k0, rtol=1e-9)
    np.testing.assert_allclose(normal, -normal0, atol=1e-12)
    assert h.mean() == pytest.approx(-1 / RADIUS, rel=0.01)


@ti.kernel
def probe(solver: ti.template(), tris: ti.types.ndarray(), bary: ti.types.ndarray(),
          out: ti.types.ndarray()):
    for q in range(tris.shape[0]):
        h, k, n = solver.interpolate(tris[q], ti.Vector([bary[q, 0], bary[q, 1], bary[q, 2]]))
        out[q, 0], out[q, 1] = h, k
        for c in ti.static(range(3)):
            out[q, 2 + c] = n[c]


def test_interpolate(sphere, rng):
    mesh, solver = sphere
    h, k, normal = solver.to_numpy()
    tris = rng.integers(0, len(mesh.faces), 200).astype(np.int32)
    bary = np.vstack([np.full((100, 3), 1 / 3), rng.dirichlet([1, 1, 1], 100)])
    out = np.zeros((200, 5))
    probe(solver.solver, tris + solver.solver.layout.face_begin[solver.m], bary, out)   # global face ids
    corners = mesh.faces[tris]
    np.testing.assert_allclose(out[:100, 0], h[corners[:100]].mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(out[:100, 1], k[corners[:100]].mean(axis=1), rtol=1e-12)
    expected_n = np.einsum("qc,qcj->qj", bary, normal[corners])
    expected_n /= np.linalg.norm(expected_n, axis=1)[:, None]
    np.testing.assert_allclose(out[:, 2:], expected_n, atol=1e-12)
    np.testing.assert_allclose(out[100:, 0], np.einsum("qc,qc->q", bary[100:], h[corners[100:]]), rtol=1e-12)


def test_deformation_recomputes_in_place(sphere):
    """Scale by 2, rotate and translate the same object's vertices: H halves, K quarters,
    normals rotate (the same compiled kernel serves every frame); the other meshes are untouched."""
    mesh, solver = sphere
    layout, m = solver.solver.layout, solver.m
    h0, k0, normal0 = solver.to_numpy()
    everything = [f.to_numpy() for f in (solver.solver.H, solver.solver.K, solver.solver.normal)]
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    try:
        layout.set_vertices(m, 2.0 * mesh.vertices @ rot.T + [0.3, -1.0, 2.0])
        solver.solver.compute(m)
        h, k, normal = solver.to_numpy()
        others = slice(layout.vertex_begin[m + 1], None)
        for before, field in zip(everything, (solver.solver.H, solver.solver.K, solver.solver.normal)):
            np.testing.assert_array_equal(field.to_numpy()[others], before[others])
    finally:
        layout.set_vertices(m, mesh.vertices)
        solver.solver.compute(m)
    np.testing.assert_allclose(h, h0 / 2, rtol=1e-9)
    np.testing.assert_allclose(k, k0 / 4, rtol=1e-9)
    np.testing.assert_allclose(normal, normal0 @ rot.T, atol=1e-12)


# ----------------------------------------------------------------------------- bad input

def test_bad_input_is_rejected():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    faces, nv = np.asarray(mesh.faces), len(mesh.vertices)
    with pytest.raises(ValueError, match="not closed"):
        curvature_solver([(nv, faces[1:])])
    flipped = faces.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match="inconsistently oriented"):
        curvature_solver([(nv, faces), (nv, flipped)])
    with pytest.raises(ValueError, match="belong to no face"):
        curvature_solver([(nv + 1, faces)])
    with pytest.raises(ValueError, match="rings"):
        curvature_solver([(nv, faces)], rings=0)
    box = trimesh.creation.box()                          # corners of valence 4 < 5 unknowns
    with pytest.raises(ValueError, match="increase rings"):
        curvature_solver([(len(box.vertices), box.faces)], rings=1)
    with pytest.raises(ValueError, match="containers"):
        curvature_solver([(nv, faces)], containers=[False, True])
    solver = curvature_solver([(nv, faces[:, ::-1])])
    with pytest.raises(ValueError, match="inward"):
        solver.layout.set_vertices(0, mesh.vertices)


# ----------------------------------------------------------------------------- libigl cross-check

@pytest.mark.parametrize("name", ["sphere", "uv_sphere", "cylinder", "torus"])
def test_agrees_with_libigl(name, request):
    igl = pytest.importorskip("igl", reason="libigl (test-only dependency, pip install libigl) "
                                            "is not installed: skipping the cross-check")
    mesh, solver = request.getfixturevalue(name)
    h, k, _ = solver.to_numpy()
    _, _, k_max, k_min, bad = igl.principal_curvature(
        np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
        solver.rings, True)
    assert len(bad) == 0
    if name == "cylinder":      # on the rims the fit depends on the normal weighting (not a surface point)
        smooth = cylinder_side(mesh)
        h, k, k_max, k_min = h[smooth], k[smooth], k_max[smooth], k_min[smooth]
    h_igl, k_igl = (k_max + k_min) / 2, k_max * k_min
    scale = np.abs(h_igl).max()          # 1 / (smallest radius of curvature)
    deviation = {"mean H rel": h.mean() / h_igl.mean() - 1, "mean K rel": k.mean() / k_igl.mean() - 1,
                 "max |dH| / max|H|": np.abs(h - h_igl).max() / scale,
                 "max |dK| / max|H|^2": np.abs(k - k_igl).max() / scale ** 2}
    report(f"vs libigl, {name}", deviation)
    assert abs(deviation["mean H rel"]) < 1e-3
    assert abs(deviation["max |dH| / max|H|"]) < 0.01
    assert abs(deviation["max |dK| / max|H|^2"]) < 0.02
