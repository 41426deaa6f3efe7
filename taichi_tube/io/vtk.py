"""Frame export for ParaView: one ``.vtu`` per frame (meshio) plus a ``.pvd`` series index.

Files a run writes into its directory ``outputs/<scene>/``::

    <series>_00000.vtu ...   one frame each (fluid: a point cloud; solids: triangle surfaces)
    <series>.pvd             ParaView collection: every frame written so far, with its time
    scene.pvd                every series in one collection, one part (block) each
    manifest.json            resolved config, timings, what was skipped, package versions, outputs
    rigid_bodies.csv         per frame, every dynamic body's state and fluid load (io/table.py)
    report.png               the run at a glance (post/report.py)
    checkpoint_NNNNN.npz     with output.checkpoint_every: the whole state after frame NNNNN (checkpoint.py)

Every file is written atomically: to a hidden temp file in the same directory, then
``os.replace`` (no fsync: this protects against a crashed or interrupted process, not a power
cut).  A frame whose write fails leaves no file behind, and the ``.pvd`` keeps listing only
the frames that exist, so ParaView can open the directory at any moment of a run.

:class:`OutputDirectory` creates nothing until :meth:`OutputDirectory.start`, which the run
calls once the config has validated and the solver is built (:meth:`OutputDirectory.check` first,
before building).  ``start`` on a directory that holds a previous run's files removes exactly the
files that run's manifest lists (and hidden temp files of ours) and leaves anything else alone; a
file named like one this run writes that no manifest lists (the user's, or a killed run's) is
replaced only with ``overwrite=True``, else refused (:class:`OutputDirectoryError`).
"""
from __future__ import annotations

import bisect
import json
import os
import platform
import re
import tempfile
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from xml.etree import ElementTree as ET

import meshio
import numpy as np

MANIFEST_NAME = "manifest.json"
SCENE_PVD = "scene.pvd"
RIGID_BODIES_CSV = "rigid_bodies.csv"
REPORT_PNG = "report.png"
FRAME_DIGITS = 5
TEMP_SUFFIX = ".tmp"
NAME_MAX = 255                        # bytes in one file name (Linux, macOS, Windows)
# hidden temp files of _atomic_write ('.<name>.<random>.tmp'), left by a killed process
TEMP_PATTERN = re.compile(r"\..+\.[^.]+%s" % re.escape(TEMP_SUFFIX))
# checkpoints (taichi_tube/checkpoint.py): a run's own, listed in its manifest or not (a killed run has none);
# a fresh run removes them so that a later resume cannot pick up an older run's state
CHECKPOINT_NAME = re.compile(r"checkpoint_(\d{%d})\.npz" % FRAME_DIGITS)
_SERIES_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()        # what open() would give; mkstemp's files are private (0600)


def _atomic_write(path: Path, write) -> None:
    """Call ``write(tmp_path)`` on a hidden temp file beside ``path``, then move it into place;
    on any exception the temp file is removed and ``path`` is untouched."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic_write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def _collection_text(entries) -> str:
    """A .pvd collection of ``entries`` (time, part, block name or None, file name)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for time, part, block, name in entries:
        named = {} if block is None else {"name": block}
        ET.SubElement(coll, "DataSet", timestep=repr(float(time)), group="", part=str(part), **named, file=name)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _pvd_text(frames: list[tuple[float, str]]) -> str:
    return _collection_text([(time, 0, None, name) for time, name in frames])


def _point_data(point_data: dict | None, n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, values in (point_data or {}).items():
        arr = np.asarray(values)
        if arr.shape not in ((n,), (n, 3)):
            raise ValueError(f"point_data[{name!r}]: expected shape ({n},) or ({n}, 3) for {n} points, "
                             f"got {arr.shape}")
        out[name] = np.ascontiguousarray(arr)
    return out


class _Series:
    """Frame numbering and the ``.pvd`` index shared by point-cloud and surface series."""

    def __init__(self, directory, series_name: str):
        if not _SERIES_NAME.fullmatch(series_name):
            raise ValueError(f"series_name: {series_name!r} is not usable as a file name; use letters, digits, "
                             f"'_', '-', '.'")
        self.directory = Path(directory)
        self.series_name = series_name
        self.frames: list[tuple[float, str]] = []   # (time, file name) of every frame written

    @property
    def pvd_path(self) -> Path:
        return self.directory / f"{self.series_name}.pvd"

    def _write(self, time: float, mesh: meshio.Mesh) -> Path:
        time = float(time)
        if not np.isfinite(time) or (self.frames and time <= self.frames[-1][0]):
            last = self.frames[-1][0] if self.frames else None
            raise ValueError(f"time: frame times must be finite and increasing (got {time} after {last})")
        if not self.directory.is_dir():
            raise FileNotFoundError(f"{self.directory}: output directory does not exist; call "
                                    f"OutputDirectory.start() before writing frames")
        name = f"{self.series_name}_{len(self.frames):0{FRAME_DIGITS}d}.vtu"
        path = self.directory / name
        _atomic_write(path, lambda tmp: meshio.write(tmp, mesh, file_format="vtu"))
        self.frames.append((time, name))
        try:
            _atomic_write_text(self.pvd_path, _pvd_text(self.frames))
        except BaseException:
            self.frames.pop()        # keep the index and the frame counter in step with the .pvd
            path.unlink(missing_ok=True)
            raise
        return path

    def restore(self, frames: list[tuple[float, str]]) -> None:
        """Continue this series from a checkpoint whose frames were ``frames`` (time, file name): files of
        later frames (written after it, before the run stopped) are removed, the .pvd lists ``frames``."""
        self.frames = list(frames)
        pattern = re.compile(re.escape(self.series_name) + r"_(\d{%d})\.vtu" % FRAME_DIGITS)
        for p in self.directory.iterdir():
            m = pattern.fullmatch(p.name)
            if m and int(m.group(1)) >= len(self.frames):
                p.unlink()
        _atomic_write_text(self.pvd_path, _pvd_text(self.frames))


class SeriesWriter(_Series):
    """Point-cloud frames (one vertex cell per point), e.g. the fluid particles."""

    def write_frame(self, time: float, points, point_data: dict | None = None) -> Path:
        """Write frame ``<series>_<k>.vtu`` at ``time``; ``points`` (N, 3), ``point_data``
        name -> (N,) or (N, 3).  Returns the frame's path."""
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points: expected shape (N, 3), got {pts.shape}")
        cells = [("vertex", np.arange(len(pts), dtype=np.int64).reshape(-1, 1))]
        return self._write(time, meshio.Mesh(pts, cells, point_data=_point_data(point_data, len(pts))))


class MeshSeriesWriter(_Series):
    """Triangle-surface frames, e.g. a solid's surface (or, ``cell_type="tetra"``, tet-mesh frames:
    a soft body's tets).  A solid that never moves needs one frame only: ParaView shows a
    single-entry series at every time."""

    CELL_SIZES = {"triangle": 3, "tetra": 4}

    def __init__(self, directory, series_name: str, cell_type: str = "triangle"):
        super().__init__(directory, series_name)
        if cell_type not in self.CELL_SIZES:
            raise ValueError(f"cell_type: {cell_type!r} is not one of {', '.join(self.CELL_SIZES)}")
        self.cell_type = cell_type

    def write_frame(self, time: float, vertices, faces, point_data: dict | None = None) -> Path:
        verts, tris = np.asarray(vertices), np.asarray(faces)
        k = self.CELL_SIZES[self.cell_type]
        if verts.ndim != 2 or verts.shape[1] != 3:
            raise ValueError(f"vertices: expected shape (V, 3), got {verts.shape}")
        if tris.ndim != 2 or tris.shape[1] != k or not np.issubdtype(tris.dtype, np.integer):
            raise ValueError(f"faces: expected integer {self.cell_type} indices of shape (F, {k}), got {tris.shape} "
                             f"{tris.dtype}")
        if tris.size and (tris.min() < 0 or tris.max() >= len(verts)):
            raise ValueError(f"faces: indices must lie in [0, {len(verts)}) for {len(verts)} vertices")
        mesh = meshio.Mesh(verts, [(self.cell_type, tris.astype(np.int64))],
                           point_data=_point_data(point_data, len(verts)))
        return self._write(time, mesh)


# ----------------------------------------------------------------------------- manifest

def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def package_versions() -> dict[str, str]:
    """Versions that decide a run's numbers: python, taichi, numpy, meshio, taichi_tube."""
    out = {"python": platform.python_version()}
    for pkg in ("taichi", "numpy", "meshio", "taichi_tube"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def write_manifest(directory, resolved_config: dict, timings: dict, skipped, versions: dict | None = None,
                   outputs: dict | None = None) -> Path:
    """Write ``manifest.json`` (atomically): the resolved config, the phase timings, what the
    run skipped, the package versions (default :func:`package_versions`) and, when given, the
    files it wrote (``outputs``, e.g. :meth:`OutputDirectory.listing`).  NaN/inf in any value is
    refused, since it is not JSON."""
    path = Path(directory) / MANIFEST_NAME
    doc = {"written_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "config": resolved_config, "timings": timings, "skipped": skipped,
           "versions": package_versions() if versions is None else versions}
    if outputs is not None:
        doc["outputs"] = outputs
    _atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=False, default=_json_default) + "\n")
    return path


def update_manifest(directory, update) -> Path:
    """Rewrite ``directory``'s manifest.json (atomically) with ``update(doc)`` applied to it in place (a later
    pass over a run's output, e.g. ``taichi-tube surface``, listing its files and numbers)."""
    path = Path(directory) / MANIFEST_NAME
    doc = json.loads(path.read_text(encoding="utf-8"))
    update(doc)
    _atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=False, default=_json_default) + "\n")
    return path


def read_pvd(path) -> list[tuple[float, str]]:
    """The (time, file name) entries of a series' ``.pvd`` (as :func:`_pvd_text` writes them)."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def write_scene_pvd(directory, series: dict[str, list[tuple[float, str]]]) -> Path:
    """``scene.pvd`` (atomically) over ``series`` (name -> its (time, file) frames, in part order): at every
    time any series has a frame, each series' latest frame at or before it (see OutputDirectory.write_scene)."""
    times = {name: [t for t, _ in frames] for name, frames in series.items()}
    entries = []
    for time in sorted({t for ts in times.values() for t in ts}):
        for part, (name, frames) in enumerate(series.items()):
            k = bisect.bisect_right(times[name], time) - 1
            if k >= 0:
                entries.append((time, part, name, frames[k][1]))
    path = Path(directory) / SCENE_PVD
    _atomic_write_text(path, _collection_text(entries))
    return path


# ----------------------------------------------------------------------------- directory

class OutputDirectoryError(Exception):
    """The output directory cannot be used: a file in the way, not writable, or holding files named
    like this run's outputs that no previous run of ours wrote."""


def _series_pattern(name: str) -> re.Pattern:
    return re.compile(r"%s(\.pvd|_\d{%d}\.vtu)" % (re.escape(name), FRAME_DIGITS))


class OutputDirectory:
    """The run's output directory, created only by :meth:`start`.

    A previous run's files are those its ``manifest.json`` lists (``outputs``: ``scene.pvd``, each
    series' ``.pvd`` and frames, ``rigid_bodies.csv``, ``checkpoints``: a list of names) plus the
    manifest and hidden ``*.tmp`` files; ``start`` removes them, so stale frames of a longer earlier
    run never mix with new ones. Other files are kept, unless named like a file this run writes
    (``series_names``' ``.pvd`` and frames, ``scene.pvd``, ``rigid_bodies.csv``): those are replaced
    with ``overwrite=True``, else refused.
    :meth:`write_scene` indexes all its series in ``scene.pvd``.
    """

    def __init__(self, path, overwrite: bool = False):
        self.path = Path(path)
        self.overwrite = overwrite
        self.started = False
        self.reopened = False                 # a resume: the series' files are the run's own (restore cuts them)
        self._series: list[_Series] = []      # in the order they were claimed: the scene's parts

    def previous_run_files(self) -> list[Path]:
        """The files the last run of ours here wrote, from its manifest ([] without one)."""
        if not self.path.is_dir():
            return []
        temps = [p for p in self.path.iterdir()
                 if p.is_file() and (TEMP_PATTERN.fullmatch(p.name) or CHECKPOINT_NAME.fullmatch(p.name))]
        try:
            outputs = json.loads((self.path / MANIFEST_NAME).read_text(encoding="utf-8"))["outputs"]
            names = [MANIFEST_NAME, outputs.get("scene"), outputs.get("rigid_bodies"), outputs.get("report"),
                     *outputs.get("checkpoints", [])]
            for name, series in outputs["series"].items():
                names += [series["pvd"]] + [f"{name}_{k:0{FRAME_DIGITS}d}.vtu" for k in range(int(series["frames"]))]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return sorted(temps)
        listed = [self.path / n for n in names if isinstance(n, str) and Path(n).name == n]
        return sorted(set(temps) | {p for p in listed if p.is_file()})

    def conflicts(self, series_names, fixed: bool = True) -> list[Path]:
        """Files here, not a previous run's, named like one a run with ``series_names`` writes (with
        ``fixed``: or like scene.pvd, rigid_bodies.csv, report.png, manifest.json)."""
        if not self.path.is_dir():
            return []
        ours = set(self.previous_run_files())
        patterns = [_series_pattern(n) for n in series_names]
        fixed = {SCENE_PVD, RIGID_BODIES_CSV, REPORT_PNG, MANIFEST_NAME} if fixed else set()
        return sorted(p for p in self.path.iterdir() if p not in ours and p.is_file()
                      and (p.name in fixed or any(r.fullmatch(p.name) for r in patterns)))

    def check(self, series_names=()) -> None:
        """Raise :class:`OutputDirectoryError` unless :meth:`start` can use the directory for a run
        writing ``series_names``; creates and removes nothing."""
        long = next((part for part in self.path.parts if len(os.fsencode(part)) > NAME_MAX), None)
        if long is not None:
            raise OutputDirectoryError(f"the folder name {long[:20]}... has {len(os.fsencode(long))} bytes, more than "
                                       f"the {NAME_MAX} a file name may have; choose a shorter one")
        existing = next((p for p in (self.path, *self.path.parents) if p.exists()), None)
        if self.path.exists() and not self.path.is_dir():
            raise OutputDirectoryError(f"{self.path} exists and is not a folder; remove it or choose another folder")
        if existing is not None and not existing.is_dir():
            raise OutputDirectoryError(f"{self.path} lies under {existing}, which is a file, not a folder; choose "
                                       f"another folder")
        if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
            raise OutputDirectoryError(f"{self.path}: cannot write in {existing} (permission denied); choose a "
                                       f"folder you can write to")
        foreign = [] if self.overwrite else self.conflicts(series_names)
        if foreign:
            raise OutputDirectoryError(f"{self.path} holds {len(foreign)} file(s) named like this run's outputs "
                                       f"that no finished run of ours listed (e.g. {foreign[0].name}: yours, or a "
                                       f"killed run's); move them, choose another folder, or pass --overwrite "
                                       f"to replace them")

    def start(self, series_names=()) -> Path:
        """Check, create the directory (and parents) and clear a previous run's files (and, with
        ``overwrite``, other files named like this run's); idempotent."""
        if self.started:
            return self.path
        self.check(series_names)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputDirectoryError(f"{self.path}: cannot create the folder ({e.strerror}); choose another "
                                       f"folder") from None
        for p in self.previous_run_files() + (self.conflicts(series_names) if self.overwrite else []):
            p.unlink(missing_ok=True)
        self.started = True
        return self.path

    def reopen(self) -> Path:
        """Continue writing into the existing directory of an interrupted run (a resume): nothing is removed
        here; each series is cut back to its checkpoint's frames by :meth:`_Series.restore`."""
        if not self.path.is_dir():
            raise FileNotFoundError(f"{self.path}: not a directory; give the output directory of the run to resume")
        self.started = self.reopened = True
        return self.path

    def _claim(self, writer: _Series) -> _Series:
        if not self.started:
            raise RuntimeError("OutputDirectory.start() must be called before writers are created")
        if writer.pvd_path.name == SCENE_PVD:
            raise ValueError(f"series_name: {writer.series_name!r} is reserved for the scene's collection "
                             f"({SCENE_PVD}); give the series another name")
        if writer.series_name in {w.series_name for w in self._series}:
            raise ValueError(f"series_name: {writer.series_name!r} is already used in {self.path}; "
                             f"give each series its own name")
        taken = [] if self.reopened else self.conflicts([writer.series_name], fixed=False)
        if taken and not self.overwrite:
            raise OutputDirectoryError(f"{self.path} holds {taken[0].name}, which series {writer.series_name!r} "
                                       f"would overwrite; move it or choose another folder")
        for p in taken:
            p.unlink()
        self._series.append(writer)
        return writer

    def series(self, name: str) -> SeriesWriter:
        """A point-cloud series in this directory (each name once per run)."""
        return self._claim(SeriesWriter(self.path, name))

    def mesh_series(self, name: str, cell_type: str = "triangle") -> MeshSeriesWriter:
        """A triangle-surface (or ``cell_type="tetra"``: tet-mesh) series in this directory (each name once
        per run)."""
        return self._claim(MeshSeriesWriter(self.path, name, cell_type))

    def write_scene(self) -> Path:
        """Write ``scene.pvd`` (atomically): every series as one part (a block named after it) at
        every time any series has a frame, each with its latest frame at or before that time.
        ParaView's PVD reader shows at time t only the entries listed with timestep t, so a static
        solid's single frame is listed at every time."""
        return write_scene_pvd(self.path, {w.series_name: w.frames for w in self._series})

    def listing(self) -> dict:
        """The files written so far: ``scene`` (scene.pvd, or None before :meth:`write_scene`) and
        per series its ``.pvd`` and frame count."""
        return {"scene": SCENE_PVD if (self.path / SCENE_PVD).is_file() else None,
                "series": {w.series_name: {"pvd": w.pvd_path.name, "frames": len(w.frames)} for w in self._series}}
