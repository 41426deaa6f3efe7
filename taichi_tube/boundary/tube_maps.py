"""Tube Maps boundary handling: the closed form (boundary/tube.py) evaluated per fluid particle from
the d, n, H, K of every piece within reach (boundary/tank_faces.py: a solid's own surface, or a box
tank's faces), corrected where pieces meet at a concave junction (boundary/junction_correction.py)."""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary import tube
from taichi_tube.boundary.base import MAX_CONTACTS, BoundaryMethod
from taichi_tube.boundary.junction_correction import JunctionCorrection
from taichi_tube.boundary.tank_faces import OWN_SURFACE, pieces_of
from taichi_tube.geometry import shapes

ORTHOGONAL_TOL = 0.1      # |n_i . n_j| at which a triple's corner term D has tapered to zero


@ti.data_oriented
class TubeMapsBoundary(BoundaryMethod):
    """rho_B = sum over pieces of the Tube Maps value (order 0: the planar baseline), minus the
    over-count at junctions.

    Sharp points (box edges and corners) and curvatures above the threshold use order 0
    (paper §6). The gradient is d rho_B / d d times the normal (H and K are taken as constant
    along the normal, as in the paper). Every pair of a particle's contacts is a junction of two
    half-spaces (each piece's distance and normal at its closest point): C(a, b, alpha) is
    subtracted, its gradient split between the two contacts along their normals and its rho half to
    each; every triple adds the corner term D(a, b, c) of three perpendicular half-spaces, weighted
    by (1 - (n_i . n_j / ORTHOGONAL_TOL)^2)^2 per pair (1 at a box corner, 0 beyond the tolerance:
    no table holds other trihedral angles), a third to each contact. C and D vanish where the pieces
    do not both reach the particle's kernel ball (boundary/junction_correction.py).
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
        # the analytic kinds among the pieces (a box tank's faces: planes): only theirs are compiled in
        self.piece_kinds = tuple(sorted(set(pieces.kind) - {OWN_SURFACE}))
        # and the analytic kinds of the solids queried as their own surface (a box tank's box is not)
        self.own_kinds = tuple(sorted({solids.shapes[o].kind for o, k in zip(pieces.solid, pieces.kind)
                                       if k == OWN_SURFACE and solids.shapes[o] is not None}))
        count = max(self.num_pieces, 1)
        self.piece_solid = ti.field(ti.i32, count)
        self.piece_kind = ti.field(ti.i32, count)
        self.piece_params = ti.Vector.field(shapes.PARAM_SIZE, runtime.real(), count)
        if self.num_pieces:
            self.piece_solid.from_numpy(np.array(pieces.solid, dtype=np.int32))
            self.piece_kind.from_numpy(np.array(pieces.kind, dtype=np.int32))
            self.piece_params.from_numpy(np.stack(pieces.params).astype(runtime.np_real()))
        # The wall shifted into the solid by delta (boundary/tube.py: shrunk_surface); rho_B and the
        # junction terms vanish beyond h (1 + 1/factor) - delta: the kernel ball then misses the
        # wall's gamma ramp, which reaches h / factor - delta into the fluid.
        self.delta = self.h * float(wall_offset) / float(factor)
        self.reach = self.h * (1.0 + 1.0 / float(factor)) - self.delta
        # a single piece never meets another: no junction tables, no junction kernel compiled; with
        # fewer than three pieces no corner term. The junction terms run as a kernel of their own,
        # from each contact's distance, normal and velocity, so that their code does not grow the
        # pieces' kernel (which inlines every solid's query; LLVM's time grows faster than its size).
        self.has_junctions = self.num_pieces >= 2
        self.has_corners = self.num_pieces >= 3
        if self.has_junctions:
            self.junctions = JunctionCorrection(float(factor))
            real, shape = runtime.real(), (particles.n_max, MAX_CONTACTS)
            self.contact_dist = ti.field(real, shape)                  # phi + delta [m]
            self.contact_normal = ti.Vector.field(3, real, shape)      # into the fluid
            self.contact_velocity = ti.Vector.field(3, real, shape)    # of the surface point

    @classmethod
    def from_config(cls, boundary_config, particles, solids, support_radius):
        b = boundary_config
        return cls(particles, solids, support_radius, order=b.order, curvature_threshold=b.curvature_threshold,
                   factor=b.factor, wall_offset=b.wall_offset)

    @ti.func
    def _piece(self, e, x):
        """Piece e at world point x: a SurfacePoint."""
        o = self.piece_solid[e]
        s = self.solids.query_shape(o, self.piece_kind[e], self.piece_params[e], x, self.piece_kinds)
        if ti.static(self.any_own_surface):
            if self.piece_kind[e] == OWN_SURFACE:
                s = self.solids.query(o, x, True, self.own_kinds)
        return s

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

    def _update(self):
        self._update_pieces()
        if self.has_junctions:
            self._update_junctions()

    @ti.kernel
    def _update_pieces(self):
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            self._begin(i)
            rho_b = 0.0 * x[0]
            grad = 0.0 * x
            vb_dot_grad = 0.0 * x[0]
            for e in range(self.num_pieces):
                s, value, g = self._piece_value(e, x)
                if s.phi < self.reach:
                    if ti.static(self.has_junctions):
                        k = self.contact_count[i]
                        if k < MAX_CONTACTS:
                            self.contact_dist[i, k] = s.phi + self.delta
                            self.contact_normal[i, k] = s.normal
                            self.contact_velocity[i, k] = s.velocity
                    rho_b += value
                    grad += g
                    vb_dot_grad += s.velocity.dot(g)
                    self._add_contact(i, e, self.piece_solid[e], value, g, x, s)
            self._finish(i, rho_b, grad, vb_dot_grad)

    @ti.kernel
    def _update_junctions(self):
        for i in range(self.p.n[None]):
            count = ti.min(self.contact_count[i], MAX_CONTACTS)
            if count >= 2:        # a junction needs two contacts: most particles have fewer
                rho_b = 0.0 * self.p.rho_b[i]
                grad = 0.0 * self.p.grad_rho_b[i]
                vb_dot_grad = 0.0 * rho_b
                for k in range(count):
                    n_k, v_k, a_k = self.contact_normal[i, k], self.contact_velocity[i, k], self.contact_dist[i, k]
                    for l in range(k + 1, count):
                        n_l, v_l, a_l = self.contact_normal[i, l], self.contact_velocity[i, l], self.contact_dist[i, l]
                        c, dc_dk, dc_dl = self.junctions.pair(a_k, a_l, -n_k.dot(n_l), self.h)
                        g_k, g_l = -dc_dk * n_k, -dc_dl * n_l
                        rho_b -= c
                        grad += g_k + g_l
                        vb_dot_grad += v_k.dot(g_k) + v_l.dot(g_l)
                        self._add_to_contact(i, k, -0.5 * c, g_k)     # the over-count, half to each
                        self._add_to_contact(i, l, -0.5 * c, g_l)
                        for q in range(l + 1, count if ti.static(self.has_corners) else 0):
                            n_q = self.contact_normal[i, q]
                            w = (self._perpendicular(n_k.dot(n_l)) * self._perpendicular(n_k.dot(n_q))
                                 * self._perpendicular(n_l.dot(n_q)))
                            if w > 0.0:
                                a_q = self.contact_dist[i, q]
                                d, dd_dk, dd_dl, dd_dq = self.junctions.corner(a_k, a_l, a_q, self.h)
                                f_k, f_l, f_q = w * dd_dk * n_k, w * dd_dl * n_l, w * dd_dq * n_q
                                rho_b += w * d
                                grad += f_k + f_l + f_q
                                vb_dot_grad += v_k.dot(f_k) + v_l.dot(f_l) + self.contact_velocity[i, q].dot(f_q)
                                self._add_to_contact(i, k, w * d / 3.0, f_k)     # a third to each
                                self._add_to_contact(i, l, w * d / 3.0, f_l)
                                self._add_to_contact(i, q, w * d / 3.0, f_q)
                self.p.rho_b[i] += rho_b
                self.p.grad_rho_b[i] += grad
                self.vb_dot_grad[i] += vb_dot_grad

    @ti.func
    def _perpendicular(self, cos_angle):
        """The corner term's weight from one pair's n_i . n_j: 1 when perpendicular, 0 past ORTHOGONAL_TOL."""
        t = ti.max(1.0 - (cos_angle / ORTHOGONAL_TOL) ** 2, 0.0)
        return t * t
