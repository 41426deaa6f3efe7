"""Sharp edges, corners and convex polyhedra of closed triangle meshes (geometry/mesh_features.py)."""
import math

import numpy as np
import pytest
import trimesh

from taichi_tube.geometry.mesh_features import convex_polyhedron_planes, sharp_features
from taichi_tube.geometry.mesh_sdf import mesh_topology
from taichi_tube.geometry.shapes import Box


def _rotation(axis, angle):
    return trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]


def _l_shape():
    """L-shaped prism: the L polygon (2 x 2 minus the unit square at (1, 1)), extruded by 1;
    its inner vertical edge x = y = 1 is concave."""
    outline = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=np.float64)
    triangles = np.array([(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)])
    return trimesh.creation.extrude_triangulation(outline, triangles, 1.0)


def test_box_edges_corners_and_numbering():
    mesh = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    f = sharp_features(mesh.vertices, mesh.faces)
    topology = mesh_topology(np.asarray(mesh.faces), len(mesh.vertices))
    np.testing.assert_array_equal(f.edge_faces, topology["edge_faces"])
    # edge k of face t joins its corners k and k + 1, in that face's direction or the other one's
    faces = np.asarray(mesh.faces)
    ends = f.edge_vertices[topology["face_edges"]]
    assert np.all(np.sort(ends, axis=-1) == np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], -1), axis=-1))
    assert f.edge_angle.size == 18
    assert f.edge_sharp.sum() == 12
    np.testing.assert_allclose(f.edge_angle[f.edge_sharp], 90.0, atol=1e-9)      # convex: > 0
    np.testing.assert_allclose(f.edge_angle[~f.edge_sharp], 0.0, atol=1e-9)      # the 6 face diagonals
    assert f.vertex_corner.sum() == 8 and f.vertex_sharp.all() and f.face_touches_sharp.all()


def test_inward_box_is_concave():
    """A box with the winding reversed (a cavity seen from the fluid) turns the other way."""
    mesh = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    f = sharp_features(mesh.vertices, np.asarray(mesh.faces)[:, ::-1])
    np.testing.assert_allclose(f.edge_angle[f.edge_sharp], -90.0, atol=1e-9)
    assert f.edge_sharp.sum() == 12
    assert convex_polyhedron_planes(mesh.vertices, np.asarray(mesh.faces)[:, ::-1]) is None


def test_box_planes_are_the_analytic_box_faces():
    rotation = _rotation([1.0, 2.0, 0.5], 0.7)
    box = Box(center=[0.3, -1.2, 2.0], half_extents=[0.4, 1.5, 0.25], rotation=rotation)
    vertices, faces = box.surface_mesh()
    poly = convex_polyhedron_planes(vertices, faces)
    assert poly is not None and len(poly.points) == 6 and len(poly.pairs) == 12
    np.testing.assert_allclose(poly.pair_angle, 90.0, atol=1e-9)
    # each analytic face (outward normal, point) is exactly one patch's plane
    matched = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            outward = sign * rotation[:, axis]
            point = box.center + box.half_extents[axis] * outward
            hit = np.flatnonzero(poly.normals @ outward > 1.0 - 1e-12)
            assert hit.size == 1
            assert abs((poly.points[hit[0]] - point) @ outward) < 1e-12
            matched.append((hit[0], axis))
    axis_of_patch = dict(matched)
    assert sorted(axis_of_patch) == list(range(6))
    # the pairs are the 12 pairs of faces of different axes (a box's edges)
    assert all(axis_of_patch[i] != axis_of_patch[j] for i, j in poly.pairs)
    # as a container, the planes' half-spaces give the box SDF inside: phi = min_i (p_i - x) . n_i
    tank = Box(box.center, box.half_extents, rotation, container=True)
    x = box.center + (np.random.default_rng(3).uniform(-1.0, 1.0, (200, 3)) * box.half_extents) @ rotation.T
    planes_phi = np.min(np.einsum("pi,pi->p", poly.points, poly.normals)[None, :] - x @ poly.normals.T, axis=1)
    np.testing.assert_allclose(planes_phi, tank.phi(x), atol=1e-12)


def test_hexagonal_prism():
    mesh = trimesh.creation.cylinder(radius=1.0, height=0.5, sections=6)
    f = sharp_features(mesh.vertices, mesh.faces)
    assert f.edge_sharp.sum() == 18 and f.vertex_corner.sum() == 12
    on_axis = np.abs(mesh.vertices[:, 0]) + np.abs(mesh.vertices[:, 1]) < 1e-12   # the caps' fan centres
    assert not f.vertex_sharp[on_axis].any() and f.vertex_sharp[~on_axis].all()
    poly = convex_polyhedron_planes(mesh.vertices, mesh.faces)
    assert poly is not None and len(poly.points) == 8 and len(poly.pairs) == 18
    assert np.sum(np.isclose(poly.pair_angle, 90.0)) == 12 and np.sum(np.isclose(poly.pair_angle, 60.0)) == 6
    # the side planes are at the hexagon's apothem, the caps at +-height/2
    offset = np.einsum("pi,pi->p", poly.points, poly.normals)
    caps = np.abs(poly.normals[:, 2]) > 0.5
    np.testing.assert_allclose(offset[caps], 0.25, atol=1e-12)
    np.testing.assert_allclose(offset[~caps], math.cos(math.pi / 6), atol=1e-12)


def test_smooth_meshes_have_no_sharp_edges():
    for mesh in (trimesh.creation.icosphere(subdivisions=3), trimesh.creation.torus(1.0, 0.3)):
        f = sharp_features(mesh.vertices, mesh.faces)
        assert not f.edge_sharp.any() and not f.vertex_sharp.any() and not f.face_touches_sharp.any()
        assert convex_polyhedron_planes(mesh.vertices, mesh.faces) is None
    torus = trimesh.creation.torus(1.0, 0.3)
    assert sharp_features(torus.vertices, torus.faces).edge_angle.min() < -5.0    # its inside is saddle-shaped


def test_cylinder_rims_are_creases_not_corners():
    mesh = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=64)
    f = sharp_features(mesh.vertices, mesh.faces)
    assert f.edge_sharp.sum() == 128                                         # two circles of 64 edges
    np.testing.assert_allclose(f.edge_angle[f.edge_sharp], 90.0, atol=1e-9)
    ends = mesh.vertices[f.edge_vertices[f.edge_sharp]]
    np.testing.assert_allclose(np.abs(ends[..., 2]), 0.5, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ends[..., :2], axis=-1), 1.0, atol=1e-12)
    assert f.vertex_sharp.sum() == 128 and not f.vertex_corner.any()         # the rim turns by 5.6 degrees only
    assert convex_polyhedron_planes(mesh.vertices, mesh.faces) is None       # the side is curved


def test_bent_crease_makes_corners():
    """A flat square pyramid: the side faces meet at ~11 degrees (smooth), the base edges are
    sharp; the base corners are on two sharp edges that turn by 90 degrees: corners."""
    mesh = trimesh.creation.cone(radius=1.0, height=0.1, sections=4)
    f = sharp_features(mesh.vertices, mesh.faces)
    assert f.edge_sharp.sum() == 4
    rim = np.isclose(np.linalg.norm(mesh.vertices[:, :2], axis=1), 1.0) & np.isclose(mesh.vertices[:, 2], 0.0)
    np.testing.assert_array_equal(f.vertex_corner, rim)
    np.testing.assert_array_equal(f.vertex_sharp, rim)


def test_l_shape_has_a_concave_edge():
    mesh = _l_shape()
    assert mesh.is_watertight and mesh.volume > 0
    f = sharp_features(mesh.vertices, mesh.faces)
    assert f.edge_sharp.sum() == 18
    concave = f.edge_angle < -30.0
    assert concave.sum() == 1
    np.testing.assert_allclose(f.edge_angle[concave], -90.0, atol=1e-9)
    np.testing.assert_allclose(mesh.vertices[f.edge_vertices[concave][0]][:, :2], [[1.0, 1.0]] * 2)
    assert f.vertex_corner.sum() == 12
    assert convex_polyhedron_planes(mesh.vertices, mesh.faces) is None


def test_dented_wall_is_not_planar():
    """A fine box whose top face has one vertex pushed in by 3 mm (1 m box): no edge gets sharp,
    the top patch's mean plane moves by ~1e-5 only (every vertex stays inside every plane), but
    the patch is not planar to 1e-5 of the diagonal: no polyhedron."""
    mesh = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    vertices, faces = mesh.vertices, mesh.faces
    for _ in range(4):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    poly = convex_polyhedron_planes(vertices, faces)
    assert poly is not None and len(poly.points) == 6
    top = np.flatnonzero(np.all(np.isclose(vertices, [0.0, 0.0, 0.5]), axis=1))[0]
    vertices = vertices.copy()
    vertices[top, 2] -= 3e-3
    assert sharp_features(vertices, faces).edge_sharp.sum() == 12 * 16
    assert convex_polyhedron_planes(vertices, faces) is None


def test_float32_box_far_from_the_origin():
    box = Box(center=[40.0, -25.0, 10.0], half_extents=[1.0, 0.5, 0.75], rotation=_rotation([0.0, 1.0, 1.0], 0.3))
    vertices, faces = box.surface_mesh()
    poly = convex_polyhedron_planes(vertices.astype(np.float32), faces)
    assert poly is not None and len(poly.points) == 6 and len(poly.pairs) == 12


def test_two_boxes_are_not_one_polyhedron():
    a = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    b = a.copy()
    b.apply_translation([3.0, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    assert sharp_features(both.vertices, both.faces).edge_sharp.sum() == 24
    assert convex_polyhedron_planes(both.vertices, both.faces) is None


def test_threshold():
    icosahedron = trimesh.creation.icosphere(subdivisions=0)                  # faces meet at 41.8 degrees
    f = sharp_features(icosahedron.vertices, icosahedron.faces)
    assert f.edge_sharp.all() and f.vertex_corner.all()
    poly = convex_polyhedron_planes(icosahedron.vertices, icosahedron.faces)
    assert poly is not None and len(poly.points) == 20 and len(poly.pairs) == 30
    assert not sharp_features(icosahedron.vertices, icosahedron.faces, angle_deg=45.0).edge_sharp.any()
    box = trimesh.creation.box()
    assert not sharp_features(box.vertices, box.faces, angle_deg=90.5).edge_sharp.any()
    for bad in (0.0, 180.0, -10.0, float("nan"), "steep", None):
        with pytest.raises(ValueError, match="sharp_angle_deg"):
            sharp_features(box.vertices, box.faces, angle_deg=bad)
        with pytest.raises(ValueError, match="sharp_angle_deg"):
            convex_polyhedron_planes(box.vertices, box.faces, angle_deg=bad)


def test_open_mesh_is_refused():
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match="not closed"):
        sharp_features(box.vertices, np.asarray(box.faces)[:-1])
