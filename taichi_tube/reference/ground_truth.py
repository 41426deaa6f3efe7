"""Ground truth for the boundary density rho_B (paper Eq. 8) on analytic shapes, numpy float64.

    rho_B(x) = int_{B_h(x)} gamma(Phi(x')) W(|x - x'|) dx',   rho0 = 1 (dimensionless),

with W the cubic spline of support h (:func:`taichi_tube.sph.kernel.cubic_w_np`, the single
source of the kernel here) and gamma(s) = 1 - factor s / h for s < h / factor, else 0, not
clamped inside the solid (Phi < 0 gives gamma > 1). Phi > 0 in the fluid. An *obstacle* is a
solid with fluid outside; a *container* holds the fluid inside (Phi_container = -Phi_obstacle).
The particle sits at signed distance d from the surface, on the normal through a foot point.

Every deterministic method uses the co-area formula with |grad Phi| = 1 (paper Eq. 18, exact
here rather than approximated): rho_B = int gamma(s) F(s) ds, where F(s) is the integral of W
over the level set Phi = s; for the analytic shapes below the level sets are exact planes,
spheres, cylinders and tori. Every integral is split at each kink of its integrand (the kernel
knots |x - x'| = h/2, h, the gamma cutoff s = h / factor, the particle's own level set s = d)
and done with Gauss-Legendre (GL) on the smooth pieces:

* plane and sphere: piecewise polynomials, so GL is exact (round-off, ~1e-15);
* cylinder: s, then the circle angle numerically, the axial line integral in closed form;
* torus: s, then tube angle and ring azimuth numerically.

Where a level set passes close to the particle the kernel's r^3 term makes the angular
integrands nearly singular (the line integral behaves like a^4 log a); those angle ranges get a
geometric grading towards the nearest point. Where an angular integrand vanishes like
(edge - x)^(7/2) at the kernel support (W integrated across a tangency), GL runs on a squared
variable. Cylinder and torus then converge exponentially, to ~1e-13 at the default node count
(tests/test_ground_truth.py checks n against 2n). :func:`rho_b_monte_carlo`
is the shape-agnostic cross-check.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from taichi_tube.sph.kernel import cubic_w_np

_EXACT_NODES = 8          # GL nodes per piece where the integrand is a polynomial (exact: degree <= 15)
_GRADING = 2              # graded pieces towards a near-singular point (ratio (range/eps)^(1/_GRADING))


def gamma(s, h, factor=5.0):
    """gamma(s) = 1 - factor s / h below the cutoff h / factor, else 0; not clamped for s < 0."""
    s = np.asarray(s, dtype=np.float64)
    return np.where(s < h / factor, 1.0 - factor * s / h, 0.0)


@lru_cache(maxsize=None)
def _gl(n):
    return np.polynomial.legendre.leggauss(n)


def _composite_gl(breaks, n, square_right=False):
    """GL on the pieces between consecutive breakpoints (last axis, sorted; empty pieces allowed).

    breaks (..., m + 1) -> nodes, weights of shape (..., m * n). square_right maps each piece
    [lo, hi] by x = hi - (hi - lo) u^2, u in [0, 1], which turns an integrand behaving like
    (hi - x)^(p + 1/2) at the right end into a smooth one (GL alone converges only like n^-(2p+3))."""
    x, w = _gl(n)
    lo, hi = breaks[..., :-1, None], breaks[..., 1:, None]
    shape = breaks.shape[:-1] + (-1,)
    if square_right:
        u, wu = 0.5 * (1.0 + x), 0.5 * w
        nodes, weights = hi - (hi - lo) * u * u, 2.0 * (hi - lo) * u * wu
    else:
        half = 0.5 * (hi - lo)
        nodes, weights = lo + half * (1.0 + x), half * w
    return nodes.reshape(shape), weights.reshape(shape)


def _breaks(lo, hi, *cuts):
    """Sorted breakpoints: lo, hi and every cut clipped into [lo, hi] (all broadcast together)."""
    lo, hi = np.broadcast_arrays(np.asarray(lo, np.float64), np.asarray(hi, np.float64))
    pts = np.stack(np.broadcast_arrays(lo, hi, *cuts), axis=-1)
    return np.sort(np.clip(pts, lo[..., None], hi[..., None]), axis=-1)


def _graded(lo, hi, eps):
    """Cut points lo + eps (span/eps)^(k/_GRADING), k < _GRADING: a geometric mesh on [lo, hi] that
    resolves a near-singularity at distance ~eps (off the real axis) from its end lo."""
    span = np.maximum(hi - lo, 0.0)
    e = np.clip(eps, 1e-300, None)
    ratio = np.maximum(span / e, 1.0)
    return [lo + np.minimum(e * ratio ** (k / _GRADING), span) for k in range(_GRADING)]


def _half_angle(dist0, prod, t):
    """Angle psi in [0, pi] where sqrt(dist0^2 + 4 prod sin^2(psi/2)) = t (0 or pi when never)."""
    arg = np.maximum(t * t - dist0 * dist0, 0.0) / np.maximum(4.0 * prod, 1e-300)
    return 2.0 * np.arcsin(np.sqrt(np.clip(arg, 0.0, 1.0)))


def _as_d(d):
    d = np.atleast_1d(np.asarray(d, dtype=np.float64))
    if d.ndim != 1 or not np.all(np.isfinite(d)):
        raise ValueError("d: expected a finite scalar or 1-D array of signed distances")
    return d


def _check_positive(**values):
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be a finite positive number, got {v!r}")


# ---------------------------------------------------------------------------------------------
# plane


def slice_moment(z, h):
    """A0(z) = 2 pi int_{|z|}^{h} t W(t) dt: the kernel integrated over a plane at distance |z|.

    Zero for |z| >= h. GL split at the knot h/2 (exact: t W(t) is a quartic on each piece)."""
    _check_positive(h=h)
    z = np.asarray(z, dtype=np.float64)
    lo = np.minimum(np.abs(z), h)
    t, w = _composite_gl(_breaks(lo, h, 0.5 * h), _EXACT_NODES)
    return 2.0 * math.pi * np.sum(w * t * cubic_w_np(t, h), axis=-1)


def _s_range(d, h, factor, cuts_extra=()):
    """Breakpoints in s: [d - h, min(d + h, h/factor)] cut at d +- h/2, d and the extra kinks."""
    lo = d - h
    hi = np.maximum(lo, np.minimum(d + h, h / factor))
    return lo, hi, (d - 0.5 * h, d, d + 0.5 * h, *cuts_extra)


def rho_b_plane(d, h, factor=5.0):
    """rho_B for a half-space solid: int gamma(s) A0(d - s) ds (level sets are planes).

    Exact to round-off for any d (GL on the polynomial pieces between all kinks)."""
    _check_positive(h=h, factor=factor)
    d = _as_d(d)
    lo, hi, cuts = _s_range(d, h, factor)
    s, w = _composite_gl(_breaks(lo, hi, *cuts), _EXACT_NODES)
    return np.sum(w * gamma(s, h, factor) * slice_moment(d[:, None] - s, h), axis=-1)


# ---------------------------------------------------------------------------------------------
# sphere


def rho_b_sphere(d, R, h, container=False, factor=5.0):
    """rho_B for a solid sphere of radius R (obstacle) or the inside of a spherical container.

    Integral over concentric shells of radius rho: seen from distance D of the centre, W
    integrated over a shell is (rho / D) 2 pi int_{|D-rho|}^{min(h, D+rho)} t W dt
    = (rho / D) [A0(|D - rho|) - A0(D + rho)]. Obstacle: D = R + d, Phi = rho - R; container:
    D = R - d, Phi = R - rho. Exact (round-off) for every R > 0 and d with D > 0
    (the particle not at the centre)."""
    _check_positive(R=R, h=h, factor=factor)
    d = _as_d(d)
    D = R - d if container else R + d
    if np.any(D <= 0.0):
        raise ValueError("d: the particle must not reach the sphere's centre "
                         f"({'d < R' if container else 'd > -R'} required)")
    s_cut = h / factor
    lo, hi = np.maximum(D - h, 0.0), D + h
    if container:
        lo = np.minimum(np.maximum(lo, R - s_cut), hi)
    else:
        hi = np.maximum(np.minimum(hi, R + s_cut), lo)
    cuts = [D + k * h for k in (-0.5, 0.0, 0.5)] + [h - D, 0.5 * h - D]
    rho, w = _composite_gl(_breaks(lo, hi, *cuts), _EXACT_NODES)
    Dc = D[:, None]
    shell = rho / Dc * (slice_moment(Dc - rho, h) - slice_moment(Dc + rho, h))
    phi = R - rho if container else rho - R
    return np.sum(w * gamma(phi, h, factor) * shell, axis=-1)


# ---------------------------------------------------------------------------------------------
# cylinder


@lru_cache(maxsize=None)
def _kernel_power_coeffs():
    """Coefficients c[branch, k] with W(q h) h^3 = sum_k c[branch, k] q^k on q <= 1/2 and 1/2 < q <= 1,
    read off cubic_w_np itself (4 samples per branch; both branches are cubics)."""
    rows = []
    for a, b in ((0.0, 0.5), (0.5, 1.0)):
        q = a + (b - a) * np.array([0.1, 0.4, 0.6, 0.9])
        rows.append(np.linalg.solve(np.vander(q, 4, increasing=True), cubic_w_np(q, 1.0)))
    return np.array(rows)


def _power_antiderivatives(zeta, a):
    """int_0^zeta (a^2 + u^2)^(k/2) du for k = 0..3 (stacked on a new first axis); a >= 0."""
    r = np.sqrt(a * a + zeta * zeta)
    pos = a > 1e-150
    log_term = np.where(pos, a * a * np.arcsinh(zeta / np.where(pos, a, 1.0)), 0.0)   # a^2 asinh(zeta/a)
    return np.stack([zeta,
                     0.5 * (zeta * r + log_term),
                     a * a * zeta + zeta ** 3 / 3.0,
                     0.25 * zeta * r ** 3 + 0.375 * a * a * zeta * r + 0.375 * a * a * log_term])


def kernel_line_integral(a, h):
    """L(a) = int_{-inf}^{inf} W(sqrt(a^2 + u^2)) du: the kernel along a line at distance a.

    Closed form: W is a cubic in r on each branch and int (a^2 + u^2)^(k/2) du is elementary
    (asinh for odd k). Zero for a >= h."""
    _check_positive(h=h)
    a = np.minimum(np.abs(np.asarray(a, dtype=np.float64)), h)
    inner, outer = _kernel_power_coeffs() / h ** np.arange(4) / h ** 3        # coefficients of r^k
    z_half = np.sqrt(np.maximum(0.25 * h * h - a * a, 0.0))
    z_full = np.sqrt(h * h - a * a)
    p_half = _power_antiderivatives(z_half, a)
    p_full = _power_antiderivatives(z_full, a)
    res = np.tensordot(inner, p_half, axes=1) + np.tensordot(outer, p_full - p_half, axes=1)
    return 2.0 * res


def rho_b_cylinder(d, R, h, container=False, factor=5.0, n=16):
    """rho_B for an infinite solid cylinder of radius R (obstacle) or the inside of a cylindrical
    container, the particle at distance D = R + d (obstacle) or R - d (container) from the axis.

    Co-area: rho_B = int gamma(s) F(s) ds, F(s) = c int_0^{2 pi} L(a(phi)) dphi over the level set
    Phi = s, a circle of radius c = R + s (obstacle) or R - s (container) swept along the axis;
    a(phi)^2 = (D - c)^2 + 4 D c sin^2(phi/2) is the in-plane distance, L the closed-form
    :func:`kernel_line_integral`. n: GL nodes per piece, in s and in phi. Valid (and accurate to
    ~1e-13 at the default n) for every R > 0 and d with D > 0 (the particle off the axis)."""
    _check_positive(R=R, h=h, factor=factor)
    d = _as_d(d)
    D = R - d if container else R + d
    if np.any(D <= 0.0):
        raise ValueError("d: the particle must not reach the cylinder's axis "
                         f"({'d < R' if container else 'd > -R'} required)")
    sign = -1.0 if container else 1.0
    out = np.empty_like(d)
    for i, (di, Di) in enumerate(zip(d, D)):
        lo, hi, cuts = _s_range(di, h, factor, [sign * (t - Di - R) for t in (0.5 * h, h)])
        lo, hi = (lo, min(hi, R)) if container else (max(lo, -R), hi)     # circles of radius c >= 0
        s, ws = _composite_gl(_breaks(lo, max(lo, hi), *cuts), n)
        c = R + sign * s
        out[i] = np.sum(ws * gamma(s, h, factor) * _circle_line_integral(Di, c, h, n))
    return out


def _circle_line_integral(D, c, h, n):
    """int_0^{2 pi} c L(a(phi)) dphi for circles of radii c (1-D) seen from distance D of their centre."""
    delta, prod = np.abs(D - c), D * c
    top = _half_angle(delta, prod, h)
    half = _half_angle(delta, prod, 0.5 * h)
    eps = delta / np.sqrt(np.maximum(prod, 1e-300))
    # L(a) ~ (h - a)^(7/2) and ~ (h/2 - a)^(7/2) + smooth at the right ends of the pieces: squared GL
    phi, w = _composite_gl(_breaks(0.0, top, half, *_graded(0.0, half, eps)), n, square_right=True)
    a = np.sqrt(delta[:, None] ** 2 + 4.0 * prod[:, None] * np.sin(0.5 * phi) ** 2)
    return 2.0 * c * np.sum(w * kernel_line_integral(a, h), axis=-1)


# ---------------------------------------------------------------------------------------------
# torus


def rho_b_torus(d, major_radius, minor_radius, h, side="outer", container=False, factor=5.0, n=16):
    """rho_B for a solid torus around the z axis (obstacle) or the inside of a torus-shaped
    container; the particle in the equatorial plane on the normal through the outer equator
    (side="outer") or the inner equator facing the hole (side="inner").

    Phi = q - r (obstacle) or r - q (container), q the distance to the core circle of radius
    major_radius, r = minor_radius. Co-area over the level sets q = c (tori of tube radius
    c = r + s, resp. r - s), each parametrised by the tube angle beta (measured from the
    particle's side) and the azimuth phi. In a meridian half-plane the particle, at distance P
    from the axis and q_p from the core circle, sees the level circle at distance
    b(beta)^2 = (q_p - c)^2 + 4 q_p c sin^2(beta/2); the ring through that point, of radius
    rho(beta) = major_radius +- c cos(beta), is at 3-D distance sqrt(b^2 + 4 P rho sin^2(phi/2)).
    F(c) = 4 int_0^pi dbeta c rho(beta) int_0^pi W dphi; all three integrals by split GL with n
    nodes per piece.

    Returns (value, error_estimate): value = Q_n, error_estimate = |Q_n - Q_m| with m = 3n/4, a
    generous bound on |Q_n - exact| (the convergence is exponential: Q_12 errs by ~1e-10, Q_16
    by ~1e-13). Valid for 0 < r < major_radius, the particle not on the core circle (q_p > 0)
    and its kernel ball off the axis (P > h); the level sets are then exact tori."""
    value = _torus(d, major_radius, minor_radius, h, side, container, factor, n)
    coarse = _torus(d, major_radius, minor_radius, h, side, container, factor, max((3 * n) // 4, 2))
    return value, np.abs(value - coarse)


def _torus(d, major, r, h, side, container, factor, n):
    _check_positive(major_radius=major, minor_radius=r, h=h, factor=factor)
    if side not in ("outer", "inner"):
        raise ValueError(f"side: expected 'outer' or 'inner', got {side!r}")
    if not r < major:
        raise ValueError("minor_radius: must be smaller than major_radius (a ring torus)")
    d = _as_d(d)
    q_p = r - d if container else r + d                  # particle's distance from the core circle
    side_sign = 1.0 if side == "outer" else -1.0
    P = major + side_sign * q_p                          # particle's distance from the axis
    if np.any(q_p <= 0.0):
        raise ValueError("d: the particle must not reach the core circle "
                         f"({'d < minor_radius' if container else 'd > -minor_radius'} required)")
    if np.any(P <= h):
        raise ValueError("d: the particle's kernel ball must not reach the torus axis "
                         "(distance from the axis > h required; use a larger major_radius)")
    level_sign = -1.0 if container else 1.0             # c = r + level_sign * s
    out = np.empty_like(d)
    for i, (di, qi, Pi) in enumerate(zip(d, q_p, P)):
        lo, hi, cuts = _s_range(di, h, factor, [level_sign * (t - qi - r) for t in (0.5 * h, h)])
        lo, hi = (lo, min(hi, r)) if container else (max(lo, -r), hi)     # tube radii c >= 0
        s, ws = _composite_gl(_breaks(lo, max(lo, hi), *cuts), n)
        c = r + level_sign * s
        out[i] = np.sum(ws * gamma(s, h, factor) * _torus_level_integral(qi, Pi, c, major, side_sign, h, n))
    return out


def _torus_level_integral(q_p, P, c, major, side_sign, h, n):
    """F(c): W integrated over the level tori of tube radii c (1-D array)."""
    delta, prod = np.abs(q_p - c), q_p * c
    top, half = _half_angle(delta, prod, h), _half_angle(delta, prod, 0.5 * h)
    eps = delta / np.sqrt(np.maximum(prod, 1e-300))
    # the ring integral behaves like the line integral L at b = h/2, h: squared GL, as for the cylinder
    beta, wb = _composite_gl(_breaks(0.0, top, half, *_graded(0.0, half, eps)), n, square_right=True)
    b = np.sqrt(delta[:, None] ** 2 + 4.0 * prod[:, None] * np.sin(0.5 * beta) ** 2)    # (Ns, Nb)
    ring_radius = major + side_sign * c[:, None] * np.cos(beta)
    ring = _ring_integral(b, P * ring_radius, h, n)
    return 4.0 * c * np.sum(wb * ring_radius * ring, axis=-1)


def _ring_integral(b, prod, h, n):
    """int_0^pi W(sqrt(b^2 + 4 prod sin^2(phi/2))) dphi, elementwise over b, prod."""
    top, half = _half_angle(b, prod, h), _half_angle(b, prod, 0.5 * h)
    eps = b / np.sqrt(np.maximum(prod, 1e-300))
    # W is a polynomial in the distance on each piece, analytic in phi: plain GL
    phi, w = _composite_gl(_breaks(0.0, top, half, *_graded(0.0, half, eps)), n)
    dist = np.sqrt(b[..., None] ** 2 + 4.0 * prod[..., None] * np.sin(0.5 * phi) ** 2)
    return np.sum(w * cubic_w_np(dist, h), axis=-1)


# ---------------------------------------------------------------------------------------------
# Monte Carlo cross-check and the foot-point curvatures the closed form is fed


def rho_b_monte_carlo(phi_fn, x, h, n_samples, rng, factor=5.0, chunk=200_000):
    """Monte Carlo of Eq. 8 at one point x (3,) for any signed distance phi_fn((N, 3)) -> (N,).

    Uniform samples in the ball B_h(x), in chunks of at most `chunk`. Returns (mean, stderr)."""
    _check_positive(h=h, factor=factor)
    x = np.asarray(x, dtype=np.float64).reshape(3)
    n_samples = int(n_samples)
    if n_samples < 2:
        raise ValueError(f"n_samples: need at least 2 samples, got {n_samples}")
    total = total_sq = 0.0
    for start in range(0, n_samples, chunk):
        m = min(chunk, n_samples - start)
        direction = rng.standard_normal((m, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        radius = h * rng.random(m) ** (1.0 / 3.0)
        f = gamma(phi_fn(x + direction * radius[:, None]), h, factor) * cubic_w_np(radius, h)
        total += float(np.sum(f))
        total_sq += float(np.sum(f * f))
    volume = 4.0 / 3.0 * math.pi * h ** 3
    mean = total / n_samples
    var = max(total_sq / n_samples - mean * mean, 0.0) * n_samples / (n_samples - 1)
    return volume * mean, volume * math.sqrt(var / n_samples)


def foot_curvature_sphere(R, container=False):
    """(H, K) at the foot point, seen from the fluid: obstacle (1/R, 1/R^2), container (-1/R, 1/R^2)."""
    _check_positive(R=R)
    return (-1.0 if container else 1.0) / R, 1.0 / R ** 2


def foot_curvature_cylinder(R, container=False):
    """(H, K) seen from the fluid: obstacle (1/(2R), 0), container (-1/(2R), 0)."""
    _check_positive(R=R)
    return (-1.0 if container else 1.0) / (2.0 * R), 0.0


def foot_curvature_torus(major_radius, minor_radius, side="outer", container=False):
    """(H, K) at the equator point, seen from the fluid. Principal curvatures of the solid torus:
    tube 1/r and ring 1/(R + r) on the outer equator, 1/r and -1/(R - r) on the inner one;
    a container flips H (both curvatures change sign) and keeps K."""
    _check_positive(major_radius=major_radius, minor_radius=minor_radius)
    if side not in ("outer", "inner"):
        raise ValueError(f"side: expected 'outer' or 'inner', got {side!r}")
    r = minor_radius
    ring = 1.0 / (major_radius + r) if side == "outer" else -1.0 / (major_radius - r)
    tube = 1.0 / r
    return (-1.0 if container else 1.0) * 0.5 * (tube + ring), tube * ring
