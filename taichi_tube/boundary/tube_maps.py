"""Tube Maps boundary handling on analytic solids: the closed form (boundary/tube.py) evaluated
per fluid particle from the exact d, n, H, K of every solid entry within the support radius,
minus the over-count of summed faces at concave edges (boundary/edge_correction.py)."""
import taichi as ti

from taichi_tube.boundary import tube
from taichi_tube.boundary.base import BoundaryMethod
from taichi_tube.boundary.edge_correction import EdgeCorrection


@ti.data_oriented
class TubeMapsBoundary(BoundaryMethod):
    """rho_B = sum over solids of the Tube Maps value (order 0: the planar baseline).

    Sharp points (box edges and corners) and curvatures above the threshold use order 0
    (paper §6). The gradient is d rho_B / d d times the normal (H and K are taken as constant
    along the normal, as in the paper). Where two summed faces meet at a concave edge (a box
    tank), C(a, b) of the edge correction is subtracted, with its gradient; corners (three faces)
    are left with the three edge corrections only.
    """

    name = "tube_maps"

    def __init__(self, particles, solids, support_radius, order=2, curvature_threshold=1.0, factor=5.0):
        super().__init__(particles, solids, support_radius)
        self.order = order
        self.evaluate = tube.tube_func(order, float(factor), float(curvature_threshold))
        self.has_edges = solids.num_edges > 0
        # rho_B and the edge correction C vanish beyond h (1 + 1/factor): the kernel ball then
        # misses the wall's gamma ramp, which reaches h / factor into the fluid.
        self.reach = self.h * (1.0 + 1.0 / float(factor))
        self.edges = EdgeCorrection(float(factor)) if self.has_edges else None

    def update(self) -> None:
        self.near_boundary[None] = 0
        self._update()

    @ti.func
    def _entry_value(self, s, x):
        """(phi, closest, rho_B, grad rho_B, wall velocity) of entry s at x: from the Tube Map values
        cached on a mesh's grid (boundary_values: grid, x inside it; no closest-triangle search), else
        the closed form at the entry's exact d, H, K (order 0 at sharp points); rho_B = 0 beyond reach."""
        found, phi, closest, value, g, vb = self.solids.cached_value(s, x)
        if not found:
            phi, normal, closest, H, K, sharp, vb = self.solids.query(s, x)
            if phi < self.reach:
                if sharp:
                    H = 0.0 * H
                    K = 0.0 * K
                value, slope = self.evaluate(phi, H, K, self.h)
                g = slope * normal
        return phi, closest, value, g, vb

    @ti.kernel
    def _update(self):
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            rho_b = 0.0 * x[0]
            grad = ti.Vector([0.0, 0.0, 0.0]) * x[0]
            vb_dot_grad = 0.0 * x[0]
            strongest = 0.0 * x[0]
            owner = -1
            closest_point = x
            near_faces = 0                       # entries within reach of an edge correction
            for s in range(self.solids.num_entries):
                phi, closest, value, g, vb = self._entry_value(s, x)
                if phi < self.reach:
                    near_faces += 1
                    rho_b += value
                    grad += g
                    vb_dot_grad += vb.dot(g)
                    if value > strongest:
                        strongest = value
                        owner = self.solids.owner[s]
                        closest_point = closest
            if ti.static(self.has_edges):
                for e in range(self.solids.num_edges if near_faces >= 2 else 0):
                    pair = self.solids.edge_pairs[e]
                    phi_a, n_a, _, _, _, _, vb_a = self.solids.query(pair[0], x)
                    phi_b, n_b, _, _, _, _, vb_b = self.solids.query(pair[1], x)
                    if phi_a < self.reach and phi_b < self.reach:
                        c, dc_da, dc_db = self.edges.value_and_gradient(phi_a, phi_b, self.h)
                        rho_b -= c
                        grad -= dc_da * n_a + dc_db * n_b
                        vb_dot_grad -= dc_da * vb_a.dot(n_a) + dc_db * vb_b.dot(n_b)
            self.p.rho_b[i] = rho_b
            self.p.grad_rho_b[i] = grad
            self.vb_dot_grad[i] = vb_dot_grad
            self.solid[i] = owner
            self.closest[i] = closest_point
            self.reaction[i] = ti.Vector([0.0, 0.0, 0.0]) * x[0]
            if owner >= 0:
                ti.atomic_add(self.near_boundary[None], 1)
