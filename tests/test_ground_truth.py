"""The ground truth for rho_B (Eq. 8) against independent derivations: its own convergence, a
particle-centred spherical-coordinate quadrature, Monte Carlo, exact identities and limits."""
import math

import mpmath
import numpy as np
import pytest

from taichi_tube.reference import ground_truth as gt
from taichi_tube.sph.kernel import cubic_w_np

H = 0.1                                   # support radius (results depend on ratios only)
FACTOR = 5.0
D_SWEEP = np.linspace(-0.5, 1.0, 7) * H   # d / h in [-0.5, 1]
TORUS_CASES = [("outer", False), ("inner", False), ("outer", True), ("inner", True)]


# ---------------------------------------------------------------------------------------------
# independent helpers: signed distances for Monte Carlo and a particle-centred quadrature


def sphere_sdf(R, container):
    sign = -1.0 if container else 1.0
    return lambda p: sign * (np.linalg.norm(p, axis=-1) - R)


def cylinder_sdf(R, container):                       # axis = z
    sign = -1.0 if container else 1.0
    return lambda p: sign * (np.hypot(p[..., 0], p[..., 1]) - R)


def torus_sdf(major, minor, container):               # around the z axis
    sign = -1.0 if container else 1.0
    return lambda p: sign * (np.hypot(np.hypot(p[..., 0], p[..., 1]) - major, p[..., 2]) - minor)


def torus_particle(d, major, minor, side, container):
    """Particle on the x axis at signed distance d from the outer / inner equator point."""
    q = minor - d if container else minor + d        # distance from the core circle
    return np.array([major + q if side == "outer" else major - q, 0.0, 0.0])


def particle_centred(phi, mu_cut, t_cuts, h, factor=FACTOR, n=40):
    """rho_B = 2 pi int_0^h t^2 W(t) int_{-1}^{1} gamma(phi(t, mu)) dmu dt for an axisymmetric
    configuration: phi(t, mu) the signed distance at the point at distance t from the particle in
    the direction with cosine mu to the symmetry axis; gamma's kink phi = h/factor lies at
    mu = mu_cut(t), which crosses +-1 at the t in t_cuts. Split GL in both variables (spherical
    coordinates around the particle: no level sets, no slice moments)."""
    x, w = np.polynomial.legendre.leggauss(n)

    def pieces(edges):
        lo, hi = edges[..., :-1, None], edges[..., 1:, None]
        shape = edges.shape[:-1] + (-1,)
        return (0.5 * (lo + hi) + 0.5 * (hi - lo) * x).reshape(shape), (0.5 * (hi - lo) * w).reshape(shape)

    t_edges = np.sort(np.clip(np.array([0.0, 0.5 * h, h, *t_cuts]), 0.0, h))
    t, wt = pieces(t_edges)
    mu_edges = np.stack([-np.ones_like(t), np.clip(mu_cut(t), -1.0, 1.0), np.ones_like(t)], axis=-1)
    mu, wmu = pieces(mu_edges)
    s = phi(t[:, None], mu)
    g = np.where(s < h / factor, 1.0 - factor * s / h, 0.0)
    return 2.0 * math.pi * np.sum(wt * t ** 2 * cubic_w_np(t, h) * np.sum(wmu * g, axis=-1))


def plane_particle_centred(d, h, factor=FACTOR):
    cut = h / factor
    return particle_centred(lambda t, mu: d + t * mu, lambda t: (cut - d) / t, [abs(cut - d)], h, factor)


def sphere_particle_centred(d, R, h, container, factor=FACTOR):
    D = R - d if container else R + d
    sign = -1.0 if container else 1.0
    c = R + sign * h / factor                      # radius of the cutoff level set
    return particle_centred(lambda t, mu: sign * (np.sqrt(D * D + t * t + 2 * D * t * mu) - R),
                            lambda t: (c * c - D * D - t * t) / (2 * D * t), [abs(c - D), c + D], h, factor)


def extrapolate_to_flat(f, radii):
    """Value at 1/R = 0 of the quadratic in 1/R through f at three radii (residual O(R^-3))."""
    x = 1.0 / np.asarray(radii, dtype=np.float64)
    return np.linalg.solve(np.vander(x, 3, increasing=True), np.array([f(R) for R in radii]))[0]


# ---------------------------------------------------------------------------------------------
# building blocks


def test_slice_moment_integrates_the_kernel_to_one():
    """int_{-h}^{h} A0(z) dz = int W dV = 1; A0 vanishes beyond h; A0(0) by mpmath."""
    x, w = np.polynomial.legendre.leggauss(10)
    z = np.concatenate([0.25 * H * (x + 1) + k * 0.5 * H for k in range(2)])      # [0, h/2], [h/2, h]
    assert abs(2.0 * np.sum(np.tile(0.25 * H * w, 2) * gt.slice_moment(z, H)) - 1.0) < 1e-14
    assert np.all(gt.slice_moment(np.array([H, 1.5 * H, -2 * H]), H) == 0.0)
    a0 = 2 * mpmath.pi * mpmath.quad(lambda t: t * float(cubic_w_np(float(t), H)), [0, H / 2, H])
    assert abs(gt.slice_moment(0.0, H) - float(a0)) < 1e-13


@pytest.mark.parametrize("a_over_h", [0.0, 1e-7, 0.1, 0.3, 0.5 - 1e-6, 0.5, 0.7, 0.99])
def test_kernel_line_integral_matches_mpmath(a_over_h):
    a = a_over_h * H
    z_half = math.sqrt(max(0.25 * H * H - a * a, 0.0))
    z_full = math.sqrt(H * H - a * a)
    f = lambda u: float(cubic_w_np(math.sqrt(a * a + float(u) ** 2), H))
    ref = 2 * mpmath.quad(f, [0, z_half, z_full])
    assert abs(gt.kernel_line_integral(a, H) - float(ref)) < 1e-12 / H ** 2


# ---------------------------------------------------------------------------------------------
# plane and sphere: exact methods against an independent quadrature and identities


def test_plane_matches_particle_centred_quadrature():
    d = np.linspace(-1.2, 1.3, 11) * H
    exact = gt.rho_b_plane(d, H)
    ref = np.array([plane_particle_centred(di, H) for di in d])
    assert np.max(np.abs(exact - ref)) < 1e-12
    assert abs(gt.rho_b_plane(0.0, H)[0] - plane_particle_centred(0.0, H)) < 1e-13


def test_plane_identities():
    """Deep in the solid (ball below the gamma cutoff) rho_B = gamma(d) since W is even and
    normalised; beyond h + h/factor the ball misses gamma's support: exactly 0."""
    deep = np.array([-3.0, -1.5, 0.2 - 1.0 - 1e-9]) * H
    assert np.max(np.abs(gt.rho_b_plane(deep, H) - (1.0 - FACTOR * deep / H))) < 1e-13
    assert np.all(gt.rho_b_plane(np.array([1.2 + 1e-12, 1.5, 3.0]) * H, H) == 0.0)
    assert gt.rho_b_plane(1.19 * H, H)[0] > 0.0
    factor = 2.5
    deep = np.array([-2.0, -0.61]) * H
    assert np.max(np.abs(gt.rho_b_plane(deep, H, factor) - (1.0 - factor * deep / H))) < 1e-13


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("h_over_r", [0.05, 0.4])
def test_sphere_matches_particle_centred_quadrature(container, h_over_r):
    R = H / h_over_r
    exact = gt.rho_b_sphere(D_SWEEP, R, H, container=container)
    ref = np.array([sphere_particle_centred(di, R, H, container) for di in D_SWEEP])
    assert np.max(np.abs(exact - ref)) < 1e-12


def test_obstacle_below_plane_below_container_at_contact():
    """At d = 0 a convex solid (sphere / cylinder obstacle) bends away from the particle and holds
    less of the kernel ball than a half-space; a container bends towards it and holds more."""
    for R in (H / 0.05, H / 0.4):
        plane = gt.rho_b_plane(0.0, H)[0]
        for fn in (gt.rho_b_sphere, gt.rho_b_cylinder):
            obstacle, container = fn(0.0, R, H)[0], fn(0.0, R, H, container=True)[0]
            assert obstacle < plane < container
        assert gt.rho_b_cylinder(0.0, R, H)[0] > gt.rho_b_sphere(0.0, R, H)[0]   # H halves


# ---------------------------------------------------------------------------------------------
# cylinder and torus: convergence (n against 2n)


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("h_over_r", [0.05, 0.4])
def test_cylinder_converges(container, h_over_r):
    R = H / h_over_r
    coarse = gt.rho_b_cylinder(D_SWEEP, R, H, container=container)
    fine = gt.rho_b_cylinder(D_SWEEP, R, H, container=container, n=32)
    assert np.max(np.abs(coarse - fine)) < 1e-9


@pytest.mark.parametrize("side,container", TORUS_CASES)
@pytest.mark.parametrize("h_over_r", [0.05, 0.4])
def test_torus_converges_and_bounds_its_error(side, container, h_over_r):
    r = H / h_over_r
    value, estimate = gt.rho_b_torus(D_SWEEP, 3 * r, r, H, side=side, container=container)
    fine, _ = gt.rho_b_torus(D_SWEEP, 3 * r, r, H, side=side, container=container, n=32)
    assert np.max(np.abs(value - fine)) < 1e-9
    assert np.all(estimate < 1e-9)
    assert np.all(estimate >= np.abs(value - fine))


# ---------------------------------------------------------------------------------------------
# limits: large radii recover the plane, a large torus its cylinder


@pytest.mark.parametrize("container", [False, True])
def test_large_sphere_and_cylinder_tend_to_the_plane(container):
    """Fit in 1/R through R = 1000, 2000, 4000 h: the 1/R = 0 value is the plane to O(R^-3)."""
    d = np.array([-0.5, 0.0, 0.3, 1.0]) * H
    plane = gt.rho_b_plane(d, H)
    radii = [1000 * H, 2000 * H, 4000 * H]
    for fn in (gt.rho_b_sphere, gt.rho_b_cylinder):
        assert np.max(np.abs(fn(d, radii[0], H, container=container) - plane)) > 1e-5   # curvature shows
        flat = extrapolate_to_flat(lambda R: fn(d, R, H, container=container), radii)
        assert np.max(np.abs(flat - plane)) < 1e-10


@pytest.mark.parametrize("side,container", [("outer", False), ("inner", True)])
def test_large_torus_tends_to_its_cylinder(side, container):
    """Same fit in 1/major: the straightened torus is the cylinder of radius minor; the two use
    different quadratures (ring and tube angle numerically vs closed-form line integral)."""
    r = H / 0.4
    d = np.array([-0.5, 0.0, 0.3, 1.0]) * H
    cylinder = gt.rho_b_cylinder(d, r, H, container=container)
    majors = [400 * r, 800 * r, 1600 * r]
    torus = lambda M: gt.rho_b_torus(d, M, r, H, side=side, container=container, n=12)[0]
    assert np.max(np.abs(torus(majors[0]) - cylinder)) > 1e-5
    assert np.max(np.abs(extrapolate_to_flat(torus, majors) - cylinder)) < 1e-9


# ---------------------------------------------------------------------------------------------
# Monte Carlo cross-check of every method (within 4 standard errors)

N_MC = 400_000


def _assert_mc(value, phi, x, rng):
    mean, stderr = gt.rho_b_monte_carlo(phi, x, H, N_MC, rng)
    assert stderr < 0.01 * max(abs(value), 0.05)
    assert abs(mean - value) < 4.0 * stderr, (mean, stderr, value)


@pytest.mark.parametrize("d_over_h", [-0.5, 0.0, 0.6])
def test_monte_carlo_plane(d_over_h, rng):
    d = d_over_h * H
    _assert_mc(gt.rho_b_plane(d, H)[0], lambda p: p[:, 2], np.array([0.0, 0.0, d]), rng)


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("d_over_h", [-0.3, 0.4])
def test_monte_carlo_sphere_and_cylinder(container, d_over_h, rng):
    R, d = H / 0.4, d_over_h * H
    x = np.array([R - d if container else R + d, 0.0, 0.0])
    _assert_mc(gt.rho_b_sphere(d, R, H, container=container)[0], sphere_sdf(R, container), x, rng)
    _assert_mc(gt.rho_b_cylinder(d, R, H, container=container)[0], cylinder_sdf(R, container), x, rng)


@pytest.mark.parametrize("side,container", TORUS_CASES)
def test_monte_carlo_torus(side, container, rng):
    r = H / 0.4
    for d in (-0.3 * H, 0.4 * H):
        value, _ = gt.rho_b_torus(d, 3 * r, r, H, side=side, container=container)
        _assert_mc(value[0], torus_sdf(3 * r, r, container), torus_particle(d, 3 * r, r, side, container), rng)


def test_monte_carlo_error_is_honest():
    """Spread of independent runs matches the reported standard error (plane at d = 0)."""
    rng = np.random.default_rng(2024)
    runs = [gt.rho_b_monte_carlo(lambda p: p[:, 2], np.zeros(3), H, 20_000, rng, chunk=7_000) for _ in range(40)]
    means, errs = np.array(runs).T
    assert 0.6 < np.std(means, ddof=1) / np.mean(errs) < 1.4


# ---------------------------------------------------------------------------------------------
# foot-point curvatures against the Hessian of the signed distance


def _hessian_curvatures(phi, x, step):
    """(H, K) from the finite-difference Hessian of phi at a surface point: its eigenvalues are
    the principal curvatures (and 0 along the normal), so H = trace / 2, K = sum of 2x2 minors."""
    e = np.eye(3) * step
    hess = np.array([[(phi(x + e[i] + e[j]) - phi(x + e[i] - e[j]) - phi(x - e[i] + e[j])
                       + phi(x - e[i] - e[j])) / (4 * step * step) for j in range(3)] for i in range(3)])
    minors = sum(np.linalg.det(hess[np.ix_(ij, ij)]) for ij in ([0, 1], [0, 2], [1, 2]))
    return 0.5 * np.trace(hess), minors


@pytest.mark.parametrize("container", [False, True])
def test_foot_curvatures_match_the_sdf_hessian(container):
    R = 0.7
    phi = lambda p: sphere_sdf(R, container)(p[None])[0]
    ref = _hessian_curvatures(phi, np.array([R, 0, 0]), 1e-4)
    assert np.allclose(gt.foot_curvature_sphere(R, container), ref, rtol=1e-5, atol=1e-5)
    phi = lambda p: cylinder_sdf(R, container)(p[None])[0]
    ref = _hessian_curvatures(phi, np.array([R, 0, 0]), 1e-4)
    assert np.allclose(gt.foot_curvature_cylinder(R, container), ref, rtol=1e-5, atol=1e-5)
    major, minor = 2.0, 0.6
    for side in ("outer", "inner"):
        phi = lambda p: torus_sdf(major, minor, container)(p[None])[0]
        ref = _hessian_curvatures(phi, torus_particle(0.0, major, minor, side, container), 1e-4)
        assert np.allclose(gt.foot_curvature_torus(major, minor, side, container), ref, rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# clear errors outside the domain of validity


def test_invalid_input_is_refused():
    with pytest.raises(ValueError, match="h"):
        gt.rho_b_plane(0.0, -1.0)
    with pytest.raises(ValueError, match="d"):
        gt.rho_b_plane(np.zeros((2, 2)), H)
    with pytest.raises(ValueError, match="d"):
        gt.rho_b_sphere(-1.0, 1.0, H)                          # particle at the centre
    with pytest.raises(ValueError, match="d"):
        gt.rho_b_cylinder(1.0, 1.0, H, container=True)         # particle on the axis
    with pytest.raises(ValueError, match="minor_radius"):
        gt.rho_b_torus(0.0, 1.0, 1.0, H)                       # not a ring torus
    with pytest.raises(ValueError, match="side"):
        gt.rho_b_torus(0.0, 3.0, 1.0, H, side="top")
    with pytest.raises(ValueError, match="axis"):
        gt.rho_b_torus(0.0, 1.0, 0.95, H, side="inner")        # kernel ball reaches the axis
    with pytest.raises(ValueError, match="n_samples"):
        gt.rho_b_monte_carlo(lambda p: p[:, 2], np.zeros(3), H, 1, np.random.default_rng(0))
