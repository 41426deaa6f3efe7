"""Per-vertex mean / Gaussian curvature and angle-weighted normals of a closed triangle mesh.

Method (paper Sec. 5, "LIBIGL's local quadric fitting", i.e. ``igl::principal_curvature``):
for every vertex p with unit normal n, take its k-ring neighbours q_j, write them in a local
frame (u, v along two tangents, w along n) and fit, by least squares,

    w = a u^2 + b u v + c v^2 + d u + e v,

the quadric libigl fits (no constant term: the graph passes through p).  libigl then reads
the curvatures from the first and second fundamental forms of that graph at the origin;
the trace and determinant of its shape operator are the textbook graph formulas

    H_up = ((1 + e^2) 2a - 2 d e b + (1 + d^2) 2c) / (2 (1 + d^2 + e^2)^(3/2)),
    K    = (4 a c - b^2) / (1 + d^2 + e^2)^2,

where H_up > 0 when the surface bends towards +w.  Curvature here is seen from the fluid
(DESIGN.md), which lies on the side n points to: a solid sphere (outward n) bends *away*
from n and must give H = +1/R, so H = -H_up (libigl negates its eigenvalues the same way).
``container=True`` (fluid inside) flips n, hence H; K does not change.

Like current libigl (its CurvatureCalculator sets ``localMode``, ``projectionPlaneCheck``), the frame
normal is the vertex's own normal and the fit drops ring vertices whose normals face away
from it (n_j . n_i <= 0; e.g. a cap centre seen from a cylinder's side), unless fewer than
five would remain.  Differences, all second order: the normal is angle-weighted (libigl's
per_vertex_normals default is area-weighted), coordinates are scaled by the fitted
points' RMS radius before the 5x5 normal equations are solved by Cholesky (libigl: SVD of
the full system), and the neighbourhood is always the k-ring (libigl's default
``radius=5`` k-ring is wider).

Topology (faces, k-rings, vertex-corner incidence) is built once in numpy; vertex positions
live in a Taichi field that may be shared with other solvers (``vertices=``), so a
deforming mesh is refreshed each frame by calling :meth:`MeshCurvature.compute` again.
Faces must form a closed, consistently oriented mesh with outward normals (positive
signed volume), for containers too.
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime

N_COEFF = 5          # a, b, c, d, e
_TINY = 1e-30        # guards normalisation of zero-area triangles / zero normals


# ----------------------------------------------------------------------------- topology (numpy)

def check_closed_mesh(faces, num_vertices: int) -> np.ndarray:
    """Validate a closed, edge-manifold, consistently oriented triangle mesh; return faces as int64."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces: expected a non-empty (F, 3) integer array, got shape {f.shape} "
                         f"and dtype {f.dtype}")
    f = f.astype(np.int64)
    if int(num_vertices) < 4:
        raise ValueError(f"num_vertices: a closed mesh needs at least 4 vertices (got {num_vertices})")
    if f.min() < 0 or f.max() >= num_vertices:
        raise ValueError(f"faces: indices must lie in [0, num_vertices={num_vertices}), got "
                         f"[{f.min()}, {f.max()}]")
    if np.any((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])):
        raise ValueError("faces: some triangles repeat a vertex; remove degenerate faces")
    unused = np.setdiff1d(np.arange(num_vertices), f.ravel())
    if len(unused):
        raise ValueError(f"faces: {len(unused)} vertices (e.g. {unused[0]}) belong to no face; "
                         "remove unreferenced vertices (trimesh: mesh.remove_unreferenced_vertices())")
    src, dst = f.ravel(), f[:, [1, 2, 0]].ravel()
    directed = np.sort(src * num_vertices + dst)
    if np.any(directed[1:] == directed[:-1]):
        raise ValueError("faces: an edge is used twice in the same direction: the mesh is "
                         "non-manifold or inconsistently oriented (trimesh: mesh.fix_normals())")
    if not np.array_equal(directed, np.sort(dst * num_vertices + src)):
        raise ValueError("faces: the mesh is not closed (some edge has one face only); "
                         "curvature needs a watertight mesh (trimesh: mesh.is_watertight)")
    return f


def k_ring(faces: np.ndarray, num_vertices: int, rings: int):
    """CSR (ptr, idx) of each vertex's k-ring (vertices within ``rings`` edges), itself excluded."""
    src, dst = faces.ravel(), faces[:, [1, 2, 0]].ravel()   # closed mesh: every edge both ways
    order = np.argsort(src, kind="stable")
    adj_ptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=num_vertices))])
    adj_idx = dst[order]
    rows, cols = np.arange(num_vertices), np.arange(num_vertices)
    for _ in range(rings):
        degree = adj_ptr[cols + 1] - adj_ptr[cols]
        first = np.repeat(adj_ptr[cols] - np.concatenate([[0], np.cumsum(degree)[:-1]]), degree)
        codes = np.concatenate([rows * num_vertices + cols,
                                np.repeat(rows, degree) * num_vertices
                                + adj_idx[first + np.arange(degree.sum())]])
        rows, cols = np.divmod(np.unique(codes), num_vertices)
    keep = rows != cols
    rows, cols = rows[keep], cols[keep]
    ptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=num_vertices))])
    return ptr, cols


def vertex_corners(faces: np.ndarray, num_vertices: int):
    """CSR (ptr, others) of each vertex's triangle corners: (next, previous) vertex, CCW order."""
    corner_vertex = faces.ravel()
    others = np.stack([faces[:, [1, 2, 0]].ravel(), faces[:, [2, 0, 1]].ravel()], axis=1)
    order = np.argsort(corner_vertex, kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(corner_vertex, minlength=num_vertices))])
    return ptr, others[order]


# ----------------------------------------------------------------------------- shared math

@ti.func
def solve_spd(m, r):
    """x with m x = r for a small symmetric positive definite m (Cholesky, fully unrolled)."""
    n = ti.static(m.n)
    low = m * 0.0
    for j in ti.static(range(n)):
        s = m[j, j]
        for k in ti.static(range(j)):
            s -= low[j, k] * low[j, k]
        low[j, j] = ti.sqrt(s)
        for i in ti.static(range(j + 1, n)):
            t = m[i, j]
            for k in ti.static(range(j)):
                t -= low[i, k] * low[j, k]
            low[i, j] = t / low[j, j]
    y = r * 0.0
    for i in ti.static(range(n)):
        t = r[i]
        for k in ti.static(range(i)):
            t -= low[i, k] * y[k]
        y[i] = t / low[i, i]
    x = r * 0.0
    for ii in ti.static(range(n)):
        i = ti.static(n - 1 - ii)
        t = y[i]
        for k in ti.static(range(i + 1, n)):
            t -= low[k, i] * x[k]
        x[i] = t / low[i, i]
    return x


@ti.func
def graph_curvature(a, b, c, d, e):
    """(H, K) at the origin of w = a u^2 + b uv + c v^2 + d u + e v, seen from +w (module doc)."""
    g = 1.0 + d * d + e * e
    h_up = ((1.0 + e * e) * a - d * e * b + (1.0 + d * d) * c) / (g * ti.sqrt(g))
    return -h_up, (4.0 * a * c - b * b) / (g * g)


def graph_curvature_np(a, b, c, d, e):
    """Numpy twin of :func:`graph_curvature`."""
    g = 1.0 + d * d + e * e
    h_up = ((1.0 + e * e) * a - d * e * b + (1.0 + d * d) * c) / g ** 1.5
    return -h_up, (4.0 * a * c - b * b) / g ** 2


@ti.func
def tangent_frame(n):
    """Two unit tangents t1, t2 with (t1, t2, n) right-handed (Duff et al. 2017, branchless)."""
    sign = ti.select(n[2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    t1 = ti.Vector([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])
    t2 = ti.Vector([b, sign + n[1] * n[1] * a, -n[1]])
    return t1, t2


# ----------------------------------------------------------------------------- solver

@ti.data_oriented
class MeshCurvature:
    """Per-vertex H, K (seen from the fluid) and angle-weighted unit normals (into the fluid).

    ``faces``: (F, 3) closed, outward-oriented triangles; ``num_vertices``: vertex count;
    ``rings``: neighbourhood size of the quadric fit; ``container``: fluid inside the mesh;
    ``vertices``: an existing ``ti.Vector.field(3, ...)`` of shape (num_vertices,) to read
    positions from (shared with e.g. the SDF grid); by default a field is made here, filled
    with :meth:`set_vertices`.  Call :meth:`compute` after every change of the positions.
    """

    def __init__(self, faces, num_vertices: int, rings: int = 2, container: bool = False,
                 vertices=None):
        num_vertices = int(num_vertices)
        faces = check_closed_mesh(faces, num_vertices)
        if int(rings) != rings or rings < 1:
            raise ValueError(f"rings: the fit neighbourhood must be a positive integer k-ring (got {rings})")
        if vertices is not None and (not isinstance(vertices, ti.MatrixField) or vertices.n != 3
                                     or vertices.m != 1 or vertices.shape != (num_vertices,)):
            raise ValueError(f"vertices: expected a ti.Vector.field(3, ...) of shape ({num_vertices},), "
                             f"got {vertices!r}")
        ring_ptr, ring_idx = k_ring(faces, num_vertices, int(rings))
        sizes = np.diff(ring_ptr)
        if sizes.min() < N_COEFF:
            raise ValueError(f"rings: vertex {int(np.argmin(sizes))} has only {sizes.min()} neighbours "
                             f"within {rings} rings, the quadric fit needs {N_COEFF}; increase rings or refine the mesh")
        corner_ptr, corner_others = vertex_corners(faces, num_vertices)

        self.num_vertices = num_vertices
        self.num_faces = len(faces)
        self.rings = int(rings)
        self.container = bool(container)
        self._side = -1.0 if self.container else 1.0     # normal = side * outward normal
        real = runtime.real()
        self.vertices = vertices if vertices is not None else ti.Vector.field(3, real, num_vertices)
        self.faces = ti.Vector.field(3, ti.i32, self.num_faces)
        self.H = ti.field(real, num_vertices)
        self.K = ti.field(real, num_vertices)
        self.normal = ti.Vector.field(3, real, num_vertices)
        self._ring_ptr = ti.field(ti.i32, num_vertices + 1)
        self._ring_idx = ti.field(ti.i32, len(ring_idx))
        self._corner_ptr = ti.field(ti.i32, num_vertices + 1)
        self._corner_others = ti.Vector.field(2, ti.i32, len(corner_others))
        self.faces.from_numpy(faces.astype(np.int32))
        self._ring_ptr.from_numpy(ring_ptr.astype(np.int32))
        self._ring_idx.from_numpy(ring_idx.astype(np.int32))
        self._corner_ptr.from_numpy(corner_ptr.astype(np.int32))
        self._corner_others.from_numpy(corner_others.astype(np.int32))
        self._faces_np = faces

    def set_vertices(self, points) -> None:
        """Upload (V, 3) positions; checks they are finite and the faces point outward."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (self.num_vertices, 3) or not np.all(np.isfinite(p)):
            raise ValueError(f"points: expected finite positions of shape ({self.num_vertices}, 3), "
                             f"got shape {p.shape}")
        tri = p[self._faces_np]
        volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
        if not volume > 0.0:
            raise ValueError(f"points: the mesh has signed volume {volume:.3g} <= 0, its faces point "
                             "inward; reverse them (faces[:, ::-1]); for fluid inside use container=True")
        self.vertices.from_numpy(p.astype(runtime.np_real()))

    def compute(self) -> None:
        """Refresh normal, H, K from the current vertex positions (same kernels every frame)."""
        self._compute_normals()
        self._compute_curvature()

    def to_numpy(self):
        """(H (V,), K (V,), normal (V, 3)) as numpy arrays."""
        return self.H.to_numpy(), self.K.to_numpy(), self.normal.to_numpy()

    @ti.func
    def interpolate(self, tri, bary):
        """(H, K, unit normal) at the point of face ``tri`` with barycentric coordinates ``bary``."""
        f = self.faces[tri]
        h = bary[0] * self.H[f[0]] + bary[1] * self.H[f[1]] + bary[2] * self.H[f[2]]
        k = bary[0] * self.K[f[0]] + bary[1] * self.K[f[1]] + bary[2] * self.K[f[2]]
        n = bary[0] * self.normal[f[0]] + bary[1] * self.normal[f[1]] + bary[2] * self.normal[f[2]]
        return h, k, n / ti.max(n.norm(), _TINY)

    @ti.kernel
    def _compute_normals(self):
        for i in range(self.num_vertices):
            self.normal[i] = self._angle_weighted_normal(i) * self._side

    @ti.kernel
    def _compute_curvature(self):
        for i in range(self.num_vertices):
            self.H[i], self.K[i] = self._fit(i)

    @ti.func
    def _angle_weighted_normal(self, i):
        """Sum over incident triangles of (corner angle) x (unit face normal), normalised."""
        p = self.vertices[i]
        acc = ti.Vector([0.0, 0.0, 0.0])
        for s in range(self._corner_ptr[i], self._corner_ptr[i + 1]):
            e1 = self.vertices[self._corner_others[s][0]] - p
            e2 = self.vertices[self._corner_others[s][1]] - p
            cross = e1.cross(e2)
            length = cross.norm()
            acc += ti.atan2(length, e1.dot(e2)) * cross / ti.max(length, _TINY)
        return acc / ti.max(acc.norm(), _TINY)

    @ti.func
    def _fit(self, i):
        """Least-squares quadric over the k-ring of vertex i in the frame (t1, t2, n_i); (H, K).
        Ring vertices with n_j . n_i <= 0 are left out unless fewer than N_COEFF remain."""
        n = self.normal[i]
        t1, t2 = tangent_frame(n)
        p = self.vertices[i]
        begin, end = self._ring_ptr[i], self._ring_ptr[i + 1]
        facing, facing_r2, all_r2 = 0, 0.0 * p[0], 0.0 * p[0]
        for s in range(begin, end):
            j = self._ring_idx[s]
            d2 = (self.vertices[j] - p).norm_sqr()
            all_r2 += d2
            if self.normal[j].dot(n) > 0.0:
                facing += 1
                facing_r2 += d2
        use_all = facing < N_COEFF
        count = ti.select(use_all, end - begin, facing)
        inv_scale = 1.0 / ti.sqrt(ti.select(use_all, all_r2, facing_r2) / count)  # unit RMS radius
        normal_matrix = ti.Matrix.zero(float, N_COEFF, N_COEFF)
        rhs = ti.Vector.zero(float, N_COEFF)
        for s in range(begin, end):
            j = self._ring_idx[s]
            if use_all or self.normal[j].dot(n) > 0.0:
                q = (self.vertices[j] - p) * inv_scale
                u, v = q.dot(t1), q.dot(t2)
                row = ti.Vector([u * u, u * v, v * v, u, v])
                normal_matrix += row.outer_product(row)
                rhs += row * q.dot(n)
        x = solve_spd(normal_matrix, rhs)
        # scaled fit w/s = a'(u/s)^2 + d'(u/s) + ...: quadratic coefficients carry 1/s, linear ones not
        return graph_curvature(x[0] * inv_scale, x[1] * inv_scale, x[2] * inv_scale, x[3], x[4])
