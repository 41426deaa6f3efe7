"""Narrow-band refresh of a deforming mesh's grid (MeshSDF.refresh, MeshSet.refresh) against full builds.

Each object holds the same mesh twice on identical grids: mesh 0 follows a sequence of deformations by
refresh (narrow while every vertex moved by less than band - spacing since the last build, else full),
mesh 1 is rebuilt from scratch at every pose.  The sequence: an icosphere pulsating by 3 % of its radius
per refresh, a translation, a non-uniform stretch, a jump longer than the band (a narrow refresh would
leave far nodes on the wrong side: it must fall back to a full build), and pulsation again.  Every node
field of mesh 0 must equal mesh 1's bit for bit (for grid-value meshes, node_rho and node_grad too),
and the band list must hold exactly the BAND rows.  Full builds are checked against brute force in
test_mesh_sdf.py."""
import numpy as np
import pytest
import trimesh

from taichi_tube.boundary import tube
from taichi_tube.geometry.mesh_layout import MeshLayout
from taichi_tube.geometry.mesh_sdf import BAND, MeshSDF
from taichi_tube.solids.mesh_set import MeshSet, MeshSpec

SPHERE = trimesh.creation.icosphere(subdivisions=3, radius=1.0)     # 1280 faces
CENTRE = np.array([0.01, -0.02, 0.03])


def poses(limit):
    """(vertices, moved) along the sequence, ``limit = band - spacing``; ``moved``: the largest vertex
    displacement from the pose before (numpy), which decides narrow (< limit) or full."""
    u = SPHERE.vertices
    shift = 0.5 * limit * np.array([0.5, -0.3, 0.2]) / np.linalg.norm([0.5, -0.3, 0.2])
    seq = [CENTRE + (1.0 + 0.03 * np.sin(1.3 * k)) * u for k in range(1, 5)]
    seq.append(seq[-1] + shift)                                            # translation
    seq.append(CENTRE + shift + u * np.array([1.06, 0.95, 1.03]))          # stretch
    seq.append(seq[-1] + np.array([2.5 * limit, 0.0, 0.0]))               # beyond the band
    seq.append(CENTRE + shift + np.array([2.5 * limit, 0.0, 0.0]) + 1.02 * u)
    before = [CENTRE + u] + seq[:-1]
    return [(v, float(np.max(np.linalg.norm(v - b, axis=1)))) for v, b in zip(seq, before)]


def assert_same_nodes(sdf, narrow_fields, full_fields, pose):
    for name, full in full_fields.items():
        np.testing.assert_array_equal(narrow_fields[name], full, err_msg=f"pose {pose}: {name}")
    for m in (0, 1):
        state = sdf.node_fields(m)["state"].reshape(-1)
        np.testing.assert_array_equal(sdf.band_list(m), np.flatnonzero(state == BAND), err_msg=f"pose {pose}, mesh {m}")


# ----------------------------------------------------------------------------- MeshSDF alone

SPACING, BAND_WIDTH = 0.08, 0.2


@pytest.fixture(scope="module")
def twins():
    layout = MeshLayout([(len(SPHERE.vertices), SPHERE.faces)] * 2)
    box = (CENTRE - 1.9, CENTRE + 1.9, SPACING, BAND_WIDTH)                # holds every pose
    sdf = MeshSDF(layout, [box, box])
    for m in (0, 1):
        layout.set_vertices(m, CENTRE + SPHERE.vertices)
        sdf.build(m)
    return sdf


def test_a_first_refresh_is_a_full_build():
    layout = MeshLayout([(len(SPHERE.vertices), SPHERE.faces)])
    sdf = MeshSDF(layout, [(CENTRE - 1.5, CENTRE + 1.5, SPACING, BAND_WIDTH)])
    layout.set_vertices(0, CENTRE + SPHERE.vertices)
    assert sdf.refresh(0) is False
    assert sdf.refresh(0) is True                # nothing moved
    sdf.invalidate_band(0)                       # node fields written from elsewhere
    assert sdf.refresh(0) is False


def test_narrow_refreshes_equal_full_builds(twins):
    sdf = twins
    expected = []
    for pose, (v, moved) in enumerate(poses(BAND_WIDTH - SPACING)):
        for m in (0, 1):
            sdf.layout.set_vertices(m, v)
        narrow = sdf.refresh(0)
        sdf.build(1)
        assert narrow == (moved < BAND_WIDTH - SPACING), f"pose {pose}: moved {moved}"
        expected.append(narrow)
        assert_same_nodes(sdf, sdf.node_fields(0), sdf.node_fields(1), pose)
    assert expected == [True] * 6 + [False, True]


# ----------------------------------------------------------------------------- MeshSet: grid values too

H = 0.15


@pytest.fixture(scope="module")
def mesh_twins():
    """Two grid-value spheres on identical grids, sized (spec vertices 1.4 R) to hold every pose."""
    specs = [MeshSpec(name, CENTRE + 1.4 * SPHERE.vertices, SPHERE.faces, boundary_values="grid", cache=False)
             for name in ("narrow", "full")]
    meshes = MeshSet(specs, H, evaluate=tube.tube_func(2, 5.0, 1.0, 0.8))
    for m in (0, 1):
        meshes.set_vertices(m, CENTRE + SPHERE.vertices)
        meshes.refresh(m)
    return meshes


def values(meshes, m):
    rows = slice(meshes.value_begin[m], meshes.value_begin[m + 1])
    curvature = dict(zip(("H", "K", "curvature_normal"), meshes.curvature.to_numpy(m)))
    return dict(meshes.sdf.node_fields(m), rho=meshes.node_rho.to_numpy()[rows],
                grad=meshes.node_grad.to_numpy()[rows], **curvature)


def test_mesh_set_narrow_refreshes_equal_full_builds(mesh_twins):
    meshes = mesh_twins
    g = meshes.sdf.grids[0]
    limit = g.band - g.spacing
    timings = {}
    for pose, (v, moved) in enumerate(poses(limit)):
        for m in (0, 1):
            meshes.set_vertices(m, v)
        meshes.refresh(0, timings=timings)
        meshes.sdf.invalidate_band(1)                    # mesh 1: a full build every time
        meshes.refresh(1)
        assert ("narrow band" in meshes.log[0]) == (moved < limit), f"pose {pose}: moved {moved}"
        assert "narrow band" not in meshes.log[1]
        narrow_fields = values(meshes, 0)
        full_fields = values(meshes, 1)
        assert np.any(full_fields["rho"] > 0) and np.any(full_fields["grad"] != 0)
        assert_same_nodes(meshes.sdf, narrow_fields, full_fields, pose)
    assert set(timings) == {"sdf", "curvature", "values"} and all(t > 0 for t in timings.values())
    assert meshes.narrow_refreshes == [7, 0]


def test_curvature_fit_skipped_only_when_asked(mesh_twins):
    """fit_curvature False (a boundary method that reads no H, K): a refresh keeps H and K but renews the
    normals; True again: H and K follow the scaling (the quadric fit is scale-covariant: scaled by 1.2,
    H / 1.2 and K / 1.44 at every vertex)."""
    meshes = mesh_twins
    meshes.set_vertices(0, CENTRE + SPHERE.vertices)
    meshes.refresh(0)
    H_before, K_before, _ = meshes.curvature.to_numpy(0)
    try:
        meshes.fit_curvature = False
        meshes.set_vertices(0, CENTRE + 1.2 * SPHERE.vertices)
        meshes.refresh(0)
        H, K, normal = meshes.curvature.to_numpy(0)
        np.testing.assert_array_equal(H, H_before)
        np.testing.assert_array_equal(K, K_before)
        meshes.fit_curvature = True
        meshes.refresh(0)
        H, K, _ = meshes.curvature.to_numpy(0)
        np.testing.assert_allclose(H, H_before / 1.2, rtol=1e-3)
        np.testing.assert_allclose(K, K_before / 1.44, rtol=2e-3)
        assert np.all(np.abs(H_before - 1.0) < 0.05)            # a unit sphere before
    finally:
        meshes.fit_curvature = True
