"""XSPH artificial viscosity (Schechter & Bridson 2012, SPlisHSPlasH's ``XSPH`` model):
v_i += c sum_j (m_j / rho_j) (v_j - v_i) W_ij, applied once per step."""
import taichi as ti

from taichi_tube import runtime
from taichi_tube.sph.kernel import cubic_w


@ti.data_oriented
class XSPH:
    def __init__(self, particles, grid, coefficient):
        self.p = particles
        self.grid = grid
        self.coefficient = float(coefficient)
        self.h = 4.0 * particles.particle_radius
        self.dv = ti.Vector.field(3, runtime.real(), particles.n_max)

    @ti.func
    def _task(self, i, j, dv: ti.template()):
        w = cubic_w((self.p.x[i] - self.p.x[j]).norm(), self.h)
        dv += self.p.mass / self.p.rho[j] * (self.p.v[j] - self.p.v[i]) * w

    @ti.kernel
    def apply(self):
        for i in range(self.p.n[None]):
            dv = ti.Vector([0.0, 0.0, 0.0]) * self.p.rho[i]
            self.grid.for_all_neighbors(i, self._task, dv)
            self.dv[i] = self.coefficient * dv
        for i in range(self.p.n[None]):
            self.p.v[i] += self.dv[i]
