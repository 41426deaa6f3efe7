"""Analytic solids: exact signed distance Phi, normal, closest point and curvatures.

Conventions (docs/conventions.md): Phi > 0 in the fluid, n = grad Phi points from the solid into the
fluid, the closest surface point is x* = x - Phi n, and the mean / Gaussian curvature H, K
are those of the surface at x*, seen from the fluid: with Phi an exact SDF, |grad Phi| = 1
gives Hess(Phi) n = 0, and at the surface the two other eigenvalues of Hess(Phi) are the
principal curvatures kappa_1, kappa_2 (a solid sphere: Hess = (I - n n^T) / R, H = +1/R).
So H = tr(Hess Phi) / 2 and K = (tr(Hess)^2 - tr(Hess^2)) / 2, evaluated at x*.  The
paper's Eq. 11 writes the surface with the opposite sign of kappa; it is not used here.

Every shape is written once as an *obstacle* (fluid outside).  ``container=True`` (fluid
inside) is applied in one place each for numpy (:meth:`Shape.query`) and Taichi
(:func:`shape_query`): Phi, n and H change sign; x*, K and the sharp flag do not.

Shapes live in their own frame; rigid motion is applied by the caller, who transforms query
points into the body frame.

Taichi side: each shape packs its parameters into a float64 vector of ``PARAM_SIZE``
(``params[0]`` = container flag, 0 or 1; the rest as laid out in each ``_pack``), which a
caller stores in a ``ti.Vector.field(PARAM_SIZE, float, ...)`` (cast to the session's float
type on upload) next to an integer ``kind``.  ``shape_query(kind, params, x)`` returns the
tuple ``(phi, normal, closest, H, K, sharp)`` with ``sharp`` an int (0/1); ``shape_phi``
returns phi alone.  Both are float-type agnostic (f32 or f64 by the session default).
"""
from dataclasses import dataclass

import numpy as np
import taichi as ti
import trimesh

PARAM_SIZE = 16

KIND_PLANE = 0
KIND_SPHERE = 1
KIND_CYLINDER = 2
KIND_TORUS = 3
KIND_CAPSULE = 4
KIND_BOX = 5
ALL_KINDS = (KIND_PLANE, KIND_SPHERE, KIND_CYLINDER, KIND_TORUS, KIND_CAPSULE, KIND_BOX)


@dataclass
class ShapeQuery:
    """Result of :meth:`Shape.query` for N points."""
    phi: np.ndarray      # (N,) signed distance, > 0 in the fluid
    normal: np.ndarray   # (N, 3) unit grad Phi
    closest: np.ndarray  # (N, 3) closest surface point x - phi * normal
    H: np.ndarray        # (N,) mean curvature at the closest point, seen from the fluid
    K: np.ndarray        # (N,) Gaussian curvature at the closest point
    sharp: np.ndarray    # (N,) bool: closest point on an edge/corner (see Box)


# ----------------------------------------------------------------------------- validation

def _vec3(value, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    return v


def _unit(value, name: str) -> np.ndarray:
    v = _vec3(value, name)
    length = np.linalg.norm(v)
    if length == 0.0:
        raise ValueError(f"{name}: must be a non-zero vector (it gives a direction), got {value!r}")
    return v / length


def _positive(value, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name}: must be a positive length, got {value!r}")
    return v


def _points(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x: expected query points of shape (N, 3), got {x.shape}")
    return x


def _perpendicular_np(a: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector a (used where the normal is ambiguous)."""
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    p = np.cross(a, helper)
    return p / np.linalg.norm(p)


def _normalize_rows(w: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row norms of w and unit rows, with ``fallback`` rows where a row is zero."""
    length = np.linalg.norm(w, axis=1)
    safe = np.where(length > 0.0, length, 1.0)
    unit = np.where((length > 0.0)[:, None], w / safe[:, None], fallback)
    return length, unit


def _axis_transform(center: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """4x4 transform taking trimesh's +z-aligned primitive at the origin to (center, axis)."""
    t = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis)
    t[:3, 3] = center
    return t


# ----------------------------------------------------------------------------- numpy shapes

class Shape:
    """Base class: the obstacle/container flip and the parameter packing live here only."""
    kind: int = -1

    def __init__(self, container: bool = False):
        self.container = bool(container)

    def _obstacle(self, x: np.ndarray) -> ShapeQuery:
        raise NotImplementedError

    def _pack(self) -> list:
        raise NotImplementedError

    def _obstacle_mesh(self, extent) -> trimesh.Trimesh:
        raise NotImplementedError

    def query(self, x) -> ShapeQuery:
        q = self._obstacle(_points(x))
        if self.container:
            q = ShapeQuery(phi=-q.phi, normal=-q.normal, closest=q.closest, H=-q.H, K=q.K,
                           sharp=q.sharp)
        return q

    def phi(self, x) -> np.ndarray:
        return self.query(x).phi

    def pack(self) -> np.ndarray:
        """All parameters for :func:`shape_query`: float64 array of length PARAM_SIZE."""
        values = np.concatenate([[float(self.container)]] + [np.atleast_1d(p) for p in self._pack()])
        out = np.zeros(PARAM_SIZE, dtype=np.float64)
        out[:len(values)] = values
        return out

    def surface_mesh(self, extent: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Triangle mesh (vertices (V,3), faces (F,3)) for export; face normals point into the
        fluid (flipped for a container).  ``extent`` only matters for unbounded shapes."""
        mesh = self._obstacle_mesh(extent)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        if self.container:
            faces = faces[:, ::-1]
        return np.asarray(mesh.vertices, dtype=np.float64), faces.copy()


class Plane(Shape):
    """Half-space solid; fluid where (x - point) . normal > 0 (the other side if container).
    ``surface_mesh(extent)``: square of side extent (default 1 m) centred at ``point``."""
    kind = KIND_PLANE

    def __init__(self, point, normal, container: bool = False):
        super().__init__(container)
        self.point = _vec3(point, "point")
        self.normal = _unit(normal, "normal")

    def _pack(self):
        return [self.point, self.normal]

    def _obstacle(self, x):
        n = len(x)
        phi = (x - self.point) @ self.normal
        zeros = np.zeros(n)
        return ShapeQuery(phi, np.tile(self.normal, (n, 1)), x - phi[:, None] * self.normal,
                          zeros, zeros.copy(), np.zeros(n, dtype=bool))

    def _obstacle_mesh(self, extent):
        side = 1.0 if extent is None else _positive(extent, "extent")
        t = _axis_transform(self.point, self.normal)
        grid = np.linspace(-0.5 * side, 0.5 * side, 17)
        u, v = np.meshgrid(grid, grid, indexing="ij")
        local = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=1)
        m = len(grid)
        idx = np.arange(m * m).reshape(m, m)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
        return trimesh.Trimesh(local @ t[:3, :3].T + t[:3, 3], faces, process=False)


class Sphere(Shape):
    kind = KIND_SPHERE

    def __init__(self, center, radius, container: bool = False):
        super().__init__(container)
        self.center = _vec3(center, "center")
        self.radius = _positive(radius, "radius")

    def _pack(self):
        return [self.center, self.radius]

    def _obstacle(self, x):
        n = len(x)
        dist, normal = _normalize_rows(x - self.center, np.array([0.0, 0.0, 1.0]))
        r = self.radius
        return ShapeQuery(dist - r, normal, self.center + r * normal, np.full(n, 1.0 / r),
                          np.full(n, 1.0 / r ** 2), np.zeros(n, dtype=bool))

    def _obstacle_mesh(self, extent):
        return trimesh.creation.icosphere(subdivisions=4, radius=self.radius).apply_translation(self.center)


class Cylinder(Shape):
    """Infinite solid cylinder.  ``surface_mesh(extent)``: length extent (default 8 radii)."""
    kind = KIND_CYLINDER

    def __init__(self, center, axis, radius, container: bool = False):
        super().__init__(container)
        self.center = _vec3(center, "center")
        self.axis = _unit(axis, "axis")
        self.radius = _positive(radius, "radius")

    def _pack(self):
        return [self.center, self.axis, self.radius]

    def _obstacle(self, x):
        n = len(x)
        rel = x - self.center
        along = rel @ self.axis
        dist, normal = _normalize_rows(rel - along[:, None] * self.axis, _perpendicular_np(self.axis))
        r = self.radius
        closest = self.center + along[:, None] * self.axis + r * normal
        return ShapeQuery(dist - r, normal, closest, np.full(n, 0.5 / r), np.zeros(n),
                          np.zeros(n, dtype=bool))

    def _obstacle_mesh(self, extent):
        length = 8.0 * self.radius if extent is None else _positive(extent, "extent")
        return trimesh.creation.cylinder(radius=self.radius, height=length, sections=64,
                                         transform=_axis_transform(self.center, self.axis))


class Torus(Shape):
    """Solid torus: tube of radius ``minor_radius`` around the circle of radius ``major_radius``
    in the plane through ``center`` normal to ``axis``."""
    kind = KIND_TORUS

    def __init__(self, center, axis, major_radius, minor_radius, container: bool = False):
        super().__init__(container)
        self.center = _vec3(center, "center")
        self.axis = _unit(axis, "axis")
        self.major_radius = _positive(major_radius, "major_radius")
        self.minor_radius = _positive(minor_radius, "minor_radius")
        if self.minor_radius >= self.major_radius:
            raise ValueError(f"minor_radius: must be smaller than major_radius "
                             f"({self.minor_radius} >= {self.major_radius})")

    def _pack(self):
        return [self.center, self.axis, self.major_radius, self.minor_radius]

    def _obstacle(self, x):
        n = len(x)
        rel = x - self.center
        along = rel @ self.axis
        _, e_rho = _normalize_rows(rel - along[:, None] * self.axis, _perpendicular_np(self.axis))
        core = self.center + self.major_radius * e_rho        # nearest point of the core circle
        dist, normal = _normalize_rows(x - core, e_rho)
        r, big = self.minor_radius, self.major_radius
        # principal curvatures: 1/r around the tube, cos(theta)/(R + r cos(theta)) around the
        # axis, theta the tube angle from the outer equator (negative on the inner half: K < 0)
        cos_t = np.sum(normal * e_rho, axis=1)
        k1, k2 = 1.0 / r, cos_t / (big + r * cos_t)
        return ShapeQuery(dist - r, normal, core + r * normal, 0.5 * (k1 + k2), k1 * k2,
                          np.zeros(n, dtype=bool))

    def _obstacle_mesh(self, extent):
        return trimesh.creation.torus(self.major_radius, self.minor_radius, major_sections=64,
                                      minor_sections=32, transform=_axis_transform(self.center, self.axis))


class Capsule(Shape):
    """Segment a-b swept by a ball of ``radius``."""
    kind = KIND_CAPSULE

    def __init__(self, a, b, radius, container: bool = False):
        super().__init__(container)
        self.a = _vec3(a, "a")
        self.b = _vec3(b, "b")
        if np.allclose(self.a, self.b, rtol=0.0, atol=0.0):
            raise ValueError("b: must differ from a (zero-length capsule axis); use Sphere instead")
        self.radius = _positive(radius, "radius")

    def _pack(self):
        return [self.a, self.b, self.radius]

    def _obstacle(self, x):
        ab = self.b - self.a
        t = np.clip((x - self.a) @ ab / (ab @ ab), 0.0, 1.0)
        on_axis = self.a + t[:, None] * ab
        dist, normal = _normalize_rows(x - on_axis, _perpendicular_np(ab / np.linalg.norm(ab)))
        r = self.radius
        side = (t > 0.0) & (t < 1.0)                         # cylinder part, else a cap
        return ShapeQuery(dist - r, normal, on_axis + r * normal, np.where(side, 0.5 / r, 1.0 / r),
                          np.where(side, 0.0, 1.0 / r ** 2), np.zeros(len(x), dtype=bool))

    def _obstacle_mesh(self, extent):
        ab = self.b - self.a
        length = np.linalg.norm(ab)
        return trimesh.creation.capsule(height=length, radius=self.radius, count=[32, 32],
                                        transform=_axis_transform(0.5 * (self.a + self.b), ab / length))


class Box(Shape):
    """Box of ``half_extents`` about ``center``; ``rotation`` R (3x3, proper, orthonormal) maps
    box axes to the frame: x = center + R @ local.  Exact SDF: outside |max(q, 0)|, inside
    max_i q_i, with q = |local| - half_extents.  Faces have H = K = 0.

    ``sharp`` (independent of ``container``): True where the closest point is on an edge or a
    corner, i.e. outside points with two or more q_i > 0 (the SDF there is that of a line or a
    point; H, K are reported as 0, the faces' value, and the flag tells the caller); and, for
    points inside the box, where a second, adjacent face lies within ``sharp_band`` (second
    smallest -q_i <= sharp_band).  That is the concave edge/corner region of a container,
    where the nearest face is ambiguous within a kernel support: pass the support radius h.
    With the default 0 only points exactly on an edge are flagged inside.
    """
    kind = KIND_BOX

    def __init__(self, center, half_extents, rotation=None, container: bool = False,
                 sharp_band: float = 0.0):
        super().__init__(container)
        self.center = _vec3(center, "center")
        self.half_extents = _vec3(half_extents, "half_extents")
        if np.any(self.half_extents <= 0.0):
            raise ValueError(f"half_extents: all three must be positive, got {half_extents!r}")
        rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) \
                or np.linalg.det(rot) <= 0.0:
            raise ValueError("rotation: must be a proper 3x3 rotation matrix (orthonormal, det +1) or None")
        self.rotation = rot
        self.sharp_band = float(sharp_band)
        if not np.isfinite(self.sharp_band) or self.sharp_band < 0.0:
            raise ValueError(f"sharp_band: must be a length >= 0, got {sharp_band!r}")

    def _pack(self):
        # the third box axis is rebuilt as e0 x e1 on the Taichi side
        return [self.center, self.half_extents, self.rotation[:, 0], self.rotation[:, 1], self.sharp_band]

    def _obstacle(self, x):
        n = len(x)
        local = (x - self.center) @ self.rotation
        sgn = np.where(local < 0.0, -1.0, 1.0)
        q = np.abs(local) - self.half_extents
        excess = np.maximum(q, 0.0)
        out_len, out_dir = _normalize_rows(excess, np.zeros(3))
        face = np.argmax(q, axis=1)                           # nearest face for inside points
        inside = out_len == 0.0
        phi = np.where(inside, q[np.arange(n), face], out_len)
        face_normal = np.eye(3)[face] * sgn
        normal_local = np.where(inside[:, None], face_normal, out_dir * sgn)
        closest_local = np.clip(local, -self.half_extents, self.half_extents)
        closest_local[inside, face[inside]] = (sgn * self.half_extents)[inside, face[inside]]
        second = -np.sort(q, axis=1)[:, 1]                    # distance to the 2nd nearest face
        sharp = np.where(inside, second <= self.sharp_band, np.sum(q > 0.0, axis=1) >= 2)
        zeros = np.zeros(n)
        to_frame = np.ascontiguousarray(self.rotation.T)     # (N, 3) @ a transposed view is ~20x slower
        return ShapeQuery(phi, normal_local @ to_frame, self.center + closest_local @ to_frame,
                          zeros, zeros.copy(), sharp)

    def _obstacle_mesh(self, extent):
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.center
        return trimesh.creation.box(extents=2.0 * self.half_extents, transform=t)


# ----------------------------------------------------------------------------- Taichi twins
# Each _*_ti returns the obstacle tuple (phi, normal, closest, H, K, sharp); params[0] is the
# container flag handled by shape_query, the shape's own parameters start at params[1].

@ti.func
def _vec(params, i: ti.template()):
    return ti.Vector([params[i], params[i + 1], params[i + 2]])


@ti.func
def _perpendicular(a):
    """Unit vector perpendicular to the unit vector a (twin of _perpendicular_np)."""
    helper = ti.Vector([1.0, 0.0, 0.0])
    if ti.abs(a[1]) < ti.abs(a[0]) and ti.abs(a[1]) <= ti.abs(a[2]):
        helper = ti.Vector([0.0, 1.0, 0.0])
    elif ti.abs(a[2]) < ti.abs(a[0]) and ti.abs(a[2]) < ti.abs(a[1]):
        helper = ti.Vector([0.0, 0.0, 1.0])
    return a.cross(helper).normalized()


@ti.func
def _unit_or(w, fallback):
    """(|w|, w / |w|), or (0, fallback) for w = 0."""
    length = w.norm()
    unit = fallback
    if length > 0.0:
        unit = w / length
    return length, unit


@ti.func
def _plane_ti(params, x):
    p, nrm = _vec(params, 1), _vec(params, 4)
    phi = (x - p).dot(nrm)
    zero = 0.0 * phi
    return phi, nrm, x - phi * nrm, zero, zero, 0


@ti.func
def _sphere_ti(params, x):
    c, r = _vec(params, 1), params[4]
    dist, nrm = _unit_or(x - c, ti.Vector([0.0, 0.0, 1.0]))
    return dist - r, nrm, c + r * nrm, 1.0 / r, 1.0 / (r * r), 0


@ti.func
def _cylinder_ti(params, x):
    c, ax, r = _vec(params, 1), _vec(params, 4), params[7]
    along = (x - c).dot(ax)
    dist, nrm = _unit_or(x - c - along * ax, _perpendicular(ax))
    return dist - r, nrm, c + along * ax + r * nrm, 0.5 / r, 0.0 * r, 0


@ti.func
def _torus_ti(params, x):
    c, ax, big, r = _vec(params, 1), _vec(params, 4), params[7], params[8]
    rel = x - c
    _, e_rho = _unit_or(rel - rel.dot(ax) * ax, _perpendicular(ax))
    core = c + big * e_rho
    dist, nrm = _unit_or(x - core, e_rho)
    cos_t = nrm.dot(e_rho)
    k1, k2 = 1.0 / r, cos_t / (big + r * cos_t)
    return dist - r, nrm, core + r * nrm, 0.5 * (k1 + k2), k1 * k2, 0


@ti.func
def _capsule_ti(params, x):
    a, b, r = _vec(params, 1), _vec(params, 4), params[7]
    ab = b - a
    t = ti.math.clamp((x - a).dot(ab) / ab.dot(ab), 0.0, 1.0)
    on_axis = a + t * ab
    dist, nrm = _unit_or(x - on_axis, _perpendicular(ab.normalized()))
    h_curv, k_curv = 1.0 / r, 1.0 / (r * r)                  # caps
    if t > 0.0 and t < 1.0:                                  # cylinder part
        h_curv, k_curv = 0.5 / r, 0.0 * r
    return dist - r, nrm, on_axis + r * nrm, h_curv, k_curv, 0


@ti.func
def _box_ti(params, x):
    c, half = _vec(params, 1), _vec(params, 4)
    e0, e1 = _vec(params, 7), _vec(params, 10)
    band = params[13]
    rot = ti.Matrix.cols([e0, e1, e0.cross(e1)])
    local = rot.transpose() @ (x - c)
    sgn = ti.Vector([1.0, 1.0, 1.0])
    for i in ti.static(range(3)):
        if local[i] < 0.0:
            sgn[i] = -1.0
    q = ti.abs(local) - half
    out_len, out_dir = _unit_or(ti.max(q, 0.0), ti.Vector([0.0, 0.0, 0.0]))
    phi = out_len
    nrm_local = out_dir * sgn
    closest_local = ti.math.clamp(local, -half, half)
    n_out = 0
    for i in ti.static(range(3)):
        if q[i] > 0.0:
            n_out += 1
    sharp = 0
    if n_out >= 2:
        sharp = 1
    if out_len == 0.0:                                       # inside: nearest face = largest q
        face = 0
        if q[1] > q[face]:
            face = 1
        if q[2] > q[face]:
            face = 2
        phi = q[face]
        nrm_local = ti.Vector([0.0, 0.0, 0.0])
        nrm_local[face] = sgn[face]
        closest_local[face] = sgn[face] * half[face]
        second = -(q.sum() - q.max() - q.min())              # distance to the 2nd nearest face
        sharp = 0
        if second <= band:
            sharp = 1
    zero = 0.0 * phi
    return phi, rot @ nrm_local, c + rot @ closest_local, zero, zero, sharp


# shape_query's dispatch: _QUERIES[kind] is the Taichi query of that kind
_QUERIES = (_plane_ti, _sphere_ti, _cylinder_ti, _torus_ti, _capsule_ti, _box_ti)


@ti.func
def shape_query(kind, params, x, kinds: ti.template() = ALL_KINDS):
    """(phi, normal, closest, H, K, sharp) of shape ``kind`` with packed ``params`` at x. ``kinds``: the kinds
    ``kind`` can be (a scene's, SolidSet.kinds); only their code is compiled in (LLVM's compile time grows
    faster than a kernel's size), and a kind not among them answers phi = 0."""
    phi = 0.0 * x[0]
    nrm = ti.Vector([0.0, 0.0, 0.0])
    closest = x
    h_curv = 0.0 * x[0]
    k_curv = 0.0 * x[0]
    sharp = 0
    for k in ti.static(range(len(_QUERIES))):
        if ti.static(k in kinds):
            if kind == k:
                phi, nrm, closest, h_curv, k_curv, sharp = _QUERIES[k](params, x)
    return _oriented(params, phi, nrm, closest, h_curv, k_curv, sharp)


@ti.func
def _oriented(params, phi, nrm, closest, h_curv, k_curv, sharp):
    if params[0] > 0.5:                                      # container: fluid inside
        phi, nrm, h_curv = -phi, -nrm, -h_curv
    return phi, nrm, closest, h_curv, k_curv, sharp


@ti.func
def shape_phi(kind, params, x, kinds: ti.template() = ALL_KINDS):
    """Signed distance alone: the same code path as shape_query, so the two cannot disagree."""
    phi, _, _, _, _, _ = shape_query(kind, params, x, kinds)
    return phi
