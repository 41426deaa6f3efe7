"""The pressure next to walls as a user reads it: the solver's pressure, carried hydrostatically to the
particles the boundary reaches from the fluid beyond its reach. Computed at export only; the solver's
own field (FluidParticles.pressure, p_i = kappa_i rho_i^2 / rho0, sph/dfsph.py) is left as it is.

Why the solver's value is not the pressure at a wall: DFSPH's boundary term, -kappa_i grad rho_B,i,
has the particle's own kappa alone where a fluid pair has kappa_i + kappa_j, and with
sum_j V grad W_ij = -grad rho_B,i (a full support at rest density) particle i's own kappa cancels from
its acceleration altogether. The layer the boundary reaches carries the wall's load correctly (the
tank's force equals the fluid's weight, tests/test_boundary_physics.py), but with a kappa that is not
the pressure there: in a column at rest it reads 1.55 rho0 g depth at faces, 1.9 at edges, 2.3 in corners,
and the next layer about 0.87 (tests/test_wall_pressure.py; SPlisHSPlasH reads the same). Beyond the boundary's reach the
field is hydrostatic within a few per cent.

The estimate (Adami, Hu & Adams 2012, Eq. 27, with the wall's acceleration zero): at rest the Euler
equation is grad p = rho g, so p(x_i) = p_j + rho_j g . (x_i - x_j) for any donor j; Shepard-averaged
over the donors j with rho_B,j = 0 within REACH support radii of particle i,

    p~_i = max(0, sum_j W(|x_ij|, REACH h) [p_j + rho_j g . x_ij] / sum_j W(|x_ij|, REACH h)),   x_ij = x_i - x_j,

for every particle with rho_B,i > 0; every other particle keeps p_i (so does one without a donor: a
film thinner than the boundary's reach). REACH = 2: the boundary reaches about h into the fluid
(rho_B > 0 there), so a particle at a face finds its nearest donors about h away; within h alone it
would find none. Clamped at 0 as the solver's pressure is (no tension). Positions are those of the
step's neighbour build, where p_j, rho_j and rho_B,j were evaluated. In a flow the fluid's
acceleration a adds -rho a . x_ij (|x_ij| < 2 h) to each donor's term; the state holds no
acceleration, so the estimate is hydrostatic-consistent, exact at rest only.
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.sph.kernel import cubic_w

REACH = 2          # donors within REACH support radii (a compile-time cell count of the neighbour grid)


@ti.data_oriented
class WallPressure:
    """The export pressure of ``particles`` (the solver's pressure must be computed first:
    Simulation.pressure_for_export), with donors found on ``grid`` (built over the fluid), the
    evaluation positions of ``boundary``, and ``gravity`` (3 floats, m/s^2)."""

    def __init__(self, particles, grid, boundary, gravity):
        self.p, self.grid, self.boundary = particles, grid, boundary
        self.g = ti.Vector([float(c) for c in gravity])
        self.reach = REACH * grid.h
        self.pressure = ti.field(runtime.real(), particles.n_max)

    @ti.func
    def _donor(self, i, j, x_ij, sums: ti.template()):
        if self.p.rho_b[j] == 0.0:
            w = cubic_w(x_ij.norm(), self.reach)
            sums[0] += w * (self.p.pressure[j] + self.p.rho[j] * self.g.dot(x_ij))
            sums[1] += w

    @ti.kernel
    def _compute(self):
        for i in range(self.p.n[None]):
            p = self.p.pressure[i]
            if self.p.rho_b[i] > 0.0:
                sums = ti.Vector([0.0, 0.0]) * p
                self.grid.for_all_within(i, self.boundary.evaluated_at[i], REACH, self._donor, sums)
                if sums[1] > 0.0:
                    p = ti.max(sums[0] / sums[1], 0.0)
            self.pressure[i] = p

    def compute(self) -> np.ndarray:
        """p~ of the active particles (host copy, for export)."""
        self._compute()
        return self.pressure.to_numpy()[:self.p.num_active]
