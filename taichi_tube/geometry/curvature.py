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
(docs/conventions.md), which lies on the side n points to: a solid sphere (outward n) bends *away*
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

Topology (k-rings, vertex-corner incidence) is built once in numpy for every mesh of a
:class:`~taichi_tube.geometry.mesh_layout.MeshLayout` and concatenated (global vertex ids); vertex
positions and faces are the layout's fields, shared with the SDF grids, so a deforming mesh m is
refreshed each frame by calling :meth:`MeshCurvature.compute` (m) again.  Faces must form closed,
consistently oriented meshes with outward normals (positive signed volume), for containers too.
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
    """Per-vertex H, K (seen from the fluid) and angle-weighted unit normals (into the fluid) of every
    mesh of a :class:`~taichi_tube.geometry.mesh_layout.MeshLayout` (vertices and faces shared with the
    layout, e.g. with the SDF grids), in fields over all vertices.

    ``rings``: neighbourhood size of the quadric fit; ``containers``: per mesh, fluid inside it
    (default none); ``outward_normals``: a vertex field over the same layout holding these same
    angle-weighted normals, outward, kept up to date by someone else (MeshSDF.vertex_normal, its
    pseudo-normals): copied instead of recomputed.  Call :meth:`compute` (m) after every change of mesh m's positions; it reads and
    writes mesh m's vertex range only, with the same compiled kernels for every mesh.
    """

    def __init__(self, layout, rings: int = 2, containers=None, outward_normals=None):
        if int(rings) != rings or rings < 1:
            raise ValueError(f"rings: the fit neighbourhood must be a positive integer k-ring (got {rings})")
        containers = [False] * layout.num_meshes if containers is None else [bool(c) for c in containers]
        if len(containers) != layout.num_meshes:
            raise ValueError(f"containers: expected one flag per mesh ({layout.num_meshes}), got {len(containers)}")
        ring_ptr, ring_idx, corner_ptr, corner_others = [np.zeros(1, np.int64)], [], [np.zeros(1, np.int64)], []
        for m, faces in enumerate(layout.faces_np):
            nv, base = layout.vertex_count(m), layout.vertex_begin[m]
            faces = check_closed_mesh(faces, nv)
            ptr, idx = k_ring(faces, nv, int(rings))
            sizes = np.diff(ptr)
            if sizes.min() < N_COEFF:
                raise ValueError(f"rings: vertex {int(np.argmin(sizes))} of mesh {m} has only {sizes.min()} "
                                 f"neighbours within {rings} rings, the quadric fit needs {N_COEFF}; increase "
                                 f"rings or refine the mesh")
            cptr, others = vertex_corners(faces, nv)
            ring_ptr.append(ptr[1:] + ring_ptr[-1][-1])
            ring_idx.append(idx + base)
            corner_ptr.append(cptr[1:] + corner_ptr[-1][-1])
            corner_others.append(others + base)
        ring_ptr, ring_idx = np.concatenate(ring_ptr), np.concatenate(ring_idx)
        corner_ptr, corner_others = np.concatenate(corner_ptr), np.concatenate(corner_others)

        self.layout = layout
        self._outward = outward_normals
        self.rings = int(rings)
        self.containers = containers
        real = runtime.real()
        nv = layout.num_vertices
        self.H = ti.field(real, nv)
        self.K = ti.field(real, nv)
        self.normal = ti.Vector.field(3, real, nv)
        self._side = ti.field(real, layout.num_meshes)     # normal = side * outward normal
        self._ring_ptr = ti.field(ti.i32, nv + 1)
        self._ring_idx = ti.field(ti.i32, len(ring_idx))
        self._corner_ptr = ti.field(ti.i32, nv + 1)
        self._corner_others = ti.Vector.field(2, ti.i32, len(corner_others))
        self._side.from_numpy(np.where(containers, -1.0, 1.0).astype(runtime.np_real()))
        self._ring_ptr.from_numpy(ring_ptr.astype(np.int32))
        self._ring_idx.from_numpy(ring_idx.astype(np.int32))
        self._corner_ptr.from_numpy(corner_ptr.astype(np.int32))
        self._corner_others.from_numpy(corner_others.astype(np.int32))

    def compute(self, m: int, fit: bool = True) -> None:
        """Refresh mesh m's normal, H, K from its current vertex positions (same kernels for every mesh);
        ``fit=False``: the normals only (H and K keep their last values)."""
        if self._outward is None:
            self._compute_normals(m)
        else:
            self._copy_normals(m, self._outward)
        if fit:
            self._compute_curvature(m)

    def to_numpy(self, m: int):
        """Mesh m's (H (V,), K (V,), normal (V, 3)) as numpy arrays."""
        return tuple(self.layout.rows(f, m) for f in (self.H, self.K, self.normal))

    @ti.func
    def interpolate(self, tri, bary):
        """(H, K, unit normal) at the point of (global) face ``tri`` with barycentric coordinates ``bary``."""
        f = self.layout.faces[tri]
        h = bary[0] * self.H[f[0]] + bary[1] * self.H[f[1]] + bary[2] * self.H[f[2]]
        k = bary[0] * self.K[f[0]] + bary[1] * self.K[f[1]] + bary[2] * self.K[f[2]]
        n = bary[0] * self.normal[f[0]] + bary[1] * self.normal[f[1]] + bary[2] * self.normal[f[2]]
        return h, k, n / ti.max(n.norm(), _TINY)

    @ti.kernel
    def _compute_normals(self, m: ti.i32):
        side = self._side[m]
        for i in range(self.layout.vertex_offset[m], self.layout.vertex_offset[m + 1]):
            self.normal[i] = self._angle_weighted_normal(i) * side

    @ti.kernel
    def _copy_normals(self, m: ti.i32, outward: ti.template()):
        side = self._side[m]
        for i in range(self.layout.vertex_offset[m], self.layout.vertex_offset[m + 1]):
            self.normal[i] = outward[i] * side

    @ti.kernel
    def _compute_curvature(self, m: ti.i32):
        for i in range(self.layout.vertex_offset[m], self.layout.vertex_offset[m + 1]):
            self.H[i], self.K[i] = self._fit(i)

    @ti.func
    def _angle_weighted_normal(self, i):
        """Sum over incident triangles of (corner angle) x (unit face normal), normalised."""
        p = self.layout.vertices[i]
        acc = ti.Vector([0.0, 0.0, 0.0])
        for s in range(self._corner_ptr[i], self._corner_ptr[i + 1]):
            e1 = self.layout.vertices[self._corner_others[s][0]] - p
            e2 = self.layout.vertices[self._corner_others[s][1]] - p
            cross = e1.cross(e2)
            length = cross.norm()
            acc += ti.atan2(length, e1.dot(e2)) * cross / ti.max(length, _TINY)
        return acc / ti.max(acc.norm(), _TINY)

    @ti.func
    def _fit(self, i):
        """Least-squares quadric over the k-ring of vertex i in the frame (t1, t2, n_i); (H, K).
        Ring vertices with n_j . n_i <= 0 are left out unless fewer than N_COEFF remain.

        One pass over the ring: the normal equations are summed in unscaled coordinates and scaled
        afterwards to a unit RMS radius s (rows (u^2, uv, v^2, u, v) / (s^2, s^2, s^2, s, s): M -> D M D,
        r -> D r / s with D = diag(1/s^2, 1/s^2, 1/s^2, 1/s, 1/s)), so the Cholesky solve sees O(1) numbers."""
        n = self.normal[i]
        begin, end = self._ring_ptr[i], self._ring_ptr[i + 1]
        normal_matrix, rhs, count, r2 = self._normal_equations(i, n, begin, end, 0)
        if count < N_COEFF:
            normal_matrix, rhs, count, r2 = self._normal_equations(i, n, begin, end, 1)
        inv_scale = 1.0 / ti.sqrt(r2 / count)                    # unit RMS radius
        d = ti.Vector([inv_scale * inv_scale, inv_scale * inv_scale, inv_scale * inv_scale, inv_scale, inv_scale])
        x = solve_spd(normal_matrix * d.outer_product(d), rhs * d * inv_scale)
        # scaled fit w/s = a'(u/s)^2 + d'(u/s) + ...: quadratic coefficients carry 1/s, linear ones not
        return graph_curvature(x[0] * inv_scale, x[1] * inv_scale, x[2] * inv_scale, x[3], x[4])

    @ti.func
    def _normal_equations(self, i, n, begin, end, use_all):
        """Unscaled normal equations of the quadric fit over vertex i's ring (only the vertices whose normal
        faces n's side unless ``use_all``), with the count and sum of squared distances of those used."""
        vertices = ti.static(self.layout.vertices)
        t1, t2 = tangent_frame(n)
        p = vertices[i]
        normal_matrix = ti.Matrix.zero(float, N_COEFF, N_COEFF)
        rhs = ti.Vector.zero(float, N_COEFF)
        count, r2 = 0, 0.0 * p[0]
        for s in range(begin, end):
            j = self._ring_idx[s]
            if use_all or self.normal[j].dot(n) > 0.0:
                q = vertices[j] - p
                u, v = q.dot(t1), q.dot(t2)
                row = ti.Vector([u * u, u * v, v * v, u, v])
                for a in ti.static(range(N_COEFF)):          # the upper triangle only (symmetric)
                    for b in ti.static(range(a, N_COEFF)):
                        normal_matrix[a, b] += row[a] * row[b]
                rhs += row * q.dot(n)
                count += 1
                r2 += q.norm_sqr()
        for a in ti.static(range(N_COEFF)):
            for b in ti.static(range(a)):
                normal_matrix[a, b] = normal_matrix[b, a]
        return normal_matrix, rhs, count, r2
