"""A mesh solid's procedural deformation (a list of deformers, solids/deformers.py) as vertices and
vertex velocities at time t in its body frame, and the box the mesh occupies over a run.

The deformers apply in order to the placed rest mesh: each gets the previous one's positions and
velocities. ``center`` defaults to the centre of the rest mesh's bounding box; waves move along the
rest mesh's vertex normals (area-weighted face normals).

The box over [0, end_time] (to size the mesh's SDF grid, solids/mesh_set.py) is the union of the
vertices at N + 1 evenly spaced times, padded by the largest distance any vertex moves between two
consecutive samples. N resolves the fastest time scale T of the laws (a sine's period, a ramp's
duration, a wave's period) with SAMPLES_PER_TIME_SCALE samples, so over one sample interval a
vertex's speed changes by at most ~2 pi / 32 (20 %): off the samples it is within half an
interval's travel of one, about half the pad. N is clipped to [MIN_SAMPLES, MAX_SAMPLES] (at the
cap a 10 s run still gets 13 samples per period at 30 Hz).
"""
import inspect
import math
from functools import partial

import numpy as np

from taichi_tube.solids.deformers import BY_TYPE

SAMPLES_PER_TIME_SCALE = 32
MIN_SAMPLES, MAX_SAMPLES = 64, 4096


class DeformationError(ValueError):
    """Deformer parameters that break the mesh; ``problems``: (key path under the solid, message)."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("; ".join(f"{k}: {m}" for k, m in self.problems))


def vertex_normals(vertices, faces) -> np.ndarray:
    """Unit vertex normals, the sum of the adjacent faces' area-weighted normals."""
    tri = vertices[faces]
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])     # twice the area
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normal)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _bend_problem(config, x, center):
    """Why a bend of the input positions x cannot be circular (None if it can): a point at distance w
    toward the bend's centre of curvature crosses it when kappa w >= 1, and an arc turning by more
    than pi laps the mesh onto itself."""
    e = np.asarray(config.axis, dtype=np.float64) / np.linalg.norm(config.axis)
    d = np.asarray(config.direction, dtype=np.float64)
    d = d - (d @ e) * e
    d /= np.linalg.norm(d)
    r = x - center
    u, w = r @ e, r @ d
    kappas = [config.amplitude * f for f in config.law.value_range()]
    folds = max(float(np.max(k * w)) for k in kappas)
    turn = max(abs(k) for k in kappas) * float(np.max(np.abs(u)))
    if folds >= 1.0:
        return (f"a curvature of {max(kappas, key=abs):g} 1/m folds the mesh through the bend's centre of curvature "
                f"(the mesh reaches {float(np.max(np.abs(w))):.4g} m across the axis: need |curvature| times that "
                f"< 1); lower the amplitude")
    if turn > math.pi:
        return (f"the bend turns the mesh by {turn:.3g} rad > pi (half-length {float(np.max(np.abs(u))):.4g} m "
                f"along the axis), so it laps onto itself; lower the amplitude")
    return None


class ProceduralDeformation:
    """The deformers ``configs`` (config/deformation.py) of the placed rest mesh (vertices, faces)."""

    def __init__(self, configs, rest_vertices, faces):
        self.configs = list(configs)
        self.rest = np.asarray(rest_vertices, dtype=np.float64)
        self.static = all(c.static for c in self.configs)
        box_center = 0.5 * (self.rest.min(axis=0) + self.rest.max(axis=0))
        self.centers = [box_center if c.center is None else np.asarray(c.center, dtype=np.float64)
                        for c in self.configs]
        normals = vertex_normals(self.rest, faces) if any(c.type == "wave" for c in self.configs) else None
        self._steps = []
        for c, center in zip(self.configs, self.centers):
            fn = BY_TYPE[c.type]
            given = {"center": center, "normals": normals}
            params = {name: given[name] if name in given else getattr(c, name)
                      for name, p in inspect.signature(fn).parameters.items() if p.kind is p.KEYWORD_ONLY}
            self._steps.append(partial(fn, **params))
        self._boxes = {}
        problems = [(f"deformation[{i}].amplitude", message) for i, message in self._bend_problems()]
        if problems:
            raise DeformationError(problems)

    def at(self, t: float, count=None) -> tuple[np.ndarray, np.ndarray]:
        """(x (V, 3), v (V, 3)) after the first ``count`` deformers (all by default) at time t."""
        x, v = self.rest.copy(), np.zeros_like(self.rest)
        for step in self._steps[:count]:
            x, v = step(x, v, t)
        return x, v

    def describe(self) -> str:
        return "procedural: " + ", ".join(c.type for c in self.configs)

    def _bend_problems(self):
        """(index, message) of the bends that fold or lap the mesh, checked on their input at t = 0."""
        out = []
        for i, (c, center) in enumerate(zip(self.configs, self.centers)):
            if c.type == "bend":
                problem = _bend_problem(c, self.at(0.0, i)[0], center)
                if problem is not None:
                    out.append((i, problem))
        return out

    def sample_count(self, end_time: float) -> int:
        scale = min(c.time_scale() for c in self.configs)
        wanted = SAMPLES_PER_TIME_SCALE * end_time / scale if math.isfinite(scale) else 0
        return int(min(max(math.ceil(wanted), MIN_SAMPLES), MAX_SAMPLES))

    def box(self, end_time: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) holding the mesh over [0, end_time] (module docstring)."""
        if end_time not in self._boxes:
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
            previous, travel = None, 0.0
            for t in np.linspace(0.0, end_time, self.sample_count(end_time) + 1):
                x = self.at(float(t))[0]
                lo, hi = np.minimum(lo, x.min(axis=0)), np.maximum(hi, x.max(axis=0))
                if previous is not None:
                    travel = max(travel, float(np.max(np.linalg.norm(x - previous, axis=1))))
                previous = x
            self._boxes[end_time] = (lo - travel, hi + travel)
        return self._boxes[end_time]

