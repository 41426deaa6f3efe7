"""Concave-edge correction for a box tank whose faces are summed as half-spaces (paper Eq. 8).

A box container is represented by its six faces, each a half-space solid, and rho_B is the sum
of the faces' plane values. At a concave edge the sum over-counts. In the edge's cross-section,
with u, v the distances to the two walls (> 0 in the fluid) and h = 1, the solid (complement of
the quarter-space u, v > 0) has the exact SDF Phi = min(u, v) (u, v > 0), u (u < 0 <= v),
v (v < 0 <= u), -sqrt(u^2 + v^2) (u, v < 0), and the sum's excess density is

    E(u, v) = gamma(u) + gamma(v) - gamma(Phi(u, v)),   gamma(s) = 1 - k s for s < c = 1/k, else 0,

k = factor, gamma not clamped inside the solid. Region by region E is

    1 - k u              0 <= u < c, v <= u        (the u-wall's band, Q1 below the diagonal and Q4)
    1 - k v              0 <= v < c, u <  v        (the mirror image, Q1 above the diagonal and Q2)
    1 - k (u + v + r)    u < 0, v < 0, r = sqrt(u^2 + v^2)
    0                    elsewhere.

The correction for a particle at distances (a, b) is C(a, b) = int int E(u, v) L(|(u, v) - (a, b)|)
du dv, with L the kernel integrated along the edge (ground_truth.kernel_line_integral), so that
rho_B(edge) = P(a) + P(b) - C(a, b), P the plane value. C = 0 once a or b >= 1 + c (E vanishes
for u >= c or v >= c) and C(a, b) = C(b, a).

Quadrature: polar coordinates (rho, theta) around (a, b). For fixed rho the theta integral is
exact: the circle is cut where it crosses the kink lines u, v in {0, c} and u = v, every arc then
lies in one region, the linear terms integrate in closed form and the r-term is an incomplete
elliptic integral of the second kind (Carlson's R_F, R_D, below; numpy has no scipy here). The
rho integral (weight rho L(rho)) is Gauss-Legendre on pieces split at every kink of the result:
the kernel knots 1/2, 1, the tangencies to the kink lines and the distances to the vertices
(0, 0), (c, c); each piece maps x = lo + (hi - lo) sin^2(pi t / 2), which makes the one-sided
(x - knot)^(p + 1/2) and x^2 log x behaviours there smooth. 12 nodes per piece agree with 24 and
32 to ~3e-10 (tests/test_edge_correction.py); the default table takes ~2 s.

The table holds C on the grid a, b in lo + spacing * i (h = 1), covering [extent]. Interpolation
(Taichi and numpy twin) is tensor Catmull-Rom, so value and gradient are continuous; at the default
spacing 0.02 it errs by < 3e-6 in C and ~1e-3 / h in the gradient. Outside the
table: zero beyond the high end (the table reaches past 1 + c, where C = 0); below the low end
(a particle deeper than -extent[0] h inside a wall, which push-out prevents) the coordinate is
clamped to the table's edge and its derivative is zero there: value continuous, gradient not.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.reference.ground_truth import kernel_line_integral

DEFAULT_EXTENT = (-0.5, 1.25)
_NODES = 12                 # GL nodes per rho piece
_CARLSON_TOL = 1e-3         # duplication stops when every argument is this close to the mean (error ~ tol^6)


# ---------------------------------------------------------------------------------------------
# incomplete elliptic integral of the second kind (Carlson's symmetric forms, vectorised)


def _carlson_rf_rd(x, y, z):
    """R_F(x, y, z) and R_D(x, y, z) by duplication (Carlson 1995; the series as in Numerical Recipes).

    x, y >= 0 (at most one zero), z > 0; arrays broadcast together."""
    x, y, z = (np.array(v, dtype=np.float64) for v in np.broadcast_arrays(x, y, z))
    rd_sum, fac = np.zeros_like(x), 1.0
    for _ in range(64):
        mean = (x + y + z) / 3.0
        if np.all(np.abs(np.stack([x, y, z]) - mean) <= _CARLSON_TOL * mean):
            break
        sx, sy, sz = np.sqrt(x), np.sqrt(y), np.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        rd_sum += fac / (sz * (z + lam))
        fac *= 0.25
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
    mean = (x + y + z) / 3.0
    dx, dy = 1.0 - x / mean, 1.0 - y / mean
    dz = -(dx + dy)
    e2, e3 = dx * dy - dz * dz, dx * dy * dz
    rf = (1.0 + (e2 / 24.0 - 0.1 - 3.0 / 44.0 * e3) * e2 + e3 / 14.0) / np.sqrt(mean)
    ave = 0.2 * (x + y + 3.0 * z)
    dx, dy, dz = 1.0 - x / ave, 1.0 - y / ave, 1.0 - z / ave
    ea, eb = dx * dy, dz * dz
    ec, ed = ea - eb, ea - 6.0 * eb
    ee = ed + 2.0 * ec
    series = (1.0 + ed * (-3.0 / 14.0 + 9.0 / 88.0 * ed - 4.5 / 26.0 * dz * ee)
              + dz * (ee / 6.0 + dz * (-9.0 / 22.0 * ec + 3.0 / 26.0 * dz * ea)))
    return rf, 3.0 * rd_sum + fac * series / (ave * np.sqrt(ave))


def _ellipeinc(phi, m, delta2):
    """E(phi | m) = int_0^phi sqrt(1 - m sin^2 t) dt for any real phi, 0 <= m <= 1.

    delta2 = 1 - m sin^2 phi, passed in because callers have it without cancellation. Reduced to
    |phi'| <= pi/2 by E(phi' + j pi) = E(phi') + 2 j E(m)."""
    j = np.round(phi / np.pi)
    p = phi - j * np.pi
    s, c = np.sin(p), np.cos(p)
    tiny = 1e-300          # m = 1 (rho = D) only at nodes of zero-length rho pieces (zero weight): stay finite
    rf, rd = _carlson_rf_rd(c * c, np.maximum(delta2, tiny), 1.0)
    partial = s * rf - m / 3.0 * s ** 3 * rd
    rf, rd = _carlson_rf_rd(0.0, np.maximum(1.0 - m, tiny), 1.0)
    return partial + 2.0 * j * (rf - m / 3.0 * rd)


# ---------------------------------------------------------------------------------------------
# the correction integral


def _sin2_gl(breaks, n):
    """GL on the pieces between sorted breakpoints (last axis), each mapped by x = lo + (hi - lo) sin^2(pi t/2)."""
    t, w = np.polynomial.legendre.leggauss(n)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    lo, span = breaks[..., :-1, None], np.diff(breaks, axis=-1)[..., None]
    x = lo + span * np.sin(0.5 * np.pi * t) ** 2
    wx = span * (0.5 * np.pi) * np.sin(np.pi * t) * w
    shape = breaks.shape[:-1] + (-1,)
    return x.reshape(shape), wx.reshape(shape)


def _angular_integral(a, b, rho, k):
    """int_0^{2 pi} E(a + rho cos t, b + rho sin t) dt, exact; a, b, rho broadcast together."""
    c = 1.0 / k
    a, b, rho = np.broadcast_arrays(a, b, rho)
    a, b = a[..., None], b[..., None]
    rho = np.maximum(rho, 1e-300)[..., None]                # zero-length pieces put nodes at rho = 0
    cross_u = [np.arccos(np.clip((w - a) / rho, -1.0, 1.0)) for w in (0.0, c)]        # circle meets u = w
    cross_v = [np.arcsin(np.clip((w - b) / rho, -1.0, 1.0)) for w in (0.0, c)]        # circle meets v = w
    diag = np.arccos(np.clip((b - a) / (math.sqrt(2.0) * rho), -1.0, 1.0))            # circle meets u = v
    cuts = [*cross_u, *(-t for t in cross_u), *cross_v, *(np.pi - t for t in cross_v),
            -0.25 * np.pi + diag, -0.25 * np.pi - diag]
    theta = np.mod(np.concatenate(np.broadcast_arrays(*cuts), axis=-1), 2.0 * np.pi)
    zero = np.zeros_like(rho)
    theta = np.sort(np.concatenate([zero, theta, zero + 2.0 * np.pi], axis=-1), axis=-1)
    cos_t, sin_t = np.cos(theta), np.sin(theta)

    mid = 0.5 * (theta[..., 1:] + theta[..., :-1])
    um, vm = a + rho * np.cos(mid), b + rho * np.sin(mid)
    band_u = (um >= 0.0) & (um < c) & (vm <= um)                   # E = 1 - k u
    band_v = (vm >= 0.0) & (vm < c) & (um < vm)                    # E = 1 - k v
    solid = (um < 0.0) & (vm < 0.0)                                # E = 1 - k (u + v + r)

    arc = np.diff(theta, axis=-1)
    int_u = a * arc + rho * np.diff(sin_t, axis=-1)
    int_v = b * arc - rho * np.diff(cos_t, axis=-1)
    # int r dt with r^2 = (D + rho)^2 (1 - m sin^2((t - t_p)/2)): 2 (D + rho) E((t - t_p)/2 | m)
    dist = np.hypot(a, b)
    outer = dist + rho
    m = 4.0 * (dist / outer) * (rho / outer)
    r = np.hypot(a + rho * cos_t, b + rho * sin_t)
    prim = 2.0 * outer * _ellipeinc(0.5 * (theta - np.arctan2(b, a)), m, (r / outer) ** 2)
    int_r = np.diff(prim, axis=-1)

    total = (np.where(band_u | band_v | solid, arc, 0.0)
             - k * (np.where(band_u | solid, int_u, 0.0) + np.where(band_v | solid, int_v, 0.0))
             - k * np.where(solid, int_r, 0.0))
    return np.sum(total, axis=-1)


def edge_correction_quadrature(a, b, factor=5.0, n=_NODES):
    """C(a, b) (h = 1: a, b are distances over h) by the polar quadrature, for broadcastable arrays."""
    _check_factor(factor)
    k, c = float(factor), 1.0 / float(factor)
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    shape = a.shape
    a, b = a.reshape(-1, 1), b.reshape(-1, 1)
    knots = [np.abs(a), np.abs(b), np.abs(a - c), np.abs(b - c), np.abs(a - b) / math.sqrt(2.0),
             np.hypot(a, b), np.hypot(a - c, b - c), 0.5 + 0.0 * a]
    breaks = np.sort(np.clip(np.concatenate([0.0 * a, 1.0 + 0.0 * a, *knots], axis=-1), 0.0, 1.0), axis=-1)
    rho, w = _sin2_gl(breaks, n)
    integrand = rho * kernel_line_integral(rho, 1.0) * _angular_integral(a, b, rho, k)
    out = np.sum(w * integrand, axis=-1)
    return np.where((a[:, 0] >= 1.0 + c) | (b[:, 0] >= 1.0 + c), 0.0, out).reshape(shape)


# ---------------------------------------------------------------------------------------------
# the table


def _check_factor(factor):
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"factor: the gamma factor must be a finite positive number, got {factor!r}")


def _grid(factor, spacing, extent):
    """Validated (factor, spacing, (lo, hi)) as floats and the number of nodes covering [lo, hi]."""
    _check_factor(factor)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing: must be a finite positive fraction of h, got {spacing!r}")
    try:
        lo, hi = (float(e) for e in extent)
    except (TypeError, ValueError):
        raise ValueError(f"extent: expected (low, high) in units of h, got {extent!r}") from None
    if not lo <= 0.0:
        raise ValueError(f"extent: the low end must be <= 0 (particles on and inside a wall), got {lo}")
    if not hi >= 1.0 + 1.0 / factor:
        raise ValueError(f"extent: the high end must be >= 1 + 1/factor = {1.0 + 1.0 / factor} "
                         f"(where C vanishes), got {hi}")
    count = int(math.ceil((hi - lo) / spacing - 1e-9)) + 1
    return float(factor), float(spacing), (lo, hi), count


def table_nodes(factor=5.0, spacing=0.02, extent=DEFAULT_EXTENT) -> np.ndarray:
    """The table's node coordinates a/h = b/h = lo + spacing * i, the last one >= extent[1]."""
    _, spacing, (lo, _), count = _grid(factor, spacing, extent)
    return lo + spacing * np.arange(count)


def edge_correction_table(factor=5.0, spacing=0.02, extent=DEFAULT_EXTENT) -> np.ndarray:
    """C(a, b) on table_nodes x table_nodes (dimensionless, h = 1; symmetric; read-only, cached)."""
    table = _padded(*_grid(factor, spacing, extent)[:3])[1:-1, 1:-1]
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=None)
def _padded(factor, spacing, extent):
    """The table with one ghost node per side: the exact value one spacing below the low end and
    zero above the high end (C = 0 there), so Catmull-Rom is as accurate in the edge cells."""
    nodes = np.concatenate([[extent[0] - spacing], table_nodes(factor, spacing, extent)])
    reach = np.searchsorted(nodes, 1.0 + 1.0 / factor)           # nodes[reach:] have C = 0
    padded = np.zeros((len(nodes) + 1, len(nodes) + 1))
    for i in range(reach):                                        # upper triangle, row by row
        padded[i, i:reach] = edge_correction_quadrature(nodes[i], nodes[i:reach], factor)
    padded = np.triu(padded) + np.triu(padded, 1).T
    padded.setflags(write=False)
    return padded


# ---------------------------------------------------------------------------------------------
# interpolation (Catmull-Rom; numpy twin first, then Taichi)


def _catmull_rom_np(t):
    """Weights of nodes i-1, i, i+1, i+2 at fraction t in [0, 1) and their t-derivatives, shape (4, ...)."""
    t2, t3 = t * t, t * t * t
    w = 0.5 * np.stack([-t3 + 2.0 * t2 - t, 3.0 * t3 - 5.0 * t2 + 2.0, -3.0 * t3 + 4.0 * t2 + t, t3 - t2])
    dw = 0.5 * np.stack([-3.0 * t2 + 4.0 * t - 1.0, 9.0 * t2 - 10.0 * t, -9.0 * t2 + 8.0 * t + 1.0,
                         3.0 * t2 - 2.0 * t])
    return w, dw


def _cell_np(x, lo, spacing, count):
    """(cell index, fraction, derivative factor: 0 where clamped below, else 1, below-the-high-end flag)."""
    s = (x - lo) / spacing
    clamped = s < 0.0
    s = np.maximum(s, 0.0)
    i = np.minimum(np.floor(s), count - 2).astype(np.int64)
    return i, s - i, np.where(clamped, 0.0, 1.0), s < count - 1


def edge_correction_np(a, b, h, factor=5.0, spacing=0.02, extent=DEFAULT_EXTENT):
    """(C, dC/da, dC/db) interpolated from the table at (a/h, b/h); a, b in metres, broadcastable.

    The numpy twin of :meth:`EdgeCorrection.value_and_gradient`."""
    factor, spacing, extent, count = _grid(factor, spacing, extent)
    padded = _padded(factor, spacing, extent)
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    ia, ta, ga, in_a = _cell_np(a / h, extent[0], spacing, count)
    ib, tb, gb, in_b = _cell_np(b / h, extent[0], spacing, count)
    wa, dwa = _catmull_rom_np(ta)
    wb, dwb = _catmull_rom_np(tb)
    value, da, db = np.zeros(a.shape), np.zeros(a.shape), np.zeros(a.shape)
    for j in range(4):                       # padded index i + j is node i - 1 + j
        for l in range(4):
            f = padded[ia + j, ib + l]
            value += wa[j] * wb[l] * f
            da += dwa[j] * wb[l] * f
            db += wa[j] * dwb[l] * f
    inside = in_a & in_b
    scale = 1.0 / (spacing * h)
    return (np.where(inside, value, 0.0), np.where(inside, da * ga * scale, 0.0),
            np.where(inside, db * gb * scale, 0.0))


@ti.func
def _catmull_rom(t):
    t2 = t * t
    t3 = t2 * t
    w = 0.5 * ti.Vector([-t3 + 2.0 * t2 - t, 3.0 * t3 - 5.0 * t2 + 2.0, -3.0 * t3 + 4.0 * t2 + t, t3 - t2])
    dw = 0.5 * ti.Vector([-3.0 * t2 + 4.0 * t - 1.0, 9.0 * t2 - 10.0 * t, -9.0 * t2 + 8.0 * t + 1.0,
                          3.0 * t2 - 2.0 * t])
    return w, dw


@ti.data_oriented
class EdgeCorrection:
    """The edge correction table in a field (session float type) and its interpolation.

    rho_B near a concave box edge = P(a) + P(b) - C(a, b), a, b the particle's distances to the
    two walls; :meth:`value_and_gradient` gives (C, dC/da, dC/db)."""

    def __init__(self, factor=5.0, spacing=0.02, extent=DEFAULT_EXTENT):
        self.factor, self.spacing, self.extent, self.count = _grid(factor, spacing, extent)
        padded = _padded(self.factor, self.spacing, self.extent)
        self.table = ti.field(runtime.real(), shape=padded.shape)
        self.table.from_numpy(padded.astype(runtime.np_real()))

    def value_and_gradient_np(self, a, b, h):
        """numpy twin of :meth:`value_and_gradient` (float64)."""
        return edge_correction_np(a, b, h, self.factor, self.spacing, self.extent)

    @ti.func
    def _cell(self, s):
        """(cell index, fraction, derivative factor) for s = (x - lo) / spacing < count - 1."""
        grad = 1.0 + 0.0 * s
        if s < 0.0:                           # deeper inside the wall than the table: clamp
            grad = 0.0 * s
        x = ti.max(s, 0.0)
        i = ti.min(ti.cast(ti.floor(x), ti.i32), self.count - 2)
        return i, x - i, grad

    @ti.func
    def value_and_gradient(self, a, b, h):
        """(C, dC/da, dC/db) at distances a, b (metres) from the two walls, support radius h."""
        value = 0.0 * a
        da = 0.0 * a
        db = 0.0 * a
        sa = (a / h - self.extent[0]) / self.spacing
        sb = (b / h - self.extent[0]) / self.spacing
        if sa < self.count - 1 and sb < self.count - 1:     # zero beyond the table's high end
            ia, ta, ga = self._cell(sa)
            ib, tb, gb = self._cell(sb)
            wa, dwa = _catmull_rom(ta)
            wb, dwb = _catmull_rom(tb)
            for j, l in ti.static(ti.ndrange(4, 4)):        # padded index i + j is node i - 1 + j
                f = self.table[ia + j, ib + l]
                value += wa[j] * wb[l] * f
                da += dwa[j] * wb[l] * f
                db += wa[j] * dwb[l] * f
            da *= ga / (self.spacing * h)
            db *= gb / (self.spacing * h)
        return value, da, db
