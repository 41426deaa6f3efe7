"""The run's health: the per-step numbers the manifest reports (fastest particle, density errors,
step sizes the CFL condition wanted below time_step.min) and the runaway checks on them, so that a
run which has blown up stops with a message naming the step, the cause and the fix instead of
finishing "completed" with particles at thousands of m/s.

Three signs of a runaway, each against a bound derived from the scene, not from a run:
  speed      the fastest particle beyond SPEED_FACTOR times the fastest speed the scene can give a
             particle: free fall over the domain's height along g from the fastest initial velocity,
             sqrt(v0^2 + 2 |g| H) (energy), plus the fastest solid surface (prescribed motions:
             |c_dot| + |omega| L, L the domain's diagonal; dynamic, deforming and soft solids: their
             surface speed this step). Splashes and jets of a dam break stay within about 2x free fall.
  step size  the CFL step cfl 2r / v below time_step.min for PINNED_STEPS steps in a row (adaptive
             runs): the step is clamped, the particles move more than cfl diameters per step.
  density    the mean compression max(rho / rho0 - 1, 0) over the particles above
             max(DENSITY_FACTOR x solver.max_error, DENSITY_FLOOR) for DENSITY_STEPS steps in a row:
             the density solver cannot hold the fluid together.
"""
import math

import numpy as np

SPEED_FACTOR = 4.0
PINNED_STEPS = 20
DENSITY_FACTOR = 20.0
DENSITY_FLOOR = 0.01          # 1 % mean compression (20x the default 0.05 % tolerance)
DENSITY_STEPS = 20


def fluid_speed_scale(scene) -> float:
    """sqrt(v0^2 + 2 |g| H): the fastest initial fluid speed after free fall over the domain's height."""
    speeds = [np.linalg.norm(b.velocity) for b in scene.fluid.blocks]
    speeds += [np.linalg.norm(p.velocity) for p in scene.fluid.particles]
    g = np.asarray(scene.simulation.gravity, dtype=np.float64)
    g_norm = float(np.linalg.norm(g))
    lo, hi = (np.asarray(v, dtype=np.float64) for v in scene.domain_bounds())
    height = float(np.abs(g / g_norm) @ (hi - lo)) if g_norm > 0 else 0.0
    return math.sqrt(max(speeds, default=0.0) ** 2 + 2.0 * g_norm * height)


class RunHealth:
    """Per-step record and runaway checks of one run (Simulation.step calls :meth:`after_step`)."""

    def __init__(self, scene, motions):
        self.scene = scene
        self.motions = motions
        self.fluid_scale = fluid_speed_scale(scene)
        lo, hi = (np.asarray(v, dtype=np.float64) for v in scene.domain_bounds())
        self.diagonal = float(np.linalg.norm(hi - lo))
        solver = scene.simulation.solver
        self.compression_limit = max(DENSITY_FACTOR * solver.max_error * 0.01, DENSITY_FLOOR)
        self.max_speed = 0.0
        self.max_density_error = 0.0
        self.compression_sum = 0.0
        self.steps = 0
        self.clamped_steps = 0           # steps whose CFL step was below time_step.min (clamped)
        self._pinned = 0
        self._compressed = 0

    def _prescribed_speed(self, t) -> float:
        if self.motions is None:
            return 0.0
        fastest = 0.0
        for motion in self.motions.motions:
            if motion.moving:
                v, w = motion.velocity(t)
                fastest = max(fastest, float(np.linalg.norm(v) + np.linalg.norm(w) * self.diagonal))
        return fastest

    def after_step(self, step, t, fluid_speed, solid_speed, max_density_error, mean_compression):
        """Record the step; a message (cause and fix) when the run has run away, else None."""
        self.steps += 1
        self.max_speed = max(self.max_speed, fluid_speed)
        self.max_density_error = max(self.max_density_error, max_density_error)
        self.compression_sum += mean_compression
        ts = self.scene.simulation.time_step
        where = f"step {step} (t = {t:.6g} s)"
        bound = SPEED_FACTOR * (self.fluid_scale + max(solid_speed, self._prescribed_speed(t)))
        if fluid_speed > bound:
            return (f"{where}: runaway, the fastest particle moves at {fluid_speed:.4g} m/s, beyond "
                    f"{SPEED_FACTOR:g}x what gravity over the domain, the initial velocities and the solids "
                    f"can give ({bound / SPEED_FACTOR:.4g} m/s); lower simulation.time_step.max or cfl, and "
                    f"check the scene for overlapping fluid blocks, fluid sampled against a wall, or gravity "
                    f"and velocities not in m/s^2 and m/s")
        wanted = ts.cfl * self.scene.particle_diameter / fluid_speed if fluid_speed > 0 else math.inf
        pinned = ts.adaptive and wanted < ts.min
        self.clamped_steps += pinned
        self._pinned = self._pinned + 1 if pinned else 0
        if self._pinned >= PINNED_STEPS:
            return (f"{where}: runaway, for {PINNED_STEPS} steps the CFL condition wanted a step below "
                    f"simulation.time_step.min = {ts.min:g} s (now {wanted:.3g} s, fastest particle "
                    f"{fluid_speed:.4g} m/s), so the step was clamped; if that speed is real lower "
                    f"simulation.time_step.min, else lower time_step.max or cfl")
        self._compressed = self._compressed + 1 if mean_compression > self.compression_limit else 0
        if self._compressed >= DENSITY_STEPS:
            return (f"{where}: runaway, for {DENSITY_STEPS} steps the fluid's mean compression stayed above "
                    f"{100 * self.compression_limit:.3g} % (now {100 * mean_compression:.3g} %, max "
                    f"{100 * max_density_error:.3g} %): the density solver cannot hold it together; "
                    f"raise simulation.solver.max_iterations or lower time_step.max or cfl")
        return None

    def summary(self) -> dict:
        """For the manifest: fastest fluid particle, max and step-mean density errors, clamped steps."""
        return {"max_speed": self.max_speed,
                "max_density_error": self.max_density_error,
                "mean_density_error": self.compression_sum / max(self.steps, 1),
                "steps_clamped_to_time_step_min": self.clamped_steps}
