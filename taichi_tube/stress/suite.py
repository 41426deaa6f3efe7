"""Runs stress scenes and tabulates them. Scenes whose solids, boundary, particle radius and domain
agree (sim.restart_key) share one build: the largest is built first, the others restart it
(Simulation.restart), so their kernels compile once."""
from dataclasses import dataclass, field

import numpy as np

from taichi_tube.boundary.base import ContactOverflowError
from taichi_tube.scene import initial_particles
from taichi_tube.sim import Simulation, SimulationError, restart_key
from taichi_tube.stress import scenes as stress_scenes
from taichi_tube.stress.probe import StressProbe

# max |v| beyond this many speed scales: a runaway. A particle's own fall gives at most U; impacts pass energy
# on into jets (dam breaks' run-up at CFL 0.4: 2.4-2.6 U at full size), but 3 U is 9x a particle's share of it.
RUNAWAY_RATIO = 3.0
ENERGY_POINTS = (0.25, 0.5, 0.75, 1.0)   # fractions of the run at which the table shows the energy


@dataclass
class StressResult:
    name: str
    particles: int
    particle_radius: float
    speed_scale: float                   # U (stress/scenes.py speed_scale) [m/s]
    energy_scale: float                  # M U^2 / 2 [J]
    status: str = "completed"            # or "failed: <the SimulationError>"
    non_finite: bool = False             # a NaN / inf in the state (probe, or the step's own check)
    steps: int = 0
    time: float = 0.0
    max_speed: float = 0.0
    max_compression: float = 0.0         # max over particles and steps of max(rho / rho0 - 1, 0)
    mean_compression: float = 0.0        # its mean over particles, averaged over steps
    inside_solids: int = 0               # most particles in some obstacle's material at one step
    through_wall: int = 0                # most particles beyond the thin wall at one step
    outside_tank: int = 0                # most particles outside a container at one step
    deepest_in_solid: float = np.inf     # least phi of a particle over all obstacles and steps [m]
    deepest_out_of_tank: float = np.inf  # the same for containers (below 0: outside) [m]
    end_mean_speed: float = 0.0
    end_max_speed: float = 0.0
    pressure_iterations: float = 0.0     # density-solver iterations per step, mean over the run
    max_pressure_iterations: int = 0     # and the most in one step
    energy: list = field(default_factory=list)    # (t, kinetic + potential) after each step, (0, E0) first

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    @property
    def runaway(self) -> bool:
        return self.max_speed > RUNAWAY_RATIO * self.speed_scale

    def energy_change(self, fraction: float) -> float:
        """(E - E0) / (M U^2 / 2) at ``fraction`` of the run."""
        t, e = np.array(self.energy).T
        return float((np.interp(fraction * t[-1], t, e) - e[0]) / self.energy_scale)

    @property
    def energy_gain(self) -> float:
        """max over the run of (E - E0) / (M U^2 / 2): energy the scene's solids or the solver put in."""
        e = np.array(self.energy)[:, 1]
        return float((e.max() - e[0]) / self.energy_scale)


def run_scene(sim, probe, entry, scene, steps=None, end_time=None) -> StressResult:
    """Step ``sim`` (built or restarted for ``scene``) for ``steps`` steps or to ``end_time`` (default:
    the scene's), measuring after every step."""
    x0, v0, _ = initial_particles(scene)
    n = sim.particles.num_active
    U = stress_scenes.speed_scale(scene, x0, v0)
    result = StressResult(entry.name, n, scene.simulation.particle_radius, U, 0.5 * sim.particles.mass * n * U * U)
    thin = stress_scenes.thin_wall(scene, entry)
    containers = np.array([s.container for s in scene.solids], dtype=bool)
    end = scene.simulation.end_time if end_time is None else end_time
    compression_sum = 0.0

    def record():
        stats, inside, deepest = probe.measure(thin)
        result.energy.append((sim.time, stats["kinetic"] + stats["potential"]))
        result.non_finite |= stats["non_finite"] > 0
        result.max_speed = max(result.max_speed, stats["max_speed"])
        result.max_compression = max(result.max_compression, stats["max_compression"])
        result.inside_solids = max(result.inside_solids, int(inside[~containers].max(initial=0)))
        result.outside_tank = max(result.outside_tank, int(inside[containers].max(initial=0)))
        result.through_wall = max(result.through_wall, int(stats["beyond"]))
        result.deepest_in_solid = min(result.deepest_in_solid, float(deepest[~containers].min(initial=np.inf)))
        result.deepest_out_of_tank = min(result.deepest_out_of_tank, float(deepest[containers].min(initial=np.inf)))
        return stats

    record()
    try:
        while (sim.steps < steps) if steps is not None else (sim.time < end - 1e-12):
            sim.step()
            compression_sum += record()["sum_compression"] / n
            result.max_pressure_iterations = max(result.max_pressure_iterations, sim.parts.solver.last_iterations)
    except (SimulationError, ContactOverflowError) as err:
        result.status = f"failed: {err}"
        result.non_finite |= "non-finite" in str(err)
    result.steps, result.time = sim.steps, sim.time
    result.mean_compression = compression_sum / max(sim.steps, 1)
    result.pressure_iterations = sim.counters["pressure_iterations"] / max(sim.steps, 1)
    speed = np.linalg.norm(sim.particles.to_numpy("v")["v"], axis=1)
    result.end_mean_speed, result.end_max_speed = float(np.nanmean(speed)), float(np.nanmax(speed))
    return result


def run_all(entries, size="full", steps=None, end_time=None, extra=(), log=print) -> list[StressResult]:
    """Every entry (stress/scenes.py StressScene) at ``size``, in the given order; scenes that can share a
    build share one."""
    loaded = list(zip(entries, stress_scenes.load(entries, size, extra)))
    groups: dict[str, list] = {}
    for item in loaded:
        groups.setdefault(restart_key(item[1]), []).append(item)
    results = {}
    for group in groups.values():
        group.sort(key=lambda item: -item[1].n_fluid_particles())      # the largest first: room for all
        sim = probe = None
        for entry, scene in group:
            log(f"{entry.name}: {scene.n_fluid_particles()} particles (r = {scene.simulation.particle_radius:g} m)"
                + ("" if sim is None else f", restarting the build of {group[0][0].name}"))
            if sim is None:
                sim = Simulation(scene)
                probe = StressProbe(sim)
            else:
                sim.restart(scene)
            results[entry.name] = run_scene(sim, probe, entry, scene, steps, end_time)
    return [results[entry.name] for entry in entries]


COLUMNS = (("scene", "{r.name}"), ("N", "{r.particles}"), ("steps", "{r.steps}"), ("t s", "{r.time:.2f}"),
           ("done", "{done}"), ("NaN", "{nan}"), ("max|v|", "{r.max_speed:.2f}"), ("U", "{r.speed_scale:.2f}"),
           ("/U", "{ratio:.2f}"), ("run-", "{runaway}"), ("cmp max%", "{cmp_max:.2f}"),
           ("cmp mean%", "{cmp_mean:.3f}"), ("in solid", "{r.inside_solids}"), ("thru wall", "{r.through_wall}"),
           ("out tank", "{r.outside_tank}"), ("deepest r", "{deep}"), ("end mean|v|", "{r.end_mean_speed:.4f}"),
           ("end max|v|", "{r.end_max_speed:.3f}"), ("dE max", "{r.energy_gain:+.3f}"),
           ("iter", "{r.pressure_iterations:.1f}"), ("iter max", "{r.max_pressure_iterations}"))


def _depth(phi, radius) -> str:
    """How far the deepest particle got past a solid's surface, in particle radii ('-': none past it)."""
    return f"{-phi / radius:.2f}" if phi < 0 else "-"


def table(results) -> str:
    """One row per scene (COLUMNS), then the energy (E - E0) / (M U^2 / 2) at ENERGY_POINTS of each run."""
    rows = [[c for c, _ in COLUMNS]]
    for r in results:
        values = dict(r=r, done="yes" if r.completed else "NO", nan="NaN" if r.non_finite else "-",
                      ratio=r.max_speed / r.speed_scale, runaway="YES" if r.runaway else "-",
                      cmp_max=100 * r.max_compression, cmp_mean=100 * r.mean_compression,
                      deep=_depth(min(r.deepest_in_solid, r.deepest_out_of_tank), r.particle_radius))
        rows.append([fmt.format(**values) for _, fmt in COLUMNS])
    widths = [max(len(row[k]) for row in rows) for k in range(len(COLUMNS))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in rows]
    points = ", ".join(f"{f:g} T" for f in ENERGY_POINTS)
    lines += ["", f"energy (E - E0) / (M U^2 / 2) at {points} (T: run length)"]
    name_width = max(len(r.name) for r in results)
    lines += [f"{r.name:<{name_width}}  " + "  ".join(f"{r.energy_change(f):+8.4f}" for f in ENERGY_POINTS)
              for r in results]
    failed = [r for r in results if not r.completed]
    lines += [""] + [f"{r.name}: {r.status}" for r in failed]
    return "\n".join(lines)
