"""``output.surface``: fluid surface meshes reconstructed from the particle frames with splashsurf
(taichi_tube/post/surface.py; ``pip install -e ".[surface]"`` brings ``pysplashsurf``).

Lengths are in the scene's units (metres), not in particle radii as splashsurf's own CLI takes them;
left out, each follows the run's particle radius r:
  smoothing_length   2 r: the SPH kernel's support is twice it, 4 r, our own support h (splashsurf's
                     recommended 2.0 too)
  cube_size          0.5 r: the marching-cubes cell (splashsurf's example; the mesh has about
                     (2 / cube_size)^2 r^2 triangles per r^2 of surface, the time grows as cube_size^-3)
  iso_surface_threshold  0.6: the level of the particles' colour field (sum_j V_j W) that is the surface
  smoothing_iterations   25 weighted Laplacian smoothing passes (splashsurf's recommendation; 0: the raw
                     marching-cubes mesh), with normals smoothed for rendering (point data ``normals``)
``every``: a surface after every k-th fluid frame (frames 0, k, 2k, ...).
``clamp_to_tank``: true (default) keeps the mesh inside the scene's tank, the inner box of its static, axis-aligned
box containers (post/surface.py: tank_box): the iso-surface lies about r outside the outer particles, so it
would poke that far through the walls; every vertex is clamped onto the box (the mesh stays closed, the fluid's
wetted faces flattened onto the walls). No effect without such a container.
"""
from typing import Optional

from pydantic import Field

from taichi_tube.config.base import ConfigModel

SMOOTHING_LENGTH_RADII = 2.0
CUBE_SIZE_RADII = 0.5


class SurfaceConfig(ConfigModel):
    every: int = Field(1, ge=1)
    smoothing_length: Optional[float] = Field(None, gt=0)    # m; None: 2 r
    cube_size: Optional[float] = Field(None, gt=0)           # m; None: 0.5 r
    iso_surface_threshold: float = Field(0.6, gt=0)
    smoothing_iterations: int = Field(25, ge=0)
    clamp_to_tank: bool = True

    def lengths(self, particle_radius: float) -> tuple[float, float]:
        """(smoothing length, cube size) in metres for particles of radius ``particle_radius``."""
        return (self.smoothing_length or SMOOTHING_LENGTH_RADII * particle_radius,
                self.cube_size or CUBE_SIZE_RADII * particle_radius)
