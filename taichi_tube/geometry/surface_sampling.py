"""Points on a surface no closer than a spacing s to each other: Poisson-disk samples of a triangle mesh
or an analytic shape, for boundary particles (boundary/akinci.py).

Candidates are trimesh's uniform area samples (``trimesh.sample.sample_surface``, with their triangle
and barycentrics), 40 / (pi s^2) per unit area as SPlisHSPlasH's PoissonDiskSampling draws them; each is
kept when no kept candidate lies within s (greedy, in the candidates' random order: random sequential
adsorption, whose jammed state has about 0.70 points per s^2 and no spot farther than s from a point).
trimesh's own thinning (``remove_close``, behind ``sample_surface_even``) drops one point of every close
pair at once: on an icosphere at these counts it keeps 0.21-0.39 points per s^2 with gaps up to 2.2-3 s,
too sparse for a wall that must hold fluid, so the greedy pass is ours (one serial Taichi kernel over a
hashed grid of cells of size s / sqrt(3), which hold at most one kept point each).

SPlisHSPlasH's Akinci boundaries use Poisson-disk samples at a minimum distance of one particle radius
(its sampleMesh(..., particleRadius, ...)), or a regular triangle sampling at 1.5 r.
Deterministic: a fixed seed gives the same points.
"""
import copy
import math

import numpy as np
import taichi as ti
import trimesh

CANDIDATES_PER_AREA = 40.0 / math.pi      # per s^2 (SPlisHSPlasH: 40 area / (pi r^2) initial points)
_EMPTY = -1
_HASH = 2654435761                        # Knuth's multiplicative hash


@ti.func
def _slot(keys: ti.template(), key, size):
    """The table slot holding ``key``, or the empty slot where it would go (linear probing)."""
    slot = (key * ti.i64(_HASH)) & (size - 1)     # size: a power of two
    while keys[slot] != _EMPTY and keys[slot] != key:
        slot = (slot + 1) & (size - 1)
    return slot


@ti.kernel
def _greedy(points: ti.types.ndarray(dtype=ti.f64, ndim=2), lower: ti.types.ndarray(dtype=ti.f64, ndim=1),
            dims: ti.types.ndarray(dtype=ti.i64, ndim=1), cell: ti.f64, spacing: ti.f64,
            keys: ti.types.ndarray(dtype=ti.i64, ndim=1), owner: ti.types.ndarray(dtype=ti.i32, ndim=1),
            keep: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    size = ti.cast(keys.shape[0], ti.i64)
    s2 = spacing * spacing
    ti.loop_config(serialize=True)
    for k in range(points.shape[0]):
        p = ti.Vector([points[k, 0], points[k, 1], points[k, 2]])
        c = ti.Vector([ti.cast(ti.floor((p[d] - lower[d]) / cell), ti.i64) + 2 for d in ti.static(range(3))])
        ok = 1
        for a in range(125):                       # cells within 2 (s / cell = sqrt 3 < 2) on each axis
            q = c + ti.Vector([a // 25 - 2, (a // 5) % 5 - 2, a % 5 - 2], ti.i64)
            slot = _slot(keys, (q[0] * dims[1] + q[1]) * dims[2] + q[2], size)
            if keys[slot] != _EMPTY:
                j = owner[slot]
                r = p - ti.Vector([points[j, 0], points[j, 1], points[j, 2]])
                if r.dot(r) < s2 or a == 62:       # a == 62: p's own cell, already taken (|r| <= s)
                    ok = 0
        if ok:
            key = (c[0] * dims[1] + c[1]) * dims[2] + c[2]
            slot = _slot(keys, key, size)
            keys[slot] = key
            owner[slot] = k
        keep[k] = ok


def poisson_disk(points, spacing) -> np.ndarray:
    """Mask of the points kept by the greedy pass (module docstring): no two kept closer than spacing."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    keep = np.zeros(len(points), dtype=np.int32)
    if len(points) == 0:
        return keep.astype(bool)
    cell = spacing / math.sqrt(3.0)
    lower = points.min(axis=0)
    dims = (np.floor((points.max(axis=0) - lower) / cell).astype(np.int64) + 5)
    size = 1 << int(math.ceil(math.log2(2 * len(points) + 1)))
    keys = np.full(size, _EMPTY, dtype=np.int64)
    _greedy(points, lower, dims, cell, float(spacing), keys, np.zeros(size, dtype=np.int32), keep)
    return keep.astype(bool)


def sample_mesh(vertices, faces, spacing, seed=0):
    """(points (N, 3), triangle (N,), barycentrics (N, 3)) of Poisson-disk samples of a triangle mesh."""
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=False)
    count = max(int(math.ceil(CANDIDATES_PER_AREA * mesh.area / spacing ** 2)), 1)
    points, triangle, bary = trimesh.sample.sample_surface(mesh, count, seed=seed, return_barycentric=True)
    keep = poisson_disk(points, spacing)
    return points[keep], np.asarray(triangle)[keep], bary[keep]


def offset_shape(shape, offset):
    """The analytic shape whose surface is ``shape``'s moved by ``offset`` along its normal into the fluid
    (negative: into the solid), its edges staying sharp (a box's half-extents change)."""
    from taichi_tube.geometry import shapes
    g = -offset if shape.container else offset            # growth of the solid as an obstacle
    if isinstance(shape, shapes.Plane):
        return shapes.Plane(shape.point + g * shape.normal, shape.normal, shape.container)
    sizes = {shapes.Sphere: ("radius",), shapes.Cylinder: ("radius",), shapes.Torus: ("minor_radius",),
             shapes.Capsule: ("radius",), shapes.Box: ("half_extents",)}[type(shape)]
    moved = copy.copy(shape)
    for name in sizes:
        size = getattr(shape, name) + g
        if np.any(np.asarray(size) <= 0):
            raise ValueError(f"boundary.wall_offset: a {type(shape).__name__.lower()} of {name} {getattr(shape, name)} "
                             f"is thinner than the wall's shift into it ({abs(offset):.3g} m); lower "
                             f"boundary.wall_offset or enlarge the solid")
        setattr(moved, name, size)
    return moved


def sample_shape(shape, spacing, box=None, seed=0, offset=0.0) -> np.ndarray:
    """Poisson-disk samples (N, 3) of an analytic shape (geometry/shapes.py), in its own frame, on its
    surface moved by ``offset`` (:func:`offset_shape`): that surface's export mesh sampled, each sample
    moved to the exact surface (its closest point). An unbounded shape (plane, cylinder) is sampled where
    it crosses ``box`` = (lo, hi) (in the shape's frame, axis-aligned there), grown by the spacing: a patch
    of it wide enough to cover the box, the samples outside dropped."""
    from taichi_tube.geometry import shapes
    shape = offset_shape(shape, offset) if offset else shape
    unbounded = isinstance(shape, (shapes.Plane, shapes.Cylinder))
    if unbounded:
        lo, hi = (np.asarray(v, dtype=np.float64) for v in box)
        middle, diagonal = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo))
        if isinstance(shape, shapes.Plane):      # any point of the plane in the box lies within diagonal/2 of
            foot = middle - ((middle - shape.point) @ shape.normal) * shape.normal     # the box centre's foot
            patch = shapes.Plane(foot, shape.normal, shape.container).surface_mesh(diagonal + 4 * spacing)
        else:                                    # the caps beyond the box, grown by the spacing
            foot = shape.center + ((middle - shape.center) @ shape.axis) * shape.axis
            patch = shapes.Cylinder(foot, shape.axis, shape.radius, shape.container).surface_mesh(diagonal + 8 * spacing)
        vertices, faces = patch
    else:
        vertices, faces = shape.surface_mesh()
    points, _, _ = sample_mesh(vertices, faces, spacing, seed)
    points = shape.query(points).closest
    if unbounded:
        inside = np.all((points > lo - spacing) & (points < hi + spacing), axis=1)
        points = points[inside]
    return points
