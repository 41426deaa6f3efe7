"""Procedural deformers of a mesh's vertices in its body frame (numpy, vectorised over vertices).

Each deformer maps the positions x (V, 3) of its input and their velocities v at time t to its own,
(x', v') with v' = d/dt D(x(t), t) = dD/dt + (dD/dx) v, so deformers compose in order (the first
gets the rest mesh, v = 0). Velocities are analytic, except the bend's (its derivative in kappa is
long): there the derivative along the path, [D(x + s v, t + s) - D(x - s v, t - s)] / 2 s, whose
error is s^2/6 |d^3 D/ds^3| (the map is analytic in x and t) plus rounding eps |x| / s; with
s = PATH_STEP = 1e-6 s both are below 1e-9 m/s for metre-sized meshes moving at up to 10 Hz,
far below the f32 fields the velocities go to. Parameters are keyword arguments named as in the
deformer's config (config/deformation.py), which the caller resolves (``center``, ``normals``).
"""
import numpy as np

PATH_STEP = 1e-6        # s, of the bend's velocity (module docstring)


def law_value(law, t: float) -> tuple[float, float]:
    """(f(t), f'(t)) of a time law config: sine sin(2 pi f t + phase), constant 1, ramp the quintic
    smoothstep 10u^3 - 15u^4 + 6u^5 of u = (t - start) / duration clipped to [0, 1]."""
    if law.type == "sine":
        omega = 2.0 * np.pi * law.frequency
        return float(np.sin(omega * t + law.phase)), float(omega * np.cos(omega * t + law.phase))
    if law.type == "ramp":
        u = min(max((t - law.start) / law.duration, 0.0), 1.0)
        return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2 / law.duration
    return 1.0, 0.0


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _split(r, e):
    """(component along unit e (V,), part along e (V, 3), part across e (V, 3)) of vectors r."""
    u = r @ e
    along = u[:, None] * e
    return u, along, r - along


def pulsate(x, v, t, *, center, amplitude, law):
    """x' = c + s (x - c), s = 1 + a f(t)."""
    f, df = law_value(law, t)
    r = x - center
    s = 1.0 + amplitude * f
    return center + s * r, s * v + amplitude * df * r


def stretch(x, v, t, *, center, axis, amplitude, law, preserve_volume):
    """Scale s = 1 + a f(t) along the axis about c; across it q = 1/sqrt(s) (preserve_volume: the
    volume scales by s q^2 = 1) or 1."""
    f, df = law_value(law, t)
    e = _unit(axis)
    s, ds = 1.0 + amplitude * f, amplitude * df
    q, dq = (s ** -0.5, -0.5 * s ** -1.5 * ds) if preserve_volume else (1.0, 0.0)
    _, r_along, r_across = _split(x - center, e)
    _, v_along, v_across = _split(v, e)
    return (center + s * r_along + q * r_across,
            s * v_along + q * v_across + ds * r_along + dq * r_across)


def _bend_map(x, kappa, center, e, d):
    """The circular bend of curvature kappa: with u = (x - c).e, w = (x - c).d, the line w = 0 becomes
    the circle of radius 1/kappa about c + d/kappa, at arc length u: u e + w d -> (1 - kappa w)
    sin(theta)/kappa e + ((1 - cos theta)/kappa + w cos theta) d, theta = kappa u; the rest of x - c
    is kept. Written as u sinc and u sin(theta/2) sinc(theta/2) (1 - cos = 2 sin^2 of the half
    angle), these have no cancellation and tend smoothly to u e + w d as kappa -> 0."""
    r = x - center
    u, w = r @ e, r @ d
    theta = kappa * u
    along = (1.0 - kappa * w) * u * np.sinc(theta / np.pi)
    across = u * np.sin(0.5 * theta) * np.sinc(theta / (2.0 * np.pi)) + w * np.cos(theta)
    return x + (along - u)[:, None] * e + (across - w)[:, None] * d


def bend(x, v, t, *, center, axis, direction, amplitude, law):
    """Bend about the length axis toward direction (its part across the axis), kappa = a f(t); the
    velocity by the path derivative (module docstring)."""
    e = _unit(axis)
    d = _unit(_split(np.asarray(direction, dtype=np.float64)[None], e)[2][0])

    def at(s):
        return _bend_map(x + s * v, amplitude * law_value(law, t + s)[0], center, e, d)

    return at(0.0), (at(PATH_STEP) - at(-PATH_STEP)) / (2.0 * PATH_STEP)


def _rotate(r, e, theta):
    """Rodrigues: r rotated about unit e by theta (per row)."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return r * c + np.cross(e, r) * s + (r @ e)[:, None] * e * (1.0 - c)


def twist(x, v, t, *, center, axis, amplitude, law):
    """Rotation about the axis through c by theta = a f(t) u, u = (x - c).e; v' = R v + theta_dot
    e x (x' - c) with theta_dot = a (f' u + f v.e)."""
    f, df = law_value(law, t)
    e = _unit(axis)
    r = x - center
    u = r @ e
    theta = amplitude * f * u
    theta_dot = amplitude * (df * u + f * (v @ e))
    y = _rotate(r, e, theta)
    return center + y, _rotate(v, e, theta) + theta_dot[:, None] * np.cross(e, y)


def wave(x, v, t, *, center, normals, amplitude, wavelength, direction, angular_frequency, law):
    """x' = x + a f(t) sin(k.(x - c) - omega t) n0 along the rest normals n0, k = 2 pi / wavelength
    along direction."""
    f, df = law_value(law, t)
    k = 2.0 * np.pi / wavelength * _unit(direction)
    phase = (x - center) @ k - angular_frequency * t
    sin, cos = np.sin(phase), np.cos(phase)
    x_new = x + (amplitude * f * sin)[:, None] * normals
    v_new = v + (amplitude * (df * sin + f * cos * (v @ k - angular_frequency)))[:, None] * normals
    return x_new, v_new


BY_TYPE = {"pulsate": pulsate, "stretch": stretch, "bend": bend, "twist": twist, "wave": wave}
