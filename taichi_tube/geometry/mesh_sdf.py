"""Narrow-band signed distance grids of closed triangle meshes, built in Taichi (paper §5).

Every mesh of a scene lives in one :class:`~taichi_tube.geometry.mesh_layout.MeshLayout` (vertices and
faces concatenated, per-mesh offsets), and :class:`MeshSDF` keeps one grid per mesh in shared 1-D node
fields with small per-mesh fields (node offset, lower corner, shape, spacing, band), so its kernels
compile once for any number of meshes.  Connectivity is fixed: its topology (edges, vertex rings) is
computed once in numpy at construction; :meth:`MeshSDF.build` (m) recomputes everything else of mesh m
from its current positions (the kernels get mesh m's face, vertex and node ranges), so a deforming mesh
is refreshed by writing new positions and calling ``refresh(m)`` (its narrow band only, below) or
``build(m)`` again, and the other meshes are untouched.

Grid of mesh m: nodes ``lower + spacing * (i, j, k)``, ``n = ceil((upper - lower) / spacing) + 1`` per
axis (the last node at or beyond ``upper``), in the solid's body frame, stored in rows
``node_begin + (i n_y + j) n_z + k`` (:class:`MeshGrid`).  Per node:

- ``phi``   signed distance to the *mesh* (> 0 outside = in the fluid, < 0 inside); exact
            (to rounding) for band nodes, ``+-(band + spacing)`` for far nodes;
- ``state`` ``BAND`` (``|phi| <= band``), ``FAR_OUTSIDE`` or ``FAR_INSIDE``;
- ``tri``   global id of the triangle holding the closest point, -1 for far nodes (ties: any one);
- ``closest``, ``bary``  the closest point and its barycentrics in ``tri`` (far: the node, 0);
- ``normal`` unit grad phi of the mesh SDF, ``sign * (x - x*) / |x - x*|``, or the closest
            feature's pseudo-normal where the node lies on the surface (far nodes: 0).

Build of mesh m, all in Taichi:
1. face normals and corner angles; angle-weighted vertex pseudo-normals and edge
   pseudo-normals (sum of the two face normals), Baerentzen & Aanaes (2005);
2. scatter, parallel over mesh m's triangles: each node within ``band`` of a triangle t that t can be
   closest to gets the key ``quantised distance << id_bits | t`` by ``atomic_min`` (one pass;
   the winner is the closest triangle up to a distance quantum ``band / 2^(62 - id_bits)``,
   far below rounding; t and id_bits are mesh m's own, so a mesh's grid is the same bit for bit
   whichever meshes share the fields).  Which nodes t can be closest to: if x* on t is the closest
   point of x, then x - x* lies in the normal cone at x*, and that lies in +-cone(normals of the faces
   at x*'s feature).  For a face that is n; for an edge, the 2D wedge of its two normals; for
   a vertex, were neither +-(x - x*) in the cone of its face normals, these would lie in a
   half-space {u . n >= 0} with u normal to x - x*, and the fan of edges e, all in the
   half-space (x - x*) . e <= 0, would have to wind monotonically about u: impossible short of
   a degenerate fan.  So x - x* is within the widest angle theta_t between n_t and a face
   sharing a vertex with t: x lies in the prism |n_t . (x - a)| <= band, at most
   ``band sin(theta_t)`` beside t (``face_reach``; ``band`` where theta_t >= 90 degrees, as at
   a box's corners).  theta_t is bounded through the vertices (triangle inequality on the sphere
   of directions): a face sharing vertex v with t is within alpha_v of the pseudo-normal n_v,
   alpha_v the widest angle between n_v and v's faces, so theta_t <= max_v (angle(n_t, n_v) + alpha_v).  On a 50k-face torus this visits ~4 nodes per triangle instead of the
   ~140 within band of it, with identical results (tests compare every band node with brute
   force on rough and sharp meshes);
3. per band node: exact closest point (Ericson 2005, §5.1.5) on the winning triangle; the
   sign is that of ``(x - x*) . N`` with N the pseudo-normal of the closest feature (face,
   edge or vertex), which is correct for any closed, outward-oriented mesh;
4. far nodes, parallel over z-lines and serial along each: a line starts outside (the mesh
   lies strictly inside the grid, checked), and a far node takes the sign of the last band
   node before it.  This is exact because ``band >= spacing``: a grid segment that crosses
   the surface has both ends within ``spacing`` of it, i.e. both in the band.

Narrow-band refresh (:meth:`MeshSDF.refresh`, a deforming mesh every step): its cost grows with
the band, not with the grid.  Each mesh keeps the list of its band rows (two shared 1-D lists over
all nodes, used in turn, rows ``node_begin ..`` of each, and a count per mesh and list), and between
builds every key of a non-band node is empty.  The scatter appends a row to the new list when its
``atomic_min`` finds the key empty (the first triangle to reach it: each row once), so a build
never scans the grid for its band.  A refresh of mesh m then (a) empties the keys of the old list's
rows only, (b) scatters as above, (c) resolves the new list only, (d) sets the far value at the old
list's rows whose key stayed empty (they left the band), with the sign of their old phi, and
(e) leaves every other node as it was: far, with its sign.  Steps 1-3 are those of a full build,
so band nodes come out bit for bit as a full build makes them.

Why the far signs stay right.  Let D be the largest vertex displacement since the previous build
of mesh m (full or narrow), and let the vertices move along straight lines from there to now (the
real path does not matter, only the two end states).  Every surface point, a barycentric blend of
vertices, moves by at most D.  The winding number of a node x is an integer that changes only when
the moving surface passes through x; if it did, at some instant a surface point sat on x, and it
is now within D of x, so ``|phi(x)| <= D``.  A node that is far now has ``|phi| > band``; so with
``D < band`` its sign is that of the previous build, which its state holds (far node) or its
phi (band node: the exact sign), and by induction every far sign is right.  A refresh measures D
on the device (the positions of the last build are kept) and refreshes narrowly only while
``D < band - spacing``, else it builds in full.  The margin of one spacing stands for rounding (a
far node's distance, computed in the working precision from the rounded vertices, exceeds band
only up to rounding; one spacing is far above that), and costs nothing in practice: a mesh moves
by less than a particle radius per step (CFL), while ``band - spacing`` is over a support radius
(mesh solids: ``reach + margin``, solids/mesh_set.py).  The check is per build, not cumulative:
a mesh that drifts far over many steps refreshes narrowly at every one.

Each mesh must be closed (watertight, every edge shared by exactly two faces) and
consistently oriented; the constructor raises a ``ValueError`` otherwise, and ``build(m)``
raises if the enclosed volume is negative (faces oriented inward) or the mesh leaves its grid.

Queries (``@ti.func``, for kernels elsewhere, mesh index m at run time): :meth:`MeshSDF.sample`
interpolates the node fields trilinearly (cheap, O(spacing^2) accurate); :meth:`MeshSDF.closest_feature`
returns the exact distance to the mesh, its closest point, triangle and barycentrics.
Memory: 104 bytes per node in f64 (64 in f32), plus the meshes.
"""
from dataclasses import dataclass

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
_CHUNK = 256                 # faces or vertices per partial sum of a reduction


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


@ti.func
def _dominant_axis(n):
    """The axis along which |n| is largest (0, 1 or 2)."""
    axis = 2
    if ti.abs(n[0]) >= ti.abs(n[1]) and ti.abs(n[0]) >= ti.abs(n[2]):
        axis = 0
    elif ti.abs(n[1]) >= ti.abs(n[2]):
        axis = 1
    return axis


@ti.func
def _cycled(v, axis):
    """v's components cycled so that ``axis`` comes last: (v[axis + 1], v[axis + 2], v[axis]), mod 3."""
    out = v
    if axis == 0:
        out = ti.Vector([v[1], v[2], v[0]])
    elif axis == 1:
        out = ti.Vector([v[2], v[0], v[1]])
    return out


@ti.func
def _uncycled(w, axis):
    """The inverse of :func:`_cycled`."""
    out = w
    if axis == 0:
        out = ti.Vector([w[2], w[0], w[1]])
    elif axis == 1:
        out = ti.Vector([w[1], w[2], w[0]])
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


def concatenated_topology(layout) -> dict:
    """:func:`mesh_topology` of every mesh of a :class:`MeshLayout`, concatenated with global ids
    (faces, edges, vertices, corners ``3 * face + k``) and ``edge_begin`` (M + 1) per mesh."""
    parts = [mesh_topology(f, layout.vertex_count(m)) for m, f in enumerate(layout.faces_np)]
    edge_begin = np.concatenate([[0], np.cumsum([p["edge_faces"].shape[0] for p in parts])]).astype(np.int64)
    corner_base = 3 * layout.face_begin
    return dict(
        edge_begin=edge_begin,
        face_edges=np.concatenate([p["face_edges"] + edge_begin[m] for m, p in enumerate(parts)]),
        edge_faces=np.concatenate([p["edge_faces"] + layout.face_begin[m] for m, p in enumerate(parts)]),
        corner_offsets=np.concatenate([p["corner_offsets"][:-1] + corner_base[m] for m, p in enumerate(parts)]
                                      + [[corner_base[-1]]]),
        corners=np.concatenate([p["corners"] + corner_base[m] for m, p in enumerate(parts)]))


@dataclass(frozen=True)
class MeshGrid:
    """Where mesh m's grid lies (body frame) and which rows of the flattened node fields are its nodes:
    node (i, j, k) is row ``node_begin + (i * shape[1] + j) * shape[2] + k``."""
    lower: np.ndarray
    upper: np.ndarray            # the last node, >= the upper asked for
    shape: tuple
    spacing: float
    band: float
    node_begin: int

    @property
    def far(self) -> float:
        """|phi| stored at far nodes."""
        return self.band + self.spacing

    @property
    def num_nodes(self) -> int:
        return int(np.prod(self.shape))

    @property
    def node_end(self) -> int:
        return self.node_begin + self.num_nodes

    def nodes(self) -> np.ndarray:
        """Positions of the nodes (num_nodes, 3) in row order."""
        axes = [self.lower[d] + self.spacing * np.arange(self.shape[d]) for d in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _grid_of(m: int, lower, upper, spacing, band, node_begin: int) -> MeshGrid:
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    if lower.shape != (3,) or upper.shape != (3,) or not np.all(np.isfinite(np.r_[lower, upper])):
        raise ValueError(f"lower, upper (mesh {m}): expected 3 finite numbers each, got {lower!r}, {upper!r}")
    spacing, band = float(spacing), float(band)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing (mesh {m}): must be a positive length, got {spacing!r}")
    if not (np.isfinite(band) and band >= spacing):
        raise ValueError(f"band (mesh {m}): must be >= spacing = {spacing} (far-node signs rely on it), "
                         f"got {band!r}")
    if np.any(upper - lower < spacing):
        raise ValueError(f"upper (mesh {m}): must exceed lower by at least one spacing per axis, "
                         f"got {lower} .. {upper}")
    shape = tuple(int(n) for n in np.ceil((upper - lower) / spacing - 1e-9).astype(np.int64) + 1)
    return MeshGrid(lower, lower + spacing * (np.array(shape) - 1), shape, spacing, band, node_begin)


@ti.data_oriented
class MeshSDF:
    """Narrow-band signed distance grids of all meshes of a :class:`MeshLayout`, one grid per mesh.

    ``grids``: one ``(lower, upper, spacing, band)`` per mesh: the box its grid covers (body frame; the
    mesh must stay strictly inside), the node spacing and the half-width of the band of exact distances,
    ``band >= spacing`` (queries within ``q`` of the surface need ``band >= q + spacing``, e.g.
    ``band = h + spacing``).  Node fields are 1-D over the nodes of all grids (:class:`MeshGrid` says
    which rows are mesh m's); ``tri`` holds global triangle ids.  :meth:`build` (m) rebuilds mesh m alone,
    :meth:`refresh` (m) the same in its narrow band (module docstring).
    """

    def __init__(self, layout, grids):
        grids = list(grids)
        if len(grids) != layout.num_meshes:
            raise ValueError(f"grids: expected one (lower, upper, spacing, band) per mesh ({layout.num_meshes}), "
                             f"got {len(grids)}")
        for m in range(layout.num_meshes):
            if layout.vertex_count(m) < 4 or layout.face_count(m) < 4:
                raise ValueError(f"faces (mesh {m}): a closed mesh needs at least 4 vertices and 4 faces "
                                 f"(got {layout.vertex_count(m)}, {layout.face_count(m)})")
            f = layout.faces_np[m]
            if np.any((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])):
                raise ValueError(f"faces (mesh {m}): some faces repeat a vertex index (degenerate triangles); "
                                 f"remove them")
        topo = concatenated_topology(layout)
        self.layout = layout
        self.grids = []
        for m, (lower, upper, spacing, band) in enumerate(grids):
            begin = self.grids[-1].node_end if self.grids else 0
            self.grids.append(_grid_of(m, lower, upper, spacing, band, begin))
        self.num_meshes = layout.num_meshes
        self.num_nodes = self.grids[-1].node_end
        self.edge_begin = topo["edge_begin"]
        self._normal_tol = 1e-9 if runtime.precision() == "f64" else 1e-4   # x spacing
        id_bits = [max(1, (layout.face_count(m) - 1).bit_length()) for m in range(layout.num_meshes)]

        real = runtime.real()
        self._real = real
        num_faces, num_edges = layout.num_faces, topo["edge_faces"].shape[0]
        self.face_edges = ti.Vector.field(3, ti.i32, num_faces)
        self.edge_faces = ti.Vector.field(2, ti.i32, num_edges)
        self.corner_offsets = ti.field(ti.i32, layout.num_vertices + 1)
        self.corners = ti.field(ti.i32, 3 * num_faces)
        self.edge_offset = ti.field(ti.i32, self.num_meshes + 1)
        for name in ("face_edges", "edge_faces", "corner_offsets", "corners"):
            getattr(self, name).from_numpy(topo[name].astype(np.int32))
        self.edge_offset.from_numpy(self.edge_begin.astype(np.int32))

        self.face_normal = ti.Vector.field(3, real, num_faces)
        self.corner_angle = ti.Vector.field(3, real, num_faces)
        self.edge_normal = ti.Vector.field(3, real, num_edges)
        self.vertex_normal = ti.Vector.field(3, real, layout.num_vertices)
        self.face_reach = ti.field(real, num_faces)      # lateral reach of each face's scatter
        self.vertex_cone = ti.field(real, layout.num_vertices)   # cos of the widest angle n_v to v's faces
        self.built_vertices = ti.Vector.field(3, real, layout.num_vertices)   # positions of the last build
        # bounding box of the mesh (0:3, 3:6), its volume (6) and the largest vertex displacement since
        # the last build (7): read back in one piece by refresh and build(check=True)
        self._measures = ti.field(real, 8)

        # per mesh: where its grid lies and which node rows are its
        self.grid_lower = ti.Vector.field(3, real, self.num_meshes)
        self.grid_shape = ti.Vector.field(3, ti.i32, self.num_meshes)
        self.grid_spacing = ti.field(real, self.num_meshes)
        self.grid_band = ti.field(real, self.num_meshes)
        self.key_scale = ti.field(real, self.num_meshes)     # distance quantum^-1 of the scatter keys,
        self.id_bits = ti.field(ti.i32, self.num_meshes)     # which hold mesh m's own triangle ids
        self.node_offset = ti.field(ti.i32, self.num_meshes + 1)
        self.grid_lower.from_numpy(np.stack([g.lower for g in self.grids]).astype(runtime.np_real()))
        self.grid_shape.from_numpy(np.array([g.shape for g in self.grids], dtype=np.int32))
        self.grid_spacing.from_numpy(np.array([g.spacing for g in self.grids], dtype=runtime.np_real()))
        self.grid_band.from_numpy(np.array([g.band for g in self.grids], dtype=runtime.np_real()))
        scales = [float(2 ** (62 - bits) - 1) / g.band for g, bits in zip(self.grids, id_bits)]
        self.key_scale.from_numpy(np.array(scales, dtype=runtime.np_real()))
        self.id_bits.from_numpy(np.array(id_bits, dtype=np.int32))
        self.node_offset.from_numpy(np.array([g.node_begin for g in self.grids] + [self.num_nodes], dtype=np.int32))

        n = self.num_nodes
        self.phi = ti.field(real, n)
        self.state = ti.field(ti.i32, n)
        self.tri = ti.field(ti.i32, n)
        self.closest = ti.Vector.field(3, real, n)
        self.bary = ti.Vector.field(3, real, n)
        self.normal = ti.Vector.field(3, real, n)
        self._key = ti.field(ti.i64, n)
        # band lists, used in turn per mesh: list s of mesh m is band_rows[s, node_begin + i], i < band_count[m, s]
        self.band_rows = ti.field(ti.i32, (2, n))
        self.band_count = ti.field(ti.i32, (self.num_meshes, 2))
        self._band_side = [0] * self.num_meshes      # the list holding mesh m's band now
        self._band_listed = [False] * self.num_meshes  # keys and list match the node fields: refresh may be narrow
        self._measured_box = [None] * self.num_meshes

    @classmethod
    def around(cls, meshes, spacing: float, band: float, padding: float | None = None) -> "MeshSDF":
        """Grids around the bounding boxes of ``meshes = [(vertices, faces), ...]`` grown by ``padding``
        (default ``band + 2 spacing``), one spacing and band for all, vertices uploaded and built."""
        from taichi_tube.geometry.mesh_layout import MeshLayout
        meshes = [(np.asarray(v, dtype=np.float64), f) for v, f in meshes]
        pad = float(band) + 2.0 * float(spacing) if padding is None else float(padding)
        layout = MeshLayout([(len(v), f) for v, f in meshes])
        sdf = cls(layout, [(v.min(axis=0) - pad, v.max(axis=0) + pad, spacing, band) for v, _ in meshes])
        for m, (v, _) in enumerate(meshes):
            layout.set_vertices(m, v)
            sdf.build(m)
        return sdf

    def node_fields(self, m: int) -> dict:
        """Mesh m's node fields as numpy arrays of its grid's shape (a host read: tests, tools, the disk
        cache); ``tri`` in mesh m's own face numbering (-1 for far nodes)."""
        g = self.grids[m]
        rows = slice(g.node_begin, g.node_end)
        out = {name: getattr(self, name).to_numpy()[rows]
               for name in ("phi", "state", "tri", "closest", "bary", "normal")}
        out["tri"] = np.where(out["tri"] >= 0, out["tri"] - self.layout.face_begin[m], -1)
        return {name: a.reshape(g.shape + a.shape[1:]) for name, a in out.items()}

    def build(self, m: int, check: bool = True) -> None:
        """Recompute mesh m's pseudo-normals and node fields from its vertices (other meshes untouched).

        ``check`` (default) reads back the mesh's bounding box and volume to verify that the mesh lies
        strictly inside its grid and encloses a positive volume, raising ValueError otherwise;
        ``check=False`` skips that host read for a caller who guarantees both.
        """
        if check:
            self._check(m, self._measure_now(m))
        self._rebuild(m, narrow=False)

    def refresh(self, m: int, check: bool = True) -> bool:
        """Bring mesh m's grid up to its current vertices, in its narrow band where that is exact (module
        docstring: a build of mesh m came before and no vertex moved by ``band - spacing`` or more since),
        else by a full :meth:`build`.  Returns True for a narrow refresh.  Node fields equal a full build's.

        One host read of 8 numbers (the displacement; with ``check``, also the bounding box and volume,
        verified as in :meth:`build`); ``check=False`` suits a caller who sized the grid to hold every frame.
        """
        if not self._band_listed[m]:
            self.build(m, check=check)
            return False
        measures = self._measure_now(m)
        if check:
            self._check(m, measures)
        g = self.grids[m]
        narrow = bool(measures[7] < g.band - g.spacing)
        self._rebuild(m, narrow=narrow)
        return narrow

    def _measure_now(self, m: int) -> np.ndarray:
        """Mesh m's bounding box, volume and largest move since its last build (8 numbers, one host read)."""
        self._measure(m)
        measures = self._measures.to_numpy()
        self._measured_box[m] = (measures[0:3].astype(np.float64), measures[3:6].astype(np.float64))
        return measures

    def measured_box(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Mesh m's vertex bounding box (lo, hi) at its last checked build or refresh (no device read)."""
        return self._measured_box[m]

    def invalidate_band(self, m: int) -> None:
        """Mesh m's node fields were written from elsewhere (e.g. loaded from a disk cache): its keys and band
        list no longer match them, so its next :meth:`refresh` is a full build."""
        self._band_listed[m] = False

    def band_side(self, m: int) -> int:
        """Which of the two band lists holds mesh m's band now (the other: the one before the last build)."""
        return self._band_side[m]

    def band_list(self, m: int) -> np.ndarray:
        """Mesh m's band rows, local to its grid, sorted (a host read: tests, tools)."""
        g, side = self.grids[m], self._band_side[m]
        count = int(self.band_count[m, side])
        return np.sort(self.band_rows.to_numpy()[side, g.node_begin:g.node_begin + count] - g.node_begin)

    def _check(self, m: int, measures: np.ndarray) -> None:
        g = self.grids[m]
        lo, hi, volume = measures[0:3], measures[3:6], float(measures[6])
        if np.any(lo <= g.lower) or np.any(hi >= g.upper):
            raise ValueError(
                f"vertices (mesh {m}): the mesh (bounding box {lo} .. {hi}) must lie strictly inside the "
                f"grid {g.lower} .. {g.upper}; enlarge lower/upper (by band + spacing or more)")
        if not volume > 0:
            raise ValueError(f"vertices (mesh {m}): the mesh encloses a non-positive volume ({volume:.3g}): "
                             f"its faces point inward; reverse the winding (faces[:, ::-1])")

    def _rebuild(self, m: int, narrow: bool) -> None:
        """Steps 1-4 of a full build, or the narrow refresh (module docstring); the band goes to the other list."""
        old = self._band_side[m]
        self._pseudo_normals(m)
        self._clear_keys(m, old, narrow)
        self._scatter(m, 1 - old)
        self._resolve(m, 1 - old)
        if narrow:
            self._leave_band(m, old)
        else:
            self._sweep_far_signs(m)
        self._band_side[m] = 1 - old
        self._band_listed[m] = True

    # ------------------------------------------------------------------ per-build kernels (mesh m's ranges)

    @ti.func
    def _corners(self, t):
        f = self.layout.faces[t]
        return self.layout.vertices[f[0]], self.layout.vertices[f[1]], self.layout.vertices[f[2]]

    @ti.func
    def _node(self, m, I):
        return self.grid_lower[m] + self.grid_spacing[m] * ti.cast(I, self._real)

    @ti.func
    def _row(self, m, I):
        """Flat node row of node I = (i, j, k) of mesh m's grid."""
        shape = self.grid_shape[m]
        return self.node_offset[m] + (I[0] * shape[1] + I[1]) * shape[2] + I[2]

    @ti.func
    def node_index(self, m, row):
        """(i, j, k) of the flat node row ``row`` of mesh m's grid."""
        shape = self.grid_shape[m]
        local = row - self.node_offset[m]
        return ti.Vector([local // (shape[1] * shape[2]), (local // shape[2]) % shape[1], local % shape[2]])

    @ti.func
    def node_position(self, m, row):
        return self._node(m, self.node_index(m, row))

    @ti.kernel
    def _pseudo_normals(self, m: ti.i32):
        f0, f1 = self.layout.face_offset[m], self.layout.face_offset[m + 1]
        for t in range(f0, f1):
            a, b, c = self._corners(t)
            self.face_normal[t] = _safe_normalized((b - a).cross(c - a))
            angle_a, angle_b = _angle(b - a, c - a), _angle(c - b, a - b)
            self.corner_angle[t] = ti.Vector([angle_a, angle_b, ti.math.pi - angle_a - angle_b])
        for e in range(self.edge_offset[m], self.edge_offset[m + 1]):
            f = self.edge_faces[e]
            self.edge_normal[e] = _safe_normalized(self.face_normal[f[0]] + self.face_normal[f[1]])
        for v in range(self.layout.vertex_offset[m], self.layout.vertex_offset[m + 1]):
            n = ti.Vector([0.0, 0.0, 0.0])
            for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                corner = self.corners[s]
                n += self.corner_angle[corner // 3][corner % 3] * self.face_normal[corner // 3]
            n = _safe_normalized(n)
            cos_alpha = 1.0 + 0.0 * n[0]          # alpha_v: the widest angle between n_v and v's faces
            for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                cos_alpha = ti.min(cos_alpha, n.dot(self.face_normal[self.corners[s] // 3]))
            self.vertex_normal[v] = n
            self.vertex_cone[v] = cos_alpha
            self.built_vertices[v] = self.layout.vertices[v]     # the next refresh measures moves from here
        band, pad = self.grid_band[m], 1e-3 * self.grid_spacing[m]    # scatter prisms grown against rounding
        for t in range(f0, f1):
            # x - x* lies within theta_t of +-n_t (module docstring), theta_t <= angle(n_t, n_v) + alpha_v
            # over t's vertices v, so x is within band sin(theta_t) of t beside it
            n = self.face_normal[t]
            cos_theta = 1.0 + 0.0 * n[0]
            for k in ti.static(range(3)):
                v = self.layout.faces[t][k]
                cos_a = ti.min(ti.max(n.dot(self.vertex_normal[v]), -1.0), 1.0)
                cos_b = ti.min(ti.max(self.vertex_cone[v], -1.0), 1.0)
                # cos(a + b), a and b in [0, pi]; a + b >= pi/2 gives cos <= 0 (reach = band)
                cos_sum = cos_a * cos_b - ti.sqrt((1.0 - cos_a * cos_a) * (1.0 - cos_b * cos_b))
                if cos_a < 0.0 or cos_b < 0.0:
                    cos_sum = -1.0
                cos_theta = ti.min(cos_theta, cos_sum)
            reach = band
            if cos_theta > 0:
                reach *= ti.sqrt(ti.max(1.0 - cos_theta * cos_theta, 0.0))
            self.face_reach[t] = reach + pad

    @ti.kernel
    def _measure(self, m: ti.i32):
        # reduced per chunk of _CHUNK faces or vertices, then one atomic per chunk: atomics of every
        # thread on the same 8 numbers serialise (3 ms per refresh of a 50k-face mesh on 2 threads)
        for d in ti.static(range(3)):
            self._measures[d] = ti.math.inf
            self._measures[3 + d] = -ti.math.inf
        self._measures[6] = 0.0
        self._measures[7] = 0.0
        o = self.grid_lower[m]
        f0, f1 = self.layout.face_offset[m], self.layout.face_offset[m + 1]
        for chunk in range((f1 - f0 + _CHUNK - 1) // _CHUNK):
            volume = 0.0 * o[0]
            for t in range(f0 + chunk * _CHUNK, ti.min(f0 + (chunk + 1) * _CHUNK, f1)):
                a, b, c = self._corners(t)
                volume += (a - o).dot((b - o).cross(c - o)) / 6.0
            ti.atomic_add(self._measures[6], volume)
        v0, v1 = self.layout.vertex_offset[m], self.layout.vertex_offset[m + 1]
        for chunk in range((v1 - v0 + _CHUNK - 1) // _CHUNK):
            inf = ti.cast(ti.math.inf, self._real)
            lo, hi, move = ti.Vector([inf, inf, inf]), -ti.Vector([inf, inf, inf]), ti.cast(0.0, self._real)
            for v in range(v0 + chunk * _CHUNK, ti.min(v0 + (chunk + 1) * _CHUNK, v1)):
                x = self.layout.vertices[v]
                lo, hi = ti.min(lo, x), ti.max(hi, x)
                move = ti.max(move, (x - self.built_vertices[v]).norm())
            for d in ti.static(range(3)):
                ti.atomic_min(self._measures[d], lo[d])
                ti.atomic_max(self._measures[3 + d], hi[d])
            ti.atomic_max(self._measures[7], move)

    @ti.func
    def _row_plane(self, u, c, origin, spacing):
        """The half-space u . x <= c seen from the node rows along the last axis of a grid with lower
        corner ``origin`` (all in the same cycled coordinates): for the row at (i, j) it reads
        slope * k <= rhs0 - step_i i - step_j j; (step_i, step_j, rhs0, slope, 1 / slope or 0)."""
        slope = u[2] * spacing
        inv = 0.0 * slope
        if slope != 0:
            inv = 1.0 / slope
        return ti.Vector([u[0] * spacing, u[1] * spacing, c - u.dot(origin), slope, inv])

    @ti.func
    def _clip_row(self, k0, k1, plane, i, j):
        """Narrow the node range [k0, k1] (floats) of row (i, j) to the half-space ``plane`` (_row_plane)."""
        rhs = plane[2] - plane[0] * i - plane[1] * j
        if plane[3] > 0:
            k1 = ti.min(k1, rhs * plane[4])
        elif plane[3] < 0:
            k0 = ti.max(k0, rhs * plane[4])
        elif rhs < 0:
            k1 = k0 - 1.0
        return k0, k1

    @ti.kernel
    def _clear_keys(self, m: ti.i32, old: ti.i32, narrow: ti.template()):
        """Empty mesh m's keys, all of them or (narrow) those of its band list ``old`` only (every other key
        is empty between builds), and start the other list empty."""
        base = self.node_offset[m]
        if ti.static(narrow):
            for i in range(self.band_count[m, old]):
                self._key[self.band_rows[old, base + i]] = ti.i64(_KEY_EMPTY)
        else:
            for r in range(base, self.node_offset[m + 1]):
                self._key[r] = ti.i64(_KEY_EMPTY)
        self.band_count[m, 1 - old] = 0

    @ti.kernel
    def _scatter(self, m: ti.i32, new: ti.i32):
        base = self.node_offset[m]
        origin, spacing, band = self.grid_lower[m], self.grid_spacing[m], self.grid_band[m]
        top = ti.cast(self.grid_shape[m] - 1, self._real)
        slab = band + 1e-3 * spacing
        key_scale, id_bits, first = self.key_scale[m], self.id_bits[m], self.layout.face_offset[m]
        for t in range(first, self.layout.face_offset[m + 1]):
            a, b, c = self._corners(t)
            n = self.face_normal[t]
            reach = self.face_reach[t]
            # the prism |n.(x - a)| <= band, within `reach` of t beside it (the lateral disc of radius
            # reach spans reach sqrt(1 - n_d^2) along axis d): it lies in the box tri_lo..tri_hi swept
            # along n by s in [-slab, slab] ...
            lateral = reach * ti.sqrt(ti.max(1.0 - n * n, 0.0)) + 1e-3 * spacing
            tri_lo, tri_hi = ti.min(a, b, c) - lateral, ti.max(a, b, c) + lateral
            extent = slab * ti.abs(n)
            lo = ti.cast(ti.max(ti.ceil((tri_lo - extent - origin) / spacing), 0.0), ti.i32)
            hi = ti.cast(ti.min(ti.floor((tri_hi + extent - origin) / spacing), top), ti.i32)
            # ... taken row by row along the axis closest to n (the prism is long along n: few rows),
            # the rows (i, j) of each i being those the swept box crosses there; along a row, the
            # prism's faces: the slab and the edges pushed out by reach (outward edge normals
            # m_k = edge x n; their corners reach a little further: harmless). Rows are worked in
            # coordinates cycled so that axis comes last (dot products do not change).
            axis = _dominant_axis(n)
            nc, lo_c, hi_c, top_c = _cycled(n, axis), _cycled(lo, axis), _cycled(hi, axis), _cycled(top, axis)
            ac, bc, cc, oc = _cycled(a, axis), _cycled(b, axis), _cycled(c, axis), _cycled(origin, axis)
            box_lo, box_hi = _cycled(tri_lo, axis), _cycled(tri_hi, axis)
            m0 = _cycled(_safe_normalized((b - a).cross(n)), axis)
            m1 = _cycled(_safe_normalized((c - b).cross(n)), axis)
            m2 = _cycled(_safe_normalized((a - c).cross(n)), axis)
            p0 = self._row_plane(nc, nc.dot(ac) + slab, oc, spacing)
            p1 = self._row_plane(-nc, slab - nc.dot(ac), oc, spacing)
            p2 = self._row_plane(m0, m0.dot(ac) + reach, oc, spacing)
            p3 = self._row_plane(m1, m1.dot(bc) + reach, oc, spacing)
            p4 = self._row_plane(m2, m2.dot(cc) + reach, oc, spacing)
            for i in range(lo_c[0], hi_c[0] + 1):
                s_lo, s_hi = -slab, slab            # the sweep's s at which the box meets x_0 = that of i
                if nc[0] != 0:
                    x_i = oc[0] + spacing * i
                    s1, s2 = (x_i - box_hi[0]) / nc[0], (x_i - box_lo[0]) / nc[0]
                    s_lo, s_hi = ti.max(ti.min(s1, s2), -slab), ti.min(ti.max(s1, s2), slab)
                j_lo = ti.max(ti.cast(ti.ceil((box_lo[1] + ti.min(s_lo * nc[1], s_hi * nc[1]) - oc[1]) / spacing),
                                      ti.i32), lo_c[1])
                j_hi = ti.min(ti.cast(ti.floor((box_hi[1] + ti.max(s_lo * nc[1], s_hi * nc[1]) - oc[1]) / spacing),
                                      ti.i32), hi_c[1])
                if s_lo > s_hi:
                    j_hi = j_lo - 1
                for j in range(j_lo, j_hi + 1):
                    k0, k1 = ti.cast(lo_c[2], self._real), ti.cast(hi_c[2], self._real)
                    k0, k1 = self._clip_row(k0, k1, p0, i, j)
                    k0, k1 = self._clip_row(k0, k1, p1, i, j)
                    k0, k1 = self._clip_row(k0, k1, p2, i, j)
                    k0, k1 = self._clip_row(k0, k1, p3, i, j)
                    k0, k1 = self._clip_row(k0, k1, p4, i, j)
                    k0, k1 = ti.min(k0, top_c[2] + 1.0), ti.max(k1, -1.0)     # finite before the casts
                    for k in range(ti.cast(ti.ceil(k0), ti.i32), ti.cast(ti.floor(k1), ti.i32) + 1):
                        I = _uncycled(ti.Vector([i, j, k]), axis)
                        x = self._node(m, I)
                        p, _, _ = closest_point_on_triangle(x, a, b, c)
                        d2 = (x - p).norm_sqr()
                        if d2 <= band * band:
                            quantum = ti.cast(ti.sqrt(d2) * key_scale, ti.i64)
                            key = (quantum << id_bits) | ti.cast(t - first, ti.i64)
                            r = self._row(m, I)
                            if key < self._key[r]:   # skip most atomics
                                if ti.atomic_min(self._key[r], key) == ti.i64(_KEY_EMPTY):   # r joins the band
                                    self.band_rows[new, base + ti.atomic_add(self.band_count[m, new], 1)] = r

    @ti.func
    def _pseudo_normal(self, t, feature):
        n = self.face_normal[t]
        if feature >= FEATURE_EDGE:
            n = self.edge_normal[self.face_edges[t][feature - FEATURE_EDGE]]
        elif feature >= FEATURE_VERTEX:
            n = self.vertex_normal[self.layout.faces[t][feature - FEATURE_VERTEX]]
        return n

    @ti.func
    def triangle_distance(self, m, x, t):
        """Exact signed distance from x to triangle t of mesh m (sign from the closest feature's
        pseudo-normal), the unit gradient, the closest point, its barycentrics and its feature of t
        (``FEATURE_FACE``, ``FEATURE_VERTEX + k`` or ``FEATURE_EDGE + k``)."""
        a, b, c = self._corners(t)
        p, bary, feature = closest_point_on_triangle(x, a, b, c)
        pseudo = self._pseudo_normal(t, feature)
        diff = x - p
        sign = 1.0
        if diff.dot(pseudo) < 0:
            sign = -1.0
        dist = diff.norm()
        normal = pseudo
        if dist > self._normal_tol * self.grid_spacing[m]:
            normal = sign * diff / dist
        return sign * dist, normal, p, bary, feature

    @ti.kernel
    def _resolve(self, m: ti.i32, side: ti.i32):
        """The band nodes of mesh m (its list ``side``): exact closest point on the winning triangle, sign."""
        mask = (ti.i64(1) << self.id_bits[m]) - 1
        first, base = self.layout.face_offset[m], self.node_offset[m]
        for i in range(self.band_count[m, side]):
            r = self.band_rows[side, base + i]
            t = first + ti.cast(self._key[r] & mask, ti.i32)
            phi, normal, p, bary, _ = self.triangle_distance(m, self.node_position(m, r), t)
            self.phi[r], self.normal[r], self.closest[r], self.bary[r] = phi, normal, p, bary
            self.tri[r] = t
            self.state[r] = BAND

    @ti.func
    def _set_far(self, m, r, outside):
        """Node r of mesh m beyond the band, outside (1) or inside (0) the mesh."""
        far = self.grid_band[m] + self.grid_spacing[m]
        x = self.node_position(m, r)
        self.phi[r] = far if outside else -far
        self.state[r] = FAR_OUTSIDE if outside else FAR_INSIDE
        self.normal[r] = x * 0.0
        self.closest[r] = x
        self.bary[r] = x * 0.0
        self.tri[r] = -1

    @ti.kernel
    def _sweep_far_signs(self, m: ti.i32):
        """Full build: every node without a key is far, with the sign of the last band node before it on its z-line."""
        shape = self.grid_shape[m]
        for line in range(shape[0] * shape[1]):
            first = self._row(m, ti.Vector([line // shape[1], line % shape[1], 0]))
            outside = 1      # node k = 0 lies on the grid's face, outside the mesh
            for k in range(shape[2]):
                r = first + k
                if self._key[r] != ti.i64(_KEY_EMPTY):
                    outside = 1 if self.phi[r] >= 0 else 0
                else:
                    self._set_far(m, r, outside)

    @ti.kernel
    def _leave_band(self, m: ti.i32, old: ti.i32):
        """Narrow refresh: rows of the old list ``old`` that no triangle reached left the band; they keep the
        side of their old (exact) phi (module docstring)."""
        base = self.node_offset[m]
        for i in range(self.band_count[m, old]):
            r = self.band_rows[old, base + i]
            if self._key[r] == ti.i64(_KEY_EMPTY):
                self._set_far(m, r, 1 if self.phi[r] >= 0 else 0)

    # ------------------------------------------------------------------ queries (ti.func)

    @ti.func
    def far(self, m):
        """|phi| stored at mesh m's far nodes."""
        return self.grid_band[m] + self.grid_spacing[m]

    @ti.func
    def cell(self, m, x):
        """Cell of x in mesh m's grid: its lower corner, the fractional position in it, whether x is in the grid."""
        shape = self.grid_shape[m]
        q = (x - self.grid_lower[m]) / self.grid_spacing[m]
        inside = 1
        for d in ti.static(range(3)):
            if q[d] < 0 or q[d] > shape[d] - 1:
                inside = 0
        base = ti.min(ti.max(ti.cast(ti.floor(q), ti.i32), 0), shape - 2)
        return base, q - ti.cast(base, self._real), inside

    @ti.func
    def sample(self, m, x):
        """Trilinear interpolation in mesh m's grid at x: ``(phi, normal, in_band)``.

        ``normal`` is the normalised trilinear blend of the node normals (each the exact unit
        gradient of the mesh SDF at its node), smoother and more accurate near the surface than
        the gradient of the trilinear phi; far nodes contribute 0.  ``in_band`` is 1 when all 8
        cell corners are band nodes (then phi interpolates exact distances), else 0.  Points
        outside the grid get ``phi = +far``, a zero normal and ``in_band = 0``.
        """
        base, frac, inside = self.cell(m, x)
        phi = self.far(m) + 0.0 * x[0]
        normal = x * 0.0
        in_band = 0
        if inside:
            phi = 0.0
            in_band = 1
            for o in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                w = 1.0 + 0.0 * x[0]
                for d in ti.static(range(3)):
                    w *= frac[d] if o[d] == 1 else 1.0 - frac[d]
                r = self._row(m, base + o)
                phi += w * self.phi[r]
                normal += w * self.normal[r]
                if self.state[r] != BAND:
                    in_band = 0
            normal = _safe_normalized(normal)
        return phi, normal, in_band

    @ti.func
    def nearest_node_feature(self, m, x):
        """(tri, bary) stored at the node of mesh m's grid nearest x: the closest point of that node
        (within half a cell diagonal of x's); tri = -1 beyond the band or outside the grid."""
        base, frac, inside = self.cell(m, x)
        tri, bary = -1, x * 0.0
        if inside:
            r = self._row(m, base + ti.cast(ti.round(frac), ti.i32))
            tri, bary = self.tri[r], self.bary[r]
        return tri, bary

    @ti.func
    def _distance2(self, x, t):
        a, b, c = self._corners(t)
        p, _, _ = closest_point_on_triangle(x, a, b, c)
        return (x - p).norm_sqr()

    @ti.func
    def closest_feature(self, m, x):
        """Exact signed distance at x from mesh m itself: ``(phi, normal, closest, tri, bary, feature)``.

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
        outside the grid), a zero normal, ``closest = x``, ``bary = 0``, ``feature = -1``.  ``tri`` is
        global; ``feature`` is the closest point's face, edge or vertex of it (see :meth:`triangle_distance`).
        """
        base, frac, inside = self.cell(m, x)
        best, best_d2 = -1, ti.math.inf
        phi = self.far(m) + 0.0 * x[0]
        if inside:
            phi = self.phi[self._row(m, base + ti.cast(ti.round(frac), ti.i32))]
            for o in range(8):
                t = self.tri[self._row(m, base + ti.Vector([o & 1, (o >> 1) & 1, o >> 2]))]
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
                v = self.layout.faces[current][k]
                for s in range(self.corner_offsets[v], self.corner_offsets[v + 1]):
                    t = self.corners[s] // 3
                    if t != current:
                        d2 = self._distance2(x, t)
                        if d2 < best_d2:
                            best, best_d2, improved = t, d2, True
        normal, closest, bary, feature = x * 0.0, x, x * 0.0, -1
        if best >= 0:
            phi, normal, closest, bary, feature = self.triangle_distance(m, x, best)
        return phi, normal, closest, best, bary, feature
