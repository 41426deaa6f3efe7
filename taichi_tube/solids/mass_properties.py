"""Volume, centre of mass and inertia tensor of a solid of uniform density, in the frame the solid is
configured in (its body frame): closed forms for the bounded analytic shapes, trimesh's mass
properties (divergence theorem over the triangles) for meshes.

The inertia tensor is about the centre of mass and per unit density [m^5]: multiply by the
body's density for kg m^2.
"""
from dataclasses import dataclass

import numpy as np

from taichi_tube.geometry import shapes


@dataclass(frozen=True)
class MassProperties:
    volume: float               # m^3
    center: np.ndarray          # (3,) centre of mass
    inertia: np.ndarray         # (3, 3) about the centre of mass, per unit density


def _axial(axis, volume, i_axis, i_perp) -> np.ndarray:
    """Inertia (per unit density, volume-weighted) of a body symmetric about the unit ``axis``:
    i_axis along it, i_perp across it (both per unit volume)."""
    a = np.asarray(axis, dtype=np.float64)
    return volume * (i_axis * np.outer(a, a) + i_perp * (np.eye(3) - np.outer(a, a)))


def of_shape(shape) -> MassProperties:
    """Closed forms for a bounded analytic obstacle (geometry/shapes.py)."""
    if isinstance(shape, shapes.Sphere):
        r = shape.radius
        v = 4.0 / 3.0 * np.pi * r ** 3
        return MassProperties(v, shape.center.copy(), v * 0.4 * r * r * np.eye(3))
    if isinstance(shape, shapes.Box):
        a, b, c = 2.0 * shape.half_extents
        v = a * b * c
        local = v / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        R = shape.rotation
        return MassProperties(v, shape.center.copy(), R @ local @ R.T)
    if isinstance(shape, shapes.Capsule):
        # a cylinder of length L plus two hemispheres (their centroids 3r/8 beyond the segment's ends)
        axis = shape.b - shape.a
        length, r = np.linalg.norm(axis), shape.radius
        v_cyl, v_caps = np.pi * r * r * length, 4.0 / 3.0 * np.pi * r ** 3
        i_axis = v_cyl * r * r / 2.0 + v_caps * 0.4 * r * r
        i_perp = (v_cyl * (length ** 2 / 12.0 + r * r / 4.0)
                  + v_caps * (0.4 * r * r + length ** 2 / 4.0 + 3.0 * length * r / 8.0))
        v = v_cyl + v_caps
        return MassProperties(v, 0.5 * (shape.a + shape.b), _axial(axis / length, 1.0, i_axis, i_perp))
    if isinstance(shape, shapes.Torus):
        big, a = shape.major_radius, shape.minor_radius
        v = 2.0 * np.pi ** 2 * big * a * a
        return MassProperties(v, shape.center.copy(),
                              _axial(shape.axis, v, big * big + 0.75 * a * a, 0.5 * big * big + 0.625 * a * a))
    raise ValueError(f"{type(shape).__name__} is unbounded: it has no finite mass")


def of_mesh(vertices, faces) -> MassProperties:
    """trimesh's mass properties of a closed, outward-wound triangle mesh."""
    import trimesh
    props = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces), process=False).mass_properties
    return MassProperties(float(props.volume), np.asarray(props.center_mass, dtype=np.float64),
                          np.asarray(props.inertia, dtype=np.float64))


def of_config(solid_config) -> MassProperties:
    """Mass properties of a configured solid (analytic or mesh), in its configured pose."""
    if solid_config.shape == "mesh":
        return of_mesh(*solid_config.load())
    return of_shape(solid_config.build_shape())
