"""Tube Maps: the boundary density of paper Eq. 8 in closed form from (d, H, K).

rho_B(d, H, K) = P0(y) + (H h) P1(y) + (H h)^2 P2(y) + (K h^2) P3(y),   y = d/h - 1/factor,
with P_k piecewise polynomials (degree <= 9, knots y = -1, -1/2, 0, 1/2, 1; zero for y >= 1)
derived in tools/derive_tube.py (the derivation is in its docstring) and stored in tube_tables.py.
rho_B is dimensionless (it is multiplied by rho0 where it enters the density), the plain integral
with SPlisHSPlasH's gamma(s) = 1 - factor s / h (no 0.8 scale).

Orders (all in DESIGN.md's curvature convention, solid sphere seen from the fluid: H = +1/R):
  0        the "Planar" baseline of Supplement E (P0 only),
  1        + first-order curvature term,
  2        the full second-order expansion (default),
  "paper"  Appendix C exactly as printed (lambda_B = 1), kept to show why it is not used.
A curvature threshold (paper section 6) falls back to order 0 where |kappa|_max h exceeds it.
"""

import functools

import numpy as np
import taichi as ti

from taichi_tube.boundary.tube_tables import TABLES

ORDERS = (0, 1, 2, "paper")
N_PIECES = 5
_PIECE_UPPER = (-1.0, -0.5, 0.0, 0.5, 1.0)     # upper y-knot of each piece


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


def rho_b_and_derivative(d, H, K, h, order=2, factor=5.0, curvature_threshold=None):
    """(rho_B, d rho_B / d d) for broadcastable arrays d, H, K (numpy twin of the Taichi function)."""
    table = coefficient_table(order, float(factor))
    d, H, K = np.broadcast_arrays(np.asarray(d, np.float64), np.asarray(H, np.float64), np.asarray(K, np.float64))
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


def rho_b(d, H, K, h, order=2, factor=5.0) -> np.ndarray:
    """Dimensionless boundary density of Eq. 8 in closed form (numpy).

    d: signed distance (> 0 in the fluid), H, K: mean and Gaussian curvature at the closest point
    seen from the fluid (solid sphere: H = +1/R), h: kernel support radius; broadcastable arrays.
    """
    return rho_b_and_derivative(d, H, K, h, order=order, factor=factor)[0]


@functools.lru_cache(maxsize=None)
def tube_func(order=2, factor=5.0, curvature_threshold=None):
    """A ``@ti.func (d, H, K, h) -> (rho_B, d rho_B/d d)`` with the coefficients compiled in.

    One function object per (order, factor, threshold), so kernels that call it compile once.
    Coefficients are Python floats, so they take the session's default float type (f32 or f64).
    """
    table = coefficient_table(order, float(factor))
    # Trim trailing zero coefficients: each (k, piece) polynomial is unrolled at its own degree.
    coeffs = [[[float(c) for c in np.trim_zeros(table[k, i], "b")] for i in range(N_PIECES)] for k in range(4)]
    used = [k for k in range(4) if any(coeffs[k][i] for i in range(N_PIECES))]
    inv_factor = 1.0 / float(factor)
    use_threshold = curvature_threshold is not None
    threshold = float(curvature_threshold) if use_threshold else 0.0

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
