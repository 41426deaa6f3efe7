"""The answer every solid gives to ``query(x)``: one Taichi struct type, whatever the solid is.

Fields (world frame unless said otherwise):
  phi       signed distance, > 0 in the fluid
  normal    unit grad phi, from the solid into the fluid
  closest   closest surface point
  H, K      mean and Gaussian curvature at the closest point, seen from the fluid
  sharp     1 where the closest point is on an edge or corner (Tube Maps uses the planar order)
  tri, bary the mesh feature holding the closest point: global triangle id and barycentrics
            (tri = -1 for analytic shapes and beyond a mesh's band)
  velocity  the surface's velocity at the closest point (rigid motion plus mesh deformation)
"""
import functools

import taichi as ti

from taichi_tube import runtime


@functools.lru_cache(maxsize=None)
def _surface_point_type(real):
    vec3 = ti.types.vector(3, real)
    return ti.types.struct(phi=real, normal=vec3, closest=vec3, H=real, K=real, sharp=ti.i32, tri=ti.i32,
                           bary=vec3, velocity=vec3)


def surface_point_type():
    """The SurfacePoint struct type for the session's float type (Taichi must be initialised)."""
    return _surface_point_type(runtime.real())
