"""The soft solids of a scene (config ``shape: soft``): their XPBD bodies (softbody/xpbd.py, one
SoftBodies for all), each showing the fluid its embedded render surface as a mesh of the SolidSet's
MeshSet (identity pose: world frame = body frame), and the weak coupling with the fluid.

Per fluid step (sim.py), at its end:
  coupling      the fluid's boundary force over the step reaches the tet vertices' external_force, by
                the solid's ``coupling.rule`` (solids/coupling.py does the spreads):
                  conserving: contact c's force F_c goes to its closest point's triangle vertices
                    (barycentrics), then to the tet vertices (embedding weights); both sets of weights
                    sum to 1, so the tet forces sum to minus the boundary force on the fluid (third law);
                  effective_volume (Supplement D.2): force density f_c = F_c / V_eff with
                    V_eff = rho_B,c / (rho0 W(|x_f - x_b|)) (Eqs. 48, 51), averaged to the render vertices
                    with the barycentrics, to the tet vertices with the embedding weights (weighted means),
                    times the tet vertex volume m_j / rho_s: the momentum it hands over is not the fluid's
                    (tools/bench_coupling.py measures the defect)
  softbody      SoftBodies.step(dt): ``substeps`` substeps with that force held constant
  soft_surface  each body's render vertices and velocities at t + dt, x_s = sum_j w_sj x_j, written device
                to device into its mesh (MeshSet.write_vertices), the grid refreshed (in the narrow band,
                checked to stay inside the grid: the scene's domain); the particles' push-out, the next
                step's boundary and the export all see the surface where the tets are
The bodies collide with every other solid through their SDF contact (softbody/xpbd.py), another soft
body's surface included (each moves its own vertices out of the other's surface).
"""
import time

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.softbody.xpbd import SoftBodies


class SoftSurfaceError(RuntimeError):
    """A soft solid's surface can no longer be refreshed (it left its grid, or turned inside out)."""


@ti.kernel
def _max_speed(v: ti.template(), n: ti.i32, out: ti.template()):
    out[None] = 0.0
    for i in range(n):
        ti.atomic_max(out[None], v[i].norm())


class SoftSolids:
    """The soft solids of ``solids`` (a SolidSet; ``scene``: the validated Scene)."""

    def __init__(self, scene, solids, coupler):
        self.solids = solids
        self.coupler = coupler
        self.meshes = solids.meshes
        self.solid = [o for o in range(solids.num_solids) if solids.soft[o]]
        self.names = [solids.names[o] for o in self.solid]
        configs = [solids.configs[o] for o in self.solid]
        self.mesh = [solids.mesh_of[o] for o in self.solid]
        self.rules = [c.coupling.rule for c in configs]
        self.bodies = SoftBodies([c.body() for c in configs], scene.simulation.gravity,
                                 substeps=max(c.substeps for c in configs),
                                 iterations=max(c.iterations for c in configs), solids=solids, own_solid=self.solid)
        self.rest_volume = [c.body().rest_volume for c in configs]
        self._speed = ti.field(runtime.real(), ())
        self.dropped = {rule: 0 for rule in set(self.rules)}      # contacts no spread could place, summed
        self.refreshes = 0
        self.refresh_parts = {}     # seconds of the surfaces' refresh parts ("sdf", "curvature", ...; "boundary_map")

    def __len__(self):
        return len(self.solid)

    def update_surfaces(self) -> None:
        """Every body's render surface now into its mesh, the grid refreshed (phase soft_surface)."""
        for b, m in enumerate(self.mesh):
            self.meshes.write_vertices(m, lambda x, v, start: self.bodies.write_surface(b, x, v, start))
            try:
                self.meshes.refresh(m, check=True, timings=self.refresh_parts)
            except ValueError as e:
                raise SoftSurfaceError(f"soft solid {self.names[b]!r}: its surface cannot be refreshed ({e}); a "
                                       f"surface that left its grid (the scene's domain) needs a larger "
                                       f"simulation.domain, one turned inside out (inverted tets) a stiffer "
                                       f"material or more substeps") from None
            clock = time.perf_counter()
            self.coupler.boundary.solid_refreshed(self.solid[b])     # a method's own data (density maps)
            self.refresh_parts["boundary_map"] = self.refresh_parts.get("boundary_map", 0.0) + time.perf_counter() - clock
        self.refreshes += 1

    def load(self, rules=None) -> None:
        """The fluid's force over the last step on every tet vertex (bodies.external_force, cleared first),
        by each solid's coupling rule (``rules``: one per body to override them, as tools do)."""
        rules = self.rules if rules is None else list(rules)
        self.bodies.external_force.fill(0)
        if "conserving" in rules:
            self._count("conserving", self.coupler.spread_to_vertices())
        if "effective_volume" in rules:
            self._count("effective_volume", self.coupler.spread_force_density())
        for b, (m, rule) in enumerate(zip(self.mesh, rules)):
            start = int(self.meshes.layout.vertex_begin[m])
            if rule == "conserving":
                self.bodies.spread_surface_forces(b, self.meshes.vertex_force, start)
            else:
                self.bodies.spread_surface_force_density(b, self.coupler.force_density, start)

    def _count(self, rule, dropped):
        self.dropped[rule] = self.dropped.get(rule, 0) + dropped

    def step(self, dt: float) -> None:
        """All bodies by dt with the load held (phase softbody)."""
        self.bodies.step(dt)

    def max_surface_speed(self) -> float:
        """The largest tet vertex speed now (the render vertices move with their weighted means)."""
        _max_speed(self.bodies.v, self.bodies.num_vertices, self._speed)
        return float(self._speed[None])

    def tet_force_sums(self) -> np.ndarray:
        """(bodies, 3): the sum of each body's tet vertex external forces (a device read: tests, tools)."""
        f = self.bodies.external_force.to_numpy()
        return np.stack([f[a:b].sum(axis=0) for a, b in zip(self.bodies.vertex_offset[:-1],
                                                              self.bodies.vertex_offset[1:])])

    def summary(self) -> dict:
        """Per soft solid: its mesh sizes, rule, volume now over rest, inverted tets now (for the manifest)."""
        return {name: {"tets": len(self.bodies.bodies[b].tets), "vertices": len(self.bodies.bodies[b].vertices),
                       "surface_triangles": len(self.bodies.bodies[b].surface_faces), "coupling": self.rules[b],
                       "volume_ratio": self.bodies.volume(b) / self.rest_volume[b],
                       "inverted_tets": self.bodies.inverted_count(b), "substeps": self.bodies.substeps,
                       "surface_refreshes": self.refreshes}
                for b, name in enumerate(self.names)}
