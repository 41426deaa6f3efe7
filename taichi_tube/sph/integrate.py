"""Time integration pieces of the step: gravity, advection, and a per-step state check
(max speed for the CFL step size; the first non-finite quantity, so a run stops with its name; the
largest and the mean density error for the run's health, taichi_tube/health.py)."""
import taichi as ti

from taichi_tube import runtime

CHECKED = ("position", "velocity", "density")     # state_check codes 1, 2, 3
_HUGE = 1.0e30                                    # a squared value above this counts as non-finite


@ti.data_oriented
class Integrator:
    def __init__(self, particles, gravity):
        self.p = particles
        self.gravity = ti.Vector(list(map(float, gravity)))
        self.max_speed2 = ti.field(runtime.real(), ())
        self.bad_code = ti.field(ti.i32, ())
        self.bad_index = ti.field(ti.i32, ())
        self.max_rho = ti.field(runtime.real(), ())
        self.excess_sum = ti.field(runtime.real(), ())     # sum of max(rho - rho0, 0)

    @ti.kernel
    def add_gravity(self, dt: float):
        for i in range(self.p.n[None]):
            self.p.v[i] += dt * self.gravity

    @ti.kernel
    def damp(self, keep: float):
        """v *= keep (the damped settling of Simulation.relax)."""
        for i in range(self.p.n[None]):
            self.p.v[i] *= keep

    @ti.kernel
    def advect(self, dt: float):
        for i in range(self.p.n[None]):
            self.p.x[i] += dt * self.p.v[i]

    @ti.kernel
    def _check(self):
        self.max_speed2[None] = 0.0
        self.bad_code[None] = 0
        self.bad_index[None] = -1
        self.max_rho[None] = 0.0
        self.excess_sum[None] = 0.0
        for i in range(self.p.n[None]):
            x, v, rho = self.p.x[i], self.p.v[i], self.p.rho[i]
            code = 0
            if not x.norm_sqr() < _HUGE:           # NaN fails every comparison
                code = 1
            elif not v.norm_sqr() < _HUGE:
                code = 2
            elif not rho * rho < _HUGE:
                code = 3
            if code:
                self.bad_code[None] = code
                self.bad_index[None] = i
            else:
                ti.atomic_max(self.max_speed2[None], v.norm_sqr())
                ti.atomic_max(self.max_rho[None], rho)
                self.excess_sum[None] += ti.max(rho - self.p.rho0, 0.0)

    def check(self):
        """(max speed, None) or (None, (quantity, particle index)) for the first bad value found."""
        self._check()
        code = int(self.bad_code[None])
        if code:
            return None, (CHECKED[code - 1], int(self.bad_index[None]))
        return float(self.max_speed2[None]) ** 0.5, None

    def density_errors(self) -> tuple[float, float]:
        """(max rho / rho0 - 1, mean max(rho / rho0 - 1, 0)) over the particles at the last check."""
        rho0, n = self.p.rho0, max(self.p.num_active, 1)
        return float(self.max_rho[None]) / rho0 - 1.0, float(self.excess_sum[None]) / (rho0 * n)
