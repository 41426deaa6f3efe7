"""Density maps (Koschier & Bender 2017) as a boundary method: per solid, rho_B and grad rho_B of Eq. 8
precomputed at the nodes of a grid over the solid's narrow band, in its body frame, and interpolated
per particle.

The node grid, its build loop, twists, interpolation and rebuild timing are boundary/body_maps.py's
(shared with volume maps); this module says what a node holds.

- Nodes: a regular grid of ``spacing`` (default 0.5 h, as the mesh grids) over the solid's box grown
  by the reach of rho_B plus two cells (a mesh: its SDF grid's box; a container: the same box, whose
  inside is the fluid's). Only band nodes are integrated, -(delta + 2 spacing) < Phi < reach
  = h (1 + 1/factor) - delta: beyond the reach rho_B is exactly 0, and no particle's cell reaches
  deeper (push-out keeps particles above -delta); the other nodes hold 0. The cross derivatives
  ("twists") the Hermite interpolant needs come from central differences of the node gradients.
- Values: n^3 Gauss-Legendre quadrature of Eq. 8 and of its gradient at each band node
  (boundary/density_map.py), with Phi the solid's own signed distance in its body frame
  (SolidSet.body_phi: exact for analytic shapes and box tanks, whose edges and corners are thus
  counted once, with no Tube-Maps-style junction correction; a mesh's SDF grid sampled trilinearly).
- Per particle (``interpolation``, boundary.map_interpolation): ``hermite``, tensor cubic Hermite
  interpolation of values and gradients over the cell's corners (geometry/hermite.py, the scheme of the
  mesh grid values); or ``cubic_lagrange``, as SPlisHSPlasH: Discregrid's 32-node cubic serendipity
  element from values alone at the corners and 2 nodes per cell edge (geometry/cubic_lagrange.py), about
  7 band nodes per cell to integrate. Either way the gradient is the interpolant's own. ``boxes``
  (tools): per solid the body-frame box the grid starts at, e.g. SPlisHSPlasH's map domain.
- Fidelity to SPlisHSPlasH 2.19.0 (method 1; tools/density_map_fidelity.py, icosphere:5 and torus.obj,
  h = 0.2, cells 0.5 h): with map_interpolation cubic_lagrange on its map box, the mesh distance from a
  grid of h/8, its 26-point rule and its reading rule, the two agree to 0.0026 (sphere) / 0.0048 (torus)
  max, 0.0005 mean. By default they differ by up to 0.04 in 0.025 h < d < 0.5 h: our mesh distance is
  trilinear on a 0.5 h grid (biased outward by about dx^2 / (6 R)), SPlisHSPlasH's a cubic element of
  the exact distance; our Hermite interpolation adds up to 0.01. SPlisHSPlasH reads 0 where its SDF is
  <= 0.1 r or >= h (and where the value <= 1e-6); its "order 50" rule is 26 points per axis (< 3e-4 here).
- wall_offset: as Tube Maps (boundary/tube.py), Eq. 8 is taken for the solid shrunk by
  delta = wall_offset h / factor (gamma(Phi + delta) for smooth shapes; a box's half-extents -+ delta),
  so the methods compare at the same wall.
- Moving rigid solids: the map lives in the body frame and is never rebuilt; a deforming mesh's band
  nodes are all integrated again after each geometry refresh (:meth:`solid_refreshed`): that cost is
  what the method costs for a deforming solid.
- Contacts: one per solid within reach, at x - phi g/|g| (g its grad rho_B, phi from the solid's
  query): on the line of action through x, so each pair's torque cancels exactly (the map's gradient is
  not exactly along the query's normal); tri/bary and the surface velocity (vb_dot_grad) from the query
  (SolidSet.sampled: a mesh from its grid, no closest-triangle search).
"""
import taichi as ti

from taichi_tube.boundary.body_maps import BodyMapBoundary
from taichi_tube.boundary.density_map import DensityMapQuadrature


@ti.data_oriented
class DensityMapsBoundary(BodyMapBoundary):
    """rho_B = sum over solids of the map's interpolated value; one contact per solid within reach."""

    name = "density_maps"

    def __init__(self, particles, solids, support_radius, quadrature_nodes=50, factor=5.0, wall_offset=0.0,
                 spacing=None, interpolation="hermite", boxes=None):
        super().__init__(particles, solids, support_radius)
        h, factor = self.h, float(factor)
        self.quadrature = DensityMapQuadrature(quadrature_nodes, factor)
        delta = h * float(wall_offset) / factor
        self._init_maps(spacing, delta, reach=h * (1.0 + 1.0 / factor) - delta, interpolation=interpolation,
                        boxes=boxes)
        self.node_rho = self.node_value                       # the map's values are rho_B

    @classmethod
    def from_config(cls, boundary_config, particles, solids, support_radius):
        b = boundary_config
        nodes = 50 if b.quadrature_nodes is None else b.quadrature_nodes      # SPlisHSPlasH's
        return cls(particles, solids, support_radius, quadrature_nodes=nodes, factor=b.factor,
                   wall_offset=b.wall_offset, spacing=b.map_spacing, interpolation=b.map_interpolation)

    @ti.func
    def _node_value(self, o, x_b):
        """(rho_B, grad rho_B) of Eq. 8 at body-frame x_b for solid o shrunk by delta (n^3 quadrature)."""
        return self.quadrature.value_and_gradient(x_b, self.h, self._phi, o)

    # ------------------------------------------------------------------ per particle
    @ti.kernel
    def _update(self):
        solids = self.solids
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            self._begin(i)
            rho_b = 0.0 * x[0]
            grad = 0.0 * x
            vb_dot_grad = 0.0 * x[0]
            for o in range(solids.num_solids):
                R = solids.rotation[o]
                value, g_b = self._interpolate(o, R.transpose() @ (x - solids.translation[o]))
                g = R @ g_b
                if value != 0.0 or g.norm_sqr() > 0.0:
                    s = solids.sampled(o, x)
                    if g.norm_sqr() > 0.0:            # the contact on the line of action through x
                        s.normal = g.normalized()
                    rho_b += value
                    grad += g
                    vb_dot_grad += s.velocity.dot(g)
                    self._add_contact(i, o, o, value, g, x, s)
            self._finish(i, rho_b, grad, vb_dot_grad)
