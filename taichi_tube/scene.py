"""Builds the solver objects of a validated scene description; nothing else.

Only what the scene needs is built: no boundary method without solids, no viscosity object for
``method: none``. :attr:`Parts.skipped` says what was left out, for the run's log and manifest.
"""
from dataclasses import dataclass, field

import numpy as np

from taichi_tube.boundary import tube
from taichi_tube.boundary.base import BoundaryMethod
from taichi_tube.boundary.factory import make_boundary
from taichi_tube.config import PARTICLE_VOLUME_FACTOR, ConfigError
from taichi_tube.config.resources import MAX_NEIGHBORS
from taichi_tube.config.soft import MESH_SHAPES
from taichi_tube.sph.dfsph import DFSPH
from taichi_tube.sph.neighbors import NeighborGrid
from taichi_tube.sph.particles import FluidParticles
from taichi_tube.sph.viscosity import XSPH
from taichi_tube.solids.animated import PrescribedMotions
from taichi_tube.solids.coupling import Coupler
from taichi_tube.solids.deforming_meshes import DeformingMeshes
from taichi_tube.solids.rigid import RigidBodies
from taichi_tube.solids.soft_solids import SoftSolids
from taichi_tube.solids.solid_set import SolidSet

# Dynamic bodies test contact at surface points one particle diameter apart and rest this many
# particle radii deep in what they touch (solids/contact.py: slop).
CONTACT_SLOP = 0.05


@dataclass
class Parts:
    particles: FluidParticles
    grid: NeighborGrid
    solids: SolidSet
    motions: object              # PrescribedMotions, or None when every solid is static
    rigid: object                # RigidBodies, or None when no solid is dynamic
    deforming: object            # DeformingMeshes, or None when no solid deforms
    soft: object                 # SoftSolids, or None when no solid is soft
    boundary: BoundaryMethod
    coupler: Coupler
    solver: DFSPH
    viscosity: object            # XSPH or None
    skipped: list = field(default_factory=list)


def initial_particles(scene) -> tuple[np.ndarray, np.ndarray, int]:
    """Fluid blocks on a lattice of spacing 2r starting 2r inside the block's min corner (as
    SPlisHSPlasH fills a box, see Scene.block_particle_counts), plus the single particles.

    Lattice points closer than r to a solid (overlapping it) are not created; returns (x, v, number
    left out). Single particles are kept as given. The lattice next to a wall starts compressed
    (gamma extends the wall h/factor into the fluid): Simulation.relax settles it before t = 0."""
    d, r = scene.particle_diameter, scene.simulation.particle_radius
    shapes_ = [solid.build_shape(scene.support_radius) for solid in scene.solids if solid.shape not in MESH_SHAPES]
    meshes = [solid for solid in scene.solids if solid.shape in MESH_SHAPES]
    gap = r
    xs, vs, left_out = [], [], 0
    for block, counts in zip(scene.fluid.blocks, scene.block_particle_counts()):
        axes = [block.min[a] + d * (1 + np.arange(counts[a])) for a in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        keep = np.ones(len(grid), dtype=bool)
        for shape in shapes_:
            keep &= shape.phi(grid) >= gap
        for mesh in meshes:                         # meshes: points inside the solid are left out
            keep &= ~mesh.in_solid(grid)
        left_out += int(np.count_nonzero(~keep))
        grid = grid[keep]
        xs.append(grid)
        vs.append(np.broadcast_to(np.asarray(block.velocity, dtype=np.float64), grid.shape))
    for p in scene.fluid.particles:
        xs.append(np.asarray([p.position], dtype=np.float64))
        vs.append(np.asarray([p.velocity], dtype=np.float64))
    return np.concatenate(xs), np.concatenate(vs), left_out


def build(scene) -> Parts:
    """Every solver object for ``scene``, in its initial state (Taichi must be initialised)."""
    x, v, left_out = initial_particles(scene)
    if len(x) == 0:
        raise ConfigError(scene.source, [("fluid.blocks", "every lattice point of the fluid blocks lies inside or "
                                                          "within one particle radius of a solid; enlarge the "
                                                          "blocks or move them off the walls")])
    h = scene.support_radius
    particles = FluidParticles(len(x), scene.simulation.particle_radius, scene.fluid.density0,
                               volume_factor=PARTICLE_VOLUME_FACTOR)
    particles.from_numpy(x, v)
    lo, hi = scene.domain_bounds()
    grid = NeighborGrid(lo, hi, h, len(x), max_neighbors=MAX_NEIGHBORS)
    b = scene.boundary
    solids = SolidSet(scene.solids, h, evaluate=tube.tube_func(b.order, float(b.factor), float(b.curvature_threshold),
                                                                  float(b.wall_offset)), factor=b.factor,
                      end_time=scene.simulation.end_time, domain=(lo, hi))
    motions = PrescribedMotions(scene.solids)
    motions.advance(solids, 0.0, every=True)
    boundary = make_boundary(b, particles, solids, h)
    if solids.meshes is not None and not boundary.uses_curvature:
        solids.meshes.fit_curvature = False
    solver = DFSPH(particles, grid, boundary, scene.simulation.solver)
    skipped = list(solids.mesh_log)
    if left_out:
        skipped.append(f"fluid: {left_out} lattice points within one particle radius of a solid were not created")
    if solids.num_solids == 0:
        skipped.append("boundary: the scene has no solids")
    rigid = None
    if any(c.dynamic is not None for c in scene.solids):
        rigid = RigidBodies(solids, scene.simulation.gravity, contact_spacing=scene.particle_diameter,
                            contact_slop=CONTACT_SLOP * scene.simulation.particle_radius,
                            fluid_density=scene.fluid.density0)
    else:
        skipped.append("rigid bodies: no solid is dynamic" + ("" if any(solids.soft) else
                                                               "; fluid forces on solids are not collected each step"))
    coupler = Coupler(boundary, solids)
    soft = SoftSolids(scene, solids, coupler) if any(solids.soft) else None
    if soft is None:
        skipped.append("soft bodies: no solid is soft, no XPBD solver")
    deforming = DeformingMeshes(solids, on_refresh=boundary.solid_refreshed)
    if not len(deforming):
        deforming = None
        skipped.append("geometry refresh: no prescribed deformation" + (
            " (soft surfaces are refreshed in the soft_surface phase)" if soft is not None
            else ", mesh grids are never rebuilt"))
    if solids.meshes is not None and not boundary.uses_curvature and (deforming is not None or soft is not None):
        skipped.append(f"mesh curvature: boundary.method {boundary.name} reads no H, K; mesh refreshes fit none")
    if not motions.any_moving:
        motions = None
        skipped.append("solid motion: no solid has a prescribed motion, poses set once"
                       if rigid is not None or deforming is not None or soft is not None
                       else "solid motion: every solid is static, poses set once")
    visc = scene.simulation.viscosity
    viscosity = None
    if visc.method == "xsph" and visc.coefficient > 0:
        viscosity = XSPH(particles, grid, visc.coefficient, solver.w)
    else:
        skipped.append("viscosity: none")
    if not scene.simulation.solver.divergence_solver:
        skipped.append("divergence solver: disabled in the scene")
    return Parts(particles, grid, solids, motions, rigid, deforming, soft, boundary, coupler, solver, viscosity,
                 skipped)
