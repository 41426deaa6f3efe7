"""Sharp edges and corners of a closed triangle mesh, and convex polyhedra made of planar patches.

The closed form of Tube Maps assumes a smooth surface (paper §6); at a mesh's creases the
mesh SDF is that of a line or a point and its curvature estimate is meaningless. This module
finds those features once, in numpy, from the connectivity and the rest positions:

- per edge (numbered as in :func:`mesh_sdf.mesh_topology`), the signed turning (dihedral)
  angle between its two face normals, ``atan2((n0 x n1) . e0, n0 . n1)`` with ``e0`` the unit
  edge as face 0 traverses it: > 0 convex, < 0 concave seen from outside (outward normals,
  counter-clockwise faces seen from outside), 0 flat. An edge is sharp where
  ``|angle| > angle_deg``;
- per vertex, ``vertex_sharp`` (on a sharp edge) and ``vertex_corner`` (on three or more sharp
  edges, or on two whose directions turn by more than ``angle_deg``, i.e. a crease that bends);
  a crease's end (one sharp edge) is sharp but no corner;
- per face, ``face_touches_sharp`` (a corner of it is a sharp vertex): the faces whose points
  may have a closest point on a feature.

:func:`convex_polyhedron_planes` recognises a convex polyhedron (a box or hexagonal tank):
every sharp edge convex, every patch between sharp edges planar, all vertices on the inner side
of every patch plane. A container of that shape can then be handled as the analytic box tank
is (boundary/tank_faces.py): its patches as half-spaces, with the junction correction between the
patches a particle sees (boundary/junction_correction.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from taichi_tube.geometry.mesh_sdf import mesh_topology

DEFAULT_SHARP_ANGLE_DEG = 30.0
DEFAULT_PLANAR_TOL = 1e-5      # planarity and convexity tolerance, relative to the bounding-box diagonal


@dataclass(frozen=True)
class SharpFeatures:
    """Sharp features of a mesh; arrays are numpy, ready to upload to Taichi fields.

    ``edge_vertices`` (E, 2) int: the edge's endpoints, in face 0's direction;
    ``edge_faces`` (E, 2) int: its two faces (as mesh_topology);
    ``edge_angle`` (E,) float: signed turning angle in degrees, > 0 convex, < 0 concave;
    ``edge_sharp`` (E,) bool; ``vertex_sharp``, ``vertex_corner`` (V,) bool;
    ``face_touches_sharp`` (F,) bool; ``angle_deg`` the threshold used."""
    edge_vertices: np.ndarray
    edge_faces: np.ndarray
    edge_angle: np.ndarray
    edge_sharp: np.ndarray
    vertex_sharp: np.ndarray
    vertex_corner: np.ndarray
    face_touches_sharp: np.ndarray
    angle_deg: float


@dataclass(frozen=True)
class ConvexPolyhedron:
    """A convex polyhedron's planar patches: ``points`` (P, 3) a point of each patch's plane
    (its area-weighted centroid), ``normals`` (P, 3) unit outward normals, ``pairs`` (Q, 2) the
    patches (i < j) that share a sharp edge, ``pair_angle`` (Q,) their turning angle in degrees
    (90 for a box's edges; the interior angle is 180 minus it), ``face_patch`` (F,) each face's
    patch."""
    points: np.ndarray
    normals: np.ndarray
    pairs: np.ndarray
    pair_angle: np.ndarray
    face_patch: np.ndarray


def check_sharp_angle(angle_deg) -> float:
    """The threshold as a float; ValueError naming ``sharp_angle_deg`` unless 0 < angle < 180."""
    try:
        value = float(angle_deg)
    except (TypeError, ValueError):
        value = math.nan
    if not (0.0 < value < 180.0):
        raise ValueError(
            f"sharp_angle_deg: must be a dihedral angle in degrees with 0 < angle < 180 (edges whose "
            f"face normals turn by more than it are sharp), got {angle_deg!r}; the default is "
            f"{DEFAULT_SHARP_ANGLE_DEG:g}")
    return value


def _face_normals(vertices, faces):
    """Unit face normals and areas (a degenerate face gets the zero normal)."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    length = np.linalg.norm(cross, axis=1)
    return cross / np.where(length > 0.0, length, 1.0)[:, None], 0.5 * length


def _turn_of_two_edge_vertices(vertices, edge_vertices, sharp_edges, num_vertices):
    """Per vertex on exactly two sharp edges, the angle (degrees) by which the crease turns
    there: 180 minus the angle between the two edges' directions away from it; 0 elsewhere."""
    ends = edge_vertices[sharp_edges]
    at = ends.reshape(-1)                                 # incidences (vertex, other end)
    other = ends[:, ::-1].reshape(-1)
    order = np.argsort(at, kind="stable")
    at, other = at[order], other[order]
    degree = np.bincount(at, minlength=num_vertices)
    start = np.concatenate([[0], np.cumsum(degree)])[:-1]
    two = np.flatnonzero(degree == 2)
    d1 = vertices[other[start[two]]] - vertices[two]
    d2 = vertices[other[start[two] + 1]] - vertices[two]
    between = np.degrees(np.arctan2(np.linalg.norm(np.cross(d1, d2), axis=1), np.einsum("ij,ij->i", d1, d2)))
    turn = np.zeros(num_vertices)
    turn[two] = 180.0 - between
    return turn, degree


def sharp_features(vertices, faces, angle_deg: float = DEFAULT_SHARP_ANGLE_DEG) -> SharpFeatures:
    """Sharp edges, sharp vertices and corners of a closed, outward-oriented triangle mesh.

    Raises ValueError (from mesh_topology) for open, non-manifold or inconsistently oriented
    meshes, and naming ``sharp_angle_deg`` for a threshold outside (0, 180) degrees."""
    threshold = check_sharp_angle(angle_deg)
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    num_vertices = vertices.shape[0]
    topology = mesh_topology(faces, num_vertices)
    face_edges, edge_faces = topology["face_edges"], topology["edge_faces"]
    num_edges = edge_faces.shape[0]

    f0 = edge_faces[:, 0]
    k = np.argmax(face_edges[f0] == np.arange(num_edges)[:, None], axis=1)   # the edge's slot in face 0
    edge_vertices = np.stack([faces[f0, k], faces[f0, (k + 1) % 3]], axis=1)
    direction = vertices[edge_vertices[:, 1]] - vertices[edge_vertices[:, 0]]
    direction /= np.linalg.norm(direction, axis=1)[:, None]

    normals, _ = _face_normals(vertices, faces)
    n0, n1 = normals[f0], normals[edge_faces[:, 1]]
    # n0 x n1 is parallel to the edge; its sign along face 0's direction tells convex from concave
    edge_angle = np.degrees(np.arctan2(np.einsum("ij,ij->i", np.cross(n0, n1), direction),
                                       np.einsum("ij,ij->i", n0, n1)))
    edge_sharp = np.abs(edge_angle) > threshold

    turn, degree = _turn_of_two_edge_vertices(vertices, edge_vertices, np.flatnonzero(edge_sharp),
                                              num_vertices)
    vertex_sharp = degree >= 1
    vertex_corner = (degree >= 3) | ((degree == 2) & (turn > threshold))
    return SharpFeatures(edge_vertices=edge_vertices, edge_faces=edge_faces, edge_angle=edge_angle,
                         edge_sharp=edge_sharp, vertex_sharp=vertex_sharp, vertex_corner=vertex_corner,
                         face_touches_sharp=vertex_sharp[faces].any(axis=1), angle_deg=threshold)


def convex_polyhedron_planes(vertices, faces, angle_deg: float = DEFAULT_SHARP_ANGLE_DEG,
                             planar_tol: float = DEFAULT_PLANAR_TOL) -> ConvexPolyhedron | None:
    """The planar patches of a convex polyhedron, or None if the mesh is not one.

    Patches are the connected components of faces across non-sharp edges. The mesh is a convex
    polyhedron when it has a sharp edge, none concave, every patch is planar (its vertices lie within
    ``planar_tol`` times the mesh's bounding-box diagonal of the patch's area-weighted plane) and
    every vertex lies on the inner side of every patch plane (same tolerance; this also rules
    out several disjoint parts; cost O(vertices x patches)). A smooth curved part (a sphere, a cylinder's side) is one
    patch that is not planar."""
    features = sharp_features(vertices, faces, angle_deg)
    if not features.edge_sharp.any() or np.any(features.edge_angle[features.edge_sharp] < 0.0):
        return None
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    num_faces = faces.shape[0]
    tol = planar_tol * np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))

    smooth = ~features.edge_sharp
    a, b = features.edge_faces[smooth, 0], features.edge_faces[smooth, 1]
    adjacency = coo_matrix((np.ones(a.size), (a, b)), shape=(num_faces, num_faces))
    num_patches, face_patch = connected_components(adjacency, directed=False)

    normals, area = _face_normals(vertices, faces)
    centroid = vertices[faces].mean(axis=1)
    patch_area = np.bincount(face_patch, weights=area, minlength=num_patches)
    patch_normal = np.stack([np.bincount(face_patch, weights=area * normals[:, i], minlength=num_patches)
                             for i in range(3)], axis=1)
    patch_normal /= np.linalg.norm(patch_normal, axis=1)[:, None]
    patch_point = np.stack([np.bincount(face_patch, weights=area * centroid[:, i], minlength=num_patches)
                            for i in range(3)], axis=1) / patch_area[:, None]

    corner_patch = np.repeat(face_patch, 3)               # each face corner against its own patch's plane
    off_plane = np.einsum("ij,ij->i", vertices[faces.reshape(-1)] - patch_point[corner_patch],
                          patch_normal[corner_patch])
    if np.any(np.abs(off_plane) > tol):
        return None
    used = vertices[np.unique(faces)]
    height = used @ patch_normal.T - np.einsum("pi,pi->p", patch_point, patch_normal)   # (V, P)
    if np.any(height > tol):
        return None

    sharp = np.flatnonzero(features.edge_sharp)
    pair_of_edge = np.sort(face_patch[features.edge_faces[sharp]], axis=1)
    pairs = np.unique(pair_of_edge, axis=0)
    i, j = pairs[:, 0], pairs[:, 1]
    pair_angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(patch_normal[i], patch_normal[j]), axis=1),
                                       np.einsum("ij,ij->i", patch_normal[i], patch_normal[j])))
    return ConvexPolyhedron(points=patch_point, normals=patch_normal, pairs=pairs, pair_angle=pair_angle,
                            face_patch=face_patch)
