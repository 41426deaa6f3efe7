"""Checkpoints: a run's whole state in one file, written atomically, for ``taichi-tube resume``.

With ``output.checkpoint_every: N`` a run writes ``checkpoint_KKKKK.npz`` into its output directory right
after frame K, for K = N, 2N, ... (frames, not seconds: a checkpoint then falls between two frames, and a
resumed run writes frame K + 1 next), and keeps the newest ``output.checkpoint_keep``. One file holds:
  meta (JSON)  the format, package versions, the scene as validated (every key, defaults filled in, the
               run's --set overrides applied) and its source path, the frame, the run's stop (end time or
               step count), the next frame's time, the log lines (what was skipped), every series'
               frames (time, file) and the rigid-body CSV rows so far, and the plain numbers of the
               simulation objects (clock, step size, last step size, step counter, counters, ...)
  arrays       every registered per-particle field (x, v, rho, pressure, rho_b, grad_rho_b, DFSPH's
               warm-start stiffness and stiffness_v, the push-out flags) and the active count; every
               solid's pose and velocity (the float64 values its driver set) and last fluid load; the
               dynamic bodies' numpy state (centre of mass, velocity, angular momentum, quaternion,
               relaxed load, held displaced mass, ...); every field of the soft bodies (positions,
               velocities, previous positions, multipliers, external forces, ...); the boundary's
               push-out moves per solid; Akinci's boundary samples (re-drawn when a surface stretches).
Not saved, since the next step derives it from the scene and the restored state: prescribed poses and
deforming meshes' vertices (functions of t, set at the step's start), soft surfaces (rewritten from the
restored tets and refreshed on load), neighbour lists, kernel caches, the per-step boundary values and
contacts. Nothing in a run is random (surface sampling and graph colouring use fixed seeds). Phase
timings and wall-clock seconds in a resumed run's manifest are that process's own.

Atomic: written to a hidden temp file in the output directory (``.checkpoint_KKKKK.npz.*.tmp``, which
resume ignores and a new run removes), flushed and fsync'ed, moved into place with os.replace, the
directory fsync'ed; only then are older checkpoints deleted. A run killed at any moment leaves its
newest complete checkpoint; resume takes the newest one that loads.

Resume (runner.resume): the scene rebuilt from the checkpoint's config (no settling steps), the state
loaded (:meth:`Checkpoint.restore`), every series cut back to the checkpoint's frames (frames written
after it, before the kill, are written again, once each in the .pvd), then the run loop goes on.

Determinism: on one CPU thread (``TI_CPU_MAX_NUM_THREADS=1``) a run is deterministic and a resumed run ends
bitwise equal to an uninterrupted one (tests/test_checkpoint.py, f64, a dynamic body; checked once by hand
also in f32, with a soft body (fluid, surface and tet frames), and with a deforming mesh under Akinci's
re-sampled boundary particles). On several threads, and on a GPU, float sums done with atomics in parallel
loops add in thread-timing order: DFSPH's mean density and divergence errors (they decide when a solve stops:
one iteration more or less when an error lands on the tolerance), the fluid's force and torque on each solid
and its spread to mesh vertices (Coupler: rigid and soft bodies feel them), the soft bodies' momentum sums
(damping), the mesh refresh's volume check. Such a run is not reproducible bit for bit: two uninterrupted runs
can differ at round-off (1e-16 relative in f64, 1e-7 in f32) and the flow amplifies it, and a resumed run
differs from an uninterrupted one by no more than that (measured on the kill test's scene with 2 threads:
bitwise equal there, which is not guaranteed). Neighbour lists are sorted, so they are reproducible on any
thread count.
"""
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import taichi as ti

from taichi_tube.io.vtk import _FILE_MODE, CHECKPOINT_NAME, TEMP_SUFFIX, package_versions

FORMAT = 1

_META = "meta"
_NUMBER = (bool, int, float, np.bool_, np.number)


class CheckpointError(RuntimeError):
    """No usable checkpoint, or one that does not fit the run it should continue."""


def path_for(directory, frame: int) -> Path:
    return Path(directory) / f"checkpoint_{frame:05d}.npz"


def listing(directory) -> list[Path]:
    """The checkpoints in ``directory``, oldest first (temp files of unfinished writes are not listed)."""
    directory = Path(directory)
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := CHECKPOINT_NAME.fullmatch(p.name))] \
        if directory.is_dir() else []
    return [p for _, p in sorted(found)]


# ----------------------------------------------------------------------------- plain attributes

def _is_plain(value) -> bool:
    """A number, or a list or str-keyed dict of plain values (JSON)."""
    if isinstance(value, _NUMBER):
        return True
    if isinstance(value, (list, tuple)):
        return all(_is_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _is_plain(v) for k, v in value.items())
    return False


def _plain(obj, skip=()) -> tuple[dict, dict]:
    """(numbers, arrays): an object's attributes that are plain values or numpy arrays, so whatever scalar
    state a class keeps (a clock, a counter, a step size) is saved without this module naming it."""
    numbers, arrays = {}, {}
    for name, value in vars(obj).items():
        if name in skip:
            continue
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif _is_plain(value):
            numbers[name] = value
    return numbers, arrays


def _restore_plain(obj, numbers: dict, arrays: dict, where: str) -> None:
    for name, value in numbers.items():
        current = getattr(obj, name, None)
        if isinstance(current, dict):              # keep the dict's type (a defaultdict of counters)
            current.clear()
            current.update(value)
        elif isinstance(current, np.generic):
            setattr(obj, name, type(current)(value))
        else:
            setattr(obj, name, tuple(value) if isinstance(current, tuple) else value)
    for name, value in arrays.items():
        current = getattr(obj, name, None)
        if not isinstance(current, np.ndarray) or current.shape != value.shape:
            raise CheckpointError(f"{where}.{name}: shape {value.shape} in the checkpoint, "
                                  f"{getattr(current, 'shape', None)} in the rebuilt scene; the checkpoint belongs to "
                                  f"another scene")
        current[...] = value                       # in place: whoever holds the array sees the state


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _field_shape(field) -> tuple:
    if isinstance(field, ti.MatrixField):
        return tuple(field.shape) + ((field.n,) if field.ndim == 1 else (field.n, field.m))
    return tuple(field.shape)


def _load_field(field, value, where):
    if _field_shape(field) != value.shape:
        raise CheckpointError(f"{where}: shape {value.shape} in the checkpoint, {_field_shape(field)} in the rebuilt "
                              f"scene; the checkpoint belongs to another scene")
    field.from_numpy(value)


# ----------------------------------------------------------------------------- the state

def _holders(sim) -> dict:
    """The objects whose plain attributes are state, by name (absent parts left out)."""
    parts = sim.parts
    found = {"simulation": sim, "health": sim.health, "solver": parts.solver,
             "boundary": parts.boundary, "rigid": parts.rigid, "soft": parts.soft, "deforming": parts.deforming}
    return {name: obj for name, obj in found.items() if obj is not None}


def gather(sim) -> tuple[dict, dict]:
    """(meta, arrays): the simulation's whole state (module docstring)."""
    meta, arrays = {"plain": {}}, {}
    for name, obj in _holders(sim).items():
        numbers, own = _plain(obj, skip=("timings",))
        meta["plain"][name] = numbers
        arrays.update({f"plain/{name}/{key}": value for key, value in own.items()})
    meta["skipped"] = list(sim.skipped)
    meshes = sim.parts.solids.meshes
    meta["narrow_refreshes"] = list(meshes.narrow_refreshes) if meshes is not None else []
    p = sim.particles
    arrays["particles/n"] = np.array(p.num_active)
    arrays.update({f"particles/{name}": field.to_numpy() for name, field in p.registered().items()})
    solids = sim.parts.solids
    if solids.num_solids:
        poses = [solids.pose(o) + solids.velocity(o) for o in range(solids.num_solids)]
        for k, key in enumerate(("rotation", "translation", "linear_velocity", "angular_velocity")):
            arrays[f"solids/{key}"] = np.stack([np.asarray(pose[k], dtype=np.float64) for pose in poses])
        arrays["solids/force"], arrays["solids/torque"] = solids.force.to_numpy(), solids.torque.to_numpy()
        arrays["boundary/moves_by_solid"] = sim.parts.boundary.moves_by_solid.to_numpy()
    for o, samples in enumerate(getattr(sim.parts.boundary, "samples", [])):      # Akinci's boundary particles
        arrays.update({f"akinci/{o}/{key}": np.asarray(value) for key, value in samples.items()})
    if sim.parts.soft is not None:
        bodies = sim.parts.soft.bodies
        arrays.update({f"softbody/{name}": value.to_numpy() for name, value in vars(bodies).items()
                       if isinstance(value, ti.Field)})
    return meta, arrays


def _own(arrays: dict, holder: str) -> dict:
    prefix = f"plain/{holder}/"
    return {key[len(prefix):]: value for key, value in arrays.items() if key.startswith(prefix)}


def scatter(sim, meta: dict, arrays: dict) -> None:
    """Load a :func:`gather` of the same scene into ``sim`` (built with ``relax=False``)."""
    holders = _holders(sim)
    missing = sorted(set(meta["plain"]) ^ set(holders))
    if missing:
        raise CheckpointError(f"the checkpoint and the rebuilt scene differ in their parts ({', '.join(missing)}); the "
                              f"checkpoint belongs to another scene")
    p = sim.particles
    for name, field in p.registered().items():
        _load_field(field, arrays[f"particles/{name}"], f"particles.{name}")
    p.n[None] = int(arrays["particles/n"])
    solids = sim.parts.solids
    for o in range(solids.num_solids):
        solids.set_pose(o, *(arrays[f"solids/{key}"][o] for key in ("rotation", "translation", "linear_velocity",
                                                                      "angular_velocity")))
    if solids.num_solids:
        _load_field(solids.force, arrays["solids/force"], "solids.force")
        _load_field(solids.torque, arrays["solids/torque"], "solids.torque")
        _load_field(sim.parts.boundary.moves_by_solid, arrays["boundary/moves_by_solid"], "boundary.moves_by_solid")
    for name, obj in holders.items():
        if name != "soft":
            _restore_plain(obj, meta["plain"][name], _own(arrays, name), name)
    boundary = sim.parts.boundary
    for o in range(len(getattr(boundary, "samples", []))):
        boundary.replace_samples(o, {key: arrays[f"akinci/{o}/{key}"] for key in ("body", "tri", "bary")})
    soft = sim.parts.soft
    if soft is not None:
        for name, value in vars(soft.bodies).items():
            if isinstance(value, ti.Field):
                _load_field(value, arrays[f"softbody/{name}"], f"softbody.{name}")
        soft.update_surfaces()             # the render surfaces where the restored tets are, grids refreshed
        _restore_plain(soft, meta["plain"]["soft"], _own(arrays, "soft"), "soft")      # its refresh count as saved
    sim.skipped[:] = meta["skipped"]
    if solids.meshes is not None:                 # a summary count (the first refresh after a resume is a full one)
        solids.meshes.narrow_refreshes[:] = meta["narrow_refreshes"]


# ----------------------------------------------------------------------------- the run's output

def _exporter_state(exporter) -> dict:
    return {"frames": exporter.frames,
            "series": {w.series_name: [[t, name] for t, name in w.frames] for w in exporter.series},
            "csv_rows": exporter.bodies.rows if exporter.bodies is not None else None}


def _restore_exporter(exporter, state: dict) -> None:
    for w in exporter.series:
        frames = state["series"].get(w.series_name)
        if frames is None:
            raise CheckpointError(f"series {w.series_name!r}: not in the checkpoint; it belongs to another scene")
        w.restore([(float(t), name) for t, name in frames])
    if exporter.bodies is not None:
        exporter.bodies.rows = [list(row) for row in state["csv_rows"]]
        exporter.bodies.append([])                       # rewritten without the rows after the checkpoint
    exporter.frames = state["frames"]
    exporter.out.write_scene()


# ----------------------------------------------------------------------------- files

class Checkpoints:
    """Writes a run's checkpoints into ``directory``: after every ``every``-th frame, the newest ``keep`` kept."""

    def __init__(self, directory, every: int, keep: int):
        self.directory = Path(directory)
        self.every, self.keep = int(every), int(keep)

    @classmethod
    def of(cls, output_config, directory):
        """The writer ``output.checkpoint_every`` asks for, or None."""
        every = output_config.checkpoint_every
        return None if every is None else cls(directory, every, output_config.checkpoint_keep)

    def due(self, frame: int) -> bool:
        return frame > 0 and frame % self.every == 0

    def write(self, sim, exporter, next_frame: float, stop: dict) -> Path:
        """The state after frame ``exporter.frames - 1``; ``next_frame``: the next frame's time; ``stop``:
        {"end_time": t} or {"steps": n}."""
        meta, arrays = gather(sim)
        frame = exporter.frames - 1
        meta.update(format=FORMAT, versions=package_versions(), scene=sim.scene.model_dump(mode="json"),
                    source=sim.scene.source, frame=frame, time=sim.time, steps=sim.steps, next_frame=next_frame,
                    stop=stop, output=_exporter_state(exporter))
        path = path_for(self.directory, frame)
        arrays[_META] = np.array(json.dumps(meta, default=_json_default))
        _write_durably(path, arrays)
        stale = listing(self.directory)[:-self.keep] + list(self.directory.glob(f".checkpoint_*.npz.*{TEMP_SUFFIX}"))
        for old in stale:                      # older ones, and temp files a killed write left
            old.unlink(missing_ok=True)
        return path

    def files(self) -> list[str]:
        return [p.name for p in listing(self.directory)]


def _write_durably(path: Path, arrays: dict) -> None:
    """np.savez into a hidden temp file beside ``path``, fsync, os.replace, fsync of the directory; on any
    exception the temp file is removed and ``path`` untouched."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


class Checkpoint:
    """A checkpoint read back: ``meta`` (the JSON part) and ``arrays``."""

    def __init__(self, path):
        self.path = Path(path)
        with np.load(self.path, allow_pickle=False) as data:
            self.arrays = {key: data[key] for key in data.files}
        meta = self.arrays.pop(_META, None)
        if meta is None:
            raise CheckpointError(f"{self.path}: no meta record; not a taichi_tube checkpoint")
        self.meta = json.loads(str(meta))
        if self.meta.get("format") != FORMAT:
            raise CheckpointError(f"{self.path}: checkpoint format {self.meta.get('format')!r}, this taichi_tube reads "
                                  f"{FORMAT}; resume it with the version that wrote it "
                                  f"({self.meta.get('versions', {}).get('taichi_tube', 'unknown')})")

    @property
    def time(self) -> float:
        return float(self.meta["time"])

    def scene(self):
        """The scene the run had, validated again (mesh files are resolved against its source's folder)."""
        from pydantic import ValidationError

        from taichi_tube.config import ConfigError
        from taichi_tube.config.errors import validation_problems
        from taichi_tube.config.schema import Scene
        source = self.meta["source"]
        try:
            scene = Scene.model_validate(self.meta["scene"], context={"scene_dir": Path(source).absolute().parent})
        except ValidationError as e:
            raise ConfigError(f"{self.path} (scene of {source})", validation_problems(e, {})) from None
        scene._source = source
        return scene

    def restore(self, sim, exporter) -> float:
        """Load the state into ``sim`` and the output series into ``exporter``; returns the next frame's time."""
        scatter(sim, self.meta, self.arrays)
        _restore_exporter(exporter, self.meta["output"])
        return float(self.meta["next_frame"])


def latest(directory, log=print) -> Checkpoint:
    """The newest checkpoint in ``directory`` that loads (an unreadable one is reported and skipped)."""
    found = listing(directory)
    if not found:
        raise CheckpointError(f"{directory}: no checkpoint_NNNNN.npz here; resume needs a run with "
                              f"output.checkpoint_every set that wrote at least one")
    for path in reversed(found):
        try:
            return Checkpoint(path)
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
            log(f"warning: {path.name} cannot be read ({type(e).__name__}: {e}); trying an older one")
    raise CheckpointError(f"{directory}: none of its {len(found)} checkpoints can be read")
