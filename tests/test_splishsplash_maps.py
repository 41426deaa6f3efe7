"""tools/splishsplash_maps.py: SPlisHSPlasH 2.19.0's map build times and rho_B at chosen points.

Skipped without pysplishsplash (a benchmark-only dependency). Tiny maps on coarse icospheres; each
SPlisHSPlasH run is made once per module.
"""
import importlib.util
import itertools
import math
import pathlib

import numpy as np
import pytest

from taichi_tube.reference.ground_truth import rho_b_sphere

_PATH = pathlib.Path(__file__).resolve().parents[1] / "tools" / "splishsplash_maps.py"
_SPEC = importlib.util.spec_from_file_location("splishsplash_maps", _PATH)
spm = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(spm)

pytestmark = pytest.mark.skipif(not spm.sps.available(), reason="pysplishsplash is not installed "
                                "(pip install pysplishsplash==2.19.0, a benchmark-only dependency)")

R_PARTICLE = 0.05                       # h = 0.2 around a unit sphere
H = 4 * R_PARTICLE
D_OVER_H = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
N_DIRS = 2


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("icospheres")
    return {n: spm.icosphere_obj(n, folder) for n in (2, 3)}


@pytest.fixture(scope="module")
def times(meshes):
    return spm.map_construction_times(meshes[2], R_PARTICLE, 8, methods=(1, 2, 3))


def test_map_times_are_positive(times):
    assert sorted(times["methods"]) == [1, 2, 3]
    for method, t in times["methods"].items():
        for name in (spm.SDF_PHASE, spm.MAP_PHASES[method], "boundary_init_ms"):
            assert math.isfinite(t[name]) and t[name] > 0, (method, name, t)


def test_map_grid_is_read_back(times, meshes):
    """The logged grid is the requested one, on the mesh box grown by 8 h per side."""
    lo, hi, n_faces = spm.mesh_info(meshes[2])
    assert n_faces == 20 * 4 ** 2 and times["resolution"] == [8, 8, 8]
    np.testing.assert_allclose(times["domain_min"], lo - 8 * H, atol=1e-5)
    np.testing.assert_allclose(times["domain_max"], hi + 8 * H, atol=1e-5)
    np.testing.assert_allclose(times["cell_over_h"], (hi - lo + 16 * H) / 8 / H, rtol=1e-5)


def test_default_resolution_is_splishsplash_own(meshes):
    """Without "mapResolution" in the scene SPlisHSPlasH builds the documented default grid."""
    res = spm.map_construction_times(meshes[2], R_PARTICLE, None, methods=(3,))
    assert tuple(res["resolution"]) == spm.DEFAULT_MAP_RESOLUTION


@pytest.mark.parametrize("n", [(1, 1, 1), (2, 3, 4), (5, 1, 2)])
def test_map_nodes_counts_cubic_lagrange_nodes(n):
    """Brute force: nodes sit at thirds of a cell, with at most one coordinate off the corners."""
    axes = [np.arange(3 * k + 1) for k in n]
    count = sum(1 for p in itertools.product(*axes) if sum(c % 3 != 0 for c in p) <= 1)
    assert spm.map_nodes(n) == count


@pytest.fixture(scope="module")
def probe(meshes):
    pts, _ = spm.sphere_points(D_OVER_H, N_DIRS, H, 1.0, seed=1)
    res = spm.resolution_for_cell(meshes[3], H, 1.0)
    values = {(m, o): spm.boundary_density_at(meshes[3], R_PARTICLE, res, m, o, pts) for m, o in ((1, 0), (3, 2))}
    return pts, res, values


def test_boundary_density_one_finite_value_per_point(probe):
    pts, _, values = probe
    for v in values.values():
        assert v.shape == (len(pts),) and np.all(np.isfinite(v))


def test_boundary_density_decreases_away_from_the_sphere(probe):
    _, _, values = probe
    for key, v in values.items():
        rows = v.reshape(N_DIRS, len(D_OVER_H))
        assert np.all(np.diff(rows, axis=1) <= 1e-7), (key, rows)
        assert np.all(np.diff(rows[:, :3], axis=1) < 0), (key, rows)


def test_boundary_density_near_the_exact_sphere_integral(probe):
    """A 1 h map on a 1280-face icosphere is coarse; within 0.1 of the exact value where it is large
    (a lost 0.8 factor, a swapped particle or a sign slip is off by more)."""
    _, _, values = probe
    exact = rho_b_sphere(D_OVER_H * H, 1.0, H)
    near = D_OVER_H <= 0.5
    for key, v in values.items():
        err = v.reshape(N_DIRS, len(D_OVER_H)) - exact
        assert np.abs(err[:, near]).max() < 0.1, (key, err)


def test_value_belongs_to_its_point(probe, meshes):
    """Reversing the points reverses the values: particle i is point i (z-sort off, .pda order)."""
    pts, res, values = probe
    flipped = spm.boundary_density_at(meshes[3], R_PARTICLE, res, 3, 2, pts[::-1])
    np.testing.assert_array_equal(flipped, values[(3, 2)][::-1])


def test_volume_map_boundary_particle_per_point(probe, meshes):
    """Method 2 (volume maps): per point at 0 < d < h a boundary particle of volume V_B > 0, falling away
    from the sphere, at x_b = x - max(d + r/2, 2r) n (n radial; within 0.2 r: a 1 h map of a 1280-face
    icosphere); reversing the points reverses both."""
    pts, res, _ = probe
    volume, x_b, _, _ = spm.boundary_volume_at(meshes[3], R_PARTICLE, res, pts)
    assert volume.shape == (len(pts),) and x_b.shape == (len(pts), 3)
    rows = volume.reshape(N_DIRS, len(D_OVER_H))
    assert np.all(rows > 0) and np.all(np.diff(rows, axis=1) < 0), rows
    d = np.linalg.norm(pts, axis=1) - 1.0
    normal = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    expected = pts - np.maximum(d + 0.5 * R_PARTICLE, 2.0 * R_PARTICLE)[:, None] * normal
    assert np.abs(x_b - expected).max() < 0.2 * R_PARTICLE
    flipped, flipped_x, _, _ = spm.boundary_volume_at(meshes[3], R_PARTICLE, res, pts[::-1])
    np.testing.assert_array_equal(flipped, volume[::-1])
    np.testing.assert_array_equal(flipped_x, x_b[::-1])


@pytest.mark.parametrize("kw, word", [({"method": 2}, "method"), ({"points": np.zeros((3, 2))}, "points"),
                                      ({"points": np.full((1, 3), 9.0)}, "domain"),
                                      ({"resolution": (4, 4)}, "resolution"),
                                      ({"tube_map_order": 3}, "tube_map_order")])
def test_bad_input_names_the_parameter(meshes, kw, word):
    args = dict(mesh_path=meshes[2], particle_radius=R_PARTICLE, resolution=8, method=3, tube_map_order=2,
                points=np.array([[1.1, 0.0, 0.0]]))
    args.update(kw)
    with pytest.raises(ValueError, match=word):
        spm.boundary_density_at(**args)


def test_bad_methods_for_times(meshes):
    with pytest.raises(ValueError, match="methods"):
        spm.map_construction_times(meshes[2], R_PARTICLE, 8, methods=(0,))
