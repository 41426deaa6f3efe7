"""A triangle-mesh solid behind the boundary interface: a narrow-band SDF grid (geometry/mesh_sdf.py)
and per-vertex curvature (geometry/curvature.py) built in Taichi from one vertex field, so a new
frame's vertices refresh both with the same kernels (:meth:`MeshSolid.refresh`).

Per query point (in the solid's body frame) it returns what the analytic shapes return,
(phi, normal, closest, H, K, sharp), with phi > 0 on the fluid side:
- the closest point on the mesh (exact point-triangle distance from the grid's candidates),
- the normal and H, K interpolated at the closest point from the vertex values (barycentric),
- with ``smooth_distance`` the distance to the smooth surface the mesh approximates rather than
  to its flat faces. A triangle with vertex normals n_i approximates a surface that rises above
  it by delta = 1/2 sum_{i<j} b_i b_j (n_i - n_j).(v_i - v_j) at barycentrics b (edge ij seen as
  a circular arc of normal curvature (n_i - n_j).(v_i - v_j) / |v_i - v_j|^2; delta is exact to
  second order on a sphere: l^2 / (8 R) at an edge midpoint). So d = (x - closest).n_s - delta.
  On an icosphere of subdivision 5 this cuts the distance error from 2.8e-4 R (the sagitta of
  the facets) to 1.2e-5 R.
Points beyond the band get the grid's far value (+-(band + spacing)) so a particle that leaked
deep into the solid is still pushed out.

``boundary_values: grid`` (the paper's large-scene mode) also caches the Tube Map value and its
gradient at the grid nodes on each refresh, and particles read them by cubic Hermite interpolation
(values and gradients at the 8 cell corners): rho_B falls by about 1 over h/2, too steep for
trilinear (errs by ~0.2 on cells of h/2) or Catmull-Rom (~6e-2) interpolation of values alone.
"""
import hashlib
import pathlib

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.geometry.curvature import MeshCurvature
from taichi_tube.geometry.mesh_sdf import BAND, MeshSDFGrid

CACHE_VERSION = 1


@ti.func
def _product(phi, skip_a: ti.template(), skip_b: ti.template()):
    """The product of phi over the axes other than skip_a and skip_b."""
    out = 1.0 + 0.0 * phi[0]
    for e in ti.static(range(3)):
        if ti.static(e != skip_a and e != skip_b):
            out *= phi[e]
    return out


@ti.func
def _hermite(t, corner: ti.template()):
    """Cubic Hermite bases for the cell corner `corner` (0/1 per axis) at fractions t:
    (phi, dphi/dt, psi, dpsi/dt) per axis, phi weighting the corner value, psi its slope."""
    phi = t * 0.0
    dphi = t * 0.0
    psi = t * 0.0
    dpsi = t * 0.0
    for d in ti.static(range(3)):
        u = t[d]
        if ti.static(corner[d] == 0):
            phi[d] = 2.0 * u * u * u - 3.0 * u * u + 1.0
            dphi[d] = 6.0 * u * u - 6.0 * u
            psi[d] = u * u * u - 2.0 * u * u + u
            dpsi[d] = 3.0 * u * u - 4.0 * u + 1.0
        else:
            phi[d] = -2.0 * u * u * u + 3.0 * u * u
            dphi[d] = -6.0 * u * u + 6.0 * u
            psi[d] = u * u * u - u * u
            dpsi[d] = 3.0 * u * u - 2.0 * u
    return phi, dphi, psi, dpsi


def default_cache_dir() -> pathlib.Path:
    return pathlib.Path.home() / ".cache" / "taichi_tube" / "mesh_grids"


@ti.data_oriented
class MeshSolid:
    """A mesh solid: SDF grid + curvature + (optionally) Tube Map values at the grid nodes."""

    def __init__(self, vertices, faces, support_radius, spacing=None, margin=None, container=False,
                 smooth_distance=True, boundary_values="per_particle", evaluate=None):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        h = float(support_radius)
        self.h = h
        self.spacing = 0.5 * h if spacing is None else float(spacing)
        margin = self.spacing if margin is None else float(margin)
        # Queries reach h (+ the margin) from the surface; closest_feature needs band >= q + spacing.
        self.band = h + margin + self.spacing
        self.container = bool(container)
        self.sign = -1.0 if self.container else 1.0
        self.smooth_distance = bool(smooth_distance)
        self.smooth = ti.field(ti.i32, ())          # a run-time switch: tools compare both on one grid
        self.smooth[None] = int(self.smooth_distance)
        self.grid_values = boundary_values == "grid"
        if boundary_values not in ("per_particle", "grid"):
            raise ValueError(f"boundary_values: {boundary_values!r} is not per_particle or grid")
        if self.grid_values and evaluate is None:
            raise ValueError("evaluate: boundary_values 'grid' needs the Tube Maps function to cache values")
        self.evaluate = evaluate
        self.reach = h * 1.2          # rho_B = 0 beyond h (1 + 1/factor); factor 5 is checked by the boundary
        pad = self.band + 2.0 * self.spacing
        self.sdf = MeshSDFGrid(len(vertices), faces, vertices.min(axis=0) - pad, vertices.max(axis=0) + pad,
                               self.spacing, self.band)
        self.curvature = MeshCurvature(faces, len(vertices), container=self.container, vertices=self.sdf.vertices)
        self.faces_np, self.vertices_np = faces, vertices
        real = runtime.real()
        if self.grid_values:
            self.node_rho = ti.field(real, self.sdf.shape)
            self.node_grad = ti.Vector.field(3, real, self.sdf.shape)
        self.sdf.set_vertices(vertices)
        self.refreshes = 0

    # ------------------------------------------------------------------ per frame
    def set_vertices(self, vertices) -> None:
        """New vertex positions (body frame), e.g. the next frame of a deforming mesh."""
        self.sdf.set_vertices(vertices)

    def refresh(self, check: bool = True) -> None:
        """Rebuild the SDF grid and the curvature (and the node values) from the current vertices."""
        self.sdf.build(check=check)
        self.curvature.compute()
        if self.grid_values:
            self._fill_node_values()
        self.refreshes += 1

    # ------------------------------------------------------------------ disk cache (static meshes)
    def cache_key(self, extra="") -> str:
        digest = hashlib.sha256()
        for array in (self.vertices_np, self.faces_np):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(repr((CACHE_VERSION, self.h, self.spacing, self.band, self.container, self.smooth_distance,
                            self.grid_values, runtime.precision(), extra)).encode())
        return digest.hexdigest()[:24]

    def _cached_fields(self):
        fields = {"phi": self.sdf.phi, "state": self.sdf.state, "tri": self.sdf.tri, "closest": self.sdf.closest,
                  "bary": self.sdf.bary, "normal": self.sdf.normal, "face_normal": self.sdf.face_normal,
                  "vertex_normal": self.sdf.vertex_normal, "edge_normal": self.sdf.edge_normal,
                  "H": self.curvature.H, "K": self.curvature.K, "curv_normal": self.curvature.normal}
        if self.grid_values:
            fields.update(node_rho=self.node_rho, node_grad=self.node_grad)
        return fields

    def load_or_refresh(self, cache_dir=None, extra="") -> bool:
        """Refresh, or load a previous refresh of the same mesh, resolution and h from disk.
        Returns True when the grid came from the cache."""
        path = pathlib.Path(cache_dir or default_cache_dir()) / f"{self.cache_key(extra)}.npz"
        if path.is_file():
            try:
                with np.load(path) as data:
                    for name, field in self._cached_fields().items():
                        field.from_numpy(data[name])
                return True
            except (OSError, KeyError, ValueError):
                pass                                    # unreadable or stale: rebuild and overwrite
        self.refresh()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **{name: field.to_numpy() for name, field in self._cached_fields().items()})
        tmp.replace(path)
        return False

    # ------------------------------------------------------------------ queries (body frame)
    @ti.func
    def _smooth_offset(self, tri, bary):
        """delta: height of the smooth surface above the flat triangle at barycentrics bary."""
        f = self.sdf.faces[tri]
        delta = 0.0 * bary[0]
        for i, j in ti.static(((0, 1), (1, 2), (0, 2))):
            vi, vj = self.sdf.vertices[f[i]], self.sdf.vertices[f[j]]
            ni, nj = self.curvature.normal[f[i]], self.curvature.normal[f[j]]
            delta += 0.5 * bary[i] * bary[j] * (ni - nj).dot(vi - vj)
        return delta

    @ti.func
    def query(self, x):
        """(phi, normal, closest, H, K, sharp) at body-frame point x, phi > 0 on the fluid side.

        Points whose interpolated distance is beyond the reach of rho_B (plus a cell diagonal)
        get the interpolated value and skip the exact closest-triangle search."""
        phi, normal, in_band = self.sdf.sample(x)
        closest = x
        tri = -1
        bary = 0.0 * x
        if ti.abs(phi) <= self.reach + 2.0 * self.spacing:
            phi, normal, closest, tri, bary = self.sdf.closest_feature(x)
        H = 0.0 * phi
        K = 0.0 * phi
        phi = self.sign * phi
        normal = self.sign * normal
        if tri >= 0:
            H, K, smooth_normal = self.curvature.interpolate(tri, bary)
            if self.smooth[None]:
                # the curvature normal already points into the fluid; so does delta's sign
                phi = (x - closest).dot(smooth_normal) - self._smooth_offset(tri, bary)
                normal = smooth_normal
        return phi, normal, closest, H, K, 0

    @ti.kernel
    def _fill_node_values(self):
        for I in ti.grouped(self.node_rho):
            self.node_rho[I] = 0.0
            self.node_grad[I] = ti.Vector([0.0, 0.0, 0.0])
            if self.sdf.state[I] == BAND:
                x = self.sdf._node(I)
                phi, normal, closest, H, K, sharp = self.query(x)
                if phi < self.reach:
                    value, slope = self.evaluate(phi, H, K, self.h)
                    self.node_rho[I] = value
                    self.node_grad[I] = slope * normal

    @ti.func
    def cached_value(self, x):
        """(rho_B, grad rho_B) from the node values and gradients by tensor cubic Hermite
        interpolation over the cell's 8 corners (cross derivatives taken as zero); the gradient is
        the derivative of that interpolant, so force and density agree."""
        base, frac, inside = self.sdf._cell(x)
        rho = 0.0 * x[0]
        grad = x * 0.0
        if inside:
            for o in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                node = base + o
                value, slope = self.node_rho[node], self.node_grad[node] * self.spacing   # slope per cell
                phi, dphi, psi, dpsi = _hermite(frac, o)
                rho += value * phi[0] * phi[1] * phi[2]
                for g in ti.static(range(3)):
                    grad[g] += value * dphi[g] * _product(phi, g, g)
                for d in ti.static(range(3)):
                    rho += slope[d] * psi[d] * _product(phi, d, d)
                    for g in ti.static(range(3)):
                        if ti.static(g == d):
                            grad[g] += slope[d] * dpsi[d] * _product(phi, d, d)
                        else:
                            grad[g] += slope[d] * psi[d] * dphi[g] * _product(phi, d, g)
            grad /= self.spacing
        return rho, grad
