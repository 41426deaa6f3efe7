"""The one place where fluid forces reach solids (DESIGN.md: "Solids, boundary, coupling").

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
solid's force): the export's per-vertex fluid force now, soft bodies' load (Supp. D) later.
"""
import numpy as np
import taichi as ti


@ti.data_oriented
class Coupler:
    """Sums contacts into solids.force / solids.torque."""

    def __init__(self, boundary, solids):
        self.boundary = boundary
        self.solids = solids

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

    def spread_to_vertices(self) -> None:
        """The fluid's force on each mesh vertex during the last step, world frame, into
        solids.meshes.vertex_force (nothing to do without mesh solids)."""
        if not self.solids.has_meshes:
            return
        self.solids.meshes.vertex_force.fill(0)
        self._spread()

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
