"""A batch run: build the simulation, step to the end time, export frames, write the manifest.

Outputs in ``outputs/<scene>/`` (or ``--out``): ``fluid.pvd`` + ``fluid_NNNNN.vtu`` (particles),
``solid_<name>.pvd`` + frames (surfaces with point data ``velocity`` and, on meshes, ``fluid_force``;
every frame for a solid that moves or deforms, one for a static solid; a soft solid's also with
``displacement`` from rest), with ``output.tets``: ``tets_<name>.pvd`` + frames (a soft solid's tet
mesh with point data ``displacement`` and ``velocity``), ``scene.pvd`` (all series in
one collection), ``rigid_bodies.csv`` (with dynamic solids: per frame and body, solids/rigid.py
CSV_COLUMNS), ``manifest.json`` (resolved config, versions, phase timings, what was skipped, the
run's summary with its leak counts, status, the files written).
Nothing is written before the scene has validated and the solver is built.
"""
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_tube import runtime
from taichi_tube.io.table import CsvTable
from taichi_tube.io.vtk import RIGID_BODIES_CSV, OutputDirectory, write_manifest
from taichi_tube.sim import Simulation
from taichi_tube.solids.rigid import CSV_COLUMNS

EXPORT_NAMES = {"velocity": "v", "density": "rho", "pressure": "pressure", "rho_b": "rho_b",
                "grad_rho_b": "grad_rho_b"}


@dataclass
class RunResult:
    directory: Path
    frames: int
    status: str
    summary: dict
    simulation: Simulation      # as the run left it


class _Exporter:
    def __init__(self, sim, out: OutputDirectory):
        self.sim = sim
        cfg = sim.scene.output
        self.fluid = out.series("fluid")
        self.fields = list(cfg.fields)
        self.out = out
        self.solids = []
        if cfg.write_solids:
            self.extent = float(np.max(np.subtract(*sim.scene.domain_bounds()[::-1])))
            self.solids = [out.mesh_series(f"solid_{name}") for name in sim.parts.solids.names]
        self.bodies = CsvTable(out.path / RIGID_BODIES_CSV, CSV_COLUMNS) if sim.parts.rigid is not None else None
        soft = sim.parts.soft
        self.tets = ([out.mesh_series(f"tets_{name}", cell_type="tetra") for name in soft.names]
                     if cfg.tets and soft is not None else [])
        self.frames = 0

    def write(self):
        sim = self.sim
        if "pressure" in self.fields:
            sim.pressure_for_export()
        names = ["x"] + [EXPORT_NAMES[f] for f in self.fields]
        data = sim.particles.to_numpy(names)
        self.fluid.write_frame(sim.time, data.pop("x"), {f: data[EXPORT_NAMES[f]] for f in self.fields})
        self._write_solids()
        if self.bodies is not None:
            self.bodies.append(sim.parts.rigid.csv_rows(sim.time))
        for b, series in enumerate(self.tets):
            bodies = sim.parts.soft.bodies
            x = bodies.positions(b)
            series.write_frame(sim.time, x, bodies.tets(b), {"displacement": x - bodies.bodies[b].vertices,
                                                             "velocity": bodies.velocities(b)})
        self.out.write_scene()
        self.frames += 1

    def _write_solids(self):
        """Every solid that moves or deforms, and the others in the first frame only."""
        solids, parts = self.sim.parts.solids, self.sim.parts
        due = [o for o in range(len(self.solids)) if self.frames == 0 or solids.changes(o)]
        if not due:
            return
        if parts.motions is not None:
            # a step sets prescribed poses at its start: bring them to the frame's time (the next
            # step sets the same ones)
            parts.motions.advance(solids, self.sim.time)
        if any(solids.mesh_of[o] >= 0 for o in due):
            parts.coupler.spread_to_vertices()
        for o in due:
            surface = solids.surface(o, self.extent)
            self.solids[o].write_frame(self.sim.time, surface.vertices, surface.faces, surface.point_data)


def run(scene, out_dir=None, end_time=None, steps=None, progress=True, log=print) -> RunResult:
    """Run ``scene`` (a validated :class:`taichi_tube.config.Scene`) to its end time (or ``end_time``
    seconds, or ``steps`` steps). Initialises Taichi with the scene's arch and precision."""
    sim_cfg = scene.simulation
    runtime.init(arch=sim_cfg.arch, precision=sim_cfg.precision)
    t_build = time.perf_counter()
    if sim_cfg.relax_steps:
        log(f"settling the initial state: {sim_cfg.relax_steps} damped steps before t = 0")
    settling = _progress(progress and sim_cfg.relax_steps > 0, sim_cfg.relax_steps, True)
    try:
        sim = Simulation(scene, relax_progress=None if settling is None else settling.update)
    finally:
        if settling is not None:
            settling.close()
    build_seconds = time.perf_counter() - t_build
    end = sim_cfg.end_time if end_time is None else float(end_time)
    out = OutputDirectory(out_dir or scene.output_directory)
    out.start()
    exporter = _Exporter(sim, out)
    frame_dt = 1.0 / scene.output.fps
    next_frame = 0.0
    for line in sim.skipped:
        log(f"skipped: {line}")
    warnings = scene.warnings()
    for line in warnings:
        log(f"warning: {line}")

    bar = _progress(progress, end if steps is None else steps, steps is not None)
    status = "completed"
    wall = time.perf_counter()
    try:
        while (sim.time < end - 1e-12) if steps is None else (sim.steps < steps):
            if sim.time >= next_frame - 1e-12:
                sim._phase("export", exporter.write)
                next_frame += frame_dt
            dt = sim.step()
            if bar is not None:
                bar.update(1 if steps is not None else dt)
                elapsed = time.perf_counter() - wall
                bar.set_postfix_str(f"t={sim.time:.3f}s steps/s={sim.steps / max(elapsed, 1e-9):.1f} "
                                    f"particles={sim.particles.num_active}", refresh=False)
        sim._phase("export", exporter.write)
    except KeyboardInterrupt:
        status = "interrupted"
        log("interrupted: the frames written so far are complete")
    except Exception as err:
        status = f"failed: {err}"
        raise
    finally:
        if bar is not None:
            bar.close()
        wall = time.perf_counter() - wall
        summary = sim.summary()
        summary.update(status=status, frames=exporter.frames, build_s=build_seconds, wall_s=wall,
                       ms_per_step=1e3 * wall / max(sim.steps, 1), warnings=warnings)
        timings = {name: round(seconds, 6) for name, seconds in sorted(sim.timings.items())}
        outputs = out.listing()
        if exporter.bodies is not None:
            outputs["rigid_bodies"] = RIGID_BODIES_CSV
        write_manifest(out.path, dict(scene.resolved_dict(), summary=summary), timings, sim.skipped,
                       outputs=outputs)
    log(f"{status}: {sim.steps} steps, {exporter.frames} frames, {summary['ms_per_step']:.1f} ms/step, "
        f"{summary['pushed_out_particles']} particles moved by the push-out, "
        f"{summary['particles_inside_solids_at_end']} particles inside solids at the end -> {out.path}")
    if sim.parts.deforming is not None:
        for line in sim.parts.deforming.log_lines():
            log(line)
    return RunResult(out.path, exporter.frames, status, summary, sim)


def _progress(enabled, total, by_steps):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step" if by_steps else "s", dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} {unit} [{elapsed}<{remaining}{postfix}]")
