"""Volume maps (Bender, Kugelstadt, Weiler & Koschier 2019) as a boundary method, as SPlisHSPlasH 2.19
implements it (boundary method 2, BoundaryModel_Bender2019, SimulatorBase::initVolumeMap,
TimeStep::computeVolumeAndBoundaryX): per solid, the boundary volume

    V_B(x) = scale * int_{|xi| < h} g(Phi(x + xi)) dxi,   g = 1 (Phi <= 0), W(Phi) / W(0) (0 < Phi < h), 0 beyond

precomputed at the nodes of a body-frame grid (boundary/body_maps.py, shared with density maps) and
interpolated per particle; the boundary acts as one particle of volume V_B at the boundary point
x_b = x_i - max(Phi + r/2, 2r) n (n the SDF's normal, r the particle radius), for 0 < Phi < h.

- Nodes: V_B by SPlisHSPlasH's rule, n^3 Gauss-Legendre nodes over [-h, h]^3 (n = quadrature_nodes)
  with the nodes outside the ball dropped, times ``scale``. SPlisHSPlasH calls
  GaussQuadrature::integrate(f, box, 30), 30 being the rule's polynomial degree, which takes
  gaussian_n_1[30] = 16 points per axis (Utilities/GaussQuadrature.cpp): default n = 16. Its source
  multiplies by 0.8, but the 2.19.0 wheel's V_B is the plain integral (tools/volume_map_fidelity.py:
  ours at scale 1 and n = 16 is within 0.8 % of the kernel ball's volume of its V_B, at scale 0.8 off
  by 20 %, as its density map dropped the 0.8 too, tools/density_map_fidelity.py): default scale 1. Band
  nodes: -(delta + 2 spacing) < Phi < 2h - delta; beyond, V_B is exactly 0. The Hermite interpolant
  also wants grad V_B at the nodes: the ball moves with x, so (Reynolds) grad V_B = scale h^2
  oint g(Phi(x + h u)) u dOmega over the unit sphere, taken with n Gauss-Legendre nodes in u_z times
  2n equal steps in azimuth (g is C^1, so this is accurate where Phi is smooth).
- Per particle, per solid: V_B from the map; Phi, n, the surface velocity from the solid's query (an
  analytic shape exactly, a mesh from its SDF grid, SolidSet.sampled); where 0 < Phi < h and V_B > 0:
      rho_B = V_B W(x_i - x_b),  grad rho_B = V_B grad W(x_i - x_b),  vb_dot_grad = v_b . grad rho_B,
  one contact per solid, its force point x_b (on the line of action through x_i: gradW(x_i - x_b) is
  along n, so each pair's torque cancels). Box tanks: the box's own SDF, its corners counted once.
- Deforming meshes and soft surfaces: the band is integrated again in solid_refreshed (body_maps).

How our DFSPH (sph/dfsph.py) consumes this against SPlisHSPlasH's TimeStepDFSPH with Bender2019:
- Equal: the density rho0 (V W(0) + sum_j V W_ij + V_B W(x_i - x_b)); the factor's |sum_j V grad W_ij
  + V_B grad W(x_i - x_b)|^2; the divergence term V_B (v_i - v_b) . grad W(x_i - x_b); the pressure
  acceleration -kappa_i V_B grad W(x_i - x_b) (one term, the fluid particle's own pressure); the force
  on the solid, minus that times m_i, at x_b. grad rho_B is, as there, not the derivative of
  V_B W(x_i - x_b) with respect to x_i (V_B and x_b move with x_i): it is the boundary particle's.
  v_b: SPlisHSPlasH takes the rigid velocity at x_b, we the surface velocity at the closest point; for
  a rigid solid these differ by w x (x_b - closest), perpendicular to n, so v_b . grad rho_B is the same.
- Different: (1) the map's interpolation: Hermite from node values and gradients (the gradient from the
  sphere integral above) against Discregrid's cubic Lagrange (serendipity) elements from values alone;
  (2) Phi and n: exact for analytic shapes, a mesh's trilinear SDF grid here, against its cubic-element
  SDF and that element's gradient; (3) the map covers the band only (it: the mesh's box + 8h);
  (4) wall_offset (all methods' key) shifts the model delta = wall_offset h / factor into the solid
  (Phi -> Phi + delta everywhere: g, the 0 < Phi < h test, x_b; a box is shrunk itself, body_maps);
  SPlisHSPlasH's mapThickness moves it the other way; wall_offset 0 is SPlisHSPlasH's model;
  (5) a particle found at Phi <= 0 is pushed out by boundary/base.py's push_out (to 0.1 r, normal
  velocity into the wall removed), SPlisHSPlasH lifts it by min(2r - Phi, 0.1 r) and zeroes its velocity.

Against SPlisHSPlasH 2.19.0 (tools/volume_map_fidelity.py --subdivisions 4 --h-over-r 0.2 --cell 1.0: unit
icosphere, 160 points at d in [0.05, 1] h, both maps on 1 h cells, n = 16, scale 1, wall_offset 0): V_B
within 0.76 % of the kernel ball's volume (mean 0.27 %), x_b within 0.09 r, rho_B within 0.029 (mean
0.0053). rho_B = V_B W(d_b) is steep in d_b (about 7/h per unit of Phi near the wall), so the two SDFs
(each within 0.016 r of the mesh's exact distance) account for up to 0.028 of it; the two interpolations
of V_B (and the SDF the integrand samples) for up to 0.020. On 0.5 h cells with our mesh SDF grid at
0.125 h (--cell 0.5 --sdf-cell 0.125): V_B within 0.15 % (mean 0.05 %), rho_B within 0.024 (mean 0.0019),
of which V_B's part 0.004; the rest is where Phi + r/2 is just above the 2r floor (d = 0.4-0.55 h), from
the two SDFs (ours within 0.007 r of the exact distance, SPlisHSPlasH's cubic one within 0.013 r).
"""
import math

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary.body_maps import BodyMapBoundary
from taichi_tube.sph.kernel import cubic_grad_w, cubic_w

DEFAULT_SCALE = 1.0              # SPlisHSPlasH 2.19.0's factor on the integral (its older sources: 0.8)
DEFAULT_NODES = 16               # SPlisHSPlasH's degree-30 Gauss rule: 16 points per axis
BOUNDARY_POINT_DEPTH = 0.5       # x r: x_b lies Phi + r/2 from x_i ...
MIN_BOUNDARY_DISTANCE = 2.0      # x r: ... and at least 2 r (one particle diameter)


@ti.data_oriented
class VolumeMapsBoundary(BodyMapBoundary):
    """rho_B = sum over solids of V_B W(x_i - x_b); one contact per solid, at x_b."""

    name = "volume_maps"

    def __init__(self, particles, solids, support_radius, quadrature_nodes=DEFAULT_NODES, scale=DEFAULT_SCALE, factor=5.0,
                 wall_offset=0.0, spacing=None):
        super().__init__(particles, solids, support_radius)
        if int(quadrature_nodes) < 1:
            raise ValueError(f"boundary.quadrature_nodes: must be >= 1 (got {quadrature_nodes})")
        if not scale > 0:
            raise ValueError(f"boundary.volume_scale: must be > 0 (got {scale!r})")
        h = self.h
        self.n = int(quadrature_nodes)
        self.scale = float(scale)
        self.r = float(particles.particle_radius)
        nodes, weights = np.polynomial.legendre.leggauss(self.n)
        self.nodes = ti.field(runtime.real(), self.n)         # on [-1, 1]
        self.weights = ti.field(runtime.real(), self.n)
        self.nodes.from_numpy(nodes.astype(runtime.np_real()))
        self.weights.from_numpy(weights.astype(runtime.np_real()))
        delta = h * float(wall_offset) / float(factor)
        self._init_maps(spacing, delta, reach=2.0 * h - delta)   # V_B = 0 where Phi + delta >= 2h
        self.node_volume = self.node_value                       # the map's values are V_B [m^3]

    @classmethod
    def from_config(cls, boundary_config, particles, solids, support_radius):
        b = boundary_config
        nodes = DEFAULT_NODES if b.quadrature_nodes is None else b.quadrature_nodes
        return cls(particles, solids, support_radius, quadrature_nodes=nodes, scale=b.volume_scale,
                   factor=b.factor, wall_offset=b.wall_offset, spacing=b.map_spacing)

    # ------------------------------------------------------------------ the map's nodes
    @ti.func
    def _fill(self, phi):
        """g(Phi): 1 in the solid, W(Phi) / W(0) over the first h outside."""
        res = 0.0 * phi
        if phi <= 0.0:
            res = 1.0
        elif phi < self.h:
            res = cubic_w(phi, self.h) / cubic_w(0.0, self.h)
        return res

    @ti.func
    def _node_value(self, o, x_b):
        """(V_B, grad V_B) at body-frame x_b of solid o shrunk by delta."""
        h = self.h
        volume = 0.0 * h
        for a, b, c in ti.ndrange(self.n, self.n, self.n):      # SPlisHSPlasH's rule on [-h, h]^3
            offset = ti.Vector([self.nodes[a], self.nodes[b], self.nodes[c]]) * h
            if offset.norm_sqr() <= h * h:
                volume += self.weights[a] * self.weights[b] * self.weights[c] * self._fill(self._phi(o, x_b + offset))
        grad = 0.0 * x_b
        step = math.pi / self.n                                  # azimuth: 2n steps of 2 pi / (2n)
        for a, k in ti.ndrange(self.n, 2 * self.n):              # the ball's surface: grad V_B (Reynolds)
            t = self.nodes[a]
            s = ti.sqrt(1.0 - t * t)
            angle = (k + 0.5) * step
            u = ti.Vector([s * ti.cos(angle), s * ti.sin(angle), t])
            grad += self.weights[a] * self._fill(self._phi(o, x_b + h * u)) * u
        return self.scale * h * h * h * volume, self.scale * h * h * step * grad

    # ------------------------------------------------------------------ per particle
    @ti.func
    def _shrunk_surface(self, o, x):
        """Solid o shrunk by delta seen from world point x: a SurfacePoint (phi, normal, velocity, feature)."""
        solids = self.solids
        s = solids.query_shape(o, solids.kind[o], self.shrunk_params[o], x, solids.kinds)
        if ti.static(solids.has_meshes):
            if solids.mesh_index[o] >= 0:
                s = solids.sampled(o, x)
        s.phi += self.shrunk_shift[o]
        return s

    @ti.kernel
    def _update(self):
        solids = self.solids
        h, r = self.h, self.r
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            self._begin(i)
            rho_b = 0.0 * x[0]
            grad = 0.0 * x
            vb_dot_grad = 0.0 * x[0]
            for o in range(solids.num_solids):
                R = solids.rotation[o]
                volume, _ = self._interpolate(o, R.transpose() @ (x - solids.translation[o]))
                if volume > 0.0:
                    s = self._shrunk_surface(o, x)
                    if s.phi > 0.0 and s.phi < h and s.normal.norm_sqr() > 0.0:
                        n = s.normal.normalized()
                        d = ti.max(s.phi + BOUNDARY_POINT_DEPTH * r, MIN_BOUNDARY_DISTANCE * r)   # |x_i - x_b|
                        value = volume * cubic_w(d, h)
                        if value > 0.0:
                            g = volume * cubic_grad_w(d * n, h)
                            rho_b += value
                            grad += g
                            vb_dot_grad += s.velocity.dot(g)
                            s.phi, s.normal = d, n                  # the contact's force point: x_b = x - d n
                            self._add_contact(i, o, o, value, g, x, s)
            self._finish(i, rho_b, grad, vb_dot_grad)
