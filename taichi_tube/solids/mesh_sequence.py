"""A mesh given frame by frame (``deformation: {sequence: ...}``): frames of one topology, linear
interpolation in time, velocity from consecutive frames.

Frame k stands at t_k = k / fps. Between two frames x(t) = (1 - u) X_k + u X_{k+1}, u = fps (t - t_k),
so its velocity (X_{k+1} - X_k) fps is exact. ``loop``: after the last frame the mesh runs back to
the first over one more frame interval (period N / fps); otherwise the last frame is held (velocity
0), and before t = 0 the first.
"""
import glob
import re
from pathlib import Path

import numpy as np

from taichi_tube.io.meshes import MESH_SUFFIXES, MeshError, load_mesh


def _natural(path: Path):
    """Sort key with digit runs as numbers: frame_2 before frame_10."""
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name)]


def frame_files(pattern: str) -> list[Path]:
    """The frames of a folder (its mesh files) or a glob, in natural name order."""
    where = Path(pattern)
    found = [Path(p) for p in (glob.glob(str(where / "*")) if where.is_dir() else glob.glob(pattern))]
    files = sorted((p for p in found if p.is_file() and p.suffix.lower() in MESH_SUFFIXES), key=_natural)
    if len(files) < 2:
        raise MeshError(f"{pattern}: {len(files)} mesh file(s) ({', '.join(MESH_SUFFIXES)}) found, a sequence "
                        f"needs at least 2 frames; give a folder of frames or a glob such as frames/*.obj")
    return files


def load_frames(files, scale=1.0, rotation_deg=None, translation=None, repair=False):
    """(frames (N, V, 3) placed, faces (F, 3)) of mesh files that share one topology; MeshError naming
    the first file that does not."""
    first, faces = load_mesh(files[0], scale, rotation_deg, translation, repair=repair)
    frames = [first]
    for path in files[1:]:
        vertices, f = load_mesh(path, scale, rotation_deg, translation, repair=repair)
        if len(vertices) != len(first):
            what = f"has {len(vertices)} vertices, the first frame {files[0].name} {len(first)}"
        elif not np.array_equal(f, faces):
            what = f"has other faces (connectivity) than the first frame {files[0].name}"
        else:
            what = None
        if what is not None:
            raise MeshError(f"{path}: frame {path.name} {what}; every frame must have the same vertices in the "
                            f"same order and the same faces: export the sequence from one mesh deformed in time "
                            f"(no remeshing per frame; STL keeps no vertex order, use OBJ or PLY)")
        frames.append(vertices)
    return np.stack(frames), faces


class MeshSequence:
    """Vertices and velocities at time t of frames (N, V, 3) at ``fps``."""
    static = False

    def __init__(self, frames, fps: float, loop: bool):
        self.frames = np.asarray(frames, dtype=np.float64)
        self.fps, self.loop = float(fps), bool(loop)
        self.count = len(self.frames)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x (V, 3), v (V, 3)) in the body frame at time t."""
        position = t * self.fps
        if self.loop:
            position %= self.count
        elif position >= self.count - 1:
            return self.frames[-1].copy(), np.zeros_like(self.frames[-1])
        position = max(position, 0.0)
        k = min(int(position), self.count - 1)
        a, b = self.frames[k], self.frames[(k + 1) % self.count]
        u = position - k
        return (1.0 - u) * a + u * b, (b - a) * self.fps

    def describe(self) -> str:
        return f"sequence of {self.count} frames at {self.fps:g} fps, {'looped' if self.loop else 'last held'}"

    def box(self, end_time: float) -> tuple[np.ndarray, np.ndarray]:
        """The box holding every frame: linear interpolation stays in it (exact, for any run length)."""
        return self.frames.min(axis=(0, 1)), self.frames.max(axis=(0, 1))
