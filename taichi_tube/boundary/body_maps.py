"""Per-solid narrow-band node grids in the body frame, shared by the map methods (density maps,
boundary/density_maps.py; volume maps, boundary/volume_maps.py): the layout, the band-node build loop,
the cross derivatives ("twists") and the interpolation. A method says what a node holds by its
``_node_value(o, x_b)`` ti.func ((value, gradient) at body-frame x_b of solid o); everything else is here.

- Nodes: a regular grid of ``spacing`` over the solid's box (a mesh: its SDF grid's box; an analytic
  solid: its bounds grown by the method's reach plus two cells; a container: the same box, whose inside
  is the fluid's). Only band nodes are integrated, -(delta + 2 spacing) < Phi < reach (Phi the real
  surface's distance; the method's reach: where its value becomes exactly 0); the other nodes hold 0. ``node_known`` marks the nodes whose value is exact (band or
  beyond the reach): the twists use only those.
- Twists: central differences of the node gradients (each pair's two differences averaged; f_xyz from
  the three components' second differences), zero next to an unknown node or the grid's edge.
- Interpolation (:meth:`_interpolate`, ``interpolation``): ``hermite``, tensor cubic Hermite over the
  cell's corners from node values, gradients and twists (geometry/hermite.py); or ``cubic_lagrange``,
  SPlisHSPlasH's (Discregrid's) 32-node cubic serendipity element from values alone
  (geometry/cubic_lagrange.py), whose nodes are the corners and 2 per cell edge (at 1/3 and 2/3): rows
  after the corners, per axis a block of 2 (shape_a - 1) prod(shape_b) edge nodes (:meth:`_edge_row`),
  about 7 nodes per cell to integrate instead of 1. Either way the gradient is the interpolant's own.
- The solid shrunk by delta (boundary.wall_offset, as Tube Maps' ramp shift, boundary/tube.py):
  :meth:`_phi` is its signed distance in the body frame (Phi + delta for smooth shapes; a box shrunk
  itself, half-extents -+ delta, since a box's Phi + delta is no distance beyond an edge or corner).
- Timing: the band is integrated again in :meth:`solid_refreshed` (at construction; after a deforming
  mesh's or soft surface's refresh); build_seconds and builds count it per solid. A rigid solid's map
  lives in its body frame and is never rebuilt.
"""
import time

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary.base import BoundaryMethod
from taichi_tube.geometry import cubic_lagrange, hermite, shapes

DEFAULT_SPACING = 0.5        # x h
CELLS_BEYOND_REACH = 2       # an analytic solid's map: its bounds, grown by the reach and this many cells
CELLS_INSIDE = 2             # band nodes: this many cells deeper than the wall
INTERPOLATIONS = ("hermite", "cubic_lagrange")


@ti.data_oriented
class BodyMapBoundary(BoundaryMethod):
    """A boundary method whose per-solid values live on body-frame node grids (see the module docstring).
    Subclasses call :meth:`_init_maps` and define ``_node_value(o, x_b)`` (a ti.func)."""

    def _init_maps(self, spacing, delta, reach, interpolation="hermite", boxes=None):
        """Lay out every solid's grid (``spacing`` [m], None: 0.5 h; ``boxes``: per solid the body-frame
        (lo, hi) its grid starts at and covers, None: :meth:`_body_box`) for ``interpolation`` (one of
        INTERPOLATIONS) and build it: band nodes are those with -band_inside < Phi < reach,
        band_inside = delta + CELLS_INSIDE spacing (push-out keeps particles above -delta, so no
        particle's cell reaches deeper); delta [m] is the wall's shift into the solid."""
        solids = self.solids
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"boundary.map_interpolation: must be one of {', '.join(INTERPOLATIONS)} "
                             f"(got {interpolation!r})")
        self.interpolation = interpolation
        self.delta = float(delta)
        self.reach = float(reach)
        self.spacing = DEFAULT_SPACING * self.h if spacing is None else float(spacing)
        if not self.spacing > 0:
            raise ValueError(f"boundary.map_spacing: must be > 0 (got {spacing!r})")
        self.band_inside = self.delta + CELLS_INSIDE * self.spacing
        if boxes is None:
            boxes = [self._body_box(o) for o in range(solids.num_solids)]
        boxes = [(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)) for lo, hi in boxes]
        if len(boxes) != solids.num_solids:
            raise ValueError(f"boxes: one (lo, hi) per solid ({solids.num_solids}), got {len(boxes)}")
        grid_shapes = [np.floor((hi - lo) / self.spacing).astype(np.int64) + 2 for lo, hi in boxes]
        corners = [int(np.prod(s)) for s in grid_shapes]
        # cubic_lagrange: after the corners, per axis a, 2 nodes on each of the (s_a - 1) prod(s_b) edges
        edges = [[2 * int(np.prod(s)) // int(s[a]) * int(s[a] - 1) if interpolation == "cubic_lagrange" else 0
                  for a in range(3)] for s in grid_shapes]
        counts = [c + sum(e) for c, e in zip(corners, edges)]
        self.node_begin = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        real = runtime.real()
        count = max(solids.num_solids, 1)
        rows = max(int(self.node_begin[-1]), 1)
        self.map_lower = ti.Vector.field(3, real, count)
        self.map_shape = ti.Vector.field(3, ti.i32, count)
        self.map_offset = ti.field(ti.i32, count + 1)
        self.edge_begin = ti.Vector.field(3, ti.i32, count)   # first row of each axis's edge nodes
        self.node_value = ti.field(real, rows)
        self.node_grad = ti.Vector.field(3, real, rows)
        self.node_twist = ti.Vector.field(4, real, rows if interpolation == "hermite" else 1)   # f_yz, f_xz, f_xy, f_xyz
        self.node_known = ti.field(ti.i8, rows)             # value exact: band or beyond reach
        self.band_nodes = ti.field(ti.i32, count)           # integrated at the last build of each solid
        # the solid shrunk by delta: an analytic shape's packed params and the shift added to its distance
        self.shrunk_params = ti.Vector.field(shapes.PARAM_SIZE, real, count)
        self.shrunk_shift = ti.field(real, count)
        if solids.num_solids:
            self.map_lower.from_numpy(np.array([lo for lo, _ in boxes], dtype=runtime.np_real()))
            self.map_shape.from_numpy(np.array(grid_shapes, dtype=np.int32))
            self.map_offset.from_numpy(self.node_begin.astype(np.int32))
            self.edge_begin.from_numpy(np.array([self.node_begin[o] + c + np.concatenate([[0], np.cumsum(e)[:2]])
                                                 for o, (c, e) in enumerate(zip(corners, edges))], dtype=np.int32))
            shrunk = [self._shrunk_solid(o) for o in range(solids.num_solids)]
            self.shrunk_params.from_numpy(np.stack([p for p, _ in shrunk]).astype(runtime.np_real()))
            self.shrunk_shift.from_numpy(np.array([d for _, d in shrunk], dtype=runtime.np_real()))
        self.shapes = [tuple(int(v) for v in s) for s in grid_shapes]
        self.build_seconds = [0.0] * solids.num_solids
        self.builds = [0] * solids.num_solids
        for o in range(solids.num_solids):
            self.solid_refreshed(o)

    def _body_box(self, o):
        """(lo, hi) of solid o's map in its body frame."""
        solids = self.solids
        m = solids.mesh_of[o]
        if m >= 0:
            g = solids.meshes.sdf.grids[m]
            return np.asarray(g.lower, dtype=np.float64), np.asarray(g.upper, dtype=np.float64)
        config = solids.configs[o]
        if not config.bounded:
            raise ValueError(f"boundary.method: {self.name} needs a bounded solid to lay its map over; solid "
                             f"{config.name!r} is an unbounded {config.shape}: use a box (or a box tank) instead, "
                             f"or boundary.method tube_maps")
        lo, hi = (np.asarray(v, dtype=np.float64) for v in config.bounds(None, None))
        pad = self.reach + CELLS_BEYOND_REACH * self.spacing
        return lo - pad, hi + pad

    def _shrunk_solid(self, o):
        """(packed params, shift) with which phi(params) + shift is the signed distance of solid o shrunk
        by delta: Phi + delta, exact for planes, spheres, cylinders, tori, capsules (and a mesh's
        approximation); a box's Phi + delta is not a distance where the closest point is an edge or corner
        (outside a tank's corner: its solid side), so a box is shrunk itself, half-extents -+ delta, as
        reference/wall_density.py's eq8_phi has it."""
        shape = self.solids.shapes[o]
        if not isinstance(shape, shapes.Box):
            return (np.zeros(shapes.PARAM_SIZE) if shape is None else shape.pack()), self.delta
        half = shape.half_extents + (self.delta if shape.container else -self.delta)
        if np.any(half <= 0):
            raise ValueError(f"boundary.wall_offset: box {self.solids.names[o]!r} is thinner than twice the wall's "
                             f"shift into it ({self.delta:.3g} m); lower boundary.wall_offset or enlarge the box")
        return shapes.Box(shape.center, half, shape.rotation, container=shape.container,
                          sharp_band=shape.sharp_band).pack(), 0.0

    # ------------------------------------------------------------------ the map
    def solid_refreshed(self, o: int) -> None:
        """Integrate solid o's band nodes again (at construction; after a deforming mesh's refresh)."""
        start = time.perf_counter()
        self._build(o)
        if self.interpolation == "hermite":
            self._twists(o)
        ti.sync()
        self.build_seconds[o] += time.perf_counter() - start
        self.builds[o] += 1

    @ti.func
    def _phi(self, o, x_b):
        """Signed distance of solid o shrunk by delta (wall_offset, _shrunk_solid), body frame."""
        phi = shapes.shape_phi(self.solids.kind[o], self.shrunk_params[o], x_b, self.solids.kinds)
        if ti.static(self.solids.has_meshes):
            if self.solids.mesh_index[o] >= 0:
                phi = self.solids.body_phi(o, x_b)
        return phi + self.shrunk_shift[o]

    @ti.func
    def _node(self, o, r):
        """Grid index (i, j, k) of solid o's node row r (rows: k fastest)."""
        shape = self.map_shape[o]
        return ti.Vector([r // (shape[1] * shape[2]), (r // shape[2]) % shape[1], r % shape[2]])

    @ti.func
    def _row(self, o, I):
        shape = self.map_shape[o]
        return self.map_offset[o] + (I[0] * shape[1] + I[1]) * shape[2] + I[2]

    @ti.func
    def _edges(self, o, a: ti.template()):
        """How many axis-a edges solid o's grid has per axis: its shape, s_a - 1 along a."""
        edges = self.map_shape[o]
        edges[a] -= 1
        return edges

    @ti.func
    def _edge_row(self, o, a: ti.template(), I, t):
        """Row of the edge node t (0: at 1/3, 1: at 2/3) on solid o's axis-a edge from corner I."""
        edges = self._edges(o, a)
        return self.edge_begin[o][a] + 2 * ((I[0] * edges[1] + I[1]) * edges[2] + I[2]) + t

    @ti.func
    def _position(self, o, r):
        """Body-frame position of solid o's node row r (a corner, or a cubic_lagrange edge node)."""
        shape = self.map_shape[o]
        corners = shape[0] * shape[1] * shape[2]
        x = self.map_lower[o] + self.spacing * self._node(o, ti.min(r, corners - 1))
        if ti.static(self.interpolation == "cubic_lagrange"):
            if r >= corners:
                e = self.map_offset[o] + r                  # the absolute row, against edge_begin
                for a in ti.static(range(3)):
                    edges = self._edges(o, a)
                    k = e - self.edge_begin[o][a]
                    if k >= 0 and k < 2 * edges[0] * edges[1] * edges[2]:
                        cell = k // 2
                        I = ti.Vector([cell // (edges[1] * edges[2]), (cell // edges[2]) % edges[1], cell % edges[2]])
                        x = self.map_lower[o] + self.spacing * I
                        x[a] += self.spacing * (1.0 + (k % 2)) / 3.0
        return x

    @ti.kernel
    def _build(self, o: ti.i32):
        first = self.map_offset[o]
        self.band_nodes[o] = 0
        for r in range(self.map_offset[o + 1] - first):
            x_b = self._position(o, r)
            phi = self.solids.body_phi(o, x_b)             # the real surface's distance (reach: from it)
            value, grad = 0.0 * x_b[0], 0.0 * x_b
            if phi > -self.band_inside and phi < self.reach:
                value, grad = self._node_value(o, x_b)
                ti.atomic_add(self.band_nodes[o], 1)
            self.node_value[first + r] = value
            self.node_grad[first + r] = grad
            self.node_known[first + r] = ti.i8(phi > -self.band_inside)

    @ti.kernel
    def _twists(self, o: ti.i32):
        """The cross derivatives at solid o's nodes by central differences of the node gradients
        (each pair's two differences averaged; f_xyz from the three components' second differences),
        zero where a neighbour's value is not known (deep in the solid) or off the grid."""
        first = self.map_offset[o]
        shape = self.map_shape[o]
        for r in range(self.map_offset[o + 1] - first):
            I = self._node(o, r)
            twist = ti.Vector([0.0, 0.0, 0.0, 0.0]) * self.node_value[first + r]
            usable = 1
            for d in ti.static(range(3)):
                if I[d] < 1 or I[d] > shape[d] - 2:
                    usable = 0
            if usable:
                for c in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                    if self.node_known[self._row(o, I + c - 1)] == 0:
                        usable = 0
            if usable:
                for miss in ti.static(range(3)):                  # the pair (a, b) missing axis `miss`
                    a, b = ti.static((miss + 1) % 3, (miss + 2) % 3)
                    ea, eb = ti.Vector.unit(3, a, ti.i32), ti.Vector.unit(3, b, ti.i32)
                    d_a = self.node_grad[self._row(o, I + ea)][b] - self.node_grad[self._row(o, I - ea)][b]
                    d_b = self.node_grad[self._row(o, I + eb)][a] - self.node_grad[self._row(o, I - eb)][a]
                    twist[miss] = 0.25 * (d_a + d_b) / self.spacing
                    # f_xyz: second difference of the gradient component along `miss` over the pair (a, b)
                    g = 0.0 * twist[3]
                    for sa, sb in ti.static(((1, 1), (1, -1), (-1, 1), (-1, -1))):
                        g += sa * sb * self.node_grad[self._row(o, I + sa * ea + sb * eb)][miss]
                    twist[3] += g / (12.0 * self.spacing * self.spacing)
            self.node_twist[first + r] = twist

    # ------------------------------------------------------------------ interpolation
    @ti.func
    def _interpolate(self, o, x_b):
        """(value, gradient) of solid o's map at body-frame x_b; zeros outside the map."""
        shape = self.map_shape[o]
        q = (x_b - self.map_lower[o]) / self.spacing
        inside = 1
        for d in ti.static(range(3)):
            if q[d] < 0 or q[d] > shape[d] - 1:
                inside = 0
        value, grad = 0.0 * x_b[0], 0.0 * x_b
        if inside:
            base = ti.min(ti.cast(ti.floor(q), ti.i32), shape - 2)
            if ti.static(self.interpolation == "hermite"):
                value, grad = self._hermite(o, base, q - base)
            else:
                value, grad = self._cubic_lagrange(o, base, q - base)
        return value, grad

    @ti.func
    def _cubic_lagrange(self, o, base, frac):
        """Discregrid's 32-node cubic serendipity element in solid o's cell ``base`` at fractions ``frac``,
        from the values at its corners and edge nodes (geometry/cubic_lagrange.py): (value, gradient [1/m])."""
        xi = 2.0 * frac - 1.0                            # the reference cell [-1, 1]^3
        value, grad = 0.0 * frac[0], 0.0 * frac
        for k in ti.static(range(cubic_lagrange.NUM_NODES)):
            a = ti.static(cubic_lagrange.EDGE_AXIS[k])
            corner = ti.Vector(cubic_lagrange.CORNER[k], ti.i32)
            row = 0
            if ti.static(a < 0):
                row = self._row(o, base + corner)
            else:
                row = self._edge_row(o, a, base + corner, cubic_lagrange.EDGE_T[k])
            w, dw = cubic_lagrange.weight(xi, k)
            value += self.node_value[row] * w
            grad += self.node_value[row] * dw
        return value, grad * (2.0 / self.spacing)

    @ti.func
    def _hermite(self, o, base, frac):
        """Tensor cubic Hermite interpolation in solid o's cell ``base`` at fractions ``frac``, from the
        corners' values, gradients and twists (geometry/hermite.py): (value, gradient [1/m])."""
        dx = self.spacing
        cell_units = ti.Vector([dx * dx, dx * dx, dx * dx, dx * dx * dx])
        value, grad = 0.0 * frac[0], 0.0 * frac
        for c in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
            row = self._row(o, base + c)
            v, g = hermite.corner_term(frac, c, self.node_value[row], self.node_grad[row] * dx,
                                       self.node_twist[row] * cell_units, True)
            value += v
            grad += g
        return value, grad / dx
