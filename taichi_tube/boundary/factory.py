"""Boundary methods by name: the scene's ``boundary.method`` picks one; each is a drop-in for the
others (boundary/base.py). A new method registers its class here and adds its name to the config."""
from taichi_tube.boundary.density_maps import DensityMapsBoundary
from taichi_tube.boundary.planar import PlanarBoundary
from taichi_tube.boundary.tube_maps import TubeMapsBoundary
from taichi_tube.boundary.volume_maps import VolumeMapsBoundary

METHODS = {cls.name: cls for cls in (TubeMapsBoundary, PlanarBoundary, DensityMapsBoundary, VolumeMapsBoundary)}


def make_boundary(boundary_config, particles, solids, support_radius):
    """The boundary method of ``boundary_config.method``, built for these particles and solids."""
    try:
        cls = METHODS[boundary_config.method]
    except KeyError:
        raise ValueError(f"boundary.method: {boundary_config.method!r} is not one of {sorted(METHODS)}") from None
    return cls.from_config(boundary_config, particles, solids, support_radius)
