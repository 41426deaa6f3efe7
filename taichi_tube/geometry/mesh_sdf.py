"""Narrow-band signed distance grid of a closed triangle mesh, built in Taichi (paper §5).

The solid's surface is a closed, consistently oriented (outward) triangle mesh whose vertex
positions live in a Taichi field (:attr:`MeshSDFGrid.vertices`).  Connectivity is fixed: its
topology (edges, vertex rings) is computed once in numpy at construction; every
:meth:`MeshSDFGrid.build` recomputes everything else from the current positions with the
same compiled kernels, so a deforming mesh is refreshed by writing new positions and
calling ``build()`` again.

Grid: nodes ``lower + spacing * (i, j, k)``, ``n = ceil((upper - lower) / spacing) + 1``
per axis (the last node at or beyond ``upper``), in the solid's body frame.  Per node:

- ``phi``   signed distance to the *mesh* (> 0 outside = in the fluid, < 0 inside); exact
            (to rounding) for band nodes, ``+-(band + spacing)`` for far nodes;
- ``state`` ``BAND`` (``|phi| <= band``), ``FAR_OUTSIDE`` or ``FAR_INSIDE``;
- ``tri``   id of the triangle holding the closest point, -1 for far nodes (ties: any one);
- ``closest``, ``bary``  the closest point and its barycentrics in ``tri`` (far: the node, 0);
- ``normal`` unit grad phi of the mesh SDF, ``sign * (x - x*) / |x - x*|``, or the closest
            feature's pseudo-normal where the node lies on the surface (far nodes: 0).

Build, all in Taichi:
1. face normals and corner angles; angle-weighted vertex pseudo-normals and edge
   pseudo-normals (sum of the two face normals), Baerentzen & Aanaes (2005);
2. scatter, parallel over triangles: each node within ``band`` of a triangle t that t can be
   closest to gets the key ``quantised distance << id_bits | t`` by ``atomic_min`` (one pass;
   the winner is the closest triangle up to a distance quantum ``band / 2^(62 - id_bits)``,
   far below rounding).  Which nodes t can be closest to: if x* on t is the closest point of
   x, then x - x* lies in the normal cone at x*, and that lies in +-cone(normals of the faces
   at x*'s feature).  For a face that is n; for an edge, the 2D wedge of its two normals; for
   a vertex, were neither +-(x - x*) in the cone of its face normals, these would lie in a
   half-space {u . n >= 0} with u normal to x - x*, and the fan of edges e, all in the
   half-space (x - x*) . e <= 0, would have to wind monotonically about u: impossible short of
   a degenerate fan.  So x - x* is within the widest angle theta_t between n_t and a face
   sharing a vertex with t: x lies in the prism |n_t . (x - a)| <= band, at most
   ``band sin(theta_t)`` beside t (``face_reach``; ``band`` where theta_t >= 90 degrees, as at
   a box's corners).  On a 50k-face torus this visits ~4 nodes per triangle instead of the
   ~140 within band of it, with identical results (tests compare every band node with brute
   force on rough and sharp meshes);
3. per band node: exact closest point (Ericson 2005, §5.1.5) on the winning triangle; the
   sign is that of ``(x - x*) . N`` with N the pseudo-normal of the closest feature (face,
   edge or vertex), which is correct for any closed, outward-oriented mesh;
4. far nodes, parallel over z-lines and serial along each: a line starts outside (the mesh
   lies strictly inside the grid, checked), and a far node takes the sign of the last band
   node before it.  This is exact because ``band >= spacing``: a grid segment that crosses
   the surface has both ends within ``spacing`` of it, i.e. both in the band.

The mesh must be closed (watertight, every edge shared by exactly two faces) and
consistently oriented; the constructor raises a ``ValueError`` otherwise, and ``build()``
raises if the enclosed volume is negative (faces oriented inward) or the mesh leaves the grid.

Queries (``@ti.func``, for kernels elsewhere): :meth:`MeshSDFGrid.sample` interpolates the
node fields trilinearly (cheap, O(spacing^2) accurate); :meth:`MeshSDFGrid.closest_feature`
returns the exact distance to the mesh, its closest point, triangle and barycentrics.
Memory: 96 bytes per node in f64 (56 in f32), plus the mesh.
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime

# node state
BAND = 0
FAR_OUTSIDE = 1
FAR_INSIDE = -1

# closest feature of a triangle: the face, vertex k (corner k), or edge k (corners k, k+1 mod 3)
FEATURE_FACE = 0
FEATURE_VERTEX = 1
FEATURE_EDGE = 4

_KEY_EMPTY = (1 << 63) - 1   # no triangle within the band
_MAX_WALK = 64               # closest_feature: cap on the steps of the local descent


@ti.func
def closest_point_on_triangle(p, a, b, c):
    """Closest point of triangle abc to p (Ericson 2005, Real-Time Collision Detection §5.1.5).

    Returns ``(closest, bary, feature)``: closest = bary . (a, b, c), and the Voronoi region
    it was found in, ``FEATURE_FACE``, ``FEATURE_VERTEX + k`` or ``FEATURE_EDGE + k``.
    """
    ab = b - a
    ac = c - a
    d1 = ab.dot(p - a)
    d2 = ac.dot(p - a)
    d3 = ab.dot(p - b)
    d4 = ac.dot(p - b)
    d5 = ab.dot(p - c)
    d6 = ac.dot(p - c)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    bary = ti.Vector([1.0, 0.0, 0.0])
    feature = FEATURE_VERTEX
    if d1 <= 0 and d2 <= 0:
        pass
    elif d3 >= 0 and d4 <= d3:
        bary = ti.Vector([0.0, 1.0, 0.0])
        feature = FEATURE_VERTEX + 1
    elif vc <= 0 and d1 >= 0 and d3 <= 0:
        v = d1 / (d1 - d3)
        bary = ti.Vector([1.0 - v, v, 0.0])
        feature = FEATURE_EDGE
    elif d6 >= 0 and d5 <= d6:
        bary = ti.Vector([0.0, 0.0, 1.0])
        feature = FEATURE_VERTEX + 2
    elif vb <= 0 and d2 >= 0 and d6 <= 0:
        w = d2 / (d2 - d6)
        bary = ti.Vector([1.0 - w, 0.0, w])
        feature = FEATURE_EDGE + 2
    elif va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bary = ti.Vector([0.0, 1.0 - w, w])
        feature = FEATURE_EDGE + 1
    else:
        denom = 1.0 / (va + vb + vc)
        v = vb * denom
        w = vc * denom
        bary = ti.Vector([1.0 - v - w, v, w])
        feature = FEATURE_FACE
    return bary[0] * a + bary[1] * b + bary[2] * c, bary, feature


@ti.func
def _angle(u, v):
    """Angle between u and v, accurate at 0 and pi."""
    return ti.atan2(u.cross(v).norm(), u.dot(v))


@ti.func
def _safe_normalized(v):
    n = v.norm()
    out = v * 0.0
    if n > 0:
        out = v / n
    return out


def mesh_topology(faces: np.ndarray, num_vertices: int) -> dict:
    """Edges and vertex rings of a closed, consistently oriented triangle mesh (numpy, once).

    Returns ``face_edges`` (F, 3): edge id of edge k (corners k, k+1) of each face;
    ``edge_faces`` (E, 2): the two faces of each edge; ``corner_offsets`` (V + 1,) and
    ``corners`` (3F,): CSR list of the corners ``3 * face + k`` at each vertex.
    Raises ValueError naming the defect for open, non-manifold or inconsistently oriented meshes.
    """
    f = faces.shape[0]
    directed = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)  # edge k of t: row 3t + k
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    _, first, edge_id, counts = np.unique(lo * np.int64(num_vertices) + hi, return_index=True,
                                          return_inverse=True, return_counts=True)
    if np.any(counts == 1):
        open_edges = np.flatnonzero(counts == 1)
        example = directed[first[open_edges[0]]]
        raise ValueError(
            f"faces: the mesh is not closed: {open_edges.size} edge(s) belong to a single face "
            f"(a boundary, e.g. the edge between vertices {example[0]} and {example[1]}); the "
            f"signed distance needs a watertight mesh: fill the holes (e.g. trimesh's fill_holes)")
    if np.any(counts > 2):
        bad = np.flatnonzero(counts > 2)
        example = directed[first[bad[0]]]
        raise ValueError(
            f"faces: the mesh is not manifold: {bad.size} edge(s) are shared by more than two faces "
            f"(e.g. the edge between vertices {example[0]} and {example[1]}); split it into closed "
            f"manifold parts")
    forward = np.bincount(edge_id, weights=(directed[:, 0] < directed[:, 1]), minlength=counts.size)
    if np.any(forward != 1):
        example = directed[first[np.flatnonzero(forward != 1)[0]]]
        raise ValueError(
            f"faces: the faces are not consistently oriented (the two faces at the edge between "
            f"vertices {example[0]} and {example[1]} both traverse it the same way); fix the "
            f"winding (e.g. trimesh's fix_normals)")
    by_edge = np.argsort(edge_id, kind="stable")          # each edge's two directed copies, adjacent
    edge_faces = (by_edge // 3).reshape(-1, 2)
    vertex_of_corner = faces.reshape(-1)
    corners = np.argsort(vertex_of_corner, kind="stable")
    corner_offsets = np.concatenate([[0], np.cumsum(np.bincount(vertex_of_corner, minlength=num_vertices))])
    return dict(face_edges=edge_id.reshape(f, 3), edge_faces=edge_faces,
                corner_offsets=corner_offsets, corners=corners)


@ti.data_oriented
class MeshSDFGrid:
    """Narrow-band signed distance grid of a closed triangle mesh with Taichi-resident vertices.

    Parameters: ``num_vertices``; ``faces`` (F, 3) ints, counter-clockwise seen from outside;
    ``lower``, ``upper`` (3,) the box the grid covers (body frame; the mesh must stay strictly
    inside); ``spacing`` the node spacing; ``band`` the half-width of the band of exact
    distances, ``band >= spacing`` (queries within ``q`` of the surface need
    ``band >= q + spacing``, e.g. ``band = h + spacing``).
    """

    def __init__(self, num_vertices: int, faces, lower, upper, spacing: float, band: float):
        num_vertices = int(num_vertices)
        if num_vertices < 4:
            raise ValueError(f"num_vertices: a closed mesh needs at least 4 vertices (got {num_vertices})")
        faces = np.asarray(faces)
        if (faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] < 4
                or not np.issubdtype(faces.dtype, np.integer)):
            raise ValueError(f"faces: expected an (F, 3) integer array with F >= 4, "
                             f"got {faces.dtype} {faces.shape}")
        faces = faces.astype(np.int64)
        if faces.min() < 0 or faces.max() >= num_vertices:
            raise ValueError(f"faces: vertex indices must lie in [0, num_vertices = {num_vertices}), "
                             f"got [{faces.min()}, {faces.max()}]")
        if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])):
            raise ValueError("faces: some faces repeat a vertex index (degenerate triangles); remove them")
        lower = np.asarray(lower, dtype=np.float64)
        upper = np.asarray(upper, dtype=np.float64)
        if lower.shape != (3,) or upper.shape != (3,) or not np.all(np.isfinite(np.r_[lower, upper])):
            raise ValueError(f"lower, upper: expected 3 finite numbers each, got {lower!r}, {upper!r}")
        spacing, band = float(spacing), float(band)
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"spacing: must be a positive length, got {spacing!r}")
        if not (np.isfinite(band) and band >= spacing):
            raise ValueError(f"band: must be >= spacing = {spacing} (far-node signs rely on it), "
                             f"got {band!r}")
        if np.any(upper - lower < spacing):
            raise ValueError(f"upper: must exceed lower by at least one spacing per axis, "
                             f"got {lower} .. {upper}")
        topo = mesh_topology(faces, num_vertices)
        shape = tuple(int(n) for n in np.ceil((upper - lower) / spacing - 1e-9).astype(np.int64) + 1)

        self.num_vertices, self.num_faces = num_vertices, faces.shape[0]
        self.shape = shape
        self.lower = lower
        self.upper = lower + spacing * (np.array(shape) - 1)   # the last node, >= the upper asked for
        self.spacing, self.band = spacing, band
        self.far = band + spacing                      # |phi| stored at far nodes
        self._lower = [float(v) for v in lower]        # compile-time constants for the kernels
        self._normal_tol = spacing * (1e-9 if runtime.precision() == "f64" else 1e-4)
        self._clip_pad = 1e-3 * spacing                # scatter prisms grown against rounding
        self._id_bits = max(1, (self.num_faces - 1).bit_length())
        self._key_scale = float(2 ** (62 - self._id_bits) - 1) / band

        real = runtime.real()
        self._real = real
        self.vertices = ti.Vector.field(3, real, num_vertices)
        self.faces = ti.Vector.field(3, ti.i32, self.num_faces)
        self.face_edges = ti.Vector.field(3, ti.i32, self.num_faces)
        self.edge_faces = ti.Vector.field(2, ti.i32, topo["edge_faces"].shape[0])
        self.corner_offsets = ti.field(ti.i32, num_vertices + 1)
        self.corners = ti.field(ti.i32, 3 * self.num_faces)
        self.faces.from_numpy(faces.astype(np.int32))
        self.face_edges.from_numpy(topo["face_edges"].astype(np.int32))
        self.edge_faces.from_numpy(topo["edge_faces"].astype(np.int32))
        self.corner_offsets.from_numpy(topo["corner_offsets"].astype(np.int32))
        self.corners.from_numpy(topo["corners"].astype(np.int32))

        self.face_normal = ti.Vector.field(3, real, self.num_faces)
        self.corner_angle = ti.Vector.field(3, real, self.num_faces)
        self.edge_normal = ti.Vector.field(3, real, self.edge_faces.shape[0])
        self.vertex_normal = ti.Vector.field(3, real, num_vertices)
        self.face_reach = ti.field(real, self.num_faces)    # lateral reach of each face's scatter
        self._mesh_lower = ti.Vector.field(3, real, ())    # bounding box of the mesh and its volume,
        self._mesh_upper = ti.Vector.field(3, real, ())    # read back by build(check=True)
        self._volume = ti.field(real, ())

        self.phi = ti.field(real, shape)
        self.state = ti.field(ti.i32, shape)
        self.tri = ti.field(ti.i32, shape)
        self.closest = ti.Vector.field(3, real, shape)
        self.bary = ti.Vector.field(3, real, shape)
        self.normal = ti.Vector.field(3, real, shape)
        self._key = ti.field(ti.i64, shape)

    @classmethod
    def around(cls, vertices, faces, spacing: float, band: float,
               padding: float | None = None) -> "MeshSDFGrid":
        """A grid around the bounding box of ``vertices`` grown by ``padding`` (default
        ``band + 2 spacing``), with the vertices uploaded and built."""
        x = np.asarray(vertices, dtype=np.float64)
        pad = float(band) + 2.0 * float(spacing) if padding is None else float(padding)
        grid = cls(len(x), faces, x.min(axis=0) - pad, x.max(axis=0) + pad, spacing, band)
        grid.set_vertices(x)
        grid.build()
        return grid

    def set_vertices(self, x) -> None:
        """Upload vertex positions (num_vertices, 3) from numpy; call :meth:`build` next."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.num_vertices, 3) or not np.all(np.isfinite(x)):
            raise ValueError(f"x: expected {self.num_vertices} finite vertex positions of shape "
                             f"({self.num_vertices}, 3), got shape {x.shape}")
        self.vertices.from_numpy(x.astype(runtime.np_real()))

    def build(self, check: bool = True) -> None:
        """Recompute pseudo-normals and every node field from :attr:`vertices`.

        ``check`` (default) reads back the mesh's bounding box and volume to verify that the
        mesh lies strictly inside the grid and encloses a positive volume, raising ValueError
        otherwise; ``check=False`` skips that host read for a caller who guarantees both.
        """
        self._pseudo_normals()
        if check:
            self._measure()
            lo, hi = self._mesh_lower.to_numpy(), self._mesh_upper.to_numpy()
            volume = float(self._volume[None])
            if np.any(lo <= self.lower) or np.any(hi >= self.upper):
                raise ValueError(
                    f"vertices: the mesh (bounding box {lo} .. {hi}) must lie strictly inside the "
                    f"grid {self.lower} .. {self.upper}; enlarge lower/upper (by band + spacing or more)")
            if not volume > 0:
                raise ValueError(f"vertices: the mesh encloses a non-positive volume ({volume:.3g}): its "
                                 f"faces point inward; reverse the winding (faces[:, ::-1])")
        self._scatter()
        self._resolve()
        self._sweep_far_signs()

    # ------------------------------------------------------------------ per-build kernels

    @ti.func
    def _corners(self, t):
        f = self.faces[t]
        return self.vertices[f[0]], self.vertices[f[1]], self.vertices[f[2]]

    @ti.func
    def _node(self, I):
        return ti.Vector(self._lower) + self.spacing * ti.cast(I, self._real)

    @ti.kernel
    def _pseudo_normals(self):
        for t in self.faces:
            a, b, c = self._corners(t)
            self.face_normal[t] = _safe_normalized((b - a).cross(c - a))
            angle_a, angle_b = _angle(b - a, c - a), _angle(c - b, a - b)
            self.corner_angle[t] = ti.Vector([angle_a, angle_b, ti.math.pi - angle_a - angle_b])
        for e in self.edge_faces:
            f = self.edge_faces[e]
            self.edge_normal[e] = _safe_normalized(self.face_normal[f[0]] + self.face_normal[f[1]])
        for v in self.vertex_normal:
            n = ti.Vector([0.0, 0.0, 0.0])
            for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                corner = self.corners[s]
                n += self.corner_angle[corner // 3][corner % 3] * self.face_normal[corner // 3]
            self.vertex_normal[v] = _safe_normalized(n)
        for t in self.faces:
            # x - x* lies within theta_t of +-n_t (the widest angle between n_t and a face sharing
            # a vertex with t; module docstring), so x is within band sin(theta_t) of t beside it
            n = self.face_normal[t]
            cos_min = 1.0 + 0.0 * n[0]
            for k in range(3):
                v = self.faces[t][k]
                for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                    cos_min = ti.min(cos_min, n.dot(self.face_normal[self.corners[s] // 3]))
            reach = self.band
            if cos_min > 0:
                reach *= ti.sqrt(ti.max(1.0 - cos_min * cos_min, 0.0))
            self.face_reach[t] = reach + self._clip_pad

    @ti.kernel
    def _measure(self):
        self._mesh_lower[None] = ti.Vector([ti.math.inf, ti.math.inf, ti.math.inf])
        self._mesh_upper[None] = -ti.Vector([ti.math.inf, ti.math.inf, ti.math.inf])
        self._volume[None] = 0.0
        for t in self.faces:
            a, b, c = self._corners(t)
            o = ti.Vector(self._lower)
            self._volume[None] += (a - o).dot((b - o).cross(c - o)) / 6.0
            ti.atomic_min(self._mesh_lower[None], ti.min(a, b, c))
            ti.atomic_max(self._mesh_upper[None], ti.max(a, b, c))

    @ti.func
    def _clip_row(self, k0, k1, x0, m, c):
        """Narrow the node range [k0, k1] (floats) of the z-row through x0 to m . x <= c."""
        slope = m[2] * self.spacing
        rhs = c - m.dot(x0)
        if slope > 0:
            k1 = ti.min(k1, rhs / slope)
        elif slope < 0:
            k0 = ti.max(k0, rhs / slope)
        elif rhs < 0:
            k1 = k0 - 1.0
        return k0, k1

    @ti.kernel
    def _scatter(self):
        for I in ti.grouped(self._key):
            self._key[I] = ti.i64(_KEY_EMPTY)
        for t in self.faces:
            a, b, c = self._corners(t)
            n = self.face_normal[t]
            reach = self.face_reach[t]
            slab = self.band + self._clip_pad
            # the prism |n.(x - a)| <= band, within `reach` of t beside it: its bounding box (the
            # lateral disc of radius reach spans reach sqrt(1 - n_d^2) along axis d) ...
            extent = reach * ti.sqrt(ti.max(1.0 - n * n, 0.0)) + slab * ti.abs(n)
            origin = ti.Vector(self._lower)
            top = ti.cast(ti.Vector(self.shape) - 1, self._real)
            lo = ti.cast(ti.max(ti.ceil((ti.min(a, b, c) - extent - origin) / self.spacing), 0.0), ti.i32)
            hi = ti.cast(ti.min(ti.floor((ti.max(a, b, c) + extent - origin) / self.spacing), top), ti.i32)
            # ... and, row by row along z, its faces: the slab and the edges pushed out by reach
            # (outward edge normals m = edge x n; their corners reach a little further: harmless)
            m0 = _safe_normalized((b - a).cross(n))
            m1 = _safe_normalized((c - b).cross(n))
            m2 = _safe_normalized((a - c).cross(n))
            for i, j in ti.ndrange((lo[0], hi[0] + 1), (lo[1], hi[1] + 1)):
                x0 = self._node(ti.Vector([i, j, 0]))
                k0, k1 = ti.cast(lo[2], self._real), ti.cast(hi[2], self._real)
                k0, k1 = self._clip_row(k0, k1, x0, n, n.dot(a) + slab)
                k0, k1 = self._clip_row(k0, k1, x0, -n, slab - n.dot(a))
                k0, k1 = self._clip_row(k0, k1, x0, m0, m0.dot(a) + reach)
                k0, k1 = self._clip_row(k0, k1, x0, m1, m1.dot(b) + reach)
                k0, k1 = self._clip_row(k0, k1, x0, m2, m2.dot(c) + reach)
                k0, k1 = ti.min(k0, top[2] + 1.0), ti.max(k1, -1.0)     # finite before the casts
                for k in range(ti.cast(ti.ceil(k0), ti.i32), ti.cast(ti.floor(k1), ti.i32) + 1):
                    x = self._node(ti.Vector([i, j, k]))
                    p, _, _ = closest_point_on_triangle(x, a, b, c)
                    d2 = (x - p).norm_sqr()
                    if d2 <= self.band * self.band:
                        quantum = ti.cast(ti.sqrt(d2) * self._key_scale, ti.i64)
                        key = (quantum << self._id_bits) | ti.cast(t, ti.i64)
                        if key < self._key[i, j, k]:   # skip most atomics
                            ti.atomic_min(self._key[i, j, k], key)

    @ti.func
    def _pseudo_normal(self, t, feature):
        n = self.face_normal[t]
        if feature >= FEATURE_EDGE:
            n = self.edge_normal[self.face_edges[t][feature - FEATURE_EDGE]]
        elif feature >= FEATURE_VERTEX:
            n = self.vertex_normal[self.faces[t][feature - FEATURE_VERTEX]]
        return n

    @ti.func
    def _signed(self, x, t):
        """Exact signed distance from x to triangle t (sign from the closest feature's
        pseudo-normal), the unit gradient, the closest point and its barycentrics."""
        a, b, c = self._corners(t)
        p, bary, feature = closest_point_on_triangle(x, a, b, c)
        pseudo = self._pseudo_normal(t, feature)
        diff = x - p
        sign = 1.0
        if diff.dot(pseudo) < 0:
            sign = -1.0
        dist = diff.norm()
        normal = pseudo
        if dist > self._normal_tol:
            normal = sign * diff / dist
        return sign * dist, normal, p, bary

    @ti.kernel
    def _resolve(self):
        mask = (ti.i64(1) << self._id_bits) - 1
        for I in ti.grouped(self._key):
            key = self._key[I]
            x = self._node(I)
            if key != ti.i64(_KEY_EMPTY):
                t = ti.cast(key & mask, ti.i32)
                phi, normal, p, bary = self._signed(x, t)
                self.phi[I], self.normal[I], self.closest[I], self.bary[I] = phi, normal, p, bary
                self.tri[I] = t
                self.state[I] = BAND
            else:   # far: the sweep sets the sign
                self.phi[I] = self.far
                self.normal[I] = x * 0.0
                self.closest[I] = x
                self.bary[I] = x * 0.0
                self.tri[I] = -1
                self.state[I] = FAR_OUTSIDE

    @ti.kernel
    def _sweep_far_signs(self):
        for i, j in ti.ndrange(self.shape[0], self.shape[1]):
            outside = 1      # node k = 0 lies on the grid's face, outside the mesh
            for k in range(self.shape[2]):
                if self.state[i, j, k] == BAND:
                    outside = 1 if self.phi[i, j, k] >= 0 else 0
                elif outside == 0:
                    self.phi[i, j, k] = -self.far
                    self.state[i, j, k] = FAR_INSIDE

    # ------------------------------------------------------------------ queries (ti.func)

    @ti.func
    def _cell(self, x):
        """Cell of x: its lower corner, the fractional position in it, whether x is in the grid."""
        q = (x - ti.Vector(self._lower)) / self.spacing
        inside = 1
        for d in ti.static(range(3)):
            if q[d] < 0 or q[d] > self.shape[d] - 1:
                inside = 0
        base = ti.min(ti.max(ti.cast(ti.floor(q), ti.i32), 0), ti.Vector(self.shape) - 2)
        return base, q - ti.cast(base, self._real), inside

    @ti.func
    def sample(self, x):
        """Trilinear interpolation at x: ``(phi, normal, in_band)``.

        ``normal`` is the normalised trilinear blend of the node normals (each the exact unit
        gradient of the mesh SDF at its node), smoother and more accurate near the surface than
        the gradient of the trilinear phi; far nodes contribute 0.  ``in_band`` is 1 when all 8
        cell corners are band nodes (then phi interpolates exact distances), else 0.  Points
        outside the grid get ``phi = +far``, a zero normal and ``in_band = 0``.
        """
        base, frac, inside = self._cell(x)
        phi = self.far + 0.0 * x[0]
        normal = x * 0.0
        in_band = 0
        if inside:
            phi = 0.0
            in_band = 1
            for o in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                w = 1.0 + 0.0 * x[0]
                for d in ti.static(range(3)):
                    w *= frac[d] if o[d] == 1 else 1.0 - frac[d]
                phi += w * self.phi[base + o]
                normal += w * self.normal[base + o]
                if self.state[base + o] != BAND:
                    in_band = 0
            normal = _safe_normalized(normal)
        return phi, normal, in_band

    @ti.func
    def _distance2(self, x, t):
        a, b, c = self._corners(t)
        p, _, _ = closest_point_on_triangle(x, a, b, c)
        return (x - p).norm_sqr()

    @ti.func
    def closest_feature(self, x):
        """Exact signed distance at x from the mesh itself: ``(phi, normal, closest, tri, bary)``.

        Candidates are the triangles of the band nodes among the 8 corners of x's cell.  From
        the nearest, a descent moves to any triangle sharing a vertex with the current one while
        that is strictly closer.  It ends at a triangle closer than all its neighbours; within
        the band of a fine mesh (band below the reach of the surface it approximates), the
        competing local minima of the distance sit across an edge or a vertex of the facet
        (inside near a convex crease, outside near a concave one), so this is the closest
        triangle.  Sign from the closest feature's pseudo-normal; ``normal`` is the unit
        gradient of the mesh SDF.  Guaranteed to find candidates for
        ``|phi(x)| <= band - spacing * sqrt(3) / 2`` (a corner then lies in the band); with no
        band corner it returns ``tri = -1``, the nearest node's ``phi`` (``+-far``; ``+far``
        outside the grid), a zero normal, ``closest = x``, ``bary = 0``.
        """
        base, frac, inside = self._cell(x)
        best, best_d2 = -1, ti.math.inf
        phi = self.far + 0.0 * x[0]
        if inside:
            phi = self.phi[base + ti.cast(ti.round(frac), ti.i32)]
            for o in range(8):
                t = self.tri[base + ti.Vector([o & 1, (o >> 1) & 1, o >> 2])]
                if t >= 0 and t != best:
                    d2 = self._distance2(x, t)
                    if d2 < best_d2:
                        best, best_d2 = t, d2
        improved = best >= 0
        steps = 0
        while improved and steps < _MAX_WALK:   # strictly decreasing: the cap is only a guard
            improved = False
            steps += 1
            current = best
            for k in range(3):
                v = self.faces[current][k]
                for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                    t = self.corners[s] // 3
                    if t != current:
                        d2 = self._distance2(x, t)
                        if d2 < best_d2:
                            best, best_d2, improved = t, d2, True
        normal, closest, bary = x * 0.0, x, x * 0.0
        if best >= 0:
            phi, normal, closest, bary = self._signed(x, best)
        return phi, normal, closest, best, bary
