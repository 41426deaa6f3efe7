"""Tube Maps: the boundary density of paper Eq. 8 in closed form from (d, H, K).

rho_B(d, H, K) = P0(y) + (H h) P1(y) + (H h)^2 P2(y) + (K h^2) P3(y),   y = d/h - 1/factor,
with P_k piecewise polynomials (degree <= 9, knots y = -1, -1/2, 0, 1/2, 1; zero for y >= 1)
derived in tools/derive_tube.py (the derivation is in its docstring) and stored in tube_tables.py.
rho_B is dimensionless (it is multiplied by rho0 where it enters the density), the plain integral
with SPlisHSPlasH's gamma(s) = 1 - factor s / h (no 0.8 scale).

Orders (all in docs/conventions.md's curvature convention, solid sphere seen from the fluid: H = +1/R):
  0        the "Planar" baseline of Supplement E (P0 only),
  1        + first-order curvature term,
  2        the full second-order expansion (default),
  "paper"  Appendix C exactly as printed (lambda_B = 1), kept to show why it is not used.
A curvature threshold (paper section 6) falls back to order 0 where |kappa|_max h exceeds it.

Where the wall sits (``wall_offset``, w): gamma's ramp spans h/factor. With w = 0 (SPlisHSPlasH
2.19) it lies in the fluid, beyond the surface, and the fluid meets a solid h/factor (0.8 r) larger
than the real one: a submerged body is pushed up as if it were that much larger. w shifts the ramp
w h/factor into the solid, i.e. Eq. 8 is evaluated for the solid shrunk by delta = w h/factor
(:func:`shrunk_surface`: the parallel surface at depth delta, exact for any smooth surface), so
w = 1 puts the end of the ramp, the effective wall, on the surface.
"""

import functools

import numpy as np
import taichi as ti

from taichi_tube.boundary.tube_tables import TABLES

ORDERS = (0, 1, 2, "paper")
N_PIECES = 5
_PIECE_UPPER = (-1.0, -0.5, 0.0, 0.5, 1.0)     # upper y-knot of each piece
_MIN_JACOBIAN = 1.0e-3                         # shrunk_surface: clamp of (1 - k1 delta)(1 - k2 delta)


def _check_order(order):
    if order not in ORDERS:
        raise ValueError(f"order: {order!r} is not one of {ORDERS}")
    return order


@functools.lru_cache(maxsize=None)
def coefficient_table(order=2, factor=5.0) -> np.ndarray:
    """Coefficients [k][piece][power of y] (shape (4, 5, 10)) for this order and gamma factor."""
    _check_order(order)
    if not factor > 0:
        raise ValueError(f"factor: must be > 0 (got {factor})")
    laurent = TABLES["paper" if order == "paper" else "tube"]
    table = sum(factor ** m * np.asarray(c, dtype=np.float64) for m, c in laurent.items())
    if order in (0, 1):
        table[order + 1:] = 0.0          # drop the curvature terms above this order
    table.setflags(write=False)
    return table


def _kappa_max_h(Hh, Kh2):
    """max(|kappa_1|, |kappa_2|) * h from H h and K h^2."""
    return np.abs(Hh) + np.sqrt(np.maximum(Hh * Hh - Kh2, 0.0))


def shrunk_surface(d, H, K, delta):
    """(d + delta, H', K'): the parallel surface at depth delta inside the solid, seen from a point
    at distance d of the surface. Principal curvatures k_i become k_i / (1 - k_i delta), so with
    J = (1 - k_1 delta)(1 - k_2 delta) = 1 - 2 H delta + K delta^2: H' = (H - K delta) / J and
    K' = K / J (a solid sphere R: 1/(R - delta); a spherical container: -1/(R + delta)). J is
    clamped at a small positive value where a curvature radius is below delta; the curvature
    threshold then falls back to the planar order."""
    d, H, K = (np.asarray(v, np.float64) for v in (d, H, K))
    J = np.maximum(1.0 - 2.0 * H * delta + K * delta * delta, _MIN_JACOBIAN)
    return d + delta, (H - K * delta) / J, K / J


def rho_b_and_derivative(d, H, K, h, order=2, factor=5.0, curvature_threshold=None, wall_offset=0.0):
    """(rho_B, d rho_B / d d) for broadcastable arrays d, H, K (numpy twin of the Taichi function)."""
    table = coefficient_table(order, float(factor))
    d, H, K = np.broadcast_arrays(np.asarray(d, np.float64), np.asarray(H, np.float64), np.asarray(K, np.float64))
    if wall_offset:
        d, H, K = shrunk_surface(d, H, K, wall_offset * h / factor)
    y = d / h - 1.0 / factor
    Hh, Kh2 = H * h, K * h * h
    if curvature_threshold is not None:
        planar = _kappa_max_h(Hh, Kh2) > curvature_threshold
        Hh, Kh2 = np.where(planar, 0.0, Hh), np.where(planar, 0.0, Kh2)
    piece = np.minimum(np.searchsorted(_PIECE_UPPER, y, side="left"), N_PIECES - 1)
    coeffs = table[:, piece]                     # (4, ..., 10)
    value = np.zeros((4,) + y.shape)
    slope = np.zeros((4,) + y.shape)
    for j in range(table.shape[-1] - 1, -1, -1):  # Horner over the 10 powers, vectorised over points
        slope = slope * y + value
        value = value * y + coeffs[..., j]
    weights = np.stack([np.ones_like(Hh), Hh, Hh * Hh, Kh2])
    inside = y < 1.0
    rho = np.where(inside, np.sum(weights * value, axis=0), 0.0)
    drho = np.where(inside, np.sum(weights * slope, axis=0) / h, 0.0)
    return rho, drho


def rho_b(d, H, K, h, order=2, factor=5.0, wall_offset=0.0) -> np.ndarray:
    """Dimensionless boundary density of Eq. 8 in closed form (numpy).

    d: signed distance (> 0 in the fluid), H, K: mean and Gaussian curvature at the closest point
    seen from the fluid (solid sphere: H = +1/R), h: kernel support radius; broadcastable arrays.
    """
    return rho_b_and_derivative(d, H, K, h, order=order, factor=factor, wall_offset=wall_offset)[0]


@functools.lru_cache(maxsize=None)
def tube_func(order=2, factor=5.0, curvature_threshold=None, wall_offset=0.0):
    """A ``@ti.func (d, H, K, h) -> (rho_B, d rho_B/d d)`` with the coefficients compiled in.

    One function object per (order, factor, threshold, wall offset), so kernels that call it compile once.
    Coefficients are Python floats, so they take the session's default float type (f32 or f64).
    """
    table = coefficient_table(order, float(factor))
    # Trim trailing zero coefficients: each (k, piece) polynomial is unrolled at its own degree.
    coeffs = [[[float(c) for c in np.trim_zeros(table[k, i], "b")] for i in range(N_PIECES)] for k in range(4)]
    used = [k for k in range(4) if any(coeffs[k][i] for i in range(N_PIECES))]
    inv_factor = 1.0 / float(factor)
    use_threshold = curvature_threshold is not None
    threshold = float(curvature_threshold) if use_threshold else 0.0
    shift = float(wall_offset) * inv_factor          # delta / h

    @ti.func
    def horner(y, c: ti.template()):
        value = 0.0 * y
        slope = 0.0 * y
        for j in ti.static(range(len(c) - 1, -1, -1)):
            slope = slope * y + value
            value = value * y + c[j]
        return value, slope

    @ti.func
    def evaluate(d, H, K, h):
        y = d / h - inv_factor
        Hh = H * h
        Kh2 = K * h * h
        if ti.static(shift != 0.0):                  # the solid shrunk by delta (shrunk_surface)
            J = ti.max(1.0 - 2.0 * Hh * shift + Kh2 * shift * shift, _MIN_JACOBIAN)
            y += shift
            Hh, Kh2 = (Hh - Kh2 * shift) / J, Kh2 / J
        if ti.static(use_threshold):
            kmax = ti.abs(Hh) + ti.sqrt(ti.max(Hh * Hh - Kh2, 0.0))
            if kmax > threshold:
                Hh = 0.0 * Hh
                Kh2 = 0.0 * Kh2
        w = [1.0, Hh, Hh * Hh, Kh2]
        rho = 0.0 * y
        drho = 0.0 * y
        done = y >= 1.0
        for i in ti.static(range(N_PIECES)):
            if not done and y <= _PIECE_UPPER[i]:
                done = True
                for k in ti.static(used):
                    if ti.static(len(coeffs[k][i]) > 0):
                        v, s = horner(y, coeffs[k][i])
                        rho += w[k] * v
                        drho += w[k] * s
        return rho, drho / h

    return evaluate
