"""The one interface every boundary method shares (Tube Maps now; planar, density maps, volume
maps and boundary particles later), so the fluid solver never knows which one it talks to.

After :meth:`BoundaryMethod.update`, for every fluid particle i:
  particles.rho_b[i]       dimensionless boundary density (enters rho as rho0 * rho_b)
  particles.grad_rho_b[i]  its gradient with respect to x_i [1/m]
  vb_dot_grad[i]           sum over solids of v_solid . grad rho_B,solid [1/s] (moving walls)
  closest[i], solid[i]     closest boundary point and the solid it belongs to (-1: none within h)
The fluid solver adds to ``reaction[i]`` the force particle i exerts on the boundary during the
step (``update`` zeroes it); :meth:`collect_reactions` sums them into force and torque per solid
(``solids.force/torque``) when someone needs them (export now, two-way coupling later).
"""
import taichi as ti

from taichi_tube import runtime

PUSH_OUT_DEPTH = 0.1       # x particle radius: where a particle found inside a solid is put back


@ti.data_oriented
class BoundaryMethod:
    """Per-particle boundary state and the operations shared by all methods."""

    name = "abstract"

    def __init__(self, particles, solids, support_radius):
        self.p = particles
        self.solids = solids
        self.h = float(support_radius)
        real = runtime.real()
        n = particles.n_max
        self.vb_dot_grad = ti.field(real, n)
        self.reaction = ti.Vector.field(3, real, n)
        self.closest = ti.Vector.field(3, real, n)
        self.solid = ti.field(ti.i32, n)
        self.pushed_out = ti.field(ti.i32, ())
        self.near_boundary = ti.field(ti.i32, ())        # particles with some solid within h

    def update(self) -> None:
        """Fill rho_b, grad_rho_b, vb_dot_grad, closest and solid for the current positions."""
        raise NotImplementedError

    def push_out(self) -> int:
        """Move particles found inside a solid back to depth PUSH_OUT_DEPTH * r on the fluid side
        and remove their velocity into the wall; returns how many were moved this call."""
        if self.solids.num_entries == 0:
            return 0
        self.pushed_out[None] = 0
        self._push_out(PUSH_OUT_DEPTH * self.p.particle_radius)
        return int(self.pushed_out[None])

    @ti.kernel
    def _push_out(self, depth: float):
        for i in range(self.p.n[None]):
            for s in range(self.solids.num_entries):
                phi, normal, closest, H, K, sharp, vb = self.solids.query(s, self.p.x[i])
                if phi < 0.0 and normal.norm_sqr() > 0.0:     # (a mesh gives no normal beyond its band)
                    self.p.x[i] += (depth - phi) * normal
                    into_wall = (self.p.v[i] - vb).dot(normal)
                    if into_wall < 0.0:
                        self.p.v[i] -= into_wall * normal
                    ti.atomic_add(self.pushed_out[None], 1)

    def collect_reactions(self) -> None:
        """Force and torque (about the solid's origin c) the fluid exerted on each solid last step."""
        self.solids.clear_forces()
        if self.solids.num_solids:
            self._collect()

    @ti.kernel
    def _collect(self):
        for i in range(self.p.n[None]):
            o = self.solid[i]
            if o >= 0:
                f = self.reaction[i]
                self.solids.force[o] += f
                self.solids.torque[o] += (self.closest[i] - self.solids.translation[o]).cross(f)
