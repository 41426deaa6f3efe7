"""Builds the solver objects of a validated scene description; nothing else.

Only what the scene needs is built: no boundary method without solids, no viscosity object for
``method: none``. :attr:`Parts.skipped` says what was left out, for the run's log and manifest.
"""
from dataclasses import dataclass, field

import numpy as np

from taichi_tube.boundary import tube
from taichi_tube.boundary.tube_maps import TubeMapsBoundary
from taichi_tube.config import PARTICLE_VOLUME_FACTOR
from taichi_tube.sph.dfsph import DFSPH
from taichi_tube.sph.neighbors import NeighborGrid
from taichi_tube.sph.kernel import cubic_w_np
from taichi_tube.sph.particles import FluidParticles
from taichi_tube.sph.viscosity import XSPH
from taichi_tube.solids.solid_set import SolidSet

MAX_NEIGHBORS = 96


@dataclass
class Parts:
    particles: FluidParticles
    grid: NeighborGrid
    solids: SolidSet
    boundary: TubeMapsBoundary
    solver: DFSPH
    viscosity: object            # XSPH or None
    skipped: list = field(default_factory=list)


def rest_distance(scene) -> float:
    """Distance from a flat wall at which the first layer of the initial lattice is at rest density.

    A lattice particle next to a wall gets the half-lattice kernel sum S from the fluid (itself,
    its layer and the layers behind it) plus rho_B(d) from the wall, so rest density needs
    rho_B(d) = 1 - S. Because gamma extends the wall h/factor into the fluid, this is about 1.75 r,
    not r: a block filled right up to a wall would start compressed there, and DFSPH would remove
    that compression in one step with velocities of tens of m/s.
    """
    r = scene.simulation.particle_radius
    h, spacing = scene.support_radius, scene.particle_diameter
    k = np.arange(-3, 4)
    offsets = np.stack(np.meshgrid(k, k, np.arange(0, 4), indexing="ij"), axis=-1).reshape(-1, 3) * spacing
    half_sum = scene.particle_volume * np.sum(cubic_w_np(np.linalg.norm(offsets, axis=1), h))
    target = 1.0 - half_sum
    lo, hi = 0.0, 1.5 * h                       # rho_B decreases monotonically in d
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if tube.rho_b(mid, 0.0, 0.0, h, order=0, factor=scene.boundary.factor) > target:
            lo = mid
        else:
            hi = mid
    return max(hi, r)


def initial_particles(scene) -> tuple[np.ndarray, np.ndarray, int]:
    """Fluid blocks on a lattice of spacing 2r, the first particle r inside the block's min
    corner (as SPlisHSPlasH fills a box), plus the single particles.

    Lattice points closer than :func:`rest_distance` to a solid are not created (they would start
    compressed); returns (x, v, number left out). Single particles are kept as given."""
    d, r = scene.particle_diameter, scene.simulation.particle_radius
    shapes_ = [solid.build_shape(scene.support_radius) for solid in scene.solids]
    gap = rest_distance(scene)
    xs, vs, left_out = [], [], 0
    for block, counts in zip(scene.fluid.blocks, scene.block_particle_counts()):
        axes = [block.min[a] + r + d * np.arange(counts[a]) for a in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        keep = np.ones(len(grid), dtype=bool)
        for shape in shapes_:
            keep &= shape.phi(grid) >= gap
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
        raise ValueError(f"fluid: every lattice point of the fluid blocks lies within the rest distance "
                         f"{rest_distance(scene):.4g} m of a solid; enlarge the blocks or move them off the walls")
    h = scene.support_radius
    particles = FluidParticles(len(x), scene.simulation.particle_radius, scene.fluid.density0,
                               volume_factor=PARTICLE_VOLUME_FACTOR)
    particles.from_numpy(x, v)
    lo, hi = scene.domain_bounds()
    grid = NeighborGrid(lo, hi, h, len(x), max_neighbors=MAX_NEIGHBORS)
    solids = SolidSet(scene.solids, h)
    b = scene.boundary
    boundary = TubeMapsBoundary(particles, solids, h, order=b.order, curvature_threshold=b.curvature_threshold,
                                factor=b.factor)
    solver = DFSPH(particles, grid, boundary, scene.simulation.solver)
    skipped = []
    if left_out:
        skipped.append(f"fluid: {left_out} lattice points closer than the rest distance "
                       f"{rest_distance(scene):.4g} m to a solid were not created")
    if solids.num_entries == 0:
        skipped.append("boundary: the scene has no solids")
    if not solids.any_moving:
        skipped.append("solid motion: every solid is static, poses set once")
    visc = scene.simulation.viscosity
    viscosity = None
    if visc.method == "xsph" and visc.coefficient > 0:
        viscosity = XSPH(particles, grid, visc.coefficient)
    else:
        skipped.append("viscosity: none")
    if not scene.simulation.solver.divergence_solver:
        skipped.append("divergence solver: disabled in the scene")
    return Parts(particles, grid, solids, boundary, solver, viscosity, skipped)
