"""Neighbour search on a uniform cell grid of cell size h (the support radius).

:meth:`NeighborGrid.build` runs every step, in one kernel:

1. the cell of every particle, clamped to the grid: particles outside the domain land in
   the edge cells. The search stays exact: per axis, floor and clamp both keep cell
   coordinates within 1 of each other whenever |xi - xj| < h, so every true neighbour is
   in the 3x3x3 block around the particle's cell, and the distance test itself is exact.
2. a counting sort of particle indices into cell order: per-cell counts with the slot
   returned by the atomic increment, an exclusive prefix sum over cells (parallel inside
   blocks of cells, serial over the block totals: ``ti.algorithms.PrefixSumExecutor``
   raises on the CPU backend), a scatter, then each cell's few entries sorted by index,
   since the atomic slots depend on thread timing: lists and sums are then reproducible.
3. per-particle neighbour lists: indices j != i with |xi - xj| < h, in cell order. In the
   linear cell index z varies fastest, so the 3 cells of one z-column of the stencil are a
   single contiguous range of the sorted arrays (9 ranges per particle, not 27). Positions
   are read from a copy gathered in cell order and particles are visited in cell order, so
   neighbouring threads read the same few cache lines even when particles are unsorted.

Lists are stored as fixed rows, ``neighbors[i, 0:num_neighbors[i]]``, contiguous per
particle (i32; each row has one spare column, the write slot of the branchless append).
A particle with more than ``max_neighbors`` neighbours makes :meth:`build` raise a
:class:`NeighborOverflow` (a ValueError) naming the count needed; :meth:`NeighborGrid.crowded` says
where. Positions must be finite (NaN is binned safely but gets no neighbours).

Solvers sum over neighbours with :meth:`NeighborGrid.for_all_neighbors` and a small task
function per physics term (see its docstring). :meth:`NeighborGrid.sort_order` gives the
permutation that sorts particles by cell, for :meth:`FluidParticles.reorder`.
"""
import math

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.config.resources import MAX_GRID_CELLS

#: Cells per block of the blocked prefix sum (serial work: block size + number of blocks).
_SCAN_BLOCK = 256


class NeighborOverflow(ValueError):
    """Some particle has more neighbours than the lists hold: ``needed`` of ``capacity``."""

    def __init__(self, needed: int, capacity: int, message: str):
        super().__init__(message)
        self.needed, self.capacity = needed, capacity


@ti.data_oriented
class NeighborGrid:
    """Cell grid over ``[domain_min, domain_max]`` with cell size ``support_radius``.

    Parameters
    ----------
    domain_min, domain_max : 3 floats, the box the grid covers [m] (particles may leave it;
        they are then binned into the edge cells, which stays exact but slows the search
        if many do).
    support_radius : h [m], the kernel support radius; also the cell size.
    n_max : the particle capacity (at least the particle field's length).
    max_neighbors : the capacity of each particle's neighbour list.

    Fields (read them in kernels; valid after :meth:`build`):
      neighbors[i, k]   k-th neighbour index of particle i, k < num_neighbors[i]
      num_neighbors[i]  neighbour count of particle i (self excluded)
      sorted_index[k]   particle indices in cell order (see :meth:`sort_order`)
      cell_start[c]     the particles of cell c are sorted_index[cell_start[c]:cell_start[c+1]]
    """

    def __init__(self, domain_min, domain_max, support_radius: float, n_max: int,
                 max_neighbors: int = 64):
        lo = np.asarray(domain_min, dtype=np.float64).reshape(-1)
        hi = np.asarray(domain_max, dtype=np.float64).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError(f"domain_min, domain_max: need 3 coordinates each, got {lo.shape} and {hi.shape}")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (hi > lo).all()):
            raise ValueError(f"domain_min, domain_max: need finite domain_min < domain_max on every axis, "
                             f"got {lo.tolist()} and {hi.tolist()}")
        if not (math.isfinite(support_radius) and support_radius > 0.0):
            raise ValueError(f"support_radius: must be finite and > 0, got {support_radius!r}")
        if int(n_max) != n_max or n_max < 1:
            raise ValueError(f"n_max: must be a positive integer, got {n_max!r}")
        if int(max_neighbors) != max_neighbors or max_neighbors < 1:
            raise ValueError(f"max_neighbors: must be a positive integer, got {max_neighbors!r}")
        self.h = float(support_radius)
        self.domain_min = tuple(lo.tolist())
        self.domain_max = tuple(hi.tolist())
        self.res = tuple(max(1, math.ceil((b - a) / self.h)) for a, b in zip(lo, hi))
        self.num_cells = self.res[0] * self.res[1] * self.res[2]
        if self.num_cells > MAX_GRID_CELLS:
            raise ValueError(f"domain_min/domain_max: the domain {lo.tolist()}..{hi.tolist()} holds "
                             f"{self.res} = {self.num_cells} cells of size support_radius={self.h}, more "
                             f"than {MAX_GRID_CELLS}; shrink the domain to the region the fluid can reach")
        self.n_max = int(n_max)
        self.max_neighbors = int(max_neighbors)
        self._num_blocks = -(-self.num_cells // _SCAN_BLOCK)

        self._cell_count = ti.field(ti.i32, shape=self.num_cells)
        self.cell_start = ti.field(ti.i32, shape=self.num_cells + 1)
        self._block_offset = ti.field(ti.i32, shape=self._num_blocks + 1)  # [0] stays 0
        self._particle_cell = ti.field(ti.i32, shape=self.n_max)
        self._slot = ti.field(ti.i32, shape=self.n_max)
        self.sorted_index = ti.field(ti.i32, shape=self.n_max)
        self._sorted_x = ti.Vector.field(3, runtime.real(), shape=self.n_max)
        self.neighbors = ti.field(ti.i32, shape=(self.n_max, self.max_neighbors + 1))  # + write slot
        self.num_neighbors = ti.field(ti.i32, shape=self.n_max)
        self._overflow = ti.field(ti.i32, shape=())  # largest count above max_neighbors, else 0
        self._count = ti.field(ti.i32, shape=())     # holds n when build() gets a Python int

    # ------------------------------------------------------------------ public API
    def build(self, x, n) -> None:
        """Bin the first ``n`` positions of the vector field ``x`` and rebuild the lists.

        ``n`` is a 0-d i32 field (``FluidParticles.n``, read on the device) or a Python int.
        Reads one scalar back to check the list capacity, and raises ValueError if some
        particle has more than ``max_neighbors`` neighbours.
        """
        if x.shape[0] > self.n_max:
            raise ValueError(f"build: x holds {x.shape[0]} particles but the grid was made for "
                             f"n_max={self.n_max}; construct NeighborGrid with n_max >= {x.shape[0]}")
        if isinstance(n, (int, np.integer)):
            if not 0 <= n <= x.shape[0]:
                raise ValueError(f"build: n={n} must lie in [0, {x.shape[0]}] (the length of x)")
            self._count[None] = int(n)
            n = self._count
        self._build(x, n)
        needed = int(self._overflow[None])
        if needed:
            raise NeighborOverflow(needed, self.max_neighbors,
                                   f"NeighborGrid.build: a particle has {needed} neighbours within the support "
                                   f"radius h={self.h}, more than max_neighbors={self.max_neighbors}; construct "
                                   f"NeighborGrid with max_neighbors >= {needed} (some headroom helps), or, if the "
                                   f"fluid is not meant to be that compressed, look for a blow-up (too large a "
                                   f"time step, particles collapsing onto each other)")

    def crowded(self, x, n: int):
        """Positions (k, 3) of the particles whose neighbour list is full (after a
        :class:`NeighborOverflow`: the compressed ones), from the first ``n`` of ``x``."""
        full = self.num_neighbors.to_numpy()[:n] >= self.max_neighbors
        return x.to_numpy()[:n][full]

    def sort_order(self):
        """The permutation sorting particles by cell: ``perm[k]`` is the old index of the
        particle to put at position k (cell-major, by index inside a cell).

        Valid for the positions of the last :meth:`build`. Use it now and then for memory
        locality: ``grid.build(p.x, p.n); p.reorder(grid.sort_order()); grid.build(p.x, p.n)``
        (the second build renumbers the lists; it is cheap on sorted particles).
        """
        return self.sorted_index

    @ti.func
    def for_all_neighbors(self, i, task: ti.template(), ret: ti.template()):
        """Call ``task(i, j, ret)`` for every neighbour j of particle i (j != i, |xi - xj| < h).

        ``ret`` is a local variable (scalar, ti.Vector or ti.Matrix) of the calling kernel,
        passed by reference: ti.template() arguments of a ti.func alias the caller's
        variable. The task must annotate it as well, ``def task(i, j, ret: ti.template())``;
        an unannotated ``ret`` is a copy and the sum is silently lost. The self term (j = i)
        is not visited; add it in the caller. Example, the SPH density::

            @ti.func
            def _density_task(self, i, j, rho: ti.template()):
                rho += self.p.mass * cubic_w((self.p.x[i] - self.p.x[j]).norm(), self.h)

            @ti.kernel
            def density(self):
                for i in range(self.p.n[None]):
                    rho = self.p.mass * cubic_w(0.0, self.h)
                    self.grid.for_all_neighbors(i, self._density_task, rho)
                    self.p.rho[i] = rho

        Several sums in one pass: pack them into one ti.Vector (or a ti.types.struct local).
        """
        for k in range(self.num_neighbors[i]):
            task(i, self.neighbors[i, k], ret)

    @ti.func
    def for_all_neighbor_slots(self, i, task: ti.template(), ret: ti.template()):
        """Like :meth:`for_all_neighbors` but calls ``task(i, k, j, ret)`` with the list slot k
        (``neighbors[i, k] == j``), so a solver can cache a per-pair value in a field of shape
        ``(n_max, max_neighbors)`` once per step and read it back in later passes."""
        for k in range(self.num_neighbors[i]):
            task(i, k, self.neighbors[i, k], ret)

    @ti.func
    def for_all_near(self, i, x, task: ti.template(), ret: ti.template()):
        """Call ``task(i, j, x - x_j, ret)`` for every binned point j with |x - x_j| < h, for a point x
        that need not be one of them (fluid particle i against a grid built over boundary particles);
        valid after :meth:`build`. Exact for any x: cells clamp to the grid on both sides."""
        self.for_all_within(i, x, 1, task, ret)

    @ti.func
    def for_all_within(self, i, x, cells: ti.template(), task: ti.template(), ret: ti.template()):
        """:meth:`for_all_near` out to ``cells`` h (a compile-time int): ``task(i, j, x - x_j, ret)`` for
        every binned point j with |x - x_j| < cells h, at the positions of the last :meth:`build` (a
        point that close lies at most ``cells`` cells away on each axis, clamping included)."""
        c = self._cell_of(x)
        z0 = ti.max(c[2] - cells, 0)
        z1 = ti.min(c[2] + cells, self.res[2] - 1)
        reach2 = (cells * self.h) ** 2
        for cx in range(ti.max(c[0] - cells, 0), ti.min(c[0] + cells + 1, self.res[0])):
            for cy in range(ti.max(c[1] - cells, 0), ti.min(c[1] + cells + 1, self.res[1])):
                for k in range(self.cell_start[self._linear(cx, cy, z0)],
                               self.cell_start[self._linear(cx, cy, z1) + 1]):
                    d = x - self._sorted_x[k]
                    if d.dot(d) < reach2:
                        task(i, self.sorted_index[k], d, ret)

    # ------------------------------------------------------------------ internals
    @ti.func
    def _cell_of(self, p):
        """Integer cell coordinates of position p, clamped to the grid (NaN-safe)."""
        q = (p - ti.Vector(self.domain_min)) / self.h
        c = ti.Vector([0, 0, 0])
        for d in ti.static(range(3)):
            # float clamp keeps the cast in range, the int clamp catches NaN
            c[d] = ti.math.clamp(ti.cast(ti.math.clamp(q[d], -1.0, self.res[d] * 1.0), ti.i32),
                                 0, self.res[d] - 1)
        return c

    @ti.func
    def _linear(self, cx, cy, cz):
        return (cx * self.res[1] + cy) * self.res[2] + cz

    @ti.kernel
    def _build(self, x: ti.template(), n: ti.template()):
        count = n[None]
        # 1. cells and per-cell slots (the counts are zero here: the last build's step 2 zeroed them)
        for i in range(count):
            c = self._cell_of(x[i])
            cell = self._linear(c[0], c[1], c[2])
            self._particle_cell[i] = cell
            self._slot[i] = ti.atomic_add(self._cell_count[cell], 1)
        # 2. exclusive prefix sum of cell counts: inside blocks (cell_start holds the in-block
        #    start until the cell is sorted), then over block totals
        for b in range(self._num_blocks):
            s = 0
            for c in range(b * _SCAN_BLOCK, ti.min((b + 1) * _SCAN_BLOCK, self.num_cells)):
                self.cell_start[c] = s
                s += self._cell_count[c]
            self._block_offset[b + 1] = s
        ti.loop_config(serialize=True)
        for b in range(self._num_blocks):
            self._block_offset[b + 1] += self._block_offset[b]
        self.cell_start[self.num_cells] = count
        # scatter, then per cell: its start made global, its entries sorted by particle index
        # (insertion sort: cells are small), their positions gathered, its count zeroed for the next build
        for i in range(count):
            cell = self._particle_cell[i]
            start = self.cell_start[cell] + self._block_offset[cell // _SCAN_BLOCK]
            self.sorted_index[start + self._slot[i]] = i
        for c in range(self.num_cells):
            lo = self.cell_start[c] + self._block_offset[c // _SCAN_BLOCK]
            hi = lo + self._cell_count[c]
            self.cell_start[c] = lo
            self._cell_count[c] = 0
            for a in range(lo + 1, hi):
                key = self.sorted_index[a]
                b = a
                while b > lo:
                    prev = self.sorted_index[b - 1]
                    if prev < key:
                        break
                    self.sorted_index[b] = prev
                    b -= 1
                self.sorted_index[b] = key
            for a in range(lo, hi):
                self._sorted_x[a] = x[self.sorted_index[a]]
        # 3. neighbour lists, visiting particles in cell order
        self._overflow[None] = 0
        h2 = self.h * self.h
        for ki in range(count):
            i = self.sorted_index[ki]
            xi = self._sorted_x[ki]
            c = self._cell_of(xi)
            z0 = ti.max(c[2] - 1, 0)
            z1 = ti.min(c[2] + 1, self.res[2] - 1)
            found = 0
            for cx in range(ti.max(c[0] - 1, 0), ti.min(c[0] + 2, self.res[0])):
                for cy in range(ti.max(c[1] - 1, 0), ti.min(c[1] + 2, self.res[1])):
                    for k in range(self.cell_start[self._linear(cx, cy, z0)],
                                   self.cell_start[self._linear(cx, cy, z1) + 1]):
                        j = self.sorted_index[k]
                        d = xi - self._sorted_x[k]
                        # branchless append: store j in the next free slot, keep it if it passes
                        # (the distance test is unpredictable; a branch here costs about 1.5x)
                        self.neighbors[i, ti.min(found, self.max_neighbors)] = j
                        found += ti.cast((j != i) & (d.dot(d) < h2), ti.i32)
            self.num_neighbors[i] = ti.min(found, self.max_neighbors)
            if found > self.max_neighbors:
                ti.atomic_max(self._overflow[None], found)
