"""Time integration pieces of the step: gravity, advection, and a per-step state check
(the largest speed, and the largest speed along a wall's normal, for the CFL step sizes; the first non-finite
quantity, so a run stops with its name; the largest and the mean density error for the run's health,
taichi_tube/health.py)."""
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary.base import MAX_CONTACTS

CHECKED = ("position", "velocity", "density")     # state_check codes 1, 2, 3
_HUGE = 1.0e30                                    # a squared value above this counts as non-finite


@ti.data_oriented
class Integrator:
    def __init__(self, particles, gravity, boundary):
        """``boundary``: the scene's BoundaryMethod (its contacts' gradients give the walls' normals)."""
        self.p = particles
        self.boundary = boundary
        self.gravity = ti.Vector(list(map(float, gravity)))
        self.max_speed2 = ti.field(runtime.real(), ())
        self.max_wall_speed2 = ti.field(runtime.real(), ())   # ((v - v_wall) . n)^2, n a contact's normal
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
        self.max_wall_speed2[None] = 0.0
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
                normal2 = 0.0 * rho
                b, solids = self.boundary, self.boundary.solids
                for k in range(ti.min(b.contact_count[i], MAX_CONTACTS)):
                    g = b.contact_grad[i, k]                 # along the contact's normal
                    if g.norm_sqr() > 0.0:
                        o = b.contact_solid[i, k]            # its rigid velocity where the force acts
                        wall = (solids.linear_velocity[o]
                                + solids.angular_velocity[o].cross(b.contact_point[i, k] - solids.translation[o]))
                        normal2 = ti.max(normal2, (v - wall).dot(g) ** 2 / g.norm_sqr())
                ti.atomic_max(self.max_wall_speed2[None], normal2)
                ti.atomic_max(self.max_rho[None], rho)
                self.excess_sum[None] += ti.max(rho - self.p.rho0, 0.0)

    def check(self):
        """(max speed, None) or (None, (quantity, particle index)) for the first bad value found."""
        self._check()
        code = int(self.bad_code[None])
        if code:
            return None, (CHECKED[code - 1], int(self.bad_index[None]))
        return float(self.max_speed2[None]) ** 0.5, None

    def wall_speed(self) -> float:
        """max |(v - v_wall) . n| at the last check over the particles and their contacts (n: the contact's
        normal, the direction of its share of grad rho_B, boundary/base.py; v_wall: its solid's rigid velocity
        at the contact point, a deforming mesh's own motion left out), 0 without contacts."""
        return float(self.max_wall_speed2[None]) ** 0.5

    def density_errors(self) -> tuple[float, float]:
        """(max rho / rho0 - 1, mean max(rho / rho0 - 1, 0)) over the particles at the last check."""
        rho0, n = self.p.rho0, max(self.p.num_active, 1)
        return float(self.max_rho[None]) / rho0 - 1.0, float(self.excess_sum[None]) / (rho0 * n)
