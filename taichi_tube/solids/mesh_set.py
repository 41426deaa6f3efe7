"""All triangle-mesh solids of a scene behind one query: narrow-band SDF grids (geometry/mesh_sdf.py) and
per-vertex curvature (geometry/curvature.py) over one concatenated layout (geometry/mesh_layout.py), so
one compiled build and one compiled query serve any number of meshes, and a refresh of mesh m (new
vertices) rebuilds mesh m alone with the same kernels, after its first build only in its narrow band
(where the surface was or now is; :meth:`MeshSet.refresh`, geometry/mesh_sdf.py).

Per query point (mesh m, in the solid's body frame) it returns what the analytic shapes return,
(phi, normal, closest, H, K, sharp), with phi > 0 on the fluid side, plus the closest triangle (global
id) and its barycentrics:
- the closest point on the mesh (exact point-triangle distance from the grid's candidates),
- the normal and H, K interpolated at the closest point from the vertex values (barycentric),
- with ``smooth_distance`` the distance to the smooth surface the mesh approximates rather than
  to its flat faces. A triangle with vertex normals n_i approximates a surface that rises above
  it by delta = 1/2 sum_{i<j} b_i b_j (n_i - n_j).(v_i - v_j) at barycentrics b (edge ij seen as
  a circular arc of normal curvature (n_i - n_j).(v_i - v_j) / |v_i - v_j|^2; delta is exact to
  second order on a sphere: l^2 / (8 R) at an edge midpoint). So d = (x - closest).n_s - delta.
  On an icosphere of subdivision 5 this cuts the distance error from 2.8e-4 R (the sagitta of
  the facets) to 1.2e-5 R.
Sharp features (geometry/mesh_features.py: edges whose faces turn by more than ``sharp_angle_deg``,
vertices on them) have no curvature: a point whose closest point lies on a sharp edge or vertex gets
``sharp = 1`` and the exact distance to the flat mesh, and so does, with ``sharp = 0``, every point whose
closest triangle touches a sharp vertex (the flat face: its distance, the mesh SDF's gradient, H = K = 0;
no smooth-distance correction, which would bend a box's faces by its corners' averaged normals).
Points beyond the band get the grid's far value (+-(band + spacing)) so a particle that leaked
deep into the solid is still pushed out.  rho_B vanishes beyond ``reach = h (1 + 1/factor)`` (the
kernel ball then misses the wall's gamma ramp, which reaches h / factor into the fluid); the band
covers reach + margin + spacing, so the exact search finds the closest triangle wherever rho_B != 0
(margin: one spacing for grid values, whose Hermite cells reach sqrt(3) spacings beyond, else none).

``boundary_values: grid`` (the paper's large-scene mode) also caches the Tube Map value and its
gradient at the grid nodes on each refresh (a narrow one: at the band nodes and those that left the
band; far nodes keep theirs, which depend on their own +-far alone), and particles read them by cubic
Hermite interpolation (values and gradients at the 8 cell corners): rho_B falls by about 1 over h/2,
too steep for trilinear (errs by ~0.2 on cells of h/2) or Catmull-Rom (~6e-2) interpolation of values
alone.
Such a particle needs no exact closest-triangle search: :meth:`MeshSet.sample` gives its phi and
normal from the grid (trilinear), :meth:`MeshSet.cached_value` its rho_B and gradient.

Static grids can be kept on disk per mesh (:meth:`MeshSet.load_or_refresh`): the geometry (SDF nodes,
pseudo-normals, curvature) keyed by the mesh, its grid and the precision; grid values are recomputed
from it on load (milliseconds), so they always match the boundary's Tube Maps function.
"""
import contextlib
import hashlib
import os
import pathlib
import time
from dataclasses import dataclass

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.geometry import hermite
from taichi_tube.geometry.curvature import MeshCurvature
from taichi_tube.geometry.mesh_features import DEFAULT_SHARP_ANGLE_DEG, sharp_features
from taichi_tube.geometry.mesh_layout import MeshLayout, write_rows
from taichi_tube.geometry.mesh_sdf import BAND, FEATURE_EDGE, FEATURE_VERTEX, MeshSDF

CACHE_VERSION = 3
BOUNDARY_VALUES = ("per_particle", "grid")


def default_margin(boundary_values: str, spacing: float) -> float:
    """The band's margin beyond the reach of rho_B when the spec gives none.  Grid values (Hermite cells)
    need one spacing: a point within the reach has cell corners up to reach + sqrt(3) spacing away, and
    they must be band nodes.  Per-particle values need none: the exact search of a point within the reach
    starts from a corner of its cell that is in the band when band >= reach + spacing sqrt(3) / 2, and the
    band is reach + margin + spacing.  A narrower band is a cheaper refresh (fewer nodes per triangle)."""
    return float(spacing) if boundary_values == "grid" else 0.0


@dataclass
class MeshSpec:
    """One mesh solid: body-frame ``vertices`` (V, 3) and ``faces`` (F, 3) (closed, outward-wound);
    grid ``spacing`` (None: 0.5 h) and ``margin`` beyond the reach of rho_B (None: :func:`default_margin`);
    ``container``: fluid inside; ``smooth_distance``: distance to the smooth surface the mesh
    approximates; ``boundary_values``: per_particle or grid; ``cache``: keep the static grid on disk;
    ``sharp_angle_deg``: edges whose faces turn by more are sharp (found once, at these vertices);
    ``box``: (lo, hi) the body-frame box a deforming mesh will occupy (None: its vertices' box), which
    the grid covers with the band."""
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    spacing: float | None = None
    margin: float | None = None
    container: bool = False
    smooth_distance: bool = True
    boundary_values: str = "per_particle"
    cache: bool = True
    sharp_angle_deg: float = DEFAULT_SHARP_ANGLE_DEG
    box: tuple | None = None


def _lap(timings, part, start):
    """With a ``timings`` dict: synchronise, add the seconds since ``start`` to ``timings[part]`` (none for
    part None) and return the time now; without: nothing."""
    if timings is None:
        return start
    ti.sync()
    now = time.perf_counter()
    if part is not None:
        timings[part] = timings.get(part, 0.0) + now - start
    return now


def default_cache_dir() -> pathlib.Path:
    return pathlib.Path.home() / ".cache" / "taichi_tube" / "mesh_grids"


@ti.data_oriented
class MeshSet:
    """The mesh solids ``specs`` (list of :class:`MeshSpec`) in shared fields; mesh m is ``specs[m]``.

    ``support_radius`` h and ``factor`` (gamma(s) = 1 - factor s / h) give ``reach = h (1 + 1/factor)``;
    ``evaluate`` is the Tube Maps function (boundary/tube.py: tube_func), needed by meshes with
    ``boundary_values: grid``.  Every mesh is built by the caller: :meth:`refresh` or
    :meth:`load_or_refresh` (m), or :meth:`prepare` for all.
    """

    def __init__(self, specs, support_radius, factor=5.0, evaluate=None):
        self.specs = list(specs)
        if not self.specs:
            raise ValueError("specs: expected at least one MeshSpec")
        h, factor = float(support_radius), float(factor)
        if not (h > 0 and factor > 0):
            raise ValueError(f"support_radius, factor: must be positive (got {support_radius!r}, {factor!r})")
        for s in self.specs:
            if s.boundary_values not in BOUNDARY_VALUES:
                raise ValueError(f"mesh '{s.name}': boundary_values {s.boundary_values!r} is not per_particle or grid")
        self.h, self.factor = h, factor
        self.reach = h * (1.0 + 1.0 / factor)
        self.num_meshes = len(self.specs)
        self.names = [s.name for s in self.specs]
        self.grid_values = [s.boundary_values == "grid" for s in self.specs]
        if self.has_grid_values and evaluate is None:
            raise ValueError(f"evaluate: boundary_values 'grid' (mesh '{self.names[self.grid_values.index(True)]}') "
                             f"needs the Tube Maps function to cache values")
        self.evaluate = evaluate
        self.spacings = [0.5 * h if s.spacing is None else float(s.spacing) for s in self.specs]
        margins = [default_margin(s.boundary_values, sp) if s.margin is None else float(s.margin)
                   for s, sp in zip(self.specs, self.spacings)]
        # closest_feature finds the closest triangle within band - spacing sqrt(3)/2 > reach + margin
        self.bands = [self.reach + mg + sp for mg, sp in zip(margins, self.spacings)]
        self._vertices_np = [np.asarray(s.vertices, dtype=np.float64) for s in self.specs]
        grids = []
        for v, s, sp, band in zip(self._vertices_np, self.specs, self.spacings, self.bands):
            pad = band + 2.0 * sp
            lo, hi = v.min(axis=0), v.max(axis=0)
            if s.box is not None:
                lo, hi = np.minimum(lo, s.box[0]), np.maximum(hi, s.box[1])
            grids.append((lo - pad, hi + pad, sp, band))
        try:
            self.layout = MeshLayout([(len(v), s.faces) for v, s in zip(self._vertices_np, self.specs)])
            self.sdf = MeshSDF(self.layout, grids)
            self.curvature = MeshCurvature(self.layout, containers=[s.container for s in self.specs],
                                           outward_normals=self.sdf.vertex_normal)   # its pseudo-normals
            features = [sharp_features(v, s.faces, s.sharp_angle_deg) for v, s in zip(self._vertices_np, self.specs)]
        except ValueError as e:
            raise ValueError(f"{e} (meshes: {', '.join(f'{m} = {n!r}' for m, n in enumerate(self.names))})") from None
        self.sharp_edges = [int(f.edge_sharp.sum()) for f in features]

        real = runtime.real()
        m_count = self.num_meshes
        self.sign = ti.field(real, m_count)                  # -1 for containers: fluid inside the mesh
        self.smooth = ti.field(ti.i32, m_count)              # a run-time switch: tools compare both on one grid
        self.has_values = ti.field(ti.i32, m_count)
        self.value_offset = ti.field(ti.i32, m_count + 1)    # rows of node_rho / node_grad per mesh
        self.sign.from_numpy(np.array([-1.0 if s.container else 1.0 for s in self.specs], dtype=runtime.np_real()))
        self.smooth.from_numpy(np.array([int(s.smooth_distance) for s in self.specs], dtype=np.int32))
        self.has_values.from_numpy(np.array(self.grid_values, dtype=np.int32))
        counts = [g.num_nodes if gv else 0 for g, gv in zip(self.sdf.grids, self.grid_values)]
        self.value_begin = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.value_offset.from_numpy(self.value_begin.astype(np.int32))
        self.node_rho = ti.field(real, max(int(self.value_begin[-1]), 1))
        self.node_grad = ti.Vector.field(3, real, max(int(self.value_begin[-1]), 1))
        self.vertex_velocity = ti.Vector.field(3, real, self.layout.num_vertices)   # body frame
        self.vertex_force = ti.Vector.field(3, real, self.layout.num_vertices)      # world frame, by the Coupler
        self.edge_sharp = ti.field(ti.i32, self.sdf.edge_faces.shape[0])     # per global edge (mesh_topology's)
        self.vertex_sharp = ti.field(ti.i32, self.layout.num_vertices)       # on a sharp edge
        self.face_flat = ti.field(ti.i32, self.layout.num_faces)             # touches a sharp vertex
        for field, name in ((self.edge_sharp, "edge_sharp"), (self.vertex_sharp, "vertex_sharp"),
                            (self.face_flat, "face_touches_sharp")):
            field.from_numpy(np.concatenate([getattr(f, name) for f in features]).astype(np.int32))
        for m, v in enumerate(self._vertices_np):
            self.set_vertices(m, v)
        self.refreshes = [0] * m_count
        # Refit H and K at every refresh (False: at the first build only, for a boundary method that reads
        # no curvature, BoundaryMethod.uses_curvature; the normals, which queries use, are refreshed always)
        self.fit_curvature = True
        self.narrow_refreshes = [0] * m_count       # of them, in the narrow band (MeshSDF.refresh)
        self.log = [f"mesh '{n}': not built yet" for n in self.names]

    @property
    def has_grid_values(self) -> bool:
        return any(self.grid_values)

    # ------------------------------------------------------------------ per frame (one mesh)
    def set_vertices(self, m: int, vertices, check_volume: bool = True) -> None:
        """New vertex positions of mesh m (body frame), e.g. the next frame of a deforming mesh; refresh(m) next
        (``check_volume``: see MeshLayout.set_vertices)."""
        self.layout.set_vertices(m, vertices, check_volume)
        self._vertices_np[m] = np.asarray(vertices, dtype=np.float64)

    def set_vertex_velocities(self, m: int, velocities) -> None:
        """Velocities (V, 3) of mesh m's vertices in its body frame (zero unless set)."""
        v = np.asarray(velocities, dtype=np.float64)
        n = self.layout.vertex_count(m)
        if v.shape != (n, 3) or not np.all(np.isfinite(v)):
            raise ValueError(f"velocities (mesh '{self.names[m]}'): expected {n} finite vectors of shape ({n}, 3), "
                             f"got shape {v.shape}")
        write_rows(self.vertex_velocity, int(self.layout.vertex_begin[m]), v.astype(runtime.np_real()))

    def write_vertices(self, m: int, write) -> None:
        """Mesh m's vertices and vertex velocities (body frame) written on the device by
        ``write(positions, velocities, start)`` into the shared fields from mesh m's first row (a soft
        body's embedded surface: softbody/xpbd.py SoftBodies.write_surface); refresh(m) next. The host
        copy is read back only when :meth:`vertices` asks (export)."""
        write(self.layout.vertices, self.vertex_velocity, int(self.layout.vertex_begin[m]))
        self._vertices_np[m] = None

    def vertices(self, m: int) -> np.ndarray:
        """Mesh m's vertex positions (V, 3) as last set (body frame; the host copy, read from the device
        once after a :meth:`write_vertices`)."""
        if self._vertices_np[m] is None:
            self._vertices_np[m] = self.layout.rows(self.layout.vertices, m).astype(np.float64)
        return self._vertices_np[m]

    def faces(self, m: int) -> np.ndarray:
        """Mesh m's faces (F, 3), its own vertex ids."""
        return self.layout.faces_np[m]

    def vertex_velocities(self, m: int) -> np.ndarray:
        """Mesh m's vertex velocities (V, 3), body frame (a device read: export, tests)."""
        return self.layout.rows(self.vertex_velocity, m)

    def vertex_forces(self, m: int) -> np.ndarray:
        """The fluid's force on each of mesh m's vertices (V, 3), world frame, as Coupler.spread_to_vertices
        last left it (a device read: export, tests)."""
        return self.layout.rows(self.vertex_force, m)

    def refresh(self, m: int, check: bool = True, timings: dict | None = None) -> None:
        """Bring mesh m's SDF grid, curvature (and node values) up to its current vertices: after a first
        build, only the narrow band where the surface was or now is, while that is exact (MeshSDF.refresh:
        no vertex moved by band - spacing or more since the last refresh), else everything.

        ``check``: see MeshSDF.refresh (False for a caller that sized the grid to hold every frame).
        ``timings``: when given, seconds are added to its "sdf", "curvature" and "values" entries, with a
        ti.sync() between the parts (only then)."""
        clock = _lap(timings, None, 0.0)
        narrow = self.sdf.refresh(m, check=check)
        clock = _lap(timings, "sdf", clock)
        self.curvature.compute(m, fit=self.fit_curvature or self.refreshes[m] == 0)
        clock = _lap(timings, "curvature", clock)
        if self.grid_values[m]:
            self._fill_node_values(m, narrow=narrow)
            _lap(timings, "values", clock)
        self.refreshes[m] += 1
        self.narrow_refreshes[m] += int(narrow)
        self._log(m, "refreshed in its narrow band" if narrow else "built")

    def prepare(self, cache_dir=None) -> None:
        """Build every mesh once: from the disk cache where its spec allows (``cache``), else refresh."""
        for m, spec in enumerate(self.specs):
            if spec.cache:
                self.load_or_refresh(m, cache_dir)
            else:
                self.refresh(m)

    def _log(self, m, how):
        g = self.sdf.grids[m]
        sharp = (f", {self.sharp_edges[m]} sharp edges (> {self.specs[m].sharp_angle_deg:g} deg: flat there)"
                 if self.sharp_edges[m] else "")
        self.log[m] = (f"mesh '{self.names[m]}': {self.layout.face_count(m)} triangles{sharp}, grid {g.shape} at "
                       f"spacing {g.spacing:.4g} m, {how}")

    # ------------------------------------------------------------------ disk cache (static meshes)
    def cache_key(self, m: int, extra="") -> str:
        digest = hashlib.sha256()
        for array in (self._vertices_np[m], self.layout.faces_np[m]):
            digest.update(np.ascontiguousarray(array).tobytes())
        spec = self.specs[m]
        digest.update(repr((CACHE_VERSION, self.spacings[m], self.bands[m], bool(spec.container),
                            runtime.precision(), extra)).encode())
        return digest.hexdigest()[:24]

    def _cached_rows(self, m: int):
        """name -> (field, first row, row count) of what a refresh of mesh m computes, queries read and
        the disk cache keeps."""
        sdf, curv, lay = self.sdf, self.curvature, self.layout
        g = sdf.grids[m]
        faces = (int(lay.face_begin[m]), lay.face_count(m))
        vertices = (int(lay.vertex_begin[m]), lay.vertex_count(m))
        edges = (int(sdf.edge_begin[m]), int(sdf.edge_begin[m + 1] - sdf.edge_begin[m]))
        rows = {name: (getattr(sdf, name), g.node_begin, g.num_nodes)
                for name in ("phi", "state", "tri", "closest", "bary", "normal")}
        rows.update(face_normal=(sdf.face_normal, *faces), vertex_normal=(sdf.vertex_normal, *vertices),
                    edge_normal=(sdf.edge_normal, *edges), H=(curv.H, *vertices), K=(curv.K, *vertices),
                    curv_normal=(curv.normal, *vertices))
        return rows

    def load_or_refresh(self, m: int, cache_dir=None, extra="") -> bool:
        """Load mesh m's grid from a previous refresh of the same mesh and grid on disk, or refresh and
        save it. Returns True when the grid came from the cache."""
        path = pathlib.Path(cache_dir or default_cache_dir()) / f"{self.cache_key(m, extra)}.npz"
        face_base = int(self.layout.face_begin[m])
        rows = self._cached_rows(m)
        if path.is_file():
            try:
                with np.load(path) as data:
                    arrays = {name: data[name] for name in rows}
                if all(len(arrays[name]) == count for name, (_, _, count) in rows.items()):
                    arrays["tri"] = np.where(arrays["tri"] >= 0, arrays["tri"] + face_base, -1).astype(np.int32)
                    for name, (field, first, _) in rows.items():
                        write_rows(field, first, arrays[name])
                    self.sdf.invalidate_band(m)
                    if self.grid_values[m]:
                        self._fill_node_values(m)
                    self._log(m, "loaded from the disk cache")
                    return True
            except (OSError, KeyError, ValueError):
                pass                                    # unreadable or stale: rebuild and overwrite
        self.refresh(m)
        arrays = {name: field.to_numpy()[first:first + count] for name, (field, first, count) in rows.items()}
        arrays["tri"] = np.where(arrays["tri"] >= 0, arrays["tri"] - face_base, -1)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")   # parallel runs: one each
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
            tmp.replace(path)
        except OSError as e:                            # an unwritable HOME: run on without the cache
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            self._log(m, f"built, not kept in the disk cache (cannot write {path.parent}: {e.strerror}; set "
                         f"cache: false on the solid to skip it)")
        return False

    # ------------------------------------------------------------------ queries (body frame of mesh m)
    @ti.func
    def _smooth_offset(self, tri, bary):
        """delta: height of the smooth surface above the flat triangle at barycentrics bary."""
        f = self.layout.faces[tri]
        delta = 0.0 * bary[0]
        for i, j in ti.static(((0, 1), (1, 2), (0, 2))):
            vi, vj = self.layout.vertices[f[i]], self.layout.vertices[f[j]]
            ni, nj = self.curvature.normal[f[i]], self.curvature.normal[f[j]]
            delta += 0.5 * bary[i] * bary[j] * (ni - nj).dot(vi - vj)
        return delta

    @ti.func
    def query(self, m, x):
        """(phi, normal, closest, H, K, sharp, tri, bary) of mesh m at body-frame point x, phi > 0 on
        the fluid side; tri is the global id of the closest point's triangle (-1 beyond the band);
        sharp = 1 where the closest point lies on a sharp edge or vertex.

        Points whose interpolated distance is beyond the reach of rho_B (plus two cells) get the
        interpolated value and skip the exact closest-triangle search.  Closest triangles touching a
        sharp vertex give the flat mesh's distance and gradient with H = K = 0 (module docstring)."""
        phi, normal, in_band = self.sdf.sample(m, x)
        closest = x
        tri, feature = -1, -1
        bary = 0.0 * x
        if ti.abs(phi) <= self.reach + 2.0 * self.sdf.grid_spacing[m]:
            phi, normal, closest, tri, bary, feature = self.sdf.closest_feature(m, x)
        return self._surface_of(m, x, phi, normal, closest, tri, bary, feature)

    @ti.func
    def _query_node(self, m, r):
        """:meth:`query` at band node r of mesh m, from the triangle the node's closest point lies on (its
        exact closest, found by the grid build): no search."""
        x = self.sdf.node_position(m, r)
        tri = self.sdf.tri[r]
        phi, normal, closest, bary, feature = self.sdf.triangle_distance(m, x, tri)
        return self._surface_of(m, x, phi, normal, closest, tri, bary, feature)

    @ti.func
    def _surface_of(self, m, x, phi, normal, closest, tri, bary, feature):
        """query's answer from mesh m's closest point of x (tri -1: none within the band): the fluid's side,
        sharp features, curvature and the smooth-distance correction."""
        H = 0.0 * phi
        K = 0.0 * phi
        sign = self.sign[m]
        phi = sign * phi
        normal = sign * normal
        sharp = 0
        if tri >= 0:
            sharp = self._on_sharp_feature(tri, feature)
            if sharp == 0 and self.face_flat[tri] == 0:
                H, K, smooth_normal = self.curvature.interpolate(tri, bary)
                if self.smooth[m]:
                    # the curvature normal already points into the fluid; so does delta's sign
                    phi = (x - closest).dot(smooth_normal) - self._smooth_offset(tri, bary)
                    normal = smooth_normal
        return phi, normal, closest, H, K, sharp, tri, bary

    @ti.func
    def _on_sharp_feature(self, tri, feature):
        """1 if the closest feature (of closest_feature) of triangle tri is a sharp edge or vertex."""
        sharp = 0
        if feature >= FEATURE_EDGE:
            sharp = self.edge_sharp[self.sdf.face_edges[tri][feature - FEATURE_EDGE]]
        elif feature >= FEATURE_VERTEX:
            sharp = self.vertex_sharp[self.layout.faces[tri][feature - FEATURE_VERTEX]]
        return sharp

    @ti.func
    def surface_velocity(self, tri, bary):
        """Body-frame velocity of the surface point with barycentrics bary in (global) triangle tri:
        the vertex velocities interpolated; zero for tri < 0."""
        v = 0.0 * bary
        if tri >= 0:
            f = self.layout.faces[tri]
            for k in ti.static(range(3)):
                v += bary[k] * self.vertex_velocity[f[k]]
        return v

    @ti.func
    def sample(self, m, x):
        """(phi, normal) of mesh m at body-frame x by trilinear interpolation of its grid (no search;
        the flat mesh's distance, O(spacing^2) accurate), phi > 0 on the fluid side."""
        phi, normal, _ = self.sdf.sample(m, x)
        sign = self.sign[m]
        return sign * phi, sign * normal

    @ti.func
    def nearest_node_feature(self, m, x):
        """(tri, bary) of the closest point of the grid node nearest x (for surface_velocity without a search)."""
        return self.sdf.nearest_node_feature(m, x)

    def _fill_node_values(self, m: int, narrow: bool = False) -> None:
        """node_rho, node_grad of grid-value mesh m at every node, or (``narrow``: right after a narrow
        refresh of its grid) at the rows whose value can have changed."""
        self._fill_values(m, self.sdf.band_side(m), int(narrow))

    @ti.kernel
    def _fill_values(self, m: ti.i32, side: ti.i32, narrow: ti.i32):
        """Rows: all of mesh m's, or (narrow) its band list ``side``, then the rows of the list before
        that left the band.  A far node's value depends on its own phi alone (+-far seen from the fluid:
        0 beyond the reach; the value there where the solid is, with no gradient: far nodes carry no
        normal), so the nodes that stayed far keep theirs."""
        sdf = self.sdf
        first = sdf.node_offset[m]
        fresh, before = sdf.band_count[m, side], sdf.band_count[m, 1 - side]
        count = ti.select(narrow, fresh + before, sdf.node_offset[m + 1] - first)
        for i in range(count):
            r = first + i
            if narrow:
                if i < fresh:
                    r = sdf.band_rows[side, first + i]
                else:
                    r = sdf.band_rows[1 - side, first + i - fresh]
                    if sdf.state[r] == BAND:
                        r = -1                      # still in the band: done with the new list
            if r >= 0:
                self._fill_node_value(m, r)

    @ti.func
    def _fill_node_value(self, m, r):
        """node_rho, node_grad at node r of mesh m: the Tube Map value of the query there (band nodes), or
        of the node's own +-far seen from the fluid with no gradient (far nodes carry no normal; a query at
        a node would blend in its neighbours by the rounding of its cell coordinates)."""
        x = self.sdf.node_position(m, r)
        phi = self.sign[m] * self.sdf.phi[r]
        normal, H, K = 0.0 * x, 0.0 * phi, 0.0 * phi
        if self.sdf.state[r] == BAND:
            phi, normal, _, H, K, sharp, _, _ = self._query_node(m, r)
            if sharp:
                H, K = 0.0 * H, 0.0 * K
        value, grad = 0.0 * phi, 0.0 * x
        if phi < self.reach:
            value, slope = self.evaluate(phi, H, K, self.h)
            grad = slope * normal
        rows = self.value_offset[m] - self.sdf.node_offset[m]
        self.node_rho[rows + r] = value
        self.node_grad[rows + r] = grad

    @ti.func
    def cached_value(self, m, x):
        """(found, rho_B, grad rho_B) of a grid-mode mesh m at body-frame x from the node values and
        gradients by tensor cubic Hermite interpolation over the cell's 8 corners (geometry/hermite.py,
        cross derivatives taken as zero); the gradient is that interpolant's, so force and density agree.
        found = 0 (and zeros) for a per-particle mesh or outside the grid."""
        found = 0
        rho = 0.0 * x[0]
        grad = x * 0.0
        if self.has_values[m]:
            base, frac, inside = self.sdf.cell(m, x)
            if inside:
                found = 1
                spacing = self.sdf.grid_spacing[m]
                shift = self.value_offset[m] - self.sdf.node_offset[m]
                for o in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                    row = self.sdf._row(m, base + o) + shift
                    value, g = hermite.corner_term(frac, o, self.node_rho[row], self.node_grad[row] * spacing,
                                                    ti.Vector([0.0, 0.0, 0.0, 0.0]), False)
                    rho += value
                    grad += g
                grad /= spacing
        return found, rho, grad
