"""What a scene will allocate, estimated before anything is built: fluid particles, neighbour-grid
cells, mesh-grid nodes and memory; :func:`resource_problems` refuses a scene that cannot fit the
machine (or the solver's index types) with the estimate and the key to change.

The memory estimate counts the large per-particle and per-node fields (sph/neighbors.py,
sph/dfsph.py, sph/particles.py, boundary/base.py, geometry/mesh_sdf.py); it is a lower bound.
"""
import math
import os

import numpy as np

#: Neighbours of a particle in fluid at rest density: 4/3 pi h^3 / (2r)^3 - 1 with h = 4r.
REST_NEIGHBORS = 4.0 / 3.0 * math.pi * 2.0 ** 3 - 1.0
#: Neighbour-list capacity per particle (sph/neighbors.py): three times the rest count.
MAX_NEIGHBORS = 96
#: Refuse neighbour grids with more cells than this (8 bytes per cell): the domain is too large for h.
MAX_GRID_CELLS = 1 << 27
#: Particle, node and cell indices are i32 in the kernels.
MAX_INDEX = (1 << 31) - 1
# Per particle besides the neighbour rows: positions, velocities, densities, the solver's scalars,
# the boundary's 8 contacts (about 100 values) and the numpy arrays the initial lattice is built in.
_PARTICLE_VALUES = 120
# Per mesh-grid node: phi, closest point, barycentrics, normal (10 values) + state, triangle, sort key, band rows
_NODE_VALUES, _NODE_INT_BYTES = 10, 24


def machine_memory() -> int:
    """Bytes of physical memory of this machine."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def neighbor_cells(scene) -> int:
    lo, hi = (np.asarray(b) for b in scene.domain_bounds())
    return math.prod(max(1, math.ceil(float(e) / scene.support_radius)) for e in hi - lo)


def mesh_grid_nodes(scene, solid) -> int:
    """Nodes of a mesh solid's distance grid, sized as solids/mesh_set.py sizes it: the mesh's box (a
    deforming mesh's over the run, a soft solid's: the domain) padded by its band and two spacings."""
    h = scene.support_radius
    spacing = solid.grid.spacing or 0.5 * h
    from taichi_tube.solids.mesh_set import default_margin
    margin = (default_margin(getattr(solid, "boundary_values", "per_particle"), spacing)
              if solid.grid.margin is None else solid.grid.margin)
    pad = h * (1.0 + 1.0 / scene.boundary.factor) + margin + 3.0 * spacing
    vertices = solid.load()[0]
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    if solid.shape == "soft":
        lo, hi = (np.asarray(b) for b in scene.domain_bounds())
    elif solid.deforms:
        box = solid.deformation_box(scene.simulation.end_time)
        lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
    return math.prod(math.ceil(float(e) / spacing) + 1 for e in hi - lo + 2.0 * pad)


def estimate(scene) -> dict:
    """particles, cells, mesh_nodes (per mesh solid index), bytes (at least)."""
    real = 4 if scene.simulation.precision == "f32" else 8
    particles = scene.n_fluid_particles()
    cells = neighbor_cells(scene)
    nodes = {i: mesh_grid_nodes(scene, s) for i, s in enumerate(scene.solids) if hasattr(s, "grid")}
    per_particle = 4 * (MAX_NEIGHBORS + 1) + 2 * real * MAX_NEIGHBORS + real * _PARTICLE_VALUES
    per_node = real * _NODE_VALUES + _NODE_INT_BYTES
    total = particles * per_particle + 8 * cells + per_node * sum(nodes.values())
    return {"particles": particles, "cells": cells, "mesh_nodes": nodes, "bytes": total,
            "particle_bytes": particles * per_particle, "node_bytes": {i: per_node * n for i, n in nodes.items()}}


def summary_line(est: dict) -> str:
    nodes = sum(est["mesh_nodes"].values())
    return (f"  resources: ~{est['particles']:,} particles, {est['cells']:,} neighbour cells"
            + (f", {nodes:,} mesh-grid nodes" if nodes else "") + f", at least {_bytes(est['bytes'])} of memory "
            f"(this machine: {_bytes(machine_memory())})")


def resource_problems(scene) -> list[tuple[str, str]]:
    """(key, message) for each estimate beyond the machine's memory or the solver's limits; [] if it fits."""
    est = estimate(scene)
    memory = machine_memory()
    out = []
    domain_key = "simulation.domain" if scene.simulation.domain is not None else "simulation.domain (derived)"
    if est["cells"] > MAX_GRID_CELLS:
        lo, hi = scene.domain_bounds()
        out.append((domain_key, f"the domain {[round(v, 4) for v in lo]} .. {[round(v, 4) for v in hi]} holds "
                                f"{est['cells']:.3g} neighbour cells of size h = {scene.support_radius:g} m, more than "
                                f"{MAX_GRID_CELLS:,}; set simulation.domain to the region the fluid can reach"))
    for i, nodes in est["mesh_nodes"].items():
        if nodes > MAX_INDEX or est["node_bytes"][i] > memory:
            out.append((f"solids[{i}].grid.spacing", f"the mesh grid has {nodes:.3g} nodes, about "
                                                     f"{_bytes(est['node_bytes'][i])}, more than this machine's "
                                                     f"{_bytes(memory)}; give a larger spacing (nodes ~ 1/spacing^3; "
                                                     f"default 0.5 h = {0.5 * scene.support_radius:g} m)"))
    if est["particles"] > MAX_INDEX or est["particle_bytes"] > memory:
        out.append(("simulation.particle_radius", f"the fluid blocks hold about {est['particles']:.3g} particles, "
                                                  f"at least {_bytes(est['particle_bytes'])} of memory, more than "
                                                  f"this machine's {_bytes(memory)}; raise the radius (particles ~ "
                                                  f"1/r^3) or shrink fluid.blocks"))
    if not out and est["bytes"] > memory:
        out.append(("", f"the scene needs at least {_bytes(est['bytes'])} of memory, more than this machine's "
                        f"{_bytes(memory)}; raise simulation.particle_radius or the mesh grid spacing"))
    return out
