"""Time NeighborGrid.build on a dam-break-like block: prints ms per build (no assertion).

Median and min over --repeats calls (the min is the better estimate on a shared machine).

    python tools/bench_neighbors.py [--n 50000] [--arch cpu] [--precision f32] [--threads 2]
"""
from __future__ import annotations

import argparse

import numpy as np

from taichi_tube import runtime
from timing import report_timed  # noqa: E402  (tools/timing.py)


def dam_break_block(n: int, radius: float, seed: int = 0):
    """About n particles on a jittered lattice of spacing 2r in a tank corner; the tank domain."""
    side = round(n ** (1.0 / 3.0))
    nx, ny, nz = 2 * side, side, side // 2 or 1  # a block twice as wide as tall, half as deep
    while nx * ny * nz < n:
        ny += 1
    spacing = 2.0 * radius
    idx = np.indices((nx, ny, nz)).reshape(3, -1).T[:n]
    rng = np.random.default_rng(seed)
    x = (idx + 0.5) * spacing + rng.uniform(-0.2, 0.2, size=idx.shape) * spacing  # a disordered fluid
    block = np.array([nx, ny, nz]) * spacing
    domain_max = block * np.array([4.0, 1.5, 1.0])  # the tank: 4x longer than the block
    return x, np.zeros(3), domain_max


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50_000, help="particle count")
    ap.add_argument("--radius", type=float, default=0.01, help="particle radius r [m]; h = 4r")
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--precision", default="f32", choices=["f32", "f64"])
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()

    runtime.init(arch=args.arch, precision=args.precision, cpu_threads=args.threads)
    from taichi_tube.sph.neighbors import NeighborGrid
    from taichi_tube.sph.particles import FluidParticles

    x, dmin, dmax = dam_break_block(args.n, args.radius)
    h = 4.0 * args.radius
    particles = FluidParticles(args.n, args.radius)
    particles.from_numpy(x)
    grid = NeighborGrid(dmin, dmax, h, args.n)

    def timed(label, fn):
        report_timed(label, fn, args.repeats, width=26)

    print(f"{args.n} particles, h={h}, grid {grid.res} = {grid.num_cells} cells, "
          f"arch={args.arch}, {args.precision}, threads={args.threads or 'all'}")
    timed("build, lattice order", lambda: grid.build(particles.x, particles.n))
    counts = grid.num_neighbors.to_numpy()[: args.n]
    print(f"neighbours per particle: mean {counts.mean():.1f}, max {counts.max()}")
    perm = np.random.default_rng(1).permutation(args.n)
    particles.from_numpy(x[perm])
    timed("build, shuffled order", lambda: grid.build(particles.x, particles.n))
    timed("reorder (all fields)", lambda: particles.reorder(grid.sort_order()))
    grid.build(particles.x, particles.n)
    particles.reorder(grid.sort_order())
    timed("build, cell-sorted order", lambda: grid.build(particles.x, particles.n))


if __name__ == "__main__":
    main()
