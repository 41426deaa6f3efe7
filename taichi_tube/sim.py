"""The step loop: a fixed phase order, a timer per phase, and the run (export, manifest, progress).

One step (docs/conventions.md, "One step, in order"):
  solids     prescribed motion -> poses (skipped when every solid is static)
  geometry   deforming meshes: vertices and velocities at the step's time, grids refreshed
             (solids/deforming_meshes.py; skipped when no solid deforms)
  neighbors  cell grid + neighbour lists (particles re-sorted by cell every sort_every steps)
  boundary   rho_B, grad rho_B per particle (Tube Maps)
  density    rho and the DFSPH factor
  divergence divergence-free solve (warm-started)
  forces     gravity, viscosity
  pressure   constant-density solve (warm-started)
  coupling   only with dynamic or soft solids: the fluid's force and torque on each solid over this step
             (solids/coupling.py), then the rigid bodies' step with them and gravity, contacts
             included (solids/rigid.py), so they stand at t + dt when the particles get there; for soft
             solids the same forces spread to their tet vertices (solids/soft_solids.py)
  softbody   the soft bodies' XPBD step with that load held over its substeps (softbody/xpbd.py)
  soft_surface  their render surfaces at t + dt written into their meshes, grids refreshed
             (solids/soft_solids.py), so the push-out, the next step and the export see them there
  advect     x += dt v, push particles found inside a solid back out
  check      max speed (CFL step size for the next step, the bodies' surfaces, the deforming
             meshes' and the soft bodies' vertices included) and non-finite values
The bodies' integration (rigid and soft), the house plan's first phase ("solids advance"), is done at the end
of the step that measured their load instead of the start of the next: the same arithmetic (the fluid sees the
bodies where last step's force moved them), with fluid and bodies at one time between steps, for
the frames and the trajectory CSV. Without dynamic solids the forces on solids are summed only on
request (:meth:`Simulation.solid_forces`).
"""
import math
import time
from collections import defaultdict

import numpy as np

from taichi_tube import runtime, scene as scene_builder
from taichi_tube.config.resources import REST_NEIGHBORS
from taichi_tube.history import StepHistory
from taichi_tube.health import RunHealth
from taichi_tube.sph.integrate import Integrator
from taichi_tube.sph.neighbors import NeighborOverflow


RELAX_DAMPING = 0.9        # velocity kept per settling step: terminal speed 10 g dt, e-fold time 10 dt
# A scene without settling steps of its own whose fluid starts compressed by more than this
# (lattice layers inside a wall's rest distance) settles before t = 0 until it is at rest.
# A lattice 2r off the walls starts below rest density; layers 1.1 r from a wall whose rest
# distance is 1.75 r (wall_offset 0) start 24 % compressed at a face, 51 % in a corner.
# At rest: after a multiple of AUTO_RELAX_STEPS steps (at most AUTO_RELAX_MAX_STEPS), the fluid's mean
# speed at most AUTO_SETTLED_SPEED x the damped fall speed |g| dt RELAX_DAMPING / (1 - RELAX_DAMPING)
# (0.35 m/s at dt = 4 ms); fluid at rest settles to about 0.03 of it. Thrown off the walls of a tank
# sampled 1.1 r from them, the fluid climbs 0.2 m and is still falling back after 100 steps (0.55 of
# it, pressure 0.1 of hydrostatic); after 200 it is at 0.07 and carries 0.7-0.9 of hydrostatic.
INITIAL_COMPRESSION_LIMIT = 0.05
AUTO_RELAX_STEPS = 100
AUTO_RELAX_MAX_STEPS = 500
AUTO_SETTLED_SPEED = 0.1


def _moving_corners(scene, motions) -> list:
    """(PrescribedMotion, the corners of its solid's box in the body frame) per moving solid: its surface velocity
    at a corner p = R x + c is c_dot + omega x (R x) (as stress/scenes.py solid_speed samples it)."""
    if motions is None:
        return []
    lo, hi = (np.asarray(v, dtype=np.float64) for v in scene.domain_bounds())
    out = []
    for solid, motion in zip(scene.solids, motions.motions):
        if motion.moving:
            b_lo, b_hi = solid.bounds(lo, hi)
            corners = np.array([[(b_lo, b_hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
            out.append((motion, corners))
    return out


def restart_key(scene) -> str:
    """What a scene's built solver objects depend on beyond its fluid and time stepping: scenes with
    equal keys can share one Simulation (:meth:`Simulation.restart`)."""
    kept = scene.model_dump(mode="json", include={"solids", "boundary", "simulation"})
    for key in ("time_step", "end_time", "relax_steps"):
        kept["simulation"].pop(key)
    return repr((kept, scene.domain_bounds()))

# Simulation.fields: the per-particle quantities by their export names (the .vtu point data's) -> FluidParticles fields
PARTICLE_FIELDS = {"position": "x", "velocity": "v", "density": "rho", "pressure": "pressure", "rho_b": "rho_b",
                   "grad_rho_b": "grad_rho_b"}


class SimulationError(RuntimeError):
    """The simulation cannot go on (a non-finite value, a runaway: taichi_tube/health.py)."""


class Simulation:
    """A scene's solver objects and its clock. Taichi is initialised with the scene's arch and precision
    unless it already is (taichi_tube/runtime.py). ``relax=False`` skips the scene's settling steps (relax_steps)."""

    def __init__(self, scene, relax: bool = True, relax_progress=None):
        """``relax``: False when a checkpoint's state replaces the initial one (taichi_tube/checkpoint.py): no
        settling, no frame-0 fields; ``relax_progress``: None, or a callable given 1 after each settling step
        (a progress bar's update)."""
        if not runtime.is_initialized():
            runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision)
        self.scene = scene
        self.parts = scene_builder.build(scene)
        self.particles = self.parts.particles
        self.integrator = Integrator(self.particles, scene.simulation.gravity, self.parts.boundary)
        self.time = 0.0
        self.steps = 0
        ts = scene.simulation.time_step
        self.dt = ts.initial
        self.last_dt = ts.initial      # the step size of the last step taken
        self.timings = defaultdict(float)
        self.counters = defaultdict(int)
        self.max_speed = 0.0
        self.skipped = list(self.parts.skipped)
        self.history = StepHistory()   # per step (history.py); a resumed run's starts at the resume
        self.health = RunHealth(scene, self.parts.motions)
        self._sort_every = scene.simulation.sort_every
        self._moving_corners = _moving_corners(scene, self.parts.motions)
        if relax:
            self.relax(scene.simulation.relax_steps, relax_progress)
            self._initial_fields()
            self._settle_if_compressed()
        if ts.adaptive:        # the first step obeys CFL too (a block thrown at 1000 m/s)
            self.dt = self._first_dt()

    # ------------------------------------------------------------------ one step
    def _phase(self, name, fn, *args):
        start = time.perf_counter()
        result = fn(*args)
        self.timings[name] += time.perf_counter() - start
        return result

    def _neighbors(self):
        p, grid = self.particles, self.parts.grid
        try:
            grid.build(p.x, p.n)
            if self._sort_every and self.steps % self._sort_every == 0:
                p.reorder(grid.sort_order())
                grid.build(p.x, p.n)
        except NeighborOverflow as err:
            raise SimulationError(self._crushed(err)) from None

    def _crushed(self, err) -> str:
        """Where and how far the fluid is compressed, when a neighbour list overflows."""
        x = self.parts.grid.crowded(self.particles.x, self.particles.num_active)
        lo, hi = ("(" + ", ".join(f"{c:.4g}" for c in corner) + ")" for corner in (x.min(axis=0), x.max(axis=0)))
        return (f"step {self.steps + 1} (t = {self.time:.6g} s): the fluid is crushed: {len(x)} particles in "
                f"{lo} .. {hi} have up to {err.needed} neighbours within h, {err.needed / REST_NEIGHBORS:.1f} "
                f"times the {REST_NEIGHBORS:.0f} of fluid at rest (the lists hold {err.capacity}); start the fluid "
                f"off the walls and other fluid, or lower simulation.time_step.max or cfl")

    def _forces(self, dt):
        self.integrator.add_gravity(dt)
        if self.parts.viscosity is not None:
            self.parts.viscosity.apply()

    def _couple(self, dt):
        parts = self.parts
        if parts.rigid is not None:
            parts.coupler.collect()
            n = parts.solids.num_solids
            parts.rigid.receive_fluid_load(parts.solids.force.to_numpy()[:n], parts.solids.torque.to_numpy()[:n])
            parts.rigid.advance(dt)
        if parts.soft is not None:
            parts.soft.load()

    def _advect(self, dt):
        self.integrator.advect(dt)
        self.counters["pushed_out"] += self.parts.boundary.push_out()

    def _initial_fields(self):
        """rho, rho_B and the pressure of the state at t = 0 (frame 0, and the first step's warm
        start): the first step's neighbour, boundary, density and pressure phases on it, without
        moving anything (velocities restored, clock and counters untouched)."""
        self._neighbors()
        self.parts.boundary.update()
        self.parts.solver.compute_density_and_factor()
        v = self.particles.v.to_numpy()
        self._forces(self.dt)
        self.parts.solver.solve_density(self.dt)
        self.particles.v.from_numpy(v)

    def _settle_if_compressed(self):
        """Fluid sampled inside a wall's rest distance starts compressed and is thrown off the
        wall in the first step (issue 11: a tank sampled 1.1 r from its walls reached 940 m/s or
        overflowed its neighbour lists): without settling steps of its own such a scene settles
        until it is at rest (AUTO_RELAX_STEPS rounds), and says so; unless simulation.auto_settle is
        false (an imported SPlisHSPlasH scene: a dam whose bottom layer starts 33 % compressed against
        its volume-map floor collapsed during the 500 settling steps, before t = 0)."""
        if self.scene.simulation.relax_steps > 0 or not self.scene.simulation.auto_settle:
            return
        self.integrator.check()
        compression, _ = self.integrator.density_errors()
        if compression <= INITIAL_COMPRESSION_LIMIT:
            return
        self.skipped.append(f"initial state: the fluid started {100 * compression:.0f} % compressed (lattice points "
                            f"inside a wall's rest distance): settled automatically; set simulation.relax_steps "
                            f"to choose the settling, or move the fluid blocks off the walls")
        sim_cfg = self.scene.simulation
        fall = math.hypot(*sim_cfg.gravity) * sim_cfg.time_step.max * RELAX_DAMPING / (1.0 - RELAX_DAMPING)
        self.relax(AUTO_RELAX_MAX_STEPS, settled_speed=AUTO_SETTLED_SPEED * fall)
        self._initial_fields()

    def relax(self, steps: int, progress=None, settled_speed=None) -> None:
        """Settle the initial state before t = 0: ``steps`` steps at the maximum step size, each
        followed by v *= RELAX_DAMPING, so the fluid creeps into hydrostatic balance instead of
        falling into it. The initial lattice is not at rest against a wall: the blocks start 2r
        from their faces, a lattice layer rests about 1.1 r from a wall (boundary.wall_offset 0.8;
        the settled fluid's first layer about 0.7 r), and a lattice is looser than the fluid it
        becomes, so the fluid must sink into place. (Setting v = 0 after each step caps that at g dt per step:
        too slow for a 300-step settling.) Initial velocities are restored afterwards (particles
        are not re-sorted meanwhile, so each gets its own back); the clock, counters and the
        divergence solver's warm start (a velocity change, and the velocities changed) start afresh;
        the density solver's, a pressure that holds the settled fluid, is kept. Every solid is
        held as at t = 0 and at rest: dynamic bodies where they are configured, prescribed motions at their t = 0 pose with zero velocity,
        deforming meshes as at t = 0 (grids not refreshed, vertex velocities zero); the first step
        sets their velocities. With ``settled_speed`` the settling stops early, after a multiple of
        AUTO_RELAX_STEPS steps, once the fluid's mean speed is at most that."""
        if steps <= 0:
            return
        if self.parts.motions is not None:
            self.parts.motions.hold(self.parts.solids, 0.0)
        p = self.particles
        v0 = p.v.to_numpy()
        dt = self.scene.simulation.time_step.max
        sort_every, self._sort_every = self._sort_every, 0
        taken = 0
        while taken < steps:
            self._one_step(dt, bodies_held=True)
            self.integrator.damp(RELAX_DAMPING)
            taken += 1
            if progress is not None:
                progress(1)
            if (settled_speed is not None and taken % AUTO_RELAX_STEPS == 0
                    and self._mean_speed() <= settled_speed):
                break
        self._sort_every = sort_every
        p.v.from_numpy(v0)
        self.parts.solver.stiffness_v.fill(0)
        self.steps, self.time = 0, 0.0
        self.counters.clear()
        self.parts.boundary.reset_leak_counts()
        self.timings.clear()
        self.skipped.append(f"initial state: {taken} damped settling steps before t = 0 (v *= {RELAX_DAMPING} after each)")

    def _mean_speed(self) -> float:
        return float(np.linalg.norm(self.particles.to_numpy(["v"])["v"], axis=1).mean())

    def restart(self, scene) -> None:
        """Start again from ``scene``'s initial state (its settling steps included) with the solver objects
        already built, compiled kernels and all (the stress suite runs several scenes on one build). ``scene``
        may differ from the built one only in name, fluid, time stepping, end time, settling steps and
        output, and have at most as many particles; solids with a state of their own (dynamic, soft,
        deforming) are not reset, so a scene with any is refused."""
        if self.parts.rigid is not None or self.parts.soft is not None or self.parts.deforming is not None:
            raise ValueError("restart: the scene has dynamic, soft or deforming solids, whose state a restart "
                             "does not reset; build a new Simulation")
        if restart_key(scene) != restart_key(self.scene):
            raise ValueError(f"restart: scene {scene.name!r} differs from the built {self.scene.name!r} in more than "
                             f"its fluid and time stepping (solids, boundary, particle radius, solver or domain); "
                             f"build a new Simulation")
        x, v, _ = scene_builder.initial_particles(scene)
        if len(x) > self.particles.n_max:
            raise ValueError(f"restart: scene {scene.name!r} has {len(x)} particles, the built one room for "
                             f"{self.particles.n_max}; build the larger scene first")
        self.particles.from_numpy(x, v)          # zeroes every other per-particle field, warm start included
        self.scene = scene
        ts = scene.simulation.time_step
        self.time, self.steps, self.dt, self.last_dt, self.max_speed = 0.0, 0, ts.initial, ts.initial, 0.0
        self.counters.clear()
        self.timings.clear()
        self.parts.boundary.reset_leak_counts()
        self.skipped = list(self.parts.skipped)
        self.history = StepHistory()
        self.health = RunHealth(scene, self.parts.motions)
        self.relax(scene.simulation.relax_steps)
        self._initial_fields()
        self._settle_if_compressed()
        if ts.adaptive:
            self.dt = self._first_dt()

    def step(self) -> float:
        """Advance by one time step; returns the step size used."""
        start = time.perf_counter()
        dt = self.dt
        speed = self._one_step(dt)
        self.max_speed = speed
        self.last_dt = dt
        self.dt = self._next_dt(speed, self.integrator.wall_speed())
        solver = self.parts.solver
        self.history.append(self.time, dt, solver.last_iterations, solver.last_iterations_v, speed,
                            100.0 * solver.density_error(), 1e3 * (time.perf_counter() - start))
        runaway = self.health.after_step(self.steps, self.time, self.fluid_speed, self.solid_speed,
                                         *self.integrator.density_errors())
        if runaway is not None:
            raise SimulationError(runaway)
        return dt

    def run(self, steps: int | None = None, end_time: float | None = None) -> int:
        """Step ``steps`` times, or until the clock reaches ``end_time`` (default: the scene's end time);
        returns the steps taken. Nothing is written (taichi_tube.api.Output, taichi_tube.run export)."""
        if steps is not None and end_time is not None:
            raise ValueError("run: give steps or end_time, not both")
        first = self.steps
        if steps is not None:
            while self.steps - first < steps:
                self.step()
        else:
            end = self.scene.simulation.end_time if end_time is None else end_time
            while self.time < end - 1e-12:
                self.step()
        return self.steps - first

    def _one_step(self, dt, bodies_held=False):
        parts = self.parts
        if parts.motions is not None and not bodies_held:
            self._phase("solids", parts.motions.advance, parts.solids, self.time)
        if parts.deforming is not None and not bodies_held:
            self._phase("geometry", parts.deforming.advance, parts.solids, self.time)
        self._phase("neighbors", self._neighbors)
        self._phase("boundary", parts.boundary.update)
        self._phase("density", parts.solver.compute_density_and_factor)
        if self.scene.simulation.solver.divergence_solver:
            self.counters["divergence_iterations"] += self._phase("divergence", parts.solver.solve_divergence, dt)
        self._phase("forces", self._forces, dt)
        self.counters["pressure_iterations"] += self._phase("pressure", parts.solver.solve_density, dt)
        if (parts.rigid is not None or parts.soft is not None) and not bodies_held:
            self._phase("coupling", self._couple, dt)
        if parts.soft is not None and not bodies_held:
            self._phase("softbody", parts.soft.step, dt)
            self._phase("soft_surface", parts.soft.update_surfaces)
        self._phase("advect", self._advect, dt)
        speed, bad = self._phase("check", self.integrator.check)
        self.fluid_speed, self.solid_speed = speed, self._solid_speed(bodies_held)
        if speed is not None:
            speed = max(speed, self.solid_speed)
        self.steps += 1
        self.time += dt
        if bad is not None:
            quantity, index = bad
            raise SimulationError(f"step {self.steps} (t = {self.time:.6g} s): non-finite {quantity} at particle "
                                  f"{index}; the run is unstable: lower simulation.time_step.max or cfl, or "
                                  f"check the scene for overlapping solids")
        return speed

    def _prescribed_speed(self, t) -> float:
        """The fastest corner of the prescribed-motion solids' boxes at time t (0 without moving solids)."""
        fastest = 0.0
        for motion, corners in self._moving_corners:
            (R, c), (v, w) = motion.pose(t), motion.velocity(t)
            fastest = max(fastest, float(np.linalg.norm(v + np.cross(w, corners @ R.T), axis=1).max()))
        return fastest

    def _solid_speed(self, bodies_held):
        """The fastest surface of the solids: prescribed motions at the next step's time (its corners), dynamic,
        deforming and soft solids (0 without moving solids)."""
        parts, speeds = self.parts, [0.0 if bodies_held else self._prescribed_speed(self.time + self.dt)]
        if parts.rigid is not None:
            speeds.append(parts.rigid.max_surface_speed())
        if parts.deforming is not None and not bodies_held:
            speeds.append(parts.deforming.max_surface_speed)
        if parts.soft is not None and not bodies_held:
            speeds.append(parts.soft.max_surface_speed())
        return max(speeds)

    def _first_dt(self):
        """The first step's size: time_step.initial, or less by CFL. A solid moving at t = 0 (a paddle's
        start) is counted at its full speed against the walls too: held at rest while settling, it does not
        show in the contacts' wall velocities yet."""
        moving = self._prescribed_speed(0.0)
        speed = max(self.integrator.check()[0] or 0.0, moving)
        return min(self.scene.simulation.time_step.initial,
                   self._next_dt(speed, max(self.integrator.wall_speed(), moving)))

    def _next_dt(self, speed, wall_speed):
        """CFL: dt <= cfl 2r / the fastest particle or solid surface, and <= cfl_wall 2r / ``wall_speed``, the
        fastest speed along a wall's normal of a particle within its reach, or of a solid surface (the pressure
        solve's linear prediction of rho_B holds over short moves only: config/schema.py TimeStepConfig)."""
        ts = self.scene.simulation.time_step
        if not ts.adaptive:
            return ts.initial
        dt = ts.max
        for cfl, v in ((ts.cfl, speed), (ts.cfl_wall, wall_speed)):
            if v > 0.0:
                dt = min(dt, max(ts.min, cfl * self.scene.particle_diameter / v))
        return dt

    def solid_forces(self):
        """(force, torque about each solid's origin) arrays of shape (num_solids, 3) the fluid
        exerted during the last step."""
        self.parts.coupler.collect()
        n = self.parts.solids.num_solids
        return self.parts.solids.force.to_numpy()[:n], self.parts.solids.torque.to_numpy()[:n]

    # ------------------------------------------------------------------ state for export
    def fields(self, *names) -> dict:
        """The active particles' state as numpy arrays (copies), by export name (PARTICLE_FIELDS: position,
        velocity, density, pressure, rho_b, grad_rho_b; default all). A host copy: not for per-step use."""
        names = names or tuple(PARTICLE_FIELDS)
        unknown = [n for n in names if n not in PARTICLE_FIELDS]
        if unknown:
            raise ValueError(f"fields: unknown name(s) {unknown}; known: {list(PARTICLE_FIELDS)}")
        if "pressure" in names:
            self.pressure_for_export()
        data = self.particles.to_numpy([PARTICLE_FIELDS[n] for n in names])
        return {n: data[PARTICLE_FIELDS[n]] for n in names}

    def pressure_for_export(self):
        """Pressure of the last step, from its stiffness kappa (sph/dfsph.py)."""
        self.parts.solver.compute_pressure()

    def summary(self) -> dict:
        """The run in numbers, for the manifest. The two leak counts: ``pushed_out_particles``, the
        particles the push-out safety net had to move since t = 0 (also as a fraction of all, and
        ``pushed_out_moves`` per solid: a particle moved in k steps, or out of two solids in one,
        counts each time), and ``particles_inside_solids_at_end``, the particles on the far side
        of some solid now (boundary.count_inside), also as a fraction of all."""
        steps = max(self.steps, 1)
        rigid = self.parts.rigid
        solids = ({} if rigid is None else
                  {"dynamic_bodies": len(rigid), "rigid_contacts_last_step": rigid.last_contacts})
        if self.parts.deforming is not None:
            solids["deforming_meshes"] = self.parts.deforming.summary()
        if self.parts.soft is not None:
            solids["soft_bodies"] = self.parts.soft.summary()
            solids["soft_dropped_contacts"] = dict(self.parts.soft.dropped)
        particles = self.particles.num_active
        inside = self.parts.boundary.count_inside()
        pushed, moves = self.parts.boundary.leak_counts()
        return {
            "steps": self.steps,
            "simulated_time_s": self.time,
            "particles": particles,
            "pushed_out_particles": pushed,
            "pushed_out_particles_fraction": pushed / max(particles, 1),
            "pushed_out_moves": dict(zip(self.parts.solids.names, moves)),
            "mean_pressure_iterations": self.counters["pressure_iterations"] / steps,
            "mean_divergence_iterations": self.counters["divergence_iterations"] / steps,
            "particles_near_boundary_last_step": self.parts.boundary.count_near(),
            "particles_inside_solids_at_end": inside,
            "particles_inside_solids_at_end_fraction": inside / max(particles, 1),
            **self.health.summary(),
            **solids,
        }
