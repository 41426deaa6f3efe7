"""Tube Maps boundary handling: the closed form (boundary/tube.py) evaluated per fluid particle from
the d, n, H, K of every piece within reach (boundary/tank_faces.py: a solid's own surface, or a box
tank's faces), minus the over-count of summed faces at concave edges (boundary/edge_correction.py)."""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary import tube
from taichi_tube.boundary.base import BoundaryMethod
from taichi_tube.boundary.edge_correction import EdgeCorrection
from taichi_tube.boundary.tank_faces import OWN_SURFACE, pieces_of
from taichi_tube.geometry import shapes


@ti.data_oriented
class TubeMapsBoundary(BoundaryMethod):
    """rho_B = sum over pieces of the Tube Maps value (order 0: the planar baseline).

    Sharp points (box edges and corners) and curvatures above the threshold use order 0
    (paper §6). The gradient is d rho_B / d d times the normal (H and K are taken as constant
    along the normal, as in the paper). Where two summed faces meet at a concave edge (a box
    tank), C(a, b) of the edge correction is subtracted, with its gradient split between the two
    faces' contacts along their normals; corners (three faces) are left with the three edge
    corrections only.
    """

    name = "tube_maps"
    uses_curvature = True

    def __init__(self, particles, solids, support_radius, order=2, curvature_threshold=1.0, factor=5.0,
                 wall_offset=0.0):
        super().__init__(particles, solids, support_radius)
        self.order = order
        self.evaluate = tube.tube_func(order, float(factor), float(curvature_threshold), float(wall_offset))
        pieces = pieces_of(solids)
        self.num_pieces = len(pieces)
        self.any_own_surface = OWN_SURFACE in pieces.kind    # else only analytic pieces are compiled in
        self.num_edges = len(pieces.concave_edges)
        count = max(self.num_pieces, 1)
        self.piece_solid = ti.field(ti.i32, count)
        self.piece_kind = ti.field(ti.i32, count)
        self.piece_params = ti.Vector.field(shapes.PARAM_SIZE, runtime.real(), count)
        self.edge_pairs = ti.Vector.field(2, ti.i32, max(self.num_edges, 1))   # piece pairs at concave edges
        if self.num_pieces:
            self.piece_solid.from_numpy(np.array(pieces.solid, dtype=np.int32))
            self.piece_kind.from_numpy(np.array(pieces.kind, dtype=np.int32))
            self.piece_params.from_numpy(np.stack(pieces.params).astype(runtime.np_real()))
        if self.num_edges:
            if any(pieces.kind[e] != shapes.KIND_PLANE for pair in pieces.concave_edges for e in pair):
                raise ValueError("tube_maps: a concave edge joins pieces that are not planes (tank_faces.py)")
            self.edge_pairs.from_numpy(np.array(pieces.concave_edges, dtype=np.int32))
        # The wall shifted into the solid by delta (boundary/tube.py: shrunk_surface); rho_B and the
        # edge correction C vanish beyond h (1 + 1/factor) - delta: the kernel ball then misses the
        # wall's gamma ramp, which reaches h / factor - delta into the fluid.
        self.delta = self.h * float(wall_offset) / float(factor)
        self.inside_depth = self.delta       # push-out beyond the shifted ramp's start (BoundaryMethod)
        self.reach = self.h * (1.0 + 1.0 / float(factor)) - self.delta
        self.edges = EdgeCorrection(float(factor)) if self.num_edges else None

    @classmethod
    def from_config(cls, boundary_config, particles, solids, support_radius):
        b = boundary_config
        return cls(particles, solids, support_radius, order=b.order, curvature_threshold=b.curvature_threshold,
                   factor=b.factor, wall_offset=b.wall_offset)

    @ti.func
    def _piece(self, e, x):
        """Piece e at world point x: a SurfacePoint."""
        o = self.piece_solid[e]
        s = self.solids.query_shape(o, self.piece_kind[e], self.piece_params[e], x)
        if ti.static(self.any_own_surface):
            if self.piece_kind[e] == OWN_SURFACE:
                s = self.solids.query(o, x)
        return s

    @ti.func
    def _face(self, e, x):
        """Piece e, a plane (a box tank's face: every concave edge joins two), at world point x: the edge
        correction's query, without the other shapes' and the meshes' code (a smaller kernel to compile)."""
        return self.solids.query_plane(self.piece_solid[e], self.piece_params[e], x)

    @ti.func
    def _piece_value(self, e, x):
        """(SurfacePoint, rho_B, grad rho_B) of piece e at x: from the Tube Map values cached on a
        mesh's grid (boundary_values: grid, x inside it: no closest-triangle search, no closed form),
        else the closed form at the piece's d, H, K (order 0 at sharp points); 0 beyond reach."""
        found = 0
        s = self.solids.Surface(phi=0.0 * x[0], normal=0.0 * x, closest=x, H=0.0 * x[0], K=0.0 * x[0], sharp=0,
                                tri=-1, bary=0.0 * x, velocity=0.0 * x)
        value = 0.0 * x[0]
        g = 0.0 * x
        if ti.static(self.solids.has_grid_values):
            if self.piece_kind[e] == OWN_SURFACE:
                found, s, value, g = self.solids.cached_value(self.piece_solid[e], x)
        if not found:
            s = self._piece(e, x)
            if s.phi < self.reach:
                H, K = s.H, s.K
                if s.sharp:
                    H, K = 0.0 * H, 0.0 * K
                value, slope = self.evaluate(s.phi, H, K, self.h)
                g = slope * s.normal
        return s, value, g

    @ti.kernel
    def _update(self):
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            self._begin(i)
            rho_b = 0.0 * x[0]
            grad = 0.0 * x
            vb_dot_grad = 0.0 * x[0]
            for e in range(self.num_pieces):
                s, value, g = self._piece_value(e, x)
                if s.phi < self.reach:
                    rho_b += value
                    grad += g
                    vb_dot_grad += s.velocity.dot(g)
                    self._add_contact(i, e, self.piece_solid[e], value, g, x, s)
            if ti.static(self.num_edges > 0):
                for k in range(self.num_edges if self.contact_count[i] >= 2 else 0):
                    pair = self.edge_pairs[k]
                    a = self._face(pair[0], x)
                    b = self._face(pair[1], x)
                    if a.phi < self.reach and b.phi < self.reach:
                        c, dc_da, dc_db = self.edges.value_and_gradient(a.phi + self.delta, b.phi + self.delta,
                                                                         self.h)
                        g_a, g_b = -dc_da * a.normal, -dc_db * b.normal
                        rho_b -= c
                        grad += g_a + g_b
                        vb_dot_grad += a.velocity.dot(g_a) + b.velocity.dot(g_b)
                        self._add_to_contact(i, pair[0], -0.5 * c, g_a)     # the over-count, half to each face
                        self._add_to_contact(i, pair[1], -0.5 * c, g_b)
            self._finish(i, rho_b, grad, vb_dot_grad)
