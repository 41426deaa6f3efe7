"""The Python API: what ``taichi-tube run`` does, in a script (the command line is a thin layer over it).

    import taichi_tube as tt
    scene = tt.load_scene("configs/dam_break.yaml", overrides={"simulation.particle_radius": 0.05})
    sim = tt.Simulation(scene)                  # Taichi initialised as the scene says, unless it already is
    with tt.Output(sim, "outputs/mine") as out:  # the run's series and manifest, as `taichi-tube run` writes them
        out.write_frame()
        sim.run(steps=20)                       # or sim.step(), or sim.run(end_time=0.5)
        out.write_frame()
    arrays = sim.fields("position", "velocity", "density")   # numpy, one row per particle
    tt.run(scene, out_dir="outputs/batch", steps=100)       # a whole batch run: frames at output.fps, manifest

:func:`load_scene` takes overrides as ``key.path=value`` strings (the CLI's ``--set``) or as a mapping
``{"key.path": value}``; :class:`~taichi_tube.sim.Simulation` is the step loop (``step``, ``run``, ``fields``,
``summary``, ``solid_forces``); :class:`Output` writes frames of a simulation stepped by hand;
:func:`taichi_tube.runner.run` is the batch run.
"""
import json
from collections.abc import Mapping

from taichi_tube.config import load_scene as _load_scene, validate as _validate
from taichi_tube.io.vtk import RIGID_BODIES_CSV, OutputDirectory, write_manifest


def override_strings(overrides) -> list[str]:
    """``key.path=value`` strings from a mapping ``{"key.path": value}`` (values written as JSON, which
    the loader reads back as YAML) or from a list of such strings (returned as they are)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{key}={json.dumps(value)}" for key, value in overrides.items()]
    if isinstance(overrides, str):
        raise TypeError("overrides: a list of 'key.path=value' strings or a mapping, not one string")
    return list(overrides)


def load_scene(path, overrides=None):
    """Read, override and validate a YAML scene (a :class:`~taichi_tube.config.Scene`); a
    :class:`~taichi_tube.config.ConfigError` names the key and the fix. ``overrides``: see
    :func:`override_strings`, e.g. ``{"boundary.order": 1, "solids[0].radius": 0.2}``."""
    return _load_scene(path, override_strings(overrides))


def validate(path, overrides=None) -> str:
    """The ``taichi-tube validate`` summary of a scene (raises ConfigError like :func:`load_scene`)."""
    return _validate(path, override_strings(overrides))


class Output:
    """The series (fluid, solids, soft bodies' tets, rigid_bodies.csv, scene.pvd) and the manifest of a
    simulation you step yourself: :meth:`write_frame` when you want a frame, :meth:`close` (or the ``with``
    block's end) writes ``manifest.json``. ``directory`` defaults to the scene's output folder; the folder
    rules are the batch run's (io/vtk.py OutputDirectory: ``overwrite`` for files no run of ours wrote)."""

    def __init__(self, sim, directory=None, overwrite: bool = False):
        from taichi_tube.runner import _Exporter, _prepare_output      # Taichi's modules load on first use
        self.sim = sim
        self._out = OutputDirectory(directory or sim.scene.output_directory, overwrite=overwrite)
        _prepare_output(sim.scene, self._out, directory, start=True)
        self._exporter = _Exporter(sim, self._out)

    @property
    def directory(self):
        return self._out.path

    @property
    def frames(self) -> int:
        return self._exporter.frames

    def write_frame(self) -> None:
        """One frame of every series at the simulation's current time."""
        self.sim._phase("export", self._exporter.write)

    def close(self) -> None:
        """Write ``manifest.json``: the scene as it ran (arch and precision Taichi runs with), the
        simulation's summary, its phase timings and what it skipped, the files written."""
        from taichi_tube import runtime
        sim = self.sim
        resolved = sim.scene.resolved_dict()
        resolved["simulation"].update(arch=runtime.arch(), precision=runtime.precision())
        summary = dict(sim.summary(), status="stepped by the Python API", frames=self.frames)
        outputs = self._out.listing()
        if self._exporter.bodies is not None:
            outputs["rigid_bodies"] = RIGID_BODIES_CSV
        timings = {name: round(seconds, 6) for name, seconds in sorted(sim.timings.items())}
        write_manifest(self.directory, dict(resolved, summary=summary), timings, sim.skipped, outputs=outputs)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
