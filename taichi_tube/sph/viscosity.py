"""XSPH artificial viscosity (Schechter & Bridson 2012, SPlisHSPlasH's ``XSPH`` model):
v_i += c sum_j (m_j / rho_j) (v_j - v_i) W_ij, applied once per step. W_ij is read from the
per-pair cache the pressure solver fills each step (``w_cache[i, k]``, list slot k)."""
import taichi as ti

from taichi_tube import runtime


@ti.data_oriented
class XSPH:
    def __init__(self, particles, grid, coefficient, w_cache):
        self.p = particles
        self.grid = grid
        self.coefficient = float(coefficient)
        self.w = w_cache
        self.dv = ti.Vector.field(3, runtime.real(), particles.n_max)

    @ti.func
    def _task(self, i, k, j, dv: ti.template()):
        dv += self.p.mass / self.p.rho[j] * (self.p.v[j] - self.p.v[i]) * self.w[i, k]

    @ti.kernel
    def apply(self):
        for i in range(self.p.n[None]):
            dv = ti.Vector([0.0, 0.0, 0.0]) * self.p.rho[i]
            self.grid.for_all_neighbor_slots(i, self._task, dv)
            self.dv[i] = self.coefficient * dv
        for i in range(self.p.n[None]):
            self.p.v[i] += self.dv[i]
