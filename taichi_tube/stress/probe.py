"""Per-step measurements of a run, from the particles and the solids' geometry alone (not from the
solver's own counters, such as the push-out's): one kernel, a few numbers back per call.

  speed         the fluid's max |v|                  non-finite  particles with a NaN/inf in x or v
  compression   max and sum over particles of max(rho / rho0 - 1, 0)
                rho: what the last step computed from the positions it started from (neighbour sums
                and rho_B), the actual density of the state the step before left, not the solver's prediction
  energy        kinetic sum m |v|^2 / 2 and potential sum -m g . x [J]
  inside[o]     particles with SolidSet.query(o, x).phi < 0: in solid o's material (for a container:
                outside it); deepest[o] the least phi over the particles (below 0: how far in)
  beyond        particles farther than the half thickness past the centre plane of a thin wall, on
                the side the fluid did not start on (the wall divides the tank: they went through)
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime

NO_PARTICLE = 1.0e30     # deepest phi with no particle
STATS = ("max_speed", "non_finite", "max_compression", "sum_compression", "kinetic", "potential", "beyond")


@ti.data_oriented
class StressProbe:
    """Measures ``sim`` (a Simulation, also after Simulation.restart) after each step."""

    def __init__(self, sim):
        self.p = sim.particles
        self.solids = sim.parts.solids
        self.g = ti.Vector([float(c) for c in sim.scene.simulation.gravity])
        self.stats = ti.field(runtime.real(), len(STATS))
        self.inside = ti.field(ti.i32, max(self.solids.num_solids, 1))
        self.deepest = ti.field(runtime.real(), max(self.solids.num_solids, 1))

    @ti.kernel
    def _measure(self, has_thin: ti.i32, c: ti.types.vector(3, float), n: ti.types.vector(3, float), half: float):
        for k in ti.static(range(len(STATS))):
            self.stats[k] = 0.0
        for o in range(self.solids.num_solids):
            self.inside[o] = 0
            self.deepest[o] = NO_PARTICLE
        for i in range(self.p.n[None]):
            x, v = self.p.x[i], self.p.v[i]
            if not (ti.math.isinf(x) | ti.math.isnan(x) | ti.math.isinf(v) | ti.math.isnan(v)).any():
                ti.atomic_max(self.stats[0], v.norm())
                compression = ti.max(self.p.rho[i] / self.p.rho0 - 1.0, 0.0)
                ti.atomic_max(self.stats[2], compression)
                self.stats[3] += compression
                self.stats[4] += 0.5 * self.p.mass * v.dot(v)
                self.stats[5] -= self.p.mass * self.g.dot(x)
                if has_thin and (x - c).dot(n) > half:
                    self.stats[6] += 1.0
                for o in range(self.solids.num_solids):
                    phi = self.solids.query(o, x).phi
                    ti.atomic_min(self.deepest[o], phi)
                    if phi < 0.0:
                        ti.atomic_add(self.inside[o], 1)
            else:
                self.stats[1] += 1.0

    def measure(self, thin=None) -> tuple[dict, np.ndarray, np.ndarray]:
        """(STATS by name, particles inside each solid, deepest phi per solid) now; ``thin``: a thin wall's
        (centre, unit normal toward the far side, half thickness) or None (beyond = 0)."""
        c, n, half = thin if thin is not None else (np.zeros(3), np.zeros(3), 0.0)
        self._measure(int(thin is not None), ti.Vector(list(map(float, c))), ti.Vector(list(map(float, n))),
                      float(half))
        values = self.stats.to_numpy()
        count = self.solids.num_solids
        return dict(zip(STATS, values.tolist())), self.inside.to_numpy()[:count], self.deepest.to_numpy()[:count]
