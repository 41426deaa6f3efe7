"""Density-map quadrature (Koschier & Bender 2017) against the exact integral of Eq. 8."""
import numpy as np
import pytest
import taichi as ti

from taichi_tube.boundary.density_map import DensityMapQuadrature
from taichi_tube.reference import ground_truth as gt

H_SUPPORT = 0.1
RADIUS = 0.5                         # h/R = 0.2
D = np.linspace(-0.5, 1.0, 7) * H_SUPPORT


@ti.func
def plane_phi(x):
    return x[1]


@ti.func
def sphere_phi(x):
    return x.norm() - RADIUS


def _evaluate(quadrature, phi_fn, points):
    field = ti.Vector.field(3, ti.f64, len(points))
    out = ti.field(ti.f64, len(points))
    field.from_numpy(points)

    @ti.kernel
    def run(h: ti.f64):
        for i in field:
            out[i] = quadrature.evaluate(field[i], h, phi_fn)

    run(H_SUPPORT)
    return out.to_numpy()


@pytest.fixture(scope="module")
def quadratures():
    return {n: DensityMapQuadrature(n) for n in (8, 16, 32)}


def test_plane_error_falls_with_nodes(quadratures):
    points = np.stack([np.zeros_like(D), D, np.zeros_like(D)], axis=1)
    exact = gt.rho_b_plane(D, H_SUPPORT)
    errors = [np.max(np.abs(_evaluate(q, plane_phi, points) - exact)) for q in quadratures.values()]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 5e-3


def test_sphere_matches_exact_integral(quadratures):
    points = np.stack([RADIUS + D, np.zeros_like(D), np.zeros_like(D)], axis=1)
    exact = gt.rho_b_sphere(D, RADIUS, H_SUPPORT)
    assert np.max(np.abs(_evaluate(quadratures[32], sphere_phi, points) - exact)) < 5e-3


def test_bad_node_count_is_rejected():
    with pytest.raises(ValueError, match="n"):
        DensityMapQuadrature(0)
