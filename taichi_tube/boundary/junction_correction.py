"""Concave junctions: what summing single solids' rho_B over-counts where two or three solids meet (paper Eq. 8).

Tube Maps gives each solid (or each face of a box tank) its own rho_B, P_i = int gamma(phi_i) W, and sums
them. Near a junction the solid region is the *union* of the solids, whose exact SDF Phi is not any one
phi_i, so the sum is off by

    C = P_1 + P_2 - int gamma(Phi_12) W                                  (two solids)
    rho_B(union of three) = P_1 + P_2 + P_3 - C_12 - C_13 - C_23 + D_123   (three solids; D by inclusion-exclusion)

Locally each solid is its tangent half-space at the particle's closest point: signed distance a_i, inward
normal n_i (the planar approximation; exact for planes and for a box tank's faces). gamma(s) = 1 - k s for
s < c = 1/k, else 0, not clamped inside the solid; h = 1 below (distances in units of h).

Two half-spaces, n_1 . n_2 = -cos(alpha): the fluid is the wedge u, v > 0 of opening alpha in (0, pi)
(u, v the distances to the planes; 90 degrees: a box edge). In the cross-section, vertex at the origin,
face rays t_1, t_2, the union's exact SDF is min(u, v) in the fluid, u where the nearest fluid point is on
face 1 (u <= 0, x . t_1 > 0), v likewise for face 2, and -|x| in the vertex cone (x . t_1 <= 0, x . t_2 <= 0).
The excess density E = gamma(u) + gamma(v) - gamma(Phi) is then region by region

    fluid        gamma(max(u, v))
    face 1       gamma(v)                 face 2      gamma(u)
    vertex cone  gamma(u) + gamma(v) - 1 - k |x|

and C(a, b, alpha) = int int E L(|x - p|) dx over the cross-section, L the kernel integrated along the edge
(ground_truth.kernel_line_integral), p the particle (u = a, v = b). Quadrature: polar coordinates (rho,
theta) around p. For fixed rho the theta integral is exact: the circle is cut where it crosses the kink
lines u, v in {0, c}, u = v, x . t_1 = 0, x . t_2 = 0, every arc lies in one region, the linear terms
integrate in closed form and |x| is an incomplete elliptic integral of the second kind (Carlson's R_F, R_D).
The rho integral (weight rho L(rho)) is Gauss-Legendre on pieces split at every kink of the result: the
kernel knot 1/2, the distances to the kink lines and to their pairwise crossings; each piece maps x = lo +
(hi - lo) sin^2(pi t / 2), smoothing one-sided (x - knot)^(p + 1/2) behaviour. 12 nodes per piece agree
with 24 to ~1e-10 (tests/test_junction_correction.py). C = C(b, a) and C = 0 once a or b >= 1 + c.

Three mutually perpendicular half-spaces (a box corner), distances (a, b, c): D = int e3 W over the ball
with e3 = gamma(Phi_123) + sum_i gamma(u_i) - sum_pairs gamma(Phi_ij) (Phi_123 = min u_i in the fluid,
-|min(u, 0)| inside), which vanishes once any u_i >= c, so D = 0 once any distance >= 1 + c. Quadrature:
e3 on a cell-centred grid of spacing 1/n (the kink planes u_i = 0, c on cell faces) convolved with W by
FFT, at n = 40 and 80, Richardson-extrapolated (error O(n^-2): the two extrapolations from n = 20, 40 and
40, 80 agree to ~1e-6). Other trihedral angles have no table: a triple's D is tapered to zero as its
normals leave perpendicular (TubeMapsBoundary: ORTHOGONAL_TOL).

Tables (h = 1): C on a, b in LO + SPACING i (covering [LO, HI]) and on ALPHA_NODES opening angles from
ALPHA_LO to ALPHA_HI degrees, uniform in psi = log tan(alpha / 2) (d psi = d alpha / sin alpha: denser
towards both ends, where the junction's vertex moves away as 1 / sin alpha and C changes fastest; about
6 degrees apart at 90, 2 at 17); D on the same distances, each axis. One ghost node per side of every axis,
so tensor Catmull-Rom (value and gradient continuous) is as accurate in the edge cells. Outside: zero past
the high end of a distance (C, D vanish there), clamped with zero derivative below its low end (a particle
deeper than 0.5 h inside a wall, which push-out prevents) and alpha clamped to its range (below 10 degrees
two walls nearly face each other and C tends to its parallel-slab limit; above 160 degrees the solids
nearly share a plane and C tends to P(max(a, b))). The tables for factor 5 ship with the package
(junction_tables.npz, written by tools/junctions.py --write); another factor is computed on first use
(minutes). The numpy twins below are the reference for the Taichi interpolation.
"""
from __future__ import annotations

import functools
import math
import pathlib
import warnings

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.reference.ground_truth import gamma, kernel_line_integral
from taichi_tube.sph.kernel import cubic_w_np

LO, HI, SPACING = -0.5, 1.25, 0.05            # distance nodes (h = 1)
ALPHA_LO, ALPHA_HI, ALPHA_NODES = 10.0, 160.0, 40   # opening angles (degrees), nodes uniform in psi
CORNER_GRIDS = (40, 80)                       # FFT grid resolutions (cells per h), Richardson-extrapolated
TABLE_FILE = pathlib.Path(__file__).with_name("junction_tables.npz")
_NODES = 12                 # GL nodes per rho piece
_CARLSON_TOL = 1e-3         # duplication stops when every argument is this close to the mean (error ~ tol^6)
_CHUNK = 64                 # pair-table entries per vectorised quadrature call (memory)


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
    tiny = 1e-300          # m = 1 (rho = |p|) only at nodes of zero-length rho pieces (zero weight): stay finite
    rf, rd = _carlson_rf_rd(c * c, np.maximum(delta2, tiny), 1.0)
    partial = s * rf - m / 3.0 * s ** 3 * rd
    rf, rd = _carlson_rf_rd(0.0, np.maximum(1.0 - m, tiny), 1.0)
    return partial + 2.0 * j * (rf - m / 3.0 * rd)


# ---------------------------------------------------------------------------------------------
# two half-spaces: the wedge cross-section


def _check_factor(factor):
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"factor: the gamma factor must be a finite positive number, got {factor!r}")


def _check_alpha(alpha):
    if not 0.0 < alpha < math.pi:
        raise ValueError(f"alpha: a concave junction opens between 0 and pi radians, got {alpha!r}")


def wedge_frame(alpha):
    """(n1, t1, n2, t2): inward normals and face rays of the fluid wedge of opening alpha, vertex at 0."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([0.0, 1.0]), np.array([1.0, 0.0]), np.array([sa, -ca]), np.array([ca, sa])


def wedge_point(a, b, alpha):
    """Cross-section coordinates (x, y) of the point at distance a from face 1 and b from face 2."""
    return (b + a * math.cos(alpha)) / math.sin(alpha), a


def wedge_phi(q, alpha):
    """Exact SDF of the solid around the fluid wedge (union of the two half-spaces) at points q (..., >= 2)."""
    n1, t1, n2, t2 = wedge_frame(alpha)
    q = np.asarray(q, np.float64)[..., :2]
    u, v, s1, s2 = q @ n1, q @ n2, q @ t1, q @ t2
    return np.where((u > 0) & (v > 0), np.minimum(u, v),
                    np.where((u <= 0) & (s1 > 0), u, np.where((v <= 0) & (s2 > 0), v, -np.hypot(q[..., 0], q[..., 1]))))


def _kink_lines(alpha, c):
    """The lines (unit normal m, offset w: m . x = w) where the wedge's E has a kink."""
    n1, t1, n2, t2 = wedge_frame(alpha)
    bisector = (n1 - n2) / np.linalg.norm(n1 - n2)
    return [(n1, 0.0), (n1, c), (n2, 0.0), (n2, c), (bisector, 0.0), (t1, 0.0), (t2, 0.0)]


def _angular_integral(px, py, rho, alpha, k):
    """int_0^{2 pi} E(p + rho (cos t, sin t)) dt, exact; px, py, rho broadcast together."""
    c = 1.0 / k
    n1, t1, n2, t2 = wedge_frame(alpha)
    px, py, rho = np.broadcast_arrays(px, py, rho)
    px, py = px[..., None], py[..., None]
    rho = np.maximum(rho, 1e-300)[..., None]                # zero-length pieces put nodes at rho = 0
    cuts = []
    for m, w in _kink_lines(alpha, c):                      # the circle meets m . x = w
        beta = math.atan2(m[1], m[0])
        off = np.arccos(np.clip((w - (m[0] * px + m[1] * py)) / rho, -1.0, 1.0))
        cuts += [beta + off, beta - off]
    theta = np.mod(np.concatenate(np.broadcast_arrays(*cuts), axis=-1), 2.0 * np.pi)
    zero = np.zeros_like(rho)
    theta = np.sort(np.concatenate([zero, theta, zero + 2.0 * np.pi], axis=-1), axis=-1)

    mid = 0.5 * (theta[..., 1:] + theta[..., :-1])
    qx, qy = px + rho * np.cos(mid), py + rho * np.sin(mid)
    u, v = n1[0] * qx + n1[1] * qy, n2[0] * qx + n2[1] * qy
    fluid = (u > 0.0) & (v > 0.0)
    face1 = ~fluid & (u <= 0.0) & (t1[0] * qx + t1[1] * qy > 0.0)
    face2 = ~fluid & ~face1 & (v <= 0.0) & (t2[0] * qx + t2[1] * qy > 0.0)
    vertex = ~fluid & ~face1 & ~face2
    band_u = (u < c) & ((fluid & (u >= v)) | face2 | vertex)          # terms 1 - k u
    band_v = (v < c) & ((fluid & (u < v)) | face1 | vertex)           # terms 1 - k v

    arc = np.diff(theta, axis=-1)
    beta1, beta2 = math.atan2(n1[1], n1[0]), math.atan2(n2[1], n2[0])
    int_u = (n1[0] * px + n1[1] * py) * arc + rho * np.diff(np.sin(theta - beta1), axis=-1)
    int_v = (n2[0] * px + n2[1] * py) * arc + rho * np.diff(np.sin(theta - beta2), axis=-1)
    # int |x| dt with |x|^2 = (D + rho)^2 (1 - m sin^2((t - t_p)/2)), D = |p|: 2 (D + rho) E((t - t_p)/2 | m)
    dist = np.hypot(px, py)
    outer = dist + rho
    m = 4.0 * (dist / outer) * (rho / outer)
    r = np.hypot(px + rho * np.cos(theta), py + rho * np.sin(theta))
    prim = 2.0 * outer * _ellipeinc(0.5 * (theta - np.arctan2(py, px)), m, (r / outer) ** 2)
    int_r = np.diff(prim, axis=-1)
    total = (np.where(band_u, arc - k * int_u, 0.0) + np.where(band_v, arc - k * int_v, 0.0)
             - np.where(vertex, arc + k * int_r, 0.0))
    return np.sum(total, axis=-1)


def _sin2_gl(breaks, n):
    """GL on the pieces between sorted breakpoints (last axis), each mapped by x = lo + (hi - lo) sin^2(pi t/2)."""
    t, w = np.polynomial.legendre.leggauss(n)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    lo, span = breaks[..., :-1, None], np.diff(breaks, axis=-1)[..., None]
    x = lo + span * np.sin(0.5 * np.pi * t) ** 2
    wx = span * (0.5 * np.pi) * np.sin(np.pi * t) * w
    shape = breaks.shape[:-1] + (-1,)
    return x.reshape(shape), wx.reshape(shape)


def pair_correction_quadrature(a, b, alpha, factor=5.0, n=_NODES):
    """C(a, b, alpha) (h = 1: a, b distances over h, alpha radians) by the polar quadrature; a, b broadcast."""
    _check_factor(factor)
    _check_alpha(alpha)
    k, c = float(factor), 1.0 / float(factor)
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    shape = a.shape
    a, b = a.reshape(-1, 1), b.reshape(-1, 1)
    px, py = wedge_point(a, b, alpha)
    lines = _kink_lines(alpha, c)
    knots = [np.abs(m[0] * px + m[1] * py - w) for m, w in lines]
    for i, (mi, wi) in enumerate(lines):                    # the lines' pairwise crossings
        for mj, wj in lines[i + 1:]:
            det = mi[0] * mj[1] - mi[1] * mj[0]
            if abs(det) > 1e-9:
                qx, qy = (wi * mj[1] - wj * mi[1]) / det, (mi[0] * wj - mj[0] * wi) / det
                knots.append(np.hypot(px - qx, py - qy))
    breaks = np.sort(np.clip(np.concatenate([0.0 * a, 0.5 + 0.0 * a, 1.0 + 0.0 * a, *knots], axis=-1), 0.0, 1.0),
                     axis=-1)
    rho, w = _sin2_gl(breaks, n)
    integrand = rho * kernel_line_integral(rho, 1.0) * _angular_integral(px, py, rho, alpha, k)
    out = np.sum(w * integrand, axis=-1)
    return np.where((a[:, 0] >= 1.0 + c) | (b[:, 0] >= 1.0 + c), 0.0, out).reshape(shape)


# ---------------------------------------------------------------------------------------------
# three perpendicular half-spaces: the corner


def _union_phi(*u):
    """Exact SDF of the union of the half-spaces u_i < 0 (perpendicular planes, u_i the Cartesian distances)."""
    inside = functools.reduce(np.logical_and, [x > 0.0 for x in u])
    return np.where(inside, functools.reduce(np.minimum, u),
                    -np.sqrt(sum(np.minimum(x, 0.0) ** 2 for x in u)))


def corner_excess(x, y, z, factor=5.0):
    """e3 = gamma(Phi_123) + sum gamma(u_i) - sum_pairs gamma(Phi_ij): what D integrates (h = 1)."""
    g = lambda s: gamma(s, 1.0, factor)
    return (g(_union_phi(x, y, z)) + g(x) + g(y) + g(z)
            - g(_union_phi(x, y)) - g(_union_phi(x, z)) - g(_union_phi(y, z)))


def _corner_on_grid(cells, factor):
    """D on the nodes LO - SPACING + SPACING i (each axis, i < len(_padded_nodes())) by one FFT convolution
    of e3 (cell centres of spacing 1/cells on [LO - SPACING - 1, c]) with W."""
    from scipy.signal import fftconvolve
    step, c = 1.0 / cells, 1.0 / factor
    low = LO - SPACING - 1.0
    if not (abs(SPACING * cells - round(SPACING * cells)) < 1e-9 and abs(c * cells - round(c * cells)) < 1e-9
            and abs(low * cells - round(low * cells)) < 1e-9):
        raise ValueError(f"corner grid: 1/{cells} must divide the node spacing, 1/factor and the grid's start")
    y = low + (np.arange(int(round((c - low) * cells))) + 0.5) * step
    excess = corner_excess(y[:, None, None], y[None, :, None], y[None, None, :], factor)
    offset = (np.arange(-cells + 1, cells + 1) - 0.5) * step          # kernel at node - cell centre
    r = np.sqrt(offset[:, None, None] ** 2 + offset[None, :, None] ** 2 + offset[None, None, :] ** 2)
    full = fftconvolve(excess, cubic_w_np(r, 1.0), mode="full") * step ** 3
    index = np.rint((_padded_nodes() - low) * cells).astype(int) + cells - 1
    inside = index < full.shape[0]
    out = np.zeros((len(index),) * 3)
    sel = np.ix_(*(index[inside],) * 3)
    out[np.ix_(*(np.flatnonzero(inside),) * 3)] = full[sel]
    return out


# ---------------------------------------------------------------------------------------------
# the tables


def _padded_nodes():
    """Distance nodes (h = 1) with one ghost node per side."""
    count = int(math.ceil((HI - LO) / SPACING - 1e-9)) + 1
    return LO + SPACING * np.arange(-1, count + 1)


def _psi(alpha):
    """psi = log tan(alpha / 2) (alpha radians): the table's opening-angle coordinate."""
    return np.log(np.tan(0.5 * np.asarray(alpha, np.float64)))


PSI_LO, PSI_HI = float(_psi(math.radians(ALPHA_LO))), float(_psi(math.radians(ALPHA_HI)))
PSI_STEP = (PSI_HI - PSI_LO) / (ALPHA_NODES - 1)


def _padded_alphas():
    """Opening-angle nodes (degrees) with one ghost node per side."""
    psi = PSI_LO + PSI_STEP * np.arange(-1, ALPHA_NODES + 1)
    return np.degrees(2.0 * np.arctan(np.exp(psi)))


def build_pair_table(factor=5.0, progress=None) -> np.ndarray:
    """C on padded nodes (a, b, alpha), by the quadrature (minutes; symmetric in a, b; zero past 1 + c)."""
    _check_factor(factor)
    nodes, alphas = _padded_nodes(), _padded_alphas()
    reach = int(np.searchsorted(nodes, 1.0 + 1.0 / factor))       # nodes[reach:] have C = 0
    ia, ib = np.triu_indices(reach)
    table = np.zeros((len(nodes), len(nodes), len(alphas)))
    for j, alpha in enumerate(alphas):
        values = np.concatenate([pair_correction_quadrature(nodes[ia[s:s + _CHUNK]], nodes[ib[s:s + _CHUNK]],
                                                            math.radians(alpha), factor)
                                 for s in range(0, len(ia), _CHUNK)])
        table[ia, ib, j] = values
        table[ib, ia, j] = values
        if progress:
            progress(j + 1, len(alphas))
    return table


def build_corner_table(factor=5.0) -> np.ndarray:
    """D on padded nodes (a, b, c): FFT quadrature at CORNER_GRIDS, Richardson-extrapolated (seconds)."""
    _check_factor(factor)
    coarse, fine = (_corner_on_grid(n, factor) for n in CORNER_GRIDS)
    ratio = (CORNER_GRIDS[1] / CORNER_GRIDS[0]) ** 2
    table = (ratio * fine - coarse) / (ratio - 1.0)
    far = _padded_nodes() >= 1.0 + 1.0 / factor
    table[far, :, :] = table[:, far, :] = table[:, :, far] = 0.0
    return table


@functools.lru_cache(maxsize=None)
def junction_tables(factor=5.0) -> tuple[np.ndarray, np.ndarray]:
    """(pair table, corner table) for this gamma factor: the shipped ones, else computed (minutes)."""
    _check_factor(factor)
    if TABLE_FILE.exists():
        with np.load(TABLE_FILE) as data:
            if float(data["factor"]) == float(factor) and data["pair"].shape == (len(_padded_nodes()),) * 2 + (
                    len(_padded_alphas()),):
                return _frozen(data["pair"]), _frozen(data["corner"])
    warnings.warn(f"boundary.factor = {factor}: the junction tables ship for factor 5 only; computing them "
                  f"(a few minutes)", stacklevel=2)
    return _frozen(build_pair_table(factor)), _frozen(build_corner_table(factor))


def _frozen(array):
    array = np.array(array, dtype=np.float64)
    array.setflags(write=False)
    return array


def write_tables(factor=5.0, path=TABLE_FILE, progress=None):
    """Compute both tables and store them (tools/junctions.py --write)."""
    np.savez_compressed(path, factor=float(factor), pair=build_pair_table(factor, progress),
                        corner=build_corner_table(factor))


# ---------------------------------------------------------------------------------------------
# interpolation (Catmull-Rom; numpy twins first, then Taichi)


def _catmull_rom_np(t):
    """Weights of nodes i-1, i, i+1, i+2 at fraction t in [0, 1) and their t-derivatives, shape (4, ...)."""
    t2, t3 = t * t, t * t * t
    w = 0.5 * np.stack([-t3 + 2.0 * t2 - t, 3.0 * t3 - 5.0 * t2 + 2.0, -3.0 * t3 + 4.0 * t2 + t, t3 - t2])
    dw = 0.5 * np.stack([-3.0 * t2 + 4.0 * t - 1.0, 9.0 * t2 - 10.0 * t, -9.0 * t2 + 8.0 * t + 1.0,
                         3.0 * t2 - 2.0 * t])
    return w, dw


def _distance_cell_np(x):
    """(first padded index i: nodes i..i+3 are used, fraction, derivative factor, below-the-high-end flag)."""
    count = len(_padded_nodes()) - 2
    s = (x - LO) / SPACING
    clamped = s < 0.0
    s = np.maximum(s, 0.0)
    i = np.minimum(np.floor(s), count - 2).astype(np.int64)
    return i, s - i, np.where(clamped, 0.0, 1.0), s < count - 1


def _alpha_cell_np(alpha):
    """(first padded index, fraction) of an opening angle (radians), clamped to the table's range."""
    s = np.clip((_psi(np.clip(alpha, 1e-6, math.pi - 1e-6)) - PSI_LO) / PSI_STEP, 0.0, ALPHA_NODES - 1)
    i = np.minimum(np.floor(s), ALPHA_NODES - 2).astype(np.int64)
    return i, s - i


def opening_angle(n1, n2):
    """Opening (radians) of the fluid wedge between half-spaces with inward normals n1, n2 (..., 3)."""
    return np.arccos(np.clip(-np.sum(np.asarray(n1) * np.asarray(n2), axis=-1), -1.0, 1.0))


def pair_correction_np(a, b, alpha, h, factor=5.0):
    """(C, dC/da, dC/db) interpolated at (a/h, b/h, alpha); a, b in metres, alpha radians (broadcast).

    The numpy twin of :meth:`JunctionCorrection.pair`."""
    table = junction_tables(factor)[0]
    a, b, alpha = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (a, b, alpha)))
    ia, ta, ga, in_a = _distance_cell_np(a / h)
    ib, tb, gb, in_b = _distance_cell_np(b / h)
    ic, tc = _alpha_cell_np(alpha)
    (wa, dwa), (wb, dwb), (wc, _) = _catmull_rom_np(ta), _catmull_rom_np(tb), _catmull_rom_np(tc)
    value, da, db = np.zeros(a.shape), np.zeros(a.shape), np.zeros(a.shape)
    for j in range(4):
        for l in range(4):
            for m in range(4):
                f = table[ia + j, ib + l, ic + m] * wc[m]
                value += wa[j] * wb[l] * f
                da += dwa[j] * wb[l] * f
                db += wa[j] * dwb[l] * f
    inside = in_a & in_b
    scale = 1.0 / (SPACING * h)
    return (np.where(inside, value, 0.0), np.where(inside, da * ga * scale, 0.0),
            np.where(inside, db * gb * scale, 0.0))


def corner_correction_np(a, b, c, h, factor=5.0):
    """(D, dD/da, dD/db, dD/dc) interpolated at (a/h, b/h, c/h), distances in metres (broadcast).

    The numpy twin of :meth:`JunctionCorrection.corner`."""
    table = junction_tables(factor)[1]
    cells = [_distance_cell_np(x / h) for x in np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (a, b, c)))]
    w = [_catmull_rom_np(t) for _, t, _, _ in cells]
    shape = cells[0][0].shape
    value, grads = np.zeros(shape), [np.zeros(shape) for _ in range(3)]
    for j in range(4):
        for l in range(4):
            for m in range(4):
                f = table[cells[0][0] + j, cells[1][0] + l, cells[2][0] + m]
                value += w[0][0][j] * w[1][0][l] * w[2][0][m] * f
                grads[0] += w[0][1][j] * w[1][0][l] * w[2][0][m] * f
                grads[1] += w[0][0][j] * w[1][1][l] * w[2][0][m] * f
                grads[2] += w[0][0][j] * w[1][0][l] * w[2][1][m] * f
    inside = cells[0][3] & cells[1][3] & cells[2][3]
    scale = 1.0 / (SPACING * h)
    return (np.where(inside, value, 0.0),
            *(np.where(inside, g * cell[2] * scale, 0.0) for g, cell in zip(grads, cells)))


@ti.func
def _catmull_rom(t, j):
    """Catmull-Rom weight of node j (0..3: i-1..i+2) at fraction t, and its t-derivative."""
    t2 = t * t
    t3 = t2 * t
    w = 0.5 * (t3 - t2)
    dw = 0.5 * (3.0 * t2 - 2.0 * t)
    if j == 0:
        w, dw = 0.5 * (-t3 + 2.0 * t2 - t), 0.5 * (-3.0 * t2 + 4.0 * t - 1.0)
    elif j == 1:
        w, dw = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0), 0.5 * (9.0 * t2 - 10.0 * t)
    elif j == 2:
        w, dw = 0.5 * (-3.0 * t3 + 4.0 * t2 + t), 0.5 * (-9.0 * t2 + 8.0 * t + 1.0)
    return w, dw


@ti.data_oriented
class JunctionCorrection:
    """Both tables in fields (session float type) and their interpolation (h the support radius):
    :meth:`pair` (C and its distance derivatives) and :meth:`corner` (D and its three)."""

    def __init__(self, factor=5.0):
        pair, corner = junction_tables(float(factor))
        self.count = len(_padded_nodes()) - 2                 # distance nodes without the ghosts
        self.pair_table = ti.field(runtime.real(), shape=pair.shape)
        self.pair_table.from_numpy(pair.astype(runtime.np_real()))
        self.corner_table = ti.field(runtime.real(), shape=corner.shape)
        self.corner_table.from_numpy(corner.astype(runtime.np_real()))

    @ti.func
    def _cell(self, x):
        """(first padded index, fraction, derivative factor) of a distance x / h below the high end."""
        s = (x - LO) / SPACING
        grad = 1.0 + 0.0 * s
        if s < 0.0:                           # deeper inside the wall than the table: clamp
            grad = 0.0 * s
        s = ti.max(s, 0.0)
        i = ti.min(ti.cast(ti.floor(s), ti.i32), self.count - 2)
        return i, s - i, grad

    @ti.func
    def pair(self, a, b, cos_opening, h):
        """(C, dC/da, dC/db) at distances a, b [m] from two half-spaces whose wedge opens by
        acos(cos_opening) (= -n1 . n2)."""
        value = 0.0 * a
        da = 0.0 * a
        db = 0.0 * a
        if (a / h - LO) / SPACING < self.count - 1 and (b / h - LO) / SPACING < self.count - 1:
            ia, ta, ga = self._cell(a / h)
            ib, tb, gb = self._cell(b / h)
            cos_alpha = ti.min(ti.max(cos_opening, -1.0 + 1e-6), 1.0 - 1e-6)
            psi = 0.5 * ti.log((1.0 - cos_alpha) / (1.0 + cos_alpha))        # log tan(alpha / 2)
            s = ti.min(ti.max((psi - PSI_LO) / PSI_STEP, 0.0), ALPHA_NODES - 1.0)
            ic = ti.min(ti.cast(ti.floor(s), ti.i32), ALPHA_NODES - 2)
            tc = s - ic
            for j, l, m in ti.ndrange(4, 4, 4):               # padded index i + j is node i - 1 + j
                wa, dwa = _catmull_rom(ta, j)
                wb, dwb = _catmull_rom(tb, l)
                wc, _ = _catmull_rom(tc, m)
                f = self.pair_table[ia + j, ib + l, ic + m] * wc
                value += wa * wb * f
                da += dwa * wb * f
                db += wa * dwb * f
            da *= ga / (SPACING * h)
            db *= gb / (SPACING * h)
        return value, da, db

    @ti.func
    def corner(self, a, b, c, h):
        """(D, dD/da, dD/db, dD/dc) at distances a, b, c [m] from three perpendicular half-spaces."""
        value = 0.0 * a
        grad = ti.Vector([0.0, 0.0, 0.0]) * a
        high = self.count - 1
        if (a / h - LO) / SPACING < high and (b / h - LO) / SPACING < high and (c / h - LO) / SPACING < high:
            ia, ta, ga = self._cell(a / h)
            ib, tb, gb = self._cell(b / h)
            ic, tc, gc = self._cell(c / h)
            for j, l, m in ti.ndrange(4, 4, 4):
                wa, dwa = _catmull_rom(ta, j)
                wb, dwb = _catmull_rom(tb, l)
                wc, dwc = _catmull_rom(tc, m)
                f = self.corner_table[ia + j, ib + l, ic + m]
                value += wa * wb * wc * f
                grad += ti.Vector([dwa * wb * wc, wa * dwb * wc, wa * wb * dwc]) * f
            grad *= ti.Vector([ga, gb, gc]) / (SPACING * h)
        return value, grad[0], grad[1], grad[2]
