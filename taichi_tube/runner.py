"""A batch run: build the simulation, step to the end time, export frames, write the manifest.

Outputs in ``outputs/<scene>/`` (or ``--out``): ``fluid.pvd`` + ``fluid_NNNNN.vtu`` (particles),
``solid_<name>.pvd`` + frames (surfaces with point data ``velocity`` and, on meshes, ``fluid_force``;
every frame for a solid that moves or deforms, one for a static solid; a soft solid's also with
``displacement`` from rest), with ``output.surface``: ``fluid_surface.pvd`` + frames (splashsurf
meshes of the fluid after every k-th frame, taichi_tube/post/surface.py), with ``output.tets``:
``tets_<name>.pvd`` + frames (a soft solid's tet mesh with point data ``displacement`` and
``velocity``), ``scene.pvd`` (all series in one collection), ``rigid_bodies.csv`` (with dynamic
solids: per frame and body, solids/rigid.py CSV_COLUMNS), ``report.png`` (post/report.py; unless
``output.report: false``), ``manifest.json`` (resolved config, versions, phase timings, what was
skipped, the run's summary with its leak counts, status, the files written), with
``output.checkpoint_every``: ``checkpoint_NNNNN.npz`` (the whole state after frame NNNNN, for
:func:`resume`: taichi_tube/checkpoint.py).
Nothing is written before the scene has validated and the solver is built; the output folder is
checked before building (io/vtk.py OutputDirectory: a previous run's files, listed in its manifest, are
replaced; other files named like this run's only with ``overwrite``).
"""
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_tube import runtime
from taichi_tube.checkpoint import CheckpointError, Checkpoints, latest
from taichi_tube.io.table import CsvTable
from taichi_tube.config import ConfigError
from taichi_tube.io.vtk import REPORT_PNG, RIGID_BODIES_CSV, OutputDirectory, OutputDirectoryError, write_manifest
from taichi_tube.post import surface as surfaces
from taichi_tube.sim import PARTICLE_FIELDS, Simulation
from taichi_tube.solids.rigid import CSV_COLUMNS
from taichi_tube.sph.wall_pressure import WallPressure

# Output field -> particle field (output.fields). ``pressure`` is exported wall-corrected (sph/wall_pressure.py:
# next to a wall the solver's own pressure is not the pressure there; users read loads from this one), the
# solver's own as ``solver_pressure``.
EXPORT_NAMES = {**{name: field for name, field in PARTICLE_FIELDS.items() if name != "position"},
                "solver_pressure": "pressure"}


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
        self.surface = (surfaces.SurfaceSeries(out.mesh_series(surfaces.SERIES), cfg.surface,
                                               sim.scene.simulation.particle_radius, sim.scene.fluid.density0,
                                               surfaces.tank_box([s.model_dump() for s in sim.scene.solids]))
                        if cfg.surface is not None else None)
        self.wall_pressure = None              # no solid, no wall: the solver's pressure is exported as it is
        if "pressure" in self.fields and sim.parts.solids.num_solids:
            self.wall_pressure = WallPressure(sim.particles, sim.parts.grid, sim.parts.boundary,
                                              sim.scene.simulation.gravity)
        self.frames = 0

    @property
    def series(self) -> list:
        """Every series this exporter writes (a checkpoint saves and restores their frames)."""
        return [self.fluid] + self.solids + self.tets + ([self.surface.writer] if self.surface is not None else [])

    def write(self):
        sim = self.sim
        if {"pressure", "solver_pressure"} & set(self.fields):
            sim.pressure_for_export()
        names = ["x"] + [EXPORT_NAMES[f] for f in self.fields]
        data = sim.particles.to_numpy(names)
        point_data = {f: data[EXPORT_NAMES[f]] for f in self.fields}
        if self.wall_pressure is not None:
            point_data["pressure"] = self.wall_pressure.compute()
        self.fluid.write_frame(sim.time, data.pop("x"), point_data)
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

    def surface_due(self) -> bool:
        return self.surface is not None and self.surface.due(self.frames - 1)

    def write_surface(self):
        """The fluid surface at the frame just written."""
        data = self.sim.particles.to_numpy(["x", "v"])
        self.surface.write(self.sim.time, data["x"], data["v"])
        self.out.write_scene()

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


def series_names(scene) -> list[str]:
    """The series a run of ``scene`` writes (the _Exporter's), to check the output folder before building."""
    cfg = scene.output
    return (["fluid"] + ([f"solid_{s.name}" for s in scene.solids] if cfg.write_solids else [])
            + ([f"tets_{s.name}" for s in scene.solids if s.shape == "soft"] if cfg.tets else [])
            + ([surfaces.SERIES] if cfg.surface is not None else []))


def _export(sim, exporter) -> None:
    sim._phase("export", exporter.write)
    if exporter.surface_due():
        sim._phase("surface", exporter.write_surface)


def _prepare_output(scene, out: OutputDirectory, out_dir, start: bool) -> None:
    """Check (nothing created) or start the run's output folder: a ConfigError naming --out or output.directory."""
    try:
        (out.start if start else out.check)(series_names(scene))
    except OutputDirectoryError as err:
        key = "--out" if out_dir else "output.directory" if scene.output.directory else "output folder (default)"
        raise ConfigError(scene.source, [(key, str(err))]) from None


def run(scene, out_dir=None, end_time=None, steps=None, progress=True, log=print, overwrite=False,
        resume_from=None) -> RunResult:
    """Run ``scene`` (a validated :class:`taichi_tube.config.Scene`) to its end time (or ``end_time``
    seconds, or ``steps`` steps). Initialises Taichi with the scene's arch and precision. ``overwrite``:
    replace files in the output folder named like this run's that no previous run of ours wrote.
    ``resume_from``: a :class:`~taichi_tube.checkpoint.Checkpoint` of this scene in ``out_dir`` to continue
    from (see :func:`resume`)."""
    sim_cfg = scene.simulation
    out = OutputDirectory(out_dir or scene.output_directory, overwrite=overwrite)
    if resume_from is None:                              # a resumed run's folder holds its own frames
        _prepare_output(scene, out, out_dir, start=False)
    if scene.output.surface is not None:
        try:
            surfaces.splashsurf()
        except surfaces.SurfaceError as err:
            raise ConfigError(scene.source, [("output.surface", str(err))]) from None
    runtime.init(arch=sim_cfg.arch, precision=sim_cfg.precision)
    t_build = time.perf_counter()
    settle = sim_cfg.relax_steps if resume_from is None else 0     # a resumed run's state is the checkpoint's
    if settle:
        log(f"settling the initial state: {settle} damped steps before t = 0")
    settling = _progress(progress and settle > 0, settle, True)
    try:
        sim = Simulation(scene, relax=resume_from is None,
                         relax_progress=None if settling is None else settling.update)
    finally:
        if settling is not None:
            settling.close()
    build_seconds = time.perf_counter() - t_build
    end = sim_cfg.end_time if end_time is None else float(end_time)
    if resume_from is None:
        _prepare_output(scene, out, out_dir, start=True)
    else:
        out.reopen()
    exporter = _Exporter(sim, out)
    frame_dt = 1.0 / scene.output.fps
    next_frame = 0.0 if resume_from is None else resume_from.restore(sim, exporter)
    checkpoints = Checkpoints.of(scene.output, out.path)
    stop = {"end_time": end} if steps is None else {"steps": steps}
    first_step = sim.steps
    for line in sim.skipped:
        log(f"skipped: {line}")
    warnings = scene.warnings() + runtime.notes()
    for line in warnings:
        log(f"warning: {line}")

    bar = _progress(progress, end if steps is None else steps, steps is not None)
    if bar is not None and resume_from is not None:
        bar.update(sim.time if steps is None else sim.steps)
    status = "completed"
    wall = time.perf_counter()
    try:
        while (sim.time < end - 1e-12) if steps is None else (sim.steps < steps):
            if sim.time >= next_frame - 1e-12:
                _export(sim, exporter)
                next_frame += frame_dt
                if checkpoints is not None and checkpoints.due(exporter.frames - 1):
                    sim._phase("checkpoint", checkpoints.write, sim, exporter, next_frame, stop)
            sim.step()
            if bar is not None:
                # to the clock, never past the total (summed steps overshoot it by rounding: tqdm warns)
                bar.update((sim.steps if steps is not None else min(sim.time, end)) - bar.n)
                elapsed = time.perf_counter() - wall
                bar.set_postfix_str(f"t={sim.time:.3f}s steps/s={sim.steps / max(elapsed, 1e-9):.1f} "
                                    f"particles={sim.particles.num_active}", refresh=False)
        _export(sim, exporter)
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
                       ms_per_step=1e3 * wall / max(sim.steps - first_step, 1), warnings=warnings)
        if resume_from is not None:
            summary["resumed_from"] = {"checkpoint": resume_from.path.name, "time": resume_from.time,
                                       "steps": first_step}
        timings = {name: round(seconds, 6) for name, seconds in sorted(sim.timings.items())}
        if exporter.surface is not None:
            summary["surface"] = exporter.surface.summary(surfaces.step_ms(sim.timings, sim.steps - first_step))
        outputs = out.listing()
        if scene.output.report and _report(scene, out.path, sim, summary, log):
            outputs["report"] = REPORT_PNG
        if exporter.bodies is not None:
            outputs["rigid_bodies"] = RIGID_BODIES_CSV
        if checkpoints is not None:
            outputs["checkpoints"] = checkpoints.files()
        resolved = scene.resolved_dict()
        resolved["simulation"]["arch"] = runtime.arch()      # what ran (Taichi falls back to the CPU without a GPU)
        write_manifest(out.path, dict(resolved, summary=summary), timings, sim.skipped, outputs=outputs)
    log(f"{status}: {sim.steps} steps, {exporter.frames} frames, {summary['ms_per_step']:.1f} ms/step, "
        f"{summary['pushed_out_particles']} particles moved by the push-out, "
        f"{summary['particles_inside_solids_at_end']} particles inside solids at the end -> {out.path}")
    if sim.parts.deforming is not None:
        for line in sim.parts.deforming.log_lines():
            log(line)
    if exporter.surface is not None:
        log(surfaces.summary_line(summary["surface"], out.path / surfaces.SERIES))
    return RunResult(out.path, exporter.frames, status, summary, sim)


def resume(directory, end_time=None, progress=True, log=print) -> RunResult:
    """Continue the run whose output directory is ``directory`` from its newest readable checkpoint, to
    the run's own stop (end time or step count) or to ``end_time``."""
    ckpt = latest(directory, log=log)
    stop = ckpt.meta["stop"] if end_time is None else {"end_time": float(end_time)}
    if "end_time" in stop and ckpt.time >= stop["end_time"] - 1e-12:
        raise CheckpointError(f"{ckpt.path}: at t = {ckpt.time:.6g} s, already at the end time {stop['end_time']:.6g} "
                              f"s; give --end-time beyond it")
    if "steps" in stop and ckpt.meta["steps"] >= stop["steps"]:
        raise CheckpointError(f"{ckpt.path}: at step {ckpt.meta['steps']}, already at the run's {stop['steps']} "
                              f"steps; give --end-time to go on")
    log(f"resuming from {ckpt.path.name}: frame {ckpt.meta['frame']}, t = {ckpt.time:.6g} s, step {ckpt.meta['steps']}")
    return run(ckpt.scene(), out_dir=directory, end_time=stop.get("end_time"), steps=stop.get("steps"),
               progress=progress, log=log, resume_from=ckpt)


def _report(scene, directory, sim, summary, log) -> bool:
    """report.png (post/report.py); a plotting failure is logged, never the run's failure (its frames and
    manifest are complete)."""
    from taichi_tube.post.report import write_report
    try:
        write_report(directory, sim.history.columns(), dict(sim.timings), summary,
                     scene.simulation.solver.max_error, scene.name)
    except Exception as err:                 # noqa: BLE001 - any matplotlib failure
        log(f"warning: {REPORT_PNG} not written ({type(err).__name__}: {err})")
        return False
    return True


def _progress(enabled, total, by_steps):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step" if by_steps else "s", dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} {unit} [{elapsed}<{remaining}{postfix}]")
