"""The one place where fluid forces reach solids (docs/conventions.md, "One step, in order").

Over a step the fluid solver records, per particle, pressure_weight = sum of m kappa over every
application of the boundary pressure; the boundary method keeps one contact per (particle,
surface piece) with its share g_c of grad rho_B and the point x - phi n on its line of action.
Contact c pushes its solid with F_c = pressure_weight * g_c at that point, and the boundary
pushes the particle with -sum_c F_c = -pressure_weight * grad rho_B, exactly what the solver
applied to its velocity: Newton's third law holds per pair, for forces and, because each pair
acts along one line, for torques.

Rigid bodies take force and torque (about their origin c, the body frame's origin in the world).
Mesh solids can also take F_c spread over the vertices of the contact's triangle by its
barycentrics b (vertex j gets b_j F_c, sum_j b_j = 1, so a mesh's vertex forces sum to its
solid's force): the export's per-vertex fluid force and, through the soft body's embedding
weights (which also sum to 1), the momentum-conserving load of a soft body.

The paper's own recipe (Supplement D.2, Eqs. 48-51) spreads force *densities* instead: contact c
stands for a fictitious boundary particle at its closest point x_b with the effective volume
V_eff = rho_B,c / (rho0 W(|x_f - x_b|)) that reproduces its share rho_B,c of the boundary
density (Eq. 51; rho_B is kept dimensionless here, so V_eff = rho_B,c / W); its force density
f_c = F_c / V_eff (Eq. 48) is interpolated to the triangle's vertices with the barycentric weights
(f_j = sum_c b_j f_c / sum_c b_j), and the solid multiplies it by its vertex volumes. Nothing
makes the result sum to the fluid's force (the momentum defect, measured by tools/bench_coupling.py).
Guards: a contact without a triangle (a box-mesh tank's face plane; a particle deep inside, beyond
the grid's band), beyond the kernel's support (W = 0 with rho_B,c > 0: the 0/0 of the limit) or
with rho_B,c <= 0 carries no force density and is counted as dropped.
Boundary particles (Akinci et al. 2012, Supplement D.1), once a boundary method has them: the same
force density with V_eff = 1 / sum_k W_ik, the particle's own volume, at the particle instead of a
closest point.
Soft solids (solids/soft_solids.py) take either spread on to their tet vertices.
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.sph.kernel import cubic_w

MIN_KERNEL_FRACTION = 1e-6     # W below this x W(0): the effective volume's 0/0 at the kernel's edge


@ti.data_oriented
class Coupler:
    """Sums contacts into solids.force / solids.torque."""

    def __init__(self, boundary, solids):
        self.boundary = boundary
        self.solids = solids
        self.dropped = ti.field(ti.i32, ())      # contacts the last spread could not place
        if solids.has_meshes:
            nv = solids.meshes.layout.num_vertices
            self.force_density = ti.Vector.field(3, runtime.real(), nv)   # Supp. D's f_j [N/m^3]
            self.density_weight = ti.field(runtime.real(), nv)            # sum_c b_j (0: no contact)

    def collect(self) -> None:
        """Force and torque the fluid exerted on each solid during the last step."""
        self.solids.force.fill(0)
        self.solids.torque.fill(0)
        if self.solids.num_solids:
            self._collect()

    @ti.kernel
    def _collect(self):
        b = self.boundary
        for i in range(b.p.n[None]):
            w = b.pressure_weight[i]
            for k in range(b.contact_count[i]):
                o = b.contact_solid[i, k]
                f = w * b.contact_grad[i, k]
                self.solids.force[o] += f
                self.solids.torque[o] += (b.contact_point[i, k] - self.solids.translation[o]).cross(f)

    def spread_to_vertices(self) -> int:
        """The fluid's force on each mesh vertex during the last step, world frame, into
        solids.meshes.vertex_force (nothing to do without mesh solids); returns the contacts dropped
        (no triangle found: a particle deep inside a mesh, beyond its grid's band)."""
        self.dropped[None] = 0
        if self.solids.has_meshes:
            self.solids.meshes.vertex_force.fill(0)
            self._spread()
        return int(self.dropped[None])

    @ti.kernel
    def _spread(self):
        b = self.boundary
        solids = self.solids
        for i in range(b.p.n[None]):
            w = b.pressure_weight[i]
            for k in range(b.contact_count[i]):
                o = b.contact_solid[i, k]
                if solids.mesh_index[o] >= 0:
                    tri, bary = b.contact_tri[i, k], b.contact_bary[i, k]
                    if tri < 0:      # a piece standing for the mesh (a box-mesh tank's face plane)
                        tri, bary = solids.nearest_feature(o, b.contact_point[i, k])
                    if tri >= 0:     # else a particle deep inside the solid, beyond its grid's band
                        f = w * b.contact_grad[i, k]
                        face = solids.meshes.layout.faces[tri]
                        for j in ti.static(range(3)):
                            solids.meshes.vertex_force[face[j]] += bary[j] * f
                    else:
                        ti.atomic_add(self.dropped[None], 1)

    def spread_force_density(self) -> int:
        """Supplement D's recipe (module docstring) for the last step, world frame, into
        force_density and density_weight per mesh vertex; returns the contacts dropped."""
        self.dropped[None] = 0
        if self.solids.has_meshes:
            self.force_density.fill(0)
            self.density_weight.fill(0)
            self._spread_density(self.boundary.h)
            self._normalise_density()
        return int(self.dropped[None])

    @ti.kernel
    def _spread_density(self, h: float):
        b = self.boundary
        solids = self.solids
        w_min = MIN_KERNEL_FRACTION * cubic_w(0.0, h)
        for i in range(b.p.n[None]):
            w = b.pressure_weight[i]
            for k in range(b.contact_count[i]):
                o = b.contact_solid[i, k]
                if solids.mesh_index[o] >= 0:
                    tri, bary = b.contact_tri[i, k], b.contact_bary[i, k]
                    W = cubic_w((b.evaluated_at[i] - b.contact_point[i, k]).norm(), h)
                    rho = b.contact_rho[i, k]
                    if tri >= 0 and W > w_min and rho > 0.0:
                        f = w * b.contact_grad[i, k] * W / rho        # F_c / V_eff, V_eff = rho_B,c / W
                        face = solids.meshes.layout.faces[tri]
                        for j in ti.static(range(3)):
                            self.force_density[face[j]] += bary[j] * f
                            self.density_weight[face[j]] += bary[j]
                    else:
                        ti.atomic_add(self.dropped[None], 1)

    @ti.kernel
    def _normalise_density(self):
        for v in self.density_weight:
            if self.density_weight[v] > 0.0:
                self.force_density[v] /= self.density_weight[v]

    def fluid_reaction(self) -> tuple[np.ndarray, np.ndarray]:
        """(force, torque about the world origin) the boundary exerted on the fluid during the
        last step: -pressure_weight * grad rho_B at each particle, acting where the boundary was
        evaluated (the third law's other side)."""
        n = self.boundary.p.num_active
        w = self.boundary.pressure_weight.to_numpy()[:n]
        grad = self.boundary.p.grad_rho_b.to_numpy()[:n]
        x = self.boundary.evaluated_at.to_numpy()[:n]
        f = -w[:, None] * grad
        return f.sum(axis=0), np.cross(x, f).sum(axis=0)
