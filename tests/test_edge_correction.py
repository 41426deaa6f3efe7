"""The concave-edge correction C(a, b) of the face-sum rho_B (boundary/edge_correction.py): its
quadrature against brute force, Monte Carlo and itself, the table's symmetry and support, and the
Catmull-Rom interpolation (Taichi against its numpy twin, gradient against finite differences)."""
import math

import mpmath
import numpy as np
import pytest
import taichi as ti

from taichi_tube.boundary import edge_correction as ec
from taichi_tube.boundary.tube import rho_b
from taichi_tube.reference import ground_truth as gt
from taichi_tube.sph.kernel import cubic_w_np

H = 0.04                          # a physical support radius: C is dimensionless, evaluated at a/h, b/h
FACTOR = 5.0
CUT = 1.0 + 1.0 / FACTOR          # C = 0 once a or b >= CUT (in units of h)
MC_POINTS = [(0.25, 0.25), (0.4, 0.3), (0.6, 0.2), (0.1, 0.5), (-0.2, 0.3), (0.05, -0.1)]
MC_SAMPLES = 4_000_000


def _edge_phi(x):
    """Exact SDF of the solid around the fluid quarter-space x, y > 0 (the box SDF formula)."""
    u, v = x[..., 0], x[..., 1]
    inside = np.minimum(u, v)
    outside = -np.hypot(np.minimum(u, 0.0), np.minimum(v, 0.0))
    return np.where((u > 0.0) & (v > 0.0), inside, outside)


def _excess(x, h):
    """The face sum's over-count density gamma(u) + gamma(v) - gamma(Phi) at points x (..., 3)."""
    g = lambda s: gt.gamma(s, h, FACTOR)
    return g(x[..., 0]) + g(x[..., 1]) - g(_edge_phi(x))


@pytest.fixture(scope="module")
def excess_mc():
    """{(a, b): (mean, stderr)}: Monte Carlo of int E W over the kernel ball at (a h, b h, 0)."""
    rng = np.random.default_rng(2024)
    volume = 4.0 / 3.0 * math.pi * H ** 3
    out = {}
    for a, b in MC_POINTS:
        total = total_sq = 0.0
        for _ in range(MC_SAMPLES // 1_000_000):
            direction = rng.standard_normal((1_000_000, 3))
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            r = H * rng.random(1_000_000) ** (1.0 / 3.0)
            f = _excess(np.array([a * H, b * H, 0.0]) + direction * r[:, None], H) * cubic_w_np(r, H)
            total, total_sq = total + f.sum(), total_sq + (f * f).sum()
        mean = total / MC_SAMPLES
        var = total_sq / MC_SAMPLES - mean * mean
        out[(a, b)] = (volume * mean, volume * math.sqrt(var / MC_SAMPLES))
    return out


@pytest.fixture(scope="module")
def corr():
    return ec.EdgeCorrection(FACTOR)


# ----------------------------------------------------------------------------- the integral


def test_elliptic_integral_matches_mpmath():
    phi = np.array([0.3, 1.5, 2.5, -1.2, 4.0, 1.0, 1.5707, -3.0])
    m = np.array([0.5, 0.999, 0.7, 0.2, 1.0, 0.0, 1.0 - 1e-12, 0.95])
    ours = ec._ellipeinc(phi, m, 1.0 - m * np.sin(phi) ** 2)
    ref = [float(mpmath.ellipe(p, q)) for p, q in zip(phi, m)]
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


def test_angular_integral_against_brute_force():
    """The closed-form arcs against a midpoint sum of E on the circle (periodic: error ~ 1/N^2)."""
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-0.6, 1.0, 8), rng.uniform(-0.6, 1.0, 8)
    rho = rng.uniform(0.02, 1.0, 8)
    a[:2], b[:2] = 0.0, 0.2                  # centres on kink lines
    theta = (np.arange(200_000) + 0.5) * (2.0 * np.pi / 200_000)
    for ai, bi, ri in zip(a, b, rho):
        pts = np.stack([ai + ri * np.cos(theta), bi + ri * np.sin(theta), 0.0 * theta], axis=-1)
        brute = np.mean(_excess(pts, 1.0)) * 2.0 * np.pi
        assert abs(ec._angular_integral(ai, bi, ri, FACTOR) - brute) < 1e-8


def test_quadrature_converged():
    c = 1.0 / FACTOR
    a = np.array([0.25, 0.4, c, 0.0, -0.3, 0.1, -0.5, 0.7, 0.6, 1.1])
    b = np.array([0.25, 0.3, 0.05, 0.0, 0.3, -0.1, -0.5, 0.3, 0.2, c])
    coarse = ec.edge_correction_quadrature(a, b, FACTOR)
    fine = ec.edge_correction_quadrature(a, b, FACTOR, n=24)
    assert np.max(np.abs(coarse - fine)) < 1e-9


def test_correction_matches_monte_carlo_excess(excess_mc):
    for (a, b), (mean, stderr) in excess_mc.items():
        value = ec.edge_correction_quadrature(a, b, FACTOR)
        assert abs(value - mean) < 4.0 * stderr, (a, b, value, mean, stderr)


def test_symmetric_and_zero_beyond_the_support():
    nodes = ec.table_nodes(FACTOR)
    table = ec.edge_correction_table(FACTOR)
    assert table.shape == (len(nodes), len(nodes)) and nodes[0] == -0.5 and nodes[-1] >= 1.25
    assert np.array_equal(table, table.T)
    far = nodes >= CUT
    assert np.all(table[far] == 0.0) and np.all(table[:, far] == 0.0)
    assert np.all(table[~far][:, ~far] >= 0.0) and table[0, 0] > 1.0
    # the quadrature itself, without the table's mirroring
    rng = np.random.default_rng(9)
    a, b = rng.uniform(-0.5, 1.3, 50), rng.uniform(-0.5, 1.3, 50)
    np.testing.assert_allclose(ec.edge_correction_quadrature(a, b), ec.edge_correction_quadrature(b, a),
                               rtol=0, atol=1e-13)
    # far from the edge (beyond one wall's band by a whole support) and just inside it
    b = np.linspace(-0.5, 1.5, 21)
    assert np.all(ec.edge_correction_quadrature(CUT + 1e-9, b) == 0.0)
    assert np.all(ec.edge_correction_quadrature(b, CUT + 1e-9) == 0.0)
    assert ec.edge_correction_quadrature(CUT - 0.1, 0.0) > 0.0


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="extent"):
        ec.edge_correction_table(extent=(-0.5, 1.1))
    with pytest.raises(ValueError, match="extent"):
        ec.edge_correction_table(extent=(0.1, 1.3))
    with pytest.raises(ValueError, match="spacing"):
        ec.edge_correction_table(spacing=0.0)
    with pytest.raises(ValueError, match="factor"):
        ec.edge_correction_table(factor=-1.0)


# ----------------------------------------------------------------------------- interpolation


def test_interpolation_close_to_quadrature_and_zero_outside():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-0.5, 1.3, 300), rng.uniform(-0.5, 1.3, 300)
    value, _, _ = ec.edge_correction_np(a * H, b * H, H)
    assert np.max(np.abs(value - ec.edge_correction_quadrature(a, b))) < 1e-5
    # past the table's high end: exactly zero; below the low end: clamped, no a-derivative
    out = ec.edge_correction_np(np.array([2.0, 0.3, 5.0]) * H, np.array([-0.3, 1.3, 5.0]) * H, H)
    assert all(np.all(x == 0.0) for x in out)
    deep, edge = (np.array(ec.edge_correction_np(-x * H, 0.3 * H, H)) for x in (0.8, 0.5))
    np.testing.assert_allclose(deep[:2], [edge[0], 0.0], rtol=0, atol=1e-15)
    assert deep[2] == pytest.approx(edge[2], abs=1e-12)


def test_gradient_matches_finite_differences_and_is_continuous():
    rng = np.random.default_rng(4)
    a, b = rng.uniform(-0.45, 1.25, 200) * H, rng.uniform(-0.45, 1.25, 200) * H
    _, da, db = ec.edge_correction_np(a, b, H)
    step = 1e-6 * H
    fd_a = (ec.edge_correction_np(a + step, b, H)[0] - ec.edge_correction_np(a - step, b, H)[0]) / (2 * step)
    fd_b = (ec.edge_correction_np(a, b + step, H)[0] - ec.edge_correction_np(a, b - step, H)[0]) / (2 * step)
    np.testing.assert_allclose(da, fd_a, rtol=0, atol=1e-6 / H)
    np.testing.assert_allclose(db, fd_b, rtol=0, atol=1e-6 / H)
    # Catmull-Rom is C^1: the gradient agrees on both sides of a cell boundary
    node = ec.table_nodes(FACTOR)[40] * H
    left, right = (np.array(ec.edge_correction_np(node + s, 0.33 * H, H)) for s in (-1e-10 * H, 1e-10 * H))
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-7 / H)


@ti.kernel
def _evaluate(corr: ti.template(), a: ti.types.ndarray(), b: ti.types.ndarray(), h: float,
              out: ti.types.ndarray()):
    for i in range(a.shape[0]):
        value, da, db = corr.value_and_gradient(a[i], b[i], h)
        out[i, 0] = value
        out[i, 1] = da
        out[i, 2] = db


def _taichi(corr, a, b, h):
    out = np.zeros((len(a), 3))
    _evaluate(corr, a, b, h, out)
    return out


def test_taichi_matches_numpy_twin(corr):
    rng = np.random.default_rng(6)
    a, b = rng.uniform(-0.8, 1.6, 400) * H, rng.uniform(-0.8, 1.6, 400) * H
    a[:2], b[2] = ec.table_nodes(FACTOR)[[10, -1]] * H, 0.2 * H     # on nodes and the high end
    np.testing.assert_allclose(_taichi(corr, a, b, H), np.stack(corr.value_and_gradient_np(a, b, H), axis=-1),
                               rtol=0, atol=1e-10)


def test_corrected_edge_matches_monte_carlo_truth(corr, excess_mc):
    """Planes (tube.rho_b, exact) minus the Taichi C against the full edge rho_B by Monte Carlo
    (the same samples, with the two planes' integrands as control variates: truth = P(a) + P(b)
    - int E W)."""
    pts = [(0.25, 0.25), (0.4, 0.3), (0.6, 0.2)]
    a, b = (np.array(x) * H for x in zip(*pts))
    planes = rho_b(a, 0.0, 0.0, H) + rho_b(b, 0.0, 0.0, H)
    truth = planes - np.array([excess_mc[p][0] for p in pts])
    corrected = planes - _taichi(corr, a, b, H)[:, 0]
    assert np.max(np.abs(corrected - truth)) < 1e-3
    assert np.min(np.abs(planes - truth)) > 0.01          # the uncorrected sum is visibly off
