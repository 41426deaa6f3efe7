"""``taichi-tube preview OUTPUT_DIR``: a headless quick look at a finished run, drawn with matplotlib.

Per fluid frame (every k-th), one picture looking along an axis (``--axis``, default z): the particles
coloured by speed (|velocity|) or density, with the solids' outlines, either as a projection (every
particle, nearer ones drawn over farther ones; a solid's outline is the convex hull of its projected
vertices) or as a slice (``--slice VALUE``: the particles within one particle radius of the plane
axis = VALUE, and the solids' cuts by that plane, their triangles' crossing segments). The picture's
vertical axis is the one gravity runs along (the run's ``simulation.gravity``), unless that is the axis
looked along (then a top view). The colour range is fixed over the frames (speed: 0 to the largest;
density: the 1st to 99th percentile of all frames, leaving out the zeros of a frame written before the first
step), so the frames compare.

Writes ``OUTPUT_DIR/preview/frame_NNNNN.png`` and ``preview.gif`` (Pillow, which matplotlib brings) or
``preview.mp4`` (matplotlib's ffmpeg writer, where an ffmpeg binary is on the PATH), or PNG frames only.
"""
import json
from pathlib import Path

import meshio
import numpy as np
from matplotlib import animation, colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from PIL import Image
from scipy.spatial import ConvexHull, QhullError

from taichi_tube.io.vtk import MANIFEST_NAME, read_pvd

SIZE_INCHES, DPI = (8.0, 6.0), 120           # 960 x 720 pixels
AXES = "xyz"
COLORS = {"speed": ("velocity", "speed [m/s]"), "density": ("density", "density [kg/m^3]")}
MOVIES = ("gif", "mp4", "none")


class PreviewError(Exception):
    """The folder is not a run's, or lacks what the picture needs (a field, an encoder)."""


def _colour(frame: meshio.Mesh, color: str) -> np.ndarray:
    name = COLORS[color][0]
    values = frame.point_data.get(name)
    if values is None:
        raise PreviewError(f"the fluid frames have no {name!r} point data; run with output.fields including "
                           f"{'velocity' if color == 'speed' else 'density'}, or choose --color "
                           f"{'density' if color == 'speed' else 'speed'}")
    return np.linalg.norm(values, axis=1) if color == "speed" else np.asarray(values, dtype=float)


def _view_axes(axis: int, gravity) -> tuple[int, int]:
    """(horizontal, vertical) coordinate indices of a picture looking along ``axis``."""
    up = int(np.argmax(np.abs(gravity)))
    rest = [a for a in range(3) if a != axis]
    return (rest[1 - rest.index(up)], up) if up in rest else tuple(rest)


def _slice_segments(points, triangles, axis: int, value: float, plane: tuple[int, int]) -> np.ndarray:
    """(S, 2, 2) segments where the triangles cross axis = value, in the picture's coordinates: each crossing
    edge (endpoints on opposite sides) gives the point a + (b - a) d_a / (d_a - d_b); a triangle that crosses
    has two such edges."""
    corners = points[triangles]                                  # (T, 3, 3)
    d = corners[:, :, axis] - value
    a, b = [0, 1, 2], [1, 2, 0]
    crossing = d[:, a] * d[:, b] < 0                             # (T, 3) per edge
    keep = crossing.sum(axis=1) == 2
    corners, d, crossing = corners[keep], d[keep], crossing[keep]
    s = d[:, a] / np.where(crossing, d[:, a] - d[:, b], 1.0)     # only crossing edges' values are used
    hits = corners[:, a] + (corners[:, b] - corners[:, a]) * s[:, :, None]   # (T, 3 edges, 3)
    order = np.argsort(~crossing, axis=1, kind="stable")[:, :2]             # the two crossing edges
    ends = np.take_along_axis(hits, order[:, :, None], axis=1)
    return ends[:, :, list(plane)]


def _hull(points2d: np.ndarray) -> np.ndarray:
    """(S, 2, 2) segments of the convex hull of ``points2d`` (none for fewer than 3 points or all on a line)."""
    try:
        hull = ConvexHull(points2d)
    except (QhullError, ValueError):
        return np.zeros((0, 2, 2))
    return points2d[hull.simplices]


def _outlines(meshes, view: int, slice_at: float | None, plane: tuple[int, int]) -> list[np.ndarray]:
    """Per triangle mesh, its outline's segments in the picture: the projection's hull or the slice's cut."""
    out = []
    for mesh in meshes:
        tris = mesh.cells_dict.get("triangle")
        if tris is not None:
            out.append(_hull(mesh.points[:, list(plane)]) if slice_at is None
                       else _slice_segments(mesh.points, tris, view, slice_at, plane))
    return out


class _Run:
    """What the preview reads from a run's folder: manifest, fluid frames, solid frames."""

    def __init__(self, directory: Path):
        try:
            manifest = json.loads((directory / MANIFEST_NAME).read_text(encoding="utf-8"))
            series = manifest["outputs"]["series"]
            self.fluid = read_pvd(directory / series["fluid"]["pvd"])
            self.solids = [read_pvd(directory / s["pvd"]) for name, s in series.items() if name.startswith("solid_")]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise PreviewError(f"{directory}: not the output folder of a finished run (its {MANIFEST_NAME} or a "
                               f".pvd cannot be read: {type(e).__name__}: {e}); give the folder a run wrote") from None
        config = manifest["config"]
        self.directory, self.name = directory, config["name"]
        self.radius, self.gravity = config["simulation"]["particle_radius"], config["simulation"]["gravity"]
        self.density0 = config["fluid"]["density0"]
        self._last = [(None, None)] * len(self.solids)      # per solid: (file, mesh) read last

    def read(self, name: str) -> meshio.Mesh:
        return meshio.read(self.directory / name)

    def solid_meshes(self, t: float) -> list[meshio.Mesh]:
        """Each solid's latest frame at or before ``t`` (its first before that; a static solid has one)."""
        for o, frames in enumerate(self.solids):
            name = ([name for time, name in frames if time <= t + 1e-12] or [frames[0][1]])[-1]
            if self._last[o][0] != name:
                self._last[o] = (name, self.read(name))
        return [mesh for _, mesh in self._last]


def _limits(run: _Run, frames, plane, pad) -> tuple[np.ndarray, np.ndarray]:
    """The picture's (lo, hi) in its two coordinates: every solid's first frame and every chosen fluid frame."""
    boxes = [m.points[:, list(plane)] for m in run.solid_meshes(-np.inf)] + [f[:, list(plane)] for f in frames]
    boxes = [b for b in boxes if len(b)]
    lo = np.min([b.min(axis=0) for b in boxes], axis=0) - pad
    hi = np.max([b.max(axis=0) for b in boxes], axis=0) + pad
    return lo, hi


def preview(directory, color: str = "speed", axis: str = "z", slice_at: float | None = None, every: int = 1,
            movie: str = "gif", fps: float = 10.0, log=print) -> list[Path]:
    """Render the run in ``directory`` (module docstring); returns the files written."""
    directory = Path(directory)
    if color not in COLORS:
        raise PreviewError(f"--color: {color!r} is not one of {', '.join(COLORS)}")
    if axis not in AXES:
        raise PreviewError(f"--axis: {axis!r} is not one of x, y, z")
    if movie not in MOVIES:
        raise PreviewError(f"--movie: {movie!r} is not one of {', '.join(MOVIES)}")
    if every < 1:
        raise PreviewError(f"--every: must be >= 1 (got {every})")
    if movie == "mp4" and not animation.writers.is_available("ffmpeg"):
        raise PreviewError("--movie mp4: no ffmpeg on the PATH (install it, e.g. apt-get install ffmpeg), or use "
                           "--movie gif")
    run = _Run(directory)
    view = AXES.index(axis)
    where = f"projection along {axis}" if slice_at is None else f"slice {axis} = {slice_at:g} m"
    plane = _view_axes(view, run.gravity)
    chosen = run.fluid[::every]
    if not chosen:
        raise PreviewError(f"{directory}: fluid.pvd lists no frames")
    # pass 1: positions for the limits, colours for the range (each frame read again to draw it)
    firsts, ranges = [], []
    for _, name in chosen:
        frame = run.read(name)
        keep = slice(None) if slice_at is None else np.abs(frame.points[:, view] - slice_at) <= run.radius
        firsts.append(frame.points[keep])
        c = _colour(frame, color)[keep]
        if color == "density":
            c = c[c > 0]              # a frame written before the first step has no density yet (all 0)
        if len(c):
            ranges.append((0.0, c.max()) if color == "speed" else tuple(np.percentile(c, [1, 99])))
    lo, hi = _limits(run, firsts, plane, 2 * run.radius)
    del firsts
    vmin = min((r[0] for r in ranges), default=0.0)
    vmax = max((r[1] for r in ranges), default=1.0)
    if color == "density" and not ranges:
        vmin, vmax = 0.9 * run.density0, 1.1 * run.density0
    norm = Normalize(vmin, vmax if vmax > vmin else vmin + 1e-9)
    cmap = colormaps["viridis"]

    fig = Figure(figsize=SIZE_INCHES, dpi=DPI, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # the colour bar beside the axes' box as the equal aspect leaves it (an inset), not the figure's full height
    fig.colorbar(ScalarMappable(norm, cmap), cax=ax.inset_axes([1.03, 0.0, 0.03, 1.0]), label=COLORS[color][1])
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel(f"{AXES[plane[0]]} [m]")
    ax.set_ylabel(f"{AXES[plane[1]]} [m]")
    title = ax.set_title(" ", fontsize="medium")
    canvas.draw()                            # lay out once: limits and labels stay, so the layout does too
    fig.set_layout_engine("none")
    diameter_pt = 2 * run.radius * ax.get_window_extent().width / max(hi[0] - lo[0], 1e-12) * 72.0 / DPI
    dots = ax.scatter(np.zeros(0), np.zeros(0), c=np.zeros(0), s=max(diameter_pt, 0.7) ** 2, cmap=cmap, norm=norm,
                      linewidths=0, marker="o")
    outlines = []
    out = directory / "preview"
    out.mkdir(exist_ok=True)
    for old in out.glob("frame_*.png"):               # an earlier preview's frames
        old.unlink()
    writer = animation.FFMpegWriter(fps=fps) if movie == "mp4" else None
    movie_path = out / f"preview.{movie}"
    gif_frames, written = [], []
    if writer is not None:
        writer.setup(fig, str(movie_path), dpi=DPI)
    for k, (t, name) in enumerate(chosen):
        frame = run.read(name)
        x, c = frame.points, _colour(frame, color)
        if slice_at is None:
            order = np.argsort(x[:, view])                # far to near: the nearer drawn last, on top
        else:
            order = np.flatnonzero(np.abs(x[:, view] - slice_at) <= run.radius)
        dots.set_offsets(x[order][:, list(plane)])
        dots.set_array(c[order])
        for artist in outlines:
            artist.remove()
        outlines = [ax.add_collection(LineCollection(segments, colors="k", linewidths=1.0))
                    for segments in _outlines(run.solid_meshes(t), view, slice_at, plane)]
        title.set_text(f"{run.name}: t = {t:.3f} s, {len(order)} particles, {where}")
        canvas.draw()
        image = Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB")
        path = out / f"frame_{k:05d}.png"
        image.save(path)
        written.append(path)
        if movie == "gif":
            gif_frames.append(image.quantize(colors=255, method=Image.Quantize.FASTOCTREE))
        elif writer is not None:
            writer.grab_frame()
    if writer is not None:
        writer.finish()
        written.append(movie_path)
    if gif_frames:
        gif_frames[0].save(movie_path, save_all=True, append_images=gif_frames[1:], duration=1000.0 / fps, loop=0)
        written.append(movie_path)
    log(f"preview: {len(chosen)} frames ({color}, {where}) -> {out}"
        + (f", {movie_path.name}" if movie != "none" else ""))
    return written
