"""The geometry phase of a step: every deforming mesh solid (config ``deformation`` that changes in
time) gets its body-frame vertices and vertex velocities at the step's time, uploaded, and its grid
refreshed (SDF, curvature, grid values: solids/mesh_set.py MeshSet.refresh), then the boundary method's
own data for it (``on_refresh``: a density map's band nodes). Meshes that do not
deform are never touched here; a scene without deforming meshes has no such phase.

It runs after the rigid poses are set for the same time (the step's start), so the surface
velocity a query returns, v + w x (p - c) + R v_deformation (solids/solid_set.py), and the largest
vertex speed in the world frame (:attr:`max_surface_speed`, for the step size) are both at that time.
"""
import time

import numpy as np


class DeformingMeshes:
    """The deforming mesh solids of ``solids`` (a SolidSet), each with its refresh count and times."""

    def __init__(self, solids, on_refresh=None):
        self.solids = [o for o, c in enumerate(solids.configs) if c.deforms]
        self.on_refresh = on_refresh            # (o) after solid o's refresh: the boundary's own data (a density map)
        self.names = [solids.names[o] for o in self.solids]
        self.models = [solids.configs[o].deformation_model() for o in self.solids]
        self.mesh = [solids.mesh_of[o] for o in self.solids]
        self.meshes = solids.meshes
        self.refreshes = [0] * len(self.solids)
        self.refresh_seconds = [0.0] * len(self.solids)       # MeshSet.refresh
        self.refresh_parts = [{} for _ in self.solids]        # its "sdf", "curvature", "values" seconds
        self.deform_seconds = [0.0] * len(self.solids)        # vertices, velocities, upload
        self.max_surface_speed = 0.0

    def __len__(self):
        return len(self.solids)

    def advance(self, solids, t: float) -> None:
        """Vertices and velocities of every deforming mesh at time t, uploaded and refreshed."""
        meshes = self.meshes
        speed = 0.0
        for k, (o, m, model) in enumerate(zip(self.solids, self.mesh, self.models)):
            start = time.perf_counter()
            x, v = model.at(t)
            meshes.set_vertices(m, x, check_volume=False)          # refresh checks it on the device
            meshes.set_vertex_velocities(m, v)
            speed = max(speed, self._largest_speed(solids, o, x, v))
            middle = time.perf_counter()
            try:
                meshes.refresh(m, check=True, timings=self.refresh_parts[k])
            except ValueError as e:
                raise ValueError(f"deforming mesh {meshes.names[m]!r} at t = {t:.6g} s: {e}") from None
            self._check_inside_grid(meshes, m, t)
            if self.on_refresh is not None:
                clock = time.perf_counter()
                self.on_refresh(o)
                parts = self.refresh_parts[k]
                parts["boundary_map"] = parts.get("boundary_map", 0.0) + time.perf_counter() - clock
            self.deform_seconds[k] += middle - start
            self.refresh_seconds[k] += time.perf_counter() - middle
            self.refreshes[k] += 1
        self.max_surface_speed = speed

    @staticmethod
    def _largest_speed(solids, o, x, v) -> float:
        """max |R v_b + w x (p - c) + c_dot| over the vertices (body-frame x, v), taken in the body frame,
        |v_b + R^T w x x_b + R^T c_dot| (R is a rotation), so no (V, 3) array is rotated."""
        R, _ = solids.pose(o)
        linear, angular = (R.T @ np.asarray(u, dtype=np.float64) for u in solids.velocity(o))
        u = v + linear
        if np.any(angular):
            u = u + np.cross(angular, x)
        return float(np.sqrt(np.max(np.einsum("ij,ij->i", u, u))))

    def _check_inside_grid(self, meshes, m, t):
        """The mesh must keep its band inside the grid sized for [0, end_time] (SolidSet); its box as the
        refresh measured it."""
        g = meshes.sdf.grids[m]
        lo, hi = meshes.sdf.measured_box(m)
        if np.any(lo <= g.lower + g.band) or np.any(hi >= g.upper - g.band):
            raise ValueError(f"deforming mesh {meshes.names[m]!r} at t = {t:.6g} s leaves the grid sized for it over "
                             f"[0, simulation.end_time]; run no longer than simulation.end_time, or raise it")

    def summary(self) -> dict:
        """Per deforming solid: what deforms it, refreshes run (and how many only in the narrow band)
        and their seconds, for the manifest."""
        return {name: {"deformation": self.models[k].describe(), "refreshes": self.refreshes[k],
                       "narrow_refreshes": self.meshes.narrow_refreshes[self.mesh[k]],
                       "refresh_s": round(self.refresh_seconds[k], 6),
                       "refresh_parts_s": {part: round(t, 6) for part, t in self.refresh_parts[k].items()},
                       "vertices_s": round(self.deform_seconds[k], 6)}
                for k, name in enumerate(self.names)}

    def log_lines(self) -> list[str]:
        lines = []
        for k, name in enumerate(self.names):
            parts = ", ".join(f"{part} {t:.3g} s" for part, t in self.refresh_parts[k].items())
            lines.append(f"deforming mesh {name!r} ({self.models[k].describe()}): {self.refreshes[k]} refreshes "
                         f"({self.meshes.narrow_refreshes[self.mesh[k]]} in the narrow band) in "
                         f"{self.refresh_seconds[k]:.3g} s ({parts}), vertices and velocities "
                         f"{self.deform_seconds[k]:.3g} s")
        return lines
