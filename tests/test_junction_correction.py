"""The junction correction (boundary/junction_correction.py): the corrected rho_B of two half-spaces
at 60, 90 and 120 degrees and of a three-wall corner against independent Monte Carlo of Eq. 8 with the
exact SDF of the union; the pair quadrature against brute force and itself; the shipped tables
against fresh quadrature; the Catmull-Rom interpolation (Taichi against its numpy twin, gradients
against finite differences)."""
import math

import mpmath
import numpy as np
import pytest
import taichi as ti

from taichi_tube.boundary import junction_correction as jc
from taichi_tube.reference import ground_truth as gt
from taichi_tube.sph.kernel import cubic_w_np

H = 0.04                          # a physical support radius: C and D are dimensionless, evaluated at d/h
FACTOR = 5.0
CUT = 1.0 + 1.0 / FACTOR          # C, D = 0 once a distance >= CUT (in units of h)
ANGLES = (60.0, 90.0, 120.0)
PAIR_POINTS = [(0.25, 0.25), (0.4, 0.15), (-0.1, 0.3)]          # (a, b) / h: on the bisector, off it, in a wall
CORNER_POINTS = [(0.25, 0.25, 0.25), (0.2, 0.3, 0.5), (0.1, 0.15, 0.2)]
MC_SAMPLES = 1_000_000
INTERPOLATION_TOL = 2e-4          # table against quadrature off the nodes: measured max 8e-5 with the particle in
                                  # the fluid (any angle), 1.7e-4 up to REACHABLE inside a wall at 30..160 degrees
REACHABLE = -0.2                  # x h: push-out keeps particles shallower inside a wall (wall_offset 0.8: 0.16 h)


def _ball_samples(rng, n):
    direction = rng.standard_normal((n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = rng.random(n) ** (1.0 / 3.0)
    return direction * radius[:, None], radius


def _mc_union_minus_planes(phi_union, planes, p, rng):
    """Monte Carlo (h = 1) of int [gamma(Phi_union) - sum_i gamma(u_i)] W over the ball at p: Eq. 8 for
    the union with the planes' own integrands as control variates (their P_i are exact). (mean, stderr)."""
    offset, radius = _ball_samples(rng, MC_SAMPLES)
    x = p + offset
    g = lambda s: gt.gamma(s, 1.0, FACTOR)
    f = (g(phi_union(x)) - sum(g(u(x)) for u in planes)) * cubic_w_np(radius, 1.0)
    volume = 4.0 / 3.0 * math.pi
    return volume * f.mean(), volume * f.std() / math.sqrt(f.size)


def _plane(a):
    return gt.rho_b_plane(np.atleast_1d(np.asarray(a, np.float64)), 1.0, FACTOR)[0]


@pytest.fixture(scope="module")
def pair_truth():
    """{(angle, a, b): (Eq. 8 of the wedge's union, stderr)} by Monte Carlo with the exact wedge SDF."""
    rng = np.random.default_rng(2025)
    out = {}
    for deg in ANGLES:
        alpha = math.radians(deg)
        n1, _, n2, _ = jc.wedge_frame(alpha)
        planes = [lambda x, n=n: x[:, :2] @ n for n in (n1, n2)]
        for a, b in PAIR_POINTS:
            p = np.array([*jc.wedge_point(a, b, alpha), 0.0])
            mean, err = _mc_union_minus_planes(lambda x: jc.wedge_phi(x, alpha), planes, p, rng)
            out[(deg, a, b)] = (_plane(a) + _plane(b) + mean, err)
    return out


@pytest.fixture(scope="module")
def corner_truth():
    rng = np.random.default_rng(2026)
    out = {}
    planes = [lambda x, i=i: x[:, i] for i in range(3)]
    for p in CORNER_POINTS:
        mean, err = _mc_union_minus_planes(lambda x: jc._union_phi(x[:, 0], x[:, 1], x[:, 2]), planes,
                                           np.array(p), rng)
        out[p] = (sum(_plane(a) for a in p) + mean, err)
    return out


# ----------------------------------------------------------------------------- against Eq. 8


@pytest.mark.parametrize("deg", ANGLES)
def test_corrected_pair_matches_monte_carlo_of_eq8(deg, pair_truth):
    """P(a) + P(b) - C(a, b, alpha) (table, as the boundary uses it) equals Eq. 8 of the union within
    4 Monte Carlo standard errors plus the table's interpolation error; the plain sum is far off."""
    for a, b in PAIR_POINTS:
        truth, err = pair_truth[(deg, a, b)]
        c = jc.pair_correction_np(a * H, b * H, math.radians(deg), H)[0]
        planes = _plane(a) + _plane(b)
        assert abs(planes - c - truth) < 4.0 * err + INTERPOLATION_TOL, (deg, a, b, planes - c, truth, err)
        assert planes - truth > 0.01 and planes - truth > 50.0 * err      # without the correction: visibly off


def test_corrected_corner_matches_monte_carlo_of_eq8(corner_truth):
    """Three perpendicular walls: sum P - the three edges' C + D against Eq. 8 of the corner; leaving out
    D (the old edge-only model) or the edges' C is off by more than the noise."""
    right = math.pi / 2
    for p, (truth, err) in corner_truth.items():
        a, b, c = (x * H for x in p)
        planes = sum(_plane(x) for x in p)
        edges = sum(jc.pair_correction_np(x, y, right, H)[0] for x, y in ((a, b), (a, c), (b, c)))
        d = jc.corner_correction_np(a, b, c, H)[0]
        assert abs(planes - edges + d - truth) < 4.0 * err + INTERPOLATION_TOL, (p, planes - edges + d, truth, err)
        assert truth - (planes - edges) > 10.0 * err and planes - truth > 0.05


def test_corner_term_matches_monte_carlo_of_its_integrand():
    """D itself (the table's nodes) against Monte Carlo of e3 W: e3 is local to the corner, so the
    noise is small enough to check the FFT quadrature's Richardson value to ~1e-4."""
    rng = np.random.default_rng(11)
    nodes = jc._padded_nodes()
    table = jc.junction_tables(FACTOR)[1]
    for p in [(0.0, 0.0, 0.0), (0.3, 0.3, 0.3), (-0.2, 0.3, 0.5)]:
        offset, radius = _ball_samples(rng, MC_SAMPLES)
        x = np.array(p) + offset
        f = jc.corner_excess(x[:, 0], x[:, 1], x[:, 2], FACTOR) * cubic_w_np(radius, 1.0)
        mean, err = 4.0 / 3.0 * math.pi * f.mean(), 4.0 / 3.0 * math.pi * f.std() / math.sqrt(f.size)
        i, j, k = (int(np.argmin(np.abs(nodes - v))) for v in p)
        assert abs(table[i, j, k] - mean) < 4.0 * err + 1e-5, (p, table[i, j, k], mean, err)


# ----------------------------------------------------------------------------- the pair quadrature


def test_elliptic_integral_matches_mpmath():
    phi = np.array([0.3, 1.5, 2.5, -1.2, 4.0, 1.0, 1.5707, -3.0])
    m = np.array([0.5, 0.999, 0.7, 0.2, 1.0, 0.0, 1.0 - 1e-12, 0.95])
    ours = jc._ellipeinc(phi, m, 1.0 - m * np.sin(phi) ** 2)
    ref = [float(mpmath.ellipe(p, q)) for p, q in zip(phi, m)]
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("deg", [35.0, 90.0, 135.0])
def test_angular_integral_against_brute_force(deg):
    """The closed-form arcs against a midpoint sum of E = gamma(u) + gamma(v) - gamma(Phi) on the circle,
    Phi the exact wedge SDF (periodic: error ~ 1/N^2)."""
    alpha = math.radians(deg)
    n1, _, n2, _ = jc.wedge_frame(alpha)
    rng = np.random.default_rng(5)
    a, b, rho = rng.uniform(-0.6, 1.0, 6), rng.uniform(-0.6, 1.0, 6), rng.uniform(0.02, 1.0, 6)
    a[0], b[1] = 0.0, 1.0 / FACTOR                  # centres on kink lines
    theta = (np.arange(100_000) + 0.5) * (2.0 * np.pi / 100_000)
    g = lambda s: gt.gamma(s, 1.0, FACTOR)
    for ai, bi, ri in zip(a, b, rho):
        px, py = jc.wedge_point(ai, bi, alpha)
        q = np.stack([px + ri * np.cos(theta), py + ri * np.sin(theta)], axis=-1)
        brute = np.mean(g(q @ n1) + g(q @ n2) - g(jc.wedge_phi(q, alpha))) * 2.0 * np.pi
        assert abs(jc._angular_integral(px, py, ri, alpha, FACTOR) - brute) < 1e-7


def test_quadrature_converged_symmetric_and_zero_beyond_the_support():
    rng = np.random.default_rng(8)
    a, b = rng.uniform(-0.5, 1.25, 12), rng.uniform(-0.5, 1.25, 12)
    for deg in (20.0, 90.0, 150.0):
        alpha = math.radians(deg)
        coarse = jc.pair_correction_quadrature(a, b, alpha, FACTOR)
        assert np.max(np.abs(coarse - jc.pair_correction_quadrature(a, b, alpha, FACTOR, n=24))) < 1e-9
        assert np.max(np.abs(coarse - jc.pair_correction_quadrature(b, a, alpha, FACTOR))) < 1e-12
        edge = np.linspace(-0.5, 1.5, 9)
        assert np.all(jc.pair_correction_quadrature(CUT + 1e-9, edge, alpha) == 0.0)
        assert jc.pair_correction_quadrature(0.3, 0.1, alpha) > 0.0


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="factor"):
        jc.pair_correction_quadrature(0.2, 0.2, 1.0, factor=-1.0)
    with pytest.raises(ValueError, match="alpha"):
        jc.pair_correction_quadrature(0.2, 0.2, math.pi)


# ----------------------------------------------------------------------------- the tables


def test_shipped_tables_match_fresh_quadrature():
    """Random nodes of the shipped pair table against the quadrature now (a stale file fails), and
    both tables' symmetry and support."""
    pair, corner = jc.junction_tables(FACTOR)
    nodes, alphas = jc._padded_nodes(), jc._padded_alphas()
    rng = np.random.default_rng(12)
    i, j, k = rng.integers(0, len(nodes), 8), rng.integers(0, len(nodes), 8), rng.integers(0, len(alphas), 8)
    for ii, jj, kk in zip(i, j, k):
        fresh = jc.pair_correction_quadrature(nodes[ii], nodes[jj], math.radians(alphas[kk]), FACTOR)
        assert pair[ii, jj, kk] == pytest.approx(float(fresh), abs=1e-12)
    assert np.array_equal(pair, pair.transpose(1, 0, 2))
    for perm in [(1, 0, 2), (0, 2, 1), (2, 1, 0)]:
        assert np.allclose(corner, corner.transpose(perm), rtol=0, atol=1e-12)
    far = nodes >= CUT
    assert np.all(pair[far] == 0.0) and np.all(corner[far] == 0.0) and np.all(corner[:, :, far] == 0.0)


def test_interpolation_close_to_quadrature():
    """In the fluid at any angle of the table, and up to REACHABLE inside a wall from 30 degrees (below,
    inside a wall, C varies as the vertex's distance ~ 1 / sin alpha: 1.2e-3 at 17 degrees)."""
    rng = np.random.default_rng(3)
    fluid = rng.uniform(0.0, 1.3, (2, 40))
    walls = rng.uniform(REACHABLE, 1.3, (2, 40))
    for deg, (a, b) in [(11.0, fluid), (17.0, fluid), (63.0, fluid), (152.0, fluid), (159.0, fluid),
                        (30.0, walls), (90.0, walls), (118.0, walls), (158.0, walls)]:
        value = jc.pair_correction_np(a * H, b * H, math.radians(deg), H)[0]
        exact = jc.pair_correction_quadrature(a, b, math.radians(deg), FACTOR)
        assert np.max(np.abs(value - exact)) < INTERPOLATION_TOL, deg
    # past the high end: exactly zero
    out = jc.pair_correction_np(np.array([2.0, 0.3]) * H, np.array([-0.3, 1.3]) * H, 1.0, H)
    assert all(np.all(x == 0.0) for x in out)
    assert all(np.all(x == 0.0) for x in jc.corner_correction_np(0.2 * H, 0.3 * H, 1.3 * H, H))


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(4)
    a, b, c = (rng.uniform(-0.45, 1.25, 100) * H for _ in range(3))
    alpha, step = rng.uniform(0.3, 2.7, 100), 1e-6 * H
    _, da, db = jc.pair_correction_np(a, b, alpha, H)
    value = lambda x, y: jc.pair_correction_np(x, y, alpha, H)[0]
    np.testing.assert_allclose(da, (value(a + step, b) - value(a - step, b)) / (2 * step), rtol=0, atol=1e-5 / H)
    np.testing.assert_allclose(db, (value(a, b + step) - value(a, b - step)) / (2 * step), rtol=0, atol=1e-5 / H)
    grads = jc.corner_correction_np(a, b, c, H)[1:]
    for axis, grad in enumerate(grads):
        hi, lo = [np.array(p) for p in (a, b, c)], [np.array(p) for p in (a, b, c)]
        hi[axis] += step
        lo[axis] -= step
        fd = (jc.corner_correction_np(*hi, H)[0] - jc.corner_correction_np(*lo, H)[0]) / (2 * step)
        np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-5 / H)


@ti.kernel
def _evaluate(corr: ti.template(), a: ti.types.ndarray(), b: ti.types.ndarray(), c: ti.types.ndarray(),
              cos_opening: ti.types.ndarray(), h: float, out: ti.types.ndarray()):
    for i in range(a.shape[0]):
        value, da, db = corr.pair(a[i], b[i], cos_opening[i], h)
        out[i, 0], out[i, 1], out[i, 2] = value, da, db
        d, dd_a, dd_b, dd_c = corr.corner(a[i], b[i], c[i], h)
        out[i, 3], out[i, 4], out[i, 5], out[i, 6] = d, dd_a, dd_b, dd_c


def test_taichi_matches_numpy_twins():
    corr = jc.JunctionCorrection(FACTOR)
    rng = np.random.default_rng(6)
    a, b, c = (rng.uniform(-0.8, 1.6, 300) * H for _ in range(3))
    alpha = rng.uniform(0.05, 3.1, 300)                       # below and above the table's angles too
    a[:2] = jc._padded_nodes()[[10, -2]] * H                   # on nodes and the high end
    out = np.zeros((len(a), 7))
    _evaluate(corr, a, b, c, np.cos(alpha), H, out)
    expected = np.concatenate([np.stack(jc.pair_correction_np(a, b, alpha, H), axis=-1),
                               np.stack(jc.corner_correction_np(a, b, c, H), axis=-1)], axis=-1)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9 / H)
