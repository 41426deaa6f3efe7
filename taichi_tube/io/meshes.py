"""Triangle meshes for solids: load (OBJ/STL/PLY), check, repair on request, build procedurally.

Every mesh leaves here as ``(vertices float64 (V, 3), faces int32 (F, 3))`` describing a closed,
2-manifold, consistently wound surface with outward normals (counter-clockwise seen from
outside the mesh, positive signed volume) and no zero-area face: what the signed distance
and curvature of ``geometry/`` need.  A mesh that is not gets a :class:`MeshError` naming the
file, each problem and its fix; :func:`repair_mesh` (``repair=True``) fixes what it can, and only
when asked.

trimesh reads the files and builds the procedural shapes.  Its repair and containment helpers
need networkx / rtree, which this package does not depend on, so hole filling, winding
propagation and the inside test (generalised winding number) are done here with numpy.
"""
from __future__ import annotations

import inspect
from collections import deque
from pathlib import Path

import numpy as np
import trimesh
from trimesh import creation

from taichi_tube.geometry.transforms import transform_vertices

MESH_SUFFIXES = (".obj", ".stl", ".ply")
# A face is degenerate (zero-area) when twice its area is below this times its longest edge
# squared, i.e. its height is below ~1e-12 of its longest edge (rounding noise, not a sliver).
DEGENERATE_RELATIVE_AREA = 1e-12
_REPAIR_HINT = "or load it with repair=True (scene: repair: true)"
_EXAMPLES = 3                       # problem locations quoted in a message


class MeshError(ValueError):
    """An unusable mesh; the message names the file, the problem(s) and the fix."""


# ----------------------------------------------------------------------------- loading

def load_mesh(path, scale=1.0, rotation_deg=None, translation=None, repair: bool = False):
    """Read, check (optionally repair first) and place a mesh file; returns (vertices, faces).

    ``scale`` (a number or 3 positive factors), then ``rotation_deg`` (Euler xyz, see
    :func:`taichi_tube.geometry.transforms.rotation_matrix_xyz_deg`), then ``translation``:
    x_world = R (scale * x_file) + translation.  Duplicate vertices are merged on load (STL
    stores each triangle's corners separately) and unreferenced vertices dropped; nothing else
    changes unless ``repair`` is set.  Raises :class:`MeshError` on a missing, unreadable,
    empty or invalid file.
    """
    path = Path(path)
    if path.is_dir():
        raise MeshError(f"{path}: is a folder, not a mesh file; give the path of the mesh file itself")
    if not path.is_file():
        raise MeshError(f"{path}: mesh file not found (cwd: {Path.cwd()}); check the path")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"{path}: unsupported mesh format {path.suffix!r}; convert it to one of "
                        f"{', '.join(MESH_SUFFIXES)}")
    fmt = path.suffix[1:].upper()
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except ImportError:
        # trimesh reads what is neither its binary layout nor UTF-8 text through an optional encoding guesser
        raise MeshError(f"{path}: cannot read the mesh: it is not a valid {fmt} file (neither the binary layout "
                        f"nor text); export the mesh as {fmt} again") from None
    except Exception as e:                      # trimesh raises many kinds on a corrupt file
        raise MeshError(f"{path}: cannot read the mesh ({type(e).__name__}: {e}); check that it is a "
                        f"valid {fmt} file") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{path}: the file holds no triangles; export the surface as a triangle mesh")
    bad = ~np.all(np.isfinite(mesh.vertices), axis=1)   # before processing, which drops them with their faces
    if np.any(bad):
        raise MeshError(f"{path}: {np.count_nonzero(bad)} vertices have NaN or infinite coordinates (vertices "
                        f"{_listed(np.flatnonzero(bad))}); fix them in a mesh editor")
    mesh.process()
    mesh.remove_unreferenced_vertices()
    vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
    if repair:
        vertices, faces = repair_mesh(vertices, faces, source=str(path))
    else:
        check_mesh(vertices, faces, source=str(path))
    return transform_vertices(vertices, scale, rotation_deg, translation), faces


# ----------------------------------------------------------------------------- checks

def _edges(faces):
    """Directed edges (3F, 2) in face order (f0 f1, f1 f2, f2 f0), and per directed edge the
    index of its undirected edge, the undirected edges (E, 2) and how many faces share each."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, inverse, counts = np.unique(np.sort(directed, axis=1), axis=0, return_inverse=True,
                                            return_counts=True)
    return directed, inverse.ravel(), undirected, counts


def _manifold_pairs(faces):
    """(face a, face b, same direction?) for every edge shared by exactly two faces.  Two
    neighbours are wound consistently when they traverse their shared edge in opposite
    directions."""
    directed, inverse, _, counts = _edges(faces)
    slots = np.flatnonzero(counts[inverse] == 2)
    slots = slots[np.argsort(inverse[slots], kind="stable")].reshape(-1, 2)
    same = np.all(directed[slots[:, 0]] == directed[slots[:, 1]], axis=1)
    return slots[:, 0] // 3, slots[:, 1] // 3, same


def _orientation(n_faces, a, b, same):
    """Faces to flip so that every manifold neighbour pair agrees (breadth-first over the face
    graph), keeping in each connected part the orientation most of its faces already have.
    Returns (flip mask, True if consistent after flipping; False: non-orientable surface)."""
    src = np.concatenate([a, b])
    order = np.argsort(src, kind="stable")
    start = np.searchsorted(src[order], np.arange(n_faces + 1)).tolist()
    nbr, rel = np.concatenate([b, a])[order].tolist(), np.concatenate([same, same])[order].tolist()
    flip, seen = [False] * n_faces, [False] * n_faces      # plain lists: this loop is per face
    for seed in range(n_faces):
        if seen[seed]:
            continue
        seen[seed] = True
        part, queue = [seed], deque([seed])
        while queue:
            f = queue.popleft()
            for k in range(start[f], start[f + 1]):
                g = nbr[k]
                if not seen[g]:
                    seen[g] = True
                    flip[g] = flip[f] ^ rel[k]
                    part.append(g)
                    queue.append(g)
        if 2 * sum(flip[g] for g in part) > len(part):
            for g in part:
                flip[g] = not flip[g]
    flip = np.array(flip, dtype=bool)
    return flip, bool(np.all((flip[a] ^ flip[b]) == same))


def _degenerate(vertices, faces) -> np.ndarray:
    tri = vertices[faces]
    twice_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    longest2 = np.max(np.sum((tri - np.roll(tri, 1, axis=1)) ** 2, axis=2), axis=1)
    return twice_area <= DEGENERATE_RELATIVE_AREA * longest2


def signed_volume(vertices, faces) -> float:
    """Enclosed volume by the divergence theorem (sum of det[v0, v1, v2] / 6); > 0 when the
    faces are wound outward."""
    tri = np.asarray(vertices, dtype=np.float64)[faces]
    return float(np.sum(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0)


def _listed(ids) -> str:
    return ", ".join(map(str, ids[:_EXAMPLES])) + (", ..." if len(ids) > _EXAMPLES else "")


def _point(p) -> str:
    return "(" + ", ".join(f"{c:.4g}" for c in p) + ")"


def _where_edges(vertices, edges) -> str:
    first = f"{_point(vertices[edges[0, 0]])} and {_point(vertices[edges[0, 1]])}"
    return f"(vertex pairs {_listed([f'{i}-{j}' for i, j in edges])}; the first joins {first})"


def mesh_problems(vertices, faces, suggest_repair: bool = True) -> list[str]:
    """Everything that keeps the mesh from being a closed, 2-manifold, outward-wound surface
    without zero-area faces; each item names the problem, where, and the fix (offering
    ``repair=True`` where it helps, if ``suggest_repair``).  [] if none."""
    vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1:] != (3,) or len(faces) == 0:
        return [f"expected a non-empty (F, 3) array of triangles (got shape {faces.shape}); "
                f"export the surface as a triangle mesh"]
    if faces.min() < 0 or faces.max() >= len(vertices):
        return [f"face indices must lie in 0..{len(vertices) - 1} (got {faces.min()}..{faces.max()}); "
                f"the file is corrupt"]
    if not np.all(np.isfinite(vertices)):
        return [f"{np.count_nonzero(~np.all(np.isfinite(vertices), axis=1))} vertices have NaN or infinite "
                f"coordinates; fix them in a mesh editor"]
    hint = f" {_REPAIR_HINT}" if suggest_repair else ""
    out = []
    _, _, undirected, counts = _edges(faces)
    open_edges, nonmanifold = undirected[counts == 1], undirected[counts > 2]
    if len(open_edges):
        out.append(f"not watertight: {len(open_edges)} open (boundary) edge(s) used by one face only "
                   f"{_where_edges(vertices, open_edges)}; close the holes in a mesh editor{hint}")
    if len(nonmanifold):
        out.append(f"{len(nonmanifold)} non-manifold edge(s) shared by more than 2 faces "
                   f"{_where_edges(vertices, nonmanifold)}; separate the parts that touch there, or merge "
                   f"them into one closed surface, in a mesh editor (repair cannot fix this)")
    a, b, same = _manifold_pairs(faces)
    if np.any(same):
        flip, orientable = _orientation(len(faces), a, b, same)
        if orientable:
            flipped = np.flatnonzero(flip)
            out.append(f"inconsistent winding: {len(flipped)} face(s) wound opposite to their neighbours "
                       f"(faces {_listed(flipped)}); flip them (recalculate normals outside in a mesh editor){hint}")
        else:
            out.append("not orientable (like a Moebius strip): no winding makes all neighbouring faces agree; "
                       "rebuild the surface as a closed solid")
    degenerate = np.flatnonzero(_degenerate(vertices, faces))
    if len(degenerate):
        out.append(f"{len(degenerate)} degenerate (zero-area) face(s) (faces {_listed(degenerate)}); remove them "
                   f"(merge by distance / delete degenerate faces in a mesh editor){hint}")
    if not (len(open_edges) or len(nonmanifold) or np.any(same)):   # closed, consistent: the sign means something
        volume = signed_volume(vertices, faces)
        if volume < 0.0:
            out.append(f"inside out: the faces are wound inward (signed volume {volume:.4g} < 0), so the "
                       f"normals point into the solid; flip every face (reverse each face's vertex order)"
                       f"{hint}")
        elif volume == 0.0:
            out.append("encloses no volume (signed volume 0); a solid needs a closed surface around its inside")
    return out


def check_mesh(vertices, faces, source: str = "mesh") -> None:
    """Raise :class:`MeshError` listing every problem of :func:`mesh_problems`, if any."""
    problems = mesh_problems(vertices, faces)
    if problems:
        raise MeshError(f"{source}: " + "; ".join(problems))


# ----------------------------------------------------------------------------- repair

def _fill_holes(vertices, faces):
    """Close every simple boundary loop: a triangle hole with one face, a longer one with a fan
    around the loop's centroid (a new vertex).  New faces run each boundary edge the opposite
    way to its face, so the winding stays consistent.  Loops through a vertex with several
    outgoing boundary edges are ambiguous and left open."""
    directed, inverse, _, counts = _edges(faces)
    boundary = directed[counts[inverse] == 1]
    starts, n_out = np.unique(boundary[:, 0], return_counts=True)
    nxt = {int(i): int(j) for i, j in boundary if n_out[np.searchsorted(starts, i)] == 1}
    new_vertices, new_faces = [], []
    while nxt:
        loop = [next(iter(nxt))]
        while loop[-1] in nxt and nxt[loop[-1]] != loop[0]:
            loop.append(nxt.pop(loop[-1]))
        closes = nxt.pop(loop[-1], None) == loop[0]
        if not closes or len(loop) < 3:
            continue
        if len(loop) == 3:
            new_faces.append([loop[0], loop[2], loop[1]])
            continue
        c = len(vertices) + len(new_vertices)
        new_vertices.append(vertices[loop].mean(axis=0))
        new_faces += [[c, loop[(k + 1) % len(loop)], loop[k]] for k in range(len(loop))]
    if not new_faces:
        return vertices, faces
    return (np.vstack([vertices] + [np.reshape(new_vertices, (-1, 3))]),
            np.vstack([faces, np.asarray(new_faces, dtype=faces.dtype)]))


def repair_mesh(vertices, faces, source: str = "mesh"):
    """Fix what can be fixed, then :func:`check_mesh` (raising with what is left):
    merge duplicate vertices, drop degenerate and duplicate faces and unused vertices, fill
    holes (:func:`_fill_holes`), make the winding consistent (flip the minority of faces in each
    connected part), and turn an inside-out mesh outward.  Non-manifold edges stay an error."""
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces), process=True)
    v, f = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
    f = f[~_degenerate(v, f)]
    f = f[np.sort(np.unique(np.sort(f, axis=1), axis=0, return_index=True)[1])]
    used = np.unique(f)
    remap = np.zeros(len(v), dtype=np.int32)
    remap[used] = np.arange(len(used), dtype=np.int32)
    v, f = v[used], remap[f]
    v, f = _fill_holes(v, f)
    if len(f):
        a, b, same = _manifold_pairs(f)
        flip, _ = _orientation(len(f), a, b, same)
        f[flip] = f[flip, ::-1]
        if signed_volume(v, f) < 0.0:
            f = f[:, ::-1]
    f = np.ascontiguousarray(f, dtype=np.int32)
    problems = mesh_problems(v, f, suggest_repair=False)
    if problems:
        raise MeshError(f"{source}: still invalid after repair: " + "; ".join(problems))
    return v, f


# ----------------------------------------------------------------------------- inside test

def winding_number(vertices, faces, points, chunk: int = 1 << 18) -> np.ndarray:
    """Generalised winding number of a closed mesh at each point (Jacobson et al. 2013: sum of
    the triangles' signed solid angles / 4 pi, solid angle by Van Oosterom & Strackee 1983):
    1 inside an outward mesh, 0 outside.  O(points x faces), chunked to ~``chunk`` pairs."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    out = np.empty(len(points))
    step = max(1, chunk // max(len(tri), 1))
    for s in range(0, len(points), step):
        d = tri[None, :, :, :] - points[s:s + step, None, None, :]          # (P, F, 3 corners, 3)
        la, lb, lc = np.linalg.norm(d, axis=3).transpose(2, 0, 1)
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
               + np.einsum("pfi,pfi->pf", c, a) * lb)
        out[s:s + step] = np.sum(np.arctan2(det, den), axis=1) / (2.0 * np.pi)
    return out


def contains(vertices, faces, points) -> np.ndarray:
    """Bool per point: inside the closed, outward mesh (winding number > 1/2). Only the points in the
    mesh's bounding box are tested (the winding number costs points x faces)."""
    vertices, points = np.asarray(vertices, dtype=np.float64), np.asarray(points, dtype=np.float64)
    inside = np.zeros(len(points), dtype=bool)
    boxed = np.all((points >= vertices.min(axis=0)) & (points <= vertices.max(axis=0)), axis=1)
    if np.any(boxed):
        inside[boxed] = winding_number(vertices, faces, points[boxed]) > 0.5
    return inside


# ----------------------------------------------------------------------------- procedural

def _positive(kind, **values):
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"procedural_mesh({kind!r}): {name} must be > 0 (got {v!r})")


def _counts(kind, name, value, minimum=3) -> list[int]:
    pair = [value, value] if np.ndim(value) == 0 else list(value)
    if len(pair) != 2 or any(int(n) != n or n < minimum for n in pair):
        raise ValueError(f"procedural_mesh({kind!r}): {name} must be a whole number >= {minimum} or a pair "
                         f"of them (got {value!r})")
    return [int(n) for n in pair]


def _icosphere(radius, subdivisions=3):
    _positive("icosphere", radius=radius)
    if int(subdivisions) != subdivisions or not 0 <= subdivisions <= 7:
        raise ValueError(f"procedural_mesh('icosphere'): subdivisions must be a whole number in 0..7 "
                         f"(20 * 4^s faces; got {subdivisions!r})")
    return creation.icosphere(subdivisions=int(subdivisions), radius=radius)


def _uv_sphere(radius, count=32):
    _positive("uv_sphere", radius=radius)
    return creation.uv_sphere(radius=radius, count=_counts("uv_sphere", "count", count))


def _capsule(radius, height, count=32):
    _positive("capsule", radius=radius, height=height)
    return creation.capsule(height=height, radius=radius, count=_counts("capsule", "count", count))


def _cylinder(radius, height, sections=32):
    _positive("cylinder", radius=radius, height=height)
    return creation.cylinder(radius=radius, height=height, sections=_counts("cylinder", "sections", sections)[0])


def _torus(major_radius, minor_radius, sections=32):
    _positive("torus", major_radius=major_radius, minor_radius=minor_radius)
    if minor_radius >= major_radius:
        raise ValueError(f"procedural_mesh('torus'): minor_radius must be < major_radius ({minor_radius} >= "
                         f"{major_radius}); a torus cannot self-intersect")
    major, minor = _counts("torus", "sections", sections)
    return creation.torus(major_radius=major_radius, minor_radius=minor_radius, major_sections=major,
                          minor_sections=minor)


def _box(extents, subdivisions=0):
    extents = np.broadcast_to(np.asarray(extents, dtype=np.float64), (3,))
    _positive("box", **{f"extents[{i}]": e for i, e in enumerate(extents)})
    if int(subdivisions) != subdivisions or not 0 <= subdivisions <= 6:
        raise ValueError(f"procedural_mesh('box'): subdivisions must be a whole number in 0..6 "
                         f"(12 * 4^s faces; got {subdivisions!r})")
    mesh = creation.box(extents=extents)
    for _ in range(int(subdivisions)):           # each face into 4 (a box that a deformer can bend)
        mesh = mesh.subdivide()
    return mesh


# kind -> builder; every shape is centred at the origin, axis (cylinder, capsule, torus) along z
PROCEDURAL_KINDS = {"icosphere": _icosphere, "uv_sphere": _uv_sphere, "capsule": _capsule,
                    "cylinder": _cylinder, "torus": _torus, "box": _box}


def procedural_mesh(kind: str, **params):
    """A trimesh.creation shape as checked, outward (vertices, faces), centred at the origin:

    - ``icosphere``: radius, subdivisions=3 (0..7; 20 * 4^s faces)
    - ``uv_sphere``: radius, count=32 (latitude/longitude segments: one number or a pair)
    - ``capsule``: radius, height (between the hemisphere centres; total length height + 2 radius),
      count=32, axis z
    - ``cylinder``: radius, height, sections=32, axis z, capped
    - ``torus``: major_radius, minor_radius (< major_radius), sections=32 (one number or
      (major, minor)), around the z axis
    - ``box``: extents (full side lengths, one number or 3), subdivisions=0 (0..6; 12 * 4^s faces)
    """
    build = PROCEDURAL_KINDS.get(kind)
    if build is None:
        raise ValueError(f"procedural_mesh: unknown kind {kind!r}; use one of {', '.join(PROCEDURAL_KINDS)}")
    signature = inspect.signature(build)
    try:
        signature.bind(**params)
    except TypeError as e:
        raise ValueError(f"procedural_mesh({kind!r}): {e}; its parameters are {signature}") from None
    mesh = build(**params)
    vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
    check_mesh(vertices, faces, source=f"procedural {kind}")
    return vertices, faces
