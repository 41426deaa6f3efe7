"""Mesh loading, checks, repair, placement and procedural shapes (taichi_tube.io.meshes).

The broken meshes are hand-made variants of one tetrahedron, written by hand as OBJ, ASCII STL
(each triangle's corners stored separately, so loading must merge them) or ASCII PLY.
"""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from taichi_tube.geometry.transforms import transform_vertices
from taichi_tube.io.meshes import (MeshError, contains, load_mesh, mesh_problems, procedural_mesh, repair_mesh,
                                   signed_volume)

# Unit right tetrahedron; every face counter-clockwise seen from outside (checked below).
TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
TETRA_VOLUME = 1.0 / 6.0
FORMATS = ["obj", "stl", "ply"]


def write_mesh(path, vertices, faces):
    fmt, vertices, faces = path.suffix[1:], np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    if fmt == "obj":
        text = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in vertices.tolist())
        text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    elif fmt == "stl":
        text = "solid test\n"
        for face in faces:
            text += "facet normal 0 0 0\nouter loop\n"
            text += "".join(f"vertex {x!r} {y!r} {z!r}\n" for x, y, z in vertices[face].tolist())
            text += "endloop\nendfacet\n"
        text += "endsolid test\n"
    else:
        text = (f"ply\nformat ascii 1.0\nelement vertex {len(vertices)}\nproperty float64 x\nproperty float64 y\n"
                f"property float64 z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\n"
                f"end_header\n")
        text += "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in vertices.tolist())
        text += "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
    path.write_text(text)
    return path


def triangles(vertices, faces) -> set:
    """Faces as vertex coordinates, each rotated to start at its smallest corner (keeps the
    winding, forgets vertex numbering and face order)."""
    out = set()
    for tri in np.asarray(vertices)[np.asarray(faces)]:
        rows = [tuple(np.round(p, 12)) for p in tri]
        k = rows.index(min(rows))
        out.add(tuple(rows[k:] + rows[:k]))
    return out


def outward_from(vertices, faces, center) -> np.ndarray:
    """Per face: does its right-hand normal point away from ``center`` (a point inside a convex solid)?"""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.einsum("ij,ij->i", normal, tri.mean(axis=1) - center) > 0


def load_error(path, **kwargs) -> str:
    with pytest.raises(MeshError) as info:
        load_mesh(path, **kwargs)
    text = str(info.value)
    assert str(path) in text, "every message names the file"
    return text


# ----------------------------------------------------------------------------- hand-made meshes

def test_the_reference_tetrahedron_is_outward():
    assert np.all(outward_from(TETRA_V, TETRA_F, TETRA_V.mean(axis=0)))
    assert mesh_problems(TETRA_V, TETRA_F) == []
    assert signed_volume(TETRA_V, TETRA_F) == pytest.approx(TETRA_VOLUME)


def open_tetra():                 # a face removed: 3 open edges
    return TETRA_V, TETRA_F[1:]


def flipped_face():               # one face wound against its three neighbours
    f = TETRA_F.copy()
    f[2] = f[2, ::-1]
    return TETRA_V, f


def inside_out():
    return TETRA_V, TETRA_F[:, ::-1]


def two_tetrahedra_sharing_an_edge():
    # the second is the first turned 180 degrees about the x axis: they share only edge 0-1
    v = np.vstack([TETRA_V, [[0, -1, 0], [0, 0, -1]]])
    second = np.where(TETRA_F == 2, 4, np.where(TETRA_F == 3, 5, TETRA_F))
    return v, np.vstack([TETRA_F, second])


def zero_area_face():
    # face 0-1-3 split at the midpoint M (vertex 4) of edge 0-1; the sliver 0-1-M closes the
    # T-junction: closed, manifold, consistent, but with zero area
    v = np.vstack([TETRA_V, [[0.5, 0, 0]]])
    f = np.array([[0, 2, 1], [0, 4, 3], [4, 1, 3], [0, 3, 2], [1, 2, 3], [0, 1, 4]])
    return v, f


@pytest.mark.parametrize("fmt", FORMATS)
def test_valid_mesh_loads_from_every_format(tmp_path, fmt):
    v, f = load_mesh(write_mesh(tmp_path / f"tetra.{fmt}", TETRA_V, TETRA_F))
    assert v.dtype == np.float64 and f.dtype == np.int32 and v.shape == (4, 3) and f.shape == (4, 3)
    assert triangles(v, f) == triangles(TETRA_V, TETRA_F)     # STL corners merged, winding kept


BROKEN = {   # case: (mesh, the problem's key phrase, further phrases of the message)
    "open": (open_tetra, "not watertight", ["3 open (boundary) edge(s)", "close the holes"]),
    "flipped": (flipped_face, "inconsistent winding", ["1 face(s) wound opposite", "(faces 2)", "flip them"]),
    "non_manifold": (two_tetrahedra_sharing_an_edge, "non-manifold",
                     ["1 non-manifold edge(s) shared by more than 2 faces", "(0, 0, 0)", "(1, 0, 0)"]),
    "inside_out": (inside_out, "inside out", [f"signed volume {-TETRA_VOLUME:.4g} < 0", "flip every face"]),
    "degenerate": (zero_area_face, "degenerate", ["1 degenerate (zero-area) face(s) (faces 5)", "remove them"]),
}


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("case", list(BROKEN))
def test_each_problem_is_named_with_its_fix(tmp_path, case, fmt):
    make, key, phrases = BROKEN[case]
    text = load_error(write_mesh(tmp_path / f"{case}.{fmt}", *make()))
    assert all(p in text for p in phrases), text
    assert [k for _, k, _ in BROKEN.values() if k in text] == [key], "exactly this one problem is reported"
    assert ("repair cannot fix" if case == "non_manifold" else "repair=True") in text


@pytest.mark.parametrize("case", ["open", "flipped", "inside_out"])
def test_repair_restores_the_tetrahedron(tmp_path, case):
    path = write_mesh(tmp_path / f"{case}.obj", *BROKEN[case][0]())
    v, f = load_mesh(path, repair=True)
    assert triangles(v, f) == triangles(TETRA_V, TETRA_F)


def test_repair_drops_a_face_with_a_repeated_vertex(tmp_path):
    path = write_mesh(tmp_path / "sliver.ply", TETRA_V, np.vstack([TETRA_F, [[0, 0, 1]]]))
    assert "degenerate" in load_error(path)
    v, f = load_mesh(path, repair=True)
    assert triangles(v, f) == triangles(TETRA_V, TETRA_F)


def test_repair_fills_a_large_hole_and_keeps_the_volume():
    v, f = procedural_mesh("icosphere", radius=1.0, subdivisions=3)
    cap = v[f].mean(axis=1)[:, 2] > 0.8                  # a polar cap of faces removed
    assert cap.sum() > 10 and "not watertight" in mesh_problems(v, f[~cap])[0]
    rv, rf = repair_mesh(v, f[~cap])
    # the cap's boundary loop is closed by a flat fan: the volume lost is below the cap's volume
    h = 1.0 - v[f[cap]].reshape(-1, 3)[:, 2].min()
    cap_volume = math.pi * h * h * (3.0 - h) / 3.0
    assert 0.0 < signed_volume(v, f) - signed_volume(rv, rf) < cap_volume
    assert trimesh.Trimesh(rv, rf, process=False).is_watertight


def test_repair_raises_on_what_it_cannot_fix(tmp_path):
    text = load_error(write_mesh(tmp_path / "two.obj", *two_tetrahedra_sharing_an_edge()), repair=True)
    assert "still invalid after repair" in text and "non-manifold" in text
    # the zero-area sliver closes a T-junction: removing it opens a hole whose fill is the sliver again
    text = load_error(write_mesh(tmp_path / "sliver.obj", *zero_area_face()), repair=True)
    assert "still invalid after repair" in text and "degenerate" in text


def test_repair_is_only_done_when_asked(tmp_path):
    path = write_mesh(tmp_path / "flipped.stl", *flipped_face())
    assert "inconsistent winding" in load_error(path)
    load_mesh(path, repair=True)


@pytest.mark.parametrize("name, text, fix", [
    ("absent.obj", None, "mesh file not found"),
    ("empty.obj", "", "holds no triangles"),
    ("points.obj", "v 0 0 0\nv 1 0 0\n", "holds no triangles"),
    ("bad.ply", "not a ply\n", "cannot read the mesh"),
    ("mesh.xyz", "1 2 3\n", "unsupported mesh format '.xyz'"),
])
def test_unusable_files(tmp_path, name, text, fix):
    if text is not None:
        (tmp_path / name).write_text(text)
    assert fix in load_error(tmp_path / name)


# ----------------------------------------------------------------------------- placement, hash

def test_scale_rotation_translation(tmp_path):
    path = write_mesh(tmp_path / "tetra.obj", TETRA_V, TETRA_F)
    s, t = np.array([2.0, 3.0, 4.0]), np.array([1.0, -2.0, 0.5])
    v, f = load_mesh(path, scale=s, rotation_deg=[0, 0, 90], translation=t)
    # 90 degrees about z: (x, y, z) -> (-y, x, z), applied after the scale
    x = TETRA_V * s
    expected = np.stack([-x[:, 1], x[:, 0], x[:, 2]], axis=1) + t
    assert triangles(v, f) == triangles(expected, TETRA_F)
    assert signed_volume(v, f) == pytest.approx(TETRA_VOLUME * np.prod(s))   # still outward
    v2, _ = load_mesh(path, scale=2.5)
    assert triangles(v2, f) == triangles(TETRA_V * 2.5, TETRA_F)
    with pytest.raises(ValueError, match="scale must be a positive number"):
        transform_vertices(TETRA_V, scale=[1, -1, 1])


def test_meshes_import_without_the_scene_config():
    # io.meshes sits below config (config's mesh solid loads through it), never the other way round
    code = "import sys, taichi_tube.io.meshes; assert 'taichi_tube.config' not in sys.modules, sorted(sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


# ----------------------------------------------------------------------------- procedural, inside test

R = 0.5
PROCEDURAL = [
    # kind, params, centre-inside-convex?, volume of the smooth shape, relative tolerance
    ("icosphere", dict(radius=R, subdivisions=3), True, 4 / 3 * math.pi * R ** 3, 0.02),
    ("uv_sphere", dict(radius=R, count=24), True, 4 / 3 * math.pi * R ** 3, 0.03),
    ("capsule", dict(radius=R, height=1.0, count=[24, 24]), True, math.pi * R * R * (1.0 + 4 / 3 * R), 0.03),
    ("cylinder", dict(radius=R, height=1.0, sections=24), True, math.pi * R * R, 0.03),
    ("torus", dict(major_radius=1.0, minor_radius=0.2, sections=[48, 24]), False, 2 * math.pi ** 2 * 0.04, 0.03),
    ("box", dict(extents=[1.0, 2.0, 3.0]), True, 6.0, 1e-12),
]


@pytest.mark.parametrize("kind, params, convex, volume, rtol", PROCEDURAL)
def test_procedural_meshes_are_closed_and_outward(kind, params, convex, volume, rtol):
    v, f = procedural_mesh(kind, **params)
    assert v.dtype == np.float64 and f.dtype == np.int32
    tm = trimesh.Trimesh(v, f, process=False)             # trimesh's own checks, independent of ours
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert tm.volume == pytest.approx(volume, rel=rtol)
    if convex:
        assert np.all(outward_from(v, f, np.zeros(3)))
    assert mesh_problems(v, f) == []


@pytest.mark.parametrize("kind, params, fix", [
    ("cone", dict(radius=1.0), "unknown kind 'cone'; use one of icosphere"),
    ("capsule", dict(radius=1.0), "missing a required argument: 'height'"),
    ("box", dict(extents=[1, 0, 1]), "extents[1] must be > 0"),
    ("torus", dict(major_radius=0.2, minor_radius=0.3), "minor_radius must be < major_radius"),
    ("cylinder", dict(radius=1.0, height=1.0, sections=2), "sections must be a whole number >= 3"),
    ("icosphere", dict(radius=1.0, subdivisions=9), "subdivisions must be a whole number in 0..7"),
])
def test_procedural_parameters_are_checked(kind, params, fix):
    with pytest.raises(ValueError) as info:
        procedural_mesh(kind, **params)
    assert fix in str(info.value)


def test_contains_matches_the_analytic_solids(rng):
    v, f = procedural_mesh("box", extents=[1.0, 2.0, 3.0])
    pts = rng.uniform(-2.0, 2.0, (400, 3))
    assert np.array_equal(contains(v, f, pts), np.all(np.abs(pts) < [0.5, 1.0, 1.5], axis=1))
    v, f = procedural_mesh("torus", major_radius=1.0, minor_radius=0.3, sections=[48, 24])
    pts = rng.uniform(-1.5, 1.5, (400, 3))
    tube = np.hypot(np.hypot(pts[:, 0], pts[:, 1]) - 1.0, pts[:, 2])      # distance to the core circle
    clear = np.abs(tube - 0.3) > 0.02                                     # off the faceted surface
    assert clear.sum() > 300
    assert np.array_equal(contains(v, f, pts[clear]), tube[clear] < 0.3)
