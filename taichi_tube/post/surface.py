"""Fluid surface meshes from particle frames with splashsurf (Löschner et al. 2023; PyPI ``pysplashsurf``,
the optional extra ``pip install -e ".[surface]"``), as the series ``fluid_surface`` (``.vtu`` triangle
frames with point data ``normals`` and, where the fluid frames carry it, ``velocity``; its own ``.pvd``, and a
part of ``scene.pvd``).

Two ways in: during a run, ``output.surface: {every: k, ...}`` (runner.py, phase ``surface``), and after one,
``taichi-tube surface OUTPUT_DIR`` (:func:`reconstruct_output`), which reads the fluid frames that
``fluid.pvd`` lists and the run's particle radius and rest density from its manifest. Parameters:
config/surface.py (lengths in metres, defaults from the particle radius). splashsurf takes the smoothing
length and cube size in multiples of the particle radius: converted here, at one place. The manifest's
``summary.surface`` records the series' frames, those this process reconstructed (a resumed run redoes only
the frames after its checkpoint), their seconds, ms per frame and mean triangle count and the run's
ms per step without export (its phases' sum over its steps), the comparison the reconstruction's cost is
judged by, and ``clamp_box``: the tank box the meshes were clamped to (output.surface.clamp_to_tank), or None.
"""
import json
import time
from pathlib import Path

import meshio
import numpy as np
from pydantic import ValidationError

from taichi_tube.config.surface import SurfaceConfig
from taichi_tube.io.vtk import (MANIFEST_NAME, SCENE_PVD, MeshSeriesWriter, OutputDirectory, read_pvd, update_manifest,
                                write_scene_pvd)

SERIES = "fluid_surface"
NORMAL_SMOOTHING_ITERATIONS = 10      # splashsurf's recommendation with mesh smoothing
NOT_STEP_PHASES = ("export", "checkpoint", "surface")
INSTALL = 'pip install -e ".[surface]" (or pip install pysplashsurf)'


class SurfaceError(Exception):
    """A surface pass cannot start: pysplashsurf missing, not a run's folder, bad parameters."""


def splashsurf():
    """The pysplashsurf module, or a SurfaceError that says how to install it."""
    try:
        import pysplashsurf
    except ImportError:
        raise SurfaceError(f"surface reconstruction needs pysplashsurf, which is not installed: {INSTALL}") from None
    return pysplashsurf


def tank_box(solids: list[dict]) -> tuple[list[float], list[float]] | None:
    """(min, max) of the box the fluid is held in: the intersection of the static, axis-aligned box containers
    among ``solids`` (scene solids as dicts, a manifest's ``config.solids``); None without one."""
    boxes = [(np.subtract(s["center"], s["half_extents"]), np.add(s["center"], s["half_extents"]))
             for s in solids
             if s.get("shape") == "box" and s.get("container") and not np.any(s.get("rotation_deg") or 0.0)
             and s.get("dynamic") is None and (s.get("motion") or {"type": "static"})["type"] == "static"]
    if not boxes:
        return None
    return np.max([lo for lo, _ in boxes], axis=0).tolist(), np.min([hi for _, hi in boxes], axis=0).tolist()


def step_ms(timings: dict, steps: int) -> float:
    """ms per step of the step's own phases (export, checkpoints and surfaces left out)."""
    return 1e3 * sum(s for name, s in timings.items() if name not in NOT_STEP_PHASES) / max(steps, 1)


class SurfaceSeries:
    """Reconstructs and writes the surface after every ``cfg.every``-th fluid frame into ``writer``; ``tank``:
    the scene's tank_box, the box the meshes are clamped to when ``cfg.clamp_to_tank``."""

    def __init__(self, writer: MeshSeriesWriter, cfg: SurfaceConfig, particle_radius: float, rest_density: float,
                 tank: tuple | None = None):
        self.pss = splashsurf()
        self.writer, self.cfg = writer, cfg
        self.clamp_box = tank if cfg.clamp_to_tank else None
        self.radius, self.rest_density = float(particle_radius), float(rest_density)
        self.smoothing_length, self.cube_size = cfg.lengths(self.radius)
        self.seconds = 0.0          # this process's reconstructions (a resumed run's series has earlier frames too)
        self.triangles = 0
        self.reconstructed = 0

    def due(self, fluid_frame: int) -> bool:
        return fluid_frame % self.cfg.every == 0

    def mesh(self, x: np.ndarray, velocity: np.ndarray | None = None):
        """(vertices, triangles, point data) of the fluid surface around particles ``x`` (N, 3)."""
        if len(x) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), {}
        x = np.ascontiguousarray(x)
        attributes = None if velocity is None else {"velocity": np.ascontiguousarray(velocity, dtype=x.dtype)}
        smooth = self.cfg.smoothing_iterations
        mesh, _ = self.pss.reconstruction_pipeline(
            x, attributes_to_interpolate=attributes, particle_radius=self.radius, rest_density=self.rest_density,
            smoothing_length=self.smoothing_length / self.radius, cube_size=self.cube_size / self.radius,
            iso_surface_threshold=self.cfg.iso_surface_threshold, mesh_cleanup=True,
            mesh_smoothing_iters=smooth or None, mesh_smoothing_weights=smooth > 0, compute_normals=True,
            normals_smoothing_iters=NORMAL_SMOOTHING_ITERATIONS if smooth else None)
        vertices = mesh.mesh.vertices
        if self.clamp_box is not None:
            # onto the walls, the mesh kept closed: splashsurf's own mesh_aabb_min/max would also drop every
            # triangle wholly outside the box, the whole wetted face of fluid resting on a wall
            vertices = np.clip(vertices, *self.clamp_box)
        return vertices, mesh.mesh.triangles.astype(np.int64), dict(mesh.point_attributes)

    def write(self, t: float, x: np.ndarray, velocity: np.ndarray | None = None) -> Path:
        start = time.perf_counter()
        vertices, triangles, data = self.mesh(x, velocity)
        self.seconds += time.perf_counter() - start
        self.triangles += len(triangles)
        self.reconstructed += 1
        return self.writer.write_frame(t, vertices, triangles, data)

    def summary(self, ms_per_step: float) -> dict:
        done = max(self.reconstructed, 1)
        return {"frames": len(self.writer.frames), "reconstructed": self.reconstructed, "seconds": self.seconds,
                "ms_per_frame": 1e3 * self.seconds / done, "mean_triangles": self.triangles / done,
                "step_ms": ms_per_step,
                "every": self.cfg.every, "smoothing_length": self.smoothing_length, "cube_size": self.cube_size,
                "iso_surface_threshold": self.cfg.iso_surface_threshold,
                "smoothing_iterations": self.cfg.smoothing_iterations, "clamp_box": self.clamp_box}


def surface_config(base: dict | None, overrides: dict) -> SurfaceConfig:
    """``base`` (a manifest's output.surface, or None) with the command line's ``overrides`` (None: not given);
    a SurfaceError naming the option on a bad value."""
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return SurfaceConfig(**{**(base or {}), **given})
    except ValidationError as e:
        raise SurfaceError("; ".join(f"--{'.'.join(map(str, err['loc'])).replace('_', '-')}: {err['msg']}"
                                     for err in e.errors())) from None


def reconstruct_output(directory, overrides: dict | None = None, log=print) -> dict:
    """Surfaces for the run in ``directory`` (its fluid frames, its manifest's particle radius, rest density and
    ``output.surface``, with ``overrides``: SurfaceConfig keys); replaces an earlier ``fluid_surface`` series,
    rewrites scene.pvd with it and records it in the manifest. Returns the manifest's ``summary.surface``."""
    directory = Path(directory)
    try:
        manifest = json.loads((directory / MANIFEST_NAME).read_text(encoding="utf-8"))
        config, outputs = manifest["config"], manifest["outputs"]
        fluid = read_pvd(directory / outputs["series"]["fluid"]["pvd"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SurfaceError(f"{directory}: not the output folder of a finished run (its {MANIFEST_NAME} or fluid.pvd "
                           f"cannot be read: {type(e).__name__}: {e}); give the folder a run wrote") from None
    cfg = surface_config(config["output"].get("surface"), overrides or {})
    surfaces = SurfaceSeries(MeshSeriesWriter(directory, SERIES), cfg, config["simulation"]["particle_radius"],
                             config["fluid"]["density0"], tank_box(config.get("solids", [])))
    out = OutputDirectory(directory)
    foreign = out.conflicts([SERIES], fixed=False)
    if foreign:
        raise SurfaceError(f"{directory} holds {foreign[0].name}, named like the surface series but not listed in "
                           f"the manifest; move it first")
    for p in out.previous_run_files():            # the run's own earlier surfaces
        if p.name.startswith(SERIES + "_") or p.name == SERIES + ".pvd":
            p.unlink()
    due = [(t, name) for k, (t, name) in enumerate(fluid) if surfaces.due(k)]
    for t, name in due:
        frame = meshio.read(directory / name)
        surfaces.write(t, frame.points, frame.point_data.get("velocity"))
    series = {name: read_pvd(directory / s["pvd"]) for name, s in outputs["series"].items() if name != SERIES}
    series[SERIES] = surfaces.writer.frames
    write_scene_pvd(directory, series)
    summary = surfaces.summary(step_ms(manifest["timings"], config["summary"]["steps"]))

    def record(doc):
        doc["outputs"]["series"][SERIES] = {"pvd": surfaces.writer.pvd_path.name, "frames": summary["frames"]}
        doc["outputs"]["scene"] = SCENE_PVD
        doc["config"]["summary"]["surface"] = summary
    update_manifest(directory, record)
    log(summary_line(summary, directory / SERIES))
    return summary


def summary_line(summary: dict, where) -> str:
    return (f"surface: {summary['reconstructed']} frames, {summary['ms_per_frame']:.0f} ms per frame "
            f"({summary['mean_triangles']:.0f} triangles on average) against {summary['step_ms']:.1f} ms per step "
            f"-> {where}.pvd")
