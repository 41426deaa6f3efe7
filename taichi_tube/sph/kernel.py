"""Cubic spline kernel W and its gradient, normalised as in SPlisHSPlasH.

``h`` is the support radius (docs/conventions.md: h = 4 * particle radius); sigma = 8 / (pi h^3).
Each Taichi function has a numpy twin with the same name and ``_np`` suffix, used by
tests and reference integrations.
"""
from __future__ import annotations

import math

import numpy as np
import taichi as ti


@ti.func
def cubic_w(r, h):
    """W(r) for a distance r >= 0."""
    q = r / h
    k = 8.0 / (math.pi * h * h * h)
    res = 0.0 * q
    if q <= 0.5:
        res = k * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    elif q <= 1.0:
        f = 1.0 - q
        res = k * 2.0 * f * f * f
    return res


@ti.func
def cubic_grad_w_over_r(r, h):
    """dW/dr / r for a distance r >= 0 (zero at r = 0): grad W(rvec) = cubic_grad_w_over_r(|rvec|) rvec."""
    q = r / h
    l = 48.0 / (math.pi * h * h * h)
    res = 0.0 * q
    if r > 1.0e-9 * h and q <= 1.0:
        if q <= 0.5:
            res = l * q * (3.0 * q - 2.0) / (r * h)
        else:
            f = 1.0 - q
            res = -l * f * f / (r * h)
    return res


@ti.func
def cubic_grad_w(rvec, h):
    """Gradient of W(|rvec|) with respect to rvec (zero at rvec = 0)."""
    return cubic_grad_w_over_r(rvec.norm(), h) * rvec


def cubic_w_np(r, h):
    """numpy twin of :func:`cubic_w`; r any array of distances."""
    q = np.asarray(r, dtype=np.float64) / h
    k = 8.0 / (math.pi * h ** 3)
    inner = k * (6.0 * q ** 3 - 6.0 * q ** 2 + 1.0)
    outer = k * 2.0 * (1.0 - q) ** 3
    return np.where(q <= 0.5, inner, np.where(q <= 1.0, outer, 0.0))


def cubic_dw_dr_np(r, h):
    """dW/dr, the radial derivative (numpy)."""
    q = np.asarray(r, dtype=np.float64) / h
    l = 48.0 / (math.pi * h ** 3)
    inner = l * q * (3.0 * q - 2.0) / h
    outer = -l * (1.0 - q) ** 2 / h
    return np.where(q <= 0.5, inner, np.where(q <= 1.0, outer, 0.0))


def cubic_grad_w_over_r_np(r, h):
    """numpy twin of :func:`cubic_grad_w_over_r`; r any array of distances."""
    r = np.asarray(r, dtype=np.float64)
    safe = np.where(r > 1.0e-9 * h, r, 1.0)
    return np.where(r > 1.0e-9 * h, cubic_dw_dr_np(r, h) / safe, 0.0)


def cubic_grad_w_np(rvec, h):
    """numpy twin of :func:`cubic_grad_w`; rvec of shape (..., 3)."""
    rvec = np.asarray(rvec, dtype=np.float64)
    return rvec * cubic_grad_w_over_r_np(np.linalg.norm(rvec, axis=-1), h)[..., None]
