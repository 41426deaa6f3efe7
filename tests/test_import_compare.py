"""tools/import_compare.py's quantities on synthetic particles (no simulator runs): the surge front, the inner
front, the centre of mass, a body's centre, the largest gap between two sampled curves, and the scene change that
makes SPlisHSPlasH run what the import carries over. Expected values are worked out by hand."""
import importlib.util
import math
import pathlib
import sys

import numpy as np
import pytest

_TOOLS = pathlib.Path(__file__).resolve().parents[1] / "tools"
sys.path.insert(0, str(_TOOLS))
_SPEC = importlib.util.spec_from_file_location("import_compare", _TOOLS / "import_compare.py")
ic = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(ic)


def test_surge_front_is_the_99th_percentile_along_the_direction():
    # x = 0, 1, ..., 99: the 99th percentile sits 0.99 * 99 = 98.01 places in, between 98 and 99
    x = np.zeros((100, 3))
    x[:, 0] = np.random.default_rng(1).permutation(100)
    x[:, 1] = 50.0                                                 # off the direction: no effect
    assert ic.front(x, (2, 0, 0)) == pytest.approx(98.01)          # the direction need not be unit
    assert ic.front(x, (1, 0, 0), q=100) == pytest.approx(99.0)    # q = 100: the largest x
    assert ic.front(x, (-1, 0, 0), q=100) == pytest.approx(0.0)    # flowing towards -x: its front is x = 0


def test_inner_front_is_the_fluid_nearest_the_mid_plane():
    # two columns at x = +-(1 + k / 10), k = 0..49, on the plane z = x: |x . (1, 0, 1)/sqrt 2| = sqrt 2 (1 + k/10);
    # 100 values, each twice: the 1st percentile (0.99 places in) is the smallest, sqrt 2
    k = np.arange(50) / 10.0
    s = np.concatenate([1 + k, -(1 + k)])
    x = np.stack([s, np.zeros_like(s), s], axis=1)
    assert ic.inner_front(x, (1, 0, 1)) == pytest.approx(math.sqrt(2.0))
    assert ic.inner_front(x, (1, 0, 1), q=100) == pytest.approx(math.sqrt(2.0) * 5.9)


def test_centre_and_body_quantities_of_a_scene():
    x = np.array([[0.0, 1.0, 0.0], [2.0, 3.0, 0.0], [4.0, 8.0, 0.0]])
    bodies = np.array([[np.nan] * 3, [0.1, 2.0, 0.0], [-0.2, 3.0, 0.0], [0.4, 1.0, 0.0]])
    series = {"t": np.array([0.0, 0.1]), "x": np.stack([x, x + [0.0, -1.0, 0.0]]), "bodies": np.stack([bodies] * 2)}
    q = ic.curves("DamBreakWithObjects", series)
    np.testing.assert_allclose(q["sphere centre y"], [2.0, 2.0])          # RigidBodies[1], the sphere
    np.testing.assert_allclose(q["torus centre y"], [1.0, 1.0])           # RigidBodies[3]
    g = ic.curves("GridModel_NoginaSellan2026", series)
    np.testing.assert_allclose(g["fluid centre x (down the slope)"], [2.0, 2.0])
    np.testing.assert_allclose(g["fluid centre y"], [4.0, 3.0])           # (1 + 3 + 8) / 3, then 1 lower


def test_max_gap_interpolates_the_reference_and_ignores_samples_past_it():
    # a = 2 t at 0, 0.3, 0.6, 1.2; b = 2.5 t sampled at 0, 0.5, 1 (linear: interpolation exact): the gap 0.5 t
    # is largest at t = 0.6 inside b's span; t = 1.2 lies past it and is left out
    gap = ic.max_gap([0.0, 0.3, 0.6, 1.2], [0.0, 0.6, 1.2, 2.4], np.array([0.0, 0.5, 1.0]), [0.0, 1.25, 2.5])
    assert gap == pytest.approx(0.3)


def test_as_imported_switches_off_the_viscosity_the_import_leaves_out():
    doc = {"Materials": [{"id": "Fluid", "viscosityMethod": 1, "Standard viscosity": {"viscosity": 0.01}}]}
    assert ic.as_imported(doc)["Materials"][0]["viscosityMethod"] == 0
    assert ic.as_imported({"Configuration": {}}) == {"Configuration": {}}
