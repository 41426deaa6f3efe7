"""NeighborGrid and FluidParticles against O(N^2) numpy brute force.

The random sets include particles in cell 0, on and just inside the domain's max faces,
outside the domain (near and far, so some are binned into edge cells while their true
neighbours are inside) and coincident pairs.
"""
import numpy as np
import pytest
import taichi as ti

from taichi_tube.sph.kernel import cubic_grad_w, cubic_grad_w_np, cubic_w, cubic_w_np
from taichi_tube.sph.neighbors import NeighborGrid
from taichi_tube.sph.particles import FluidParticles

H = 0.1
DMIN = np.array([0.0, 0.0, 0.0])
DMAX = np.array([1.0, 0.65, 0.8])  # 10 x 6.5 x 8 cells: one exact multiple of h, one not
N_MAX = 3000
MAX_NB = 128


def make_points(seed: int, n_uniform: int = 2000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    uniform = rng.uniform(DMIN, DMAX, size=(n_uniform, 3))
    cell0 = rng.uniform(0.0, H, size=(100, 3))
    # on the max faces (one coordinate exactly domain_max), the max corner, and just inside
    on_max = rng.uniform(DMIN, DMAX, size=(90, 3))
    on_max[np.arange(90), np.arange(90) % 3] = DMAX[np.arange(90) % 3]
    corners = np.array([DMAX, DMIN, np.nextafter(DMAX, -np.inf)])
    # outside: a shell up to 0.3 beyond every face (many within h of inside particles) + far away
    shell = rng.uniform(DMIN - 0.3, DMAX + 0.3, size=(600, 3))
    shell = shell[((shell < DMIN) | (shell > DMAX)).any(axis=1)][:200]
    far = np.array([[5.0, 0.3, 0.4], [-3.0, -2.0, 9.0], [5.0, 0.3, 0.4 + 0.5 * H]])
    dup = uniform[:5].copy()  # coincident with particles 0..4: distance 0 < h, still neighbours
    return np.concatenate([uniform, cell0, on_max, corners, shell, far, dup])


def brute_codes(x: np.ndarray, h: float = H) -> np.ndarray:
    """Sorted codes i * N + j of all ordered pairs i != j with |xi - xj| < h."""
    n = len(x)
    codes = []
    for start in range(0, n, 500):
        d2 = ((x[start:start + 500, None, :] - x[None, :, :]) ** 2).sum(axis=-1)
        i, j = np.nonzero(d2 < h * h)
        i += start
        keep = i != j
        codes.append(i[keep] * n + j[keep])
    return np.sort(np.concatenate(codes))


def grid_codes(grid: NeighborGrid, n: int) -> np.ndarray:
    """Sorted codes i * n + j of the grid's lists; asserts a list holds no index twice."""
    counts = grid.num_neighbors.to_numpy()[:n]
    nbrs = grid.neighbors.to_numpy()[:n, :grid.max_neighbors]
    mask = np.arange(grid.max_neighbors)[None, :] < counts[:, None]
    codes = np.repeat(np.arange(n), counts) * n + nbrs[mask]
    assert np.unique(codes).size == codes.size, "a neighbour list holds an index twice"
    return np.sort(codes)


def cell_coords_np(x: np.ndarray, shift: float = 0.0) -> np.ndarray:
    """Cell coordinates of x (clamped to the grid), q shifted by `shift` cells before the floor."""
    res = np.ceil((DMAX - DMIN) / H).astype(int)
    return np.clip(np.floor((x - DMIN) / H + shift), 0, res - 1).astype(int)


def assert_cell_sorted(grid: NeighborGrid, x: np.ndarray) -> None:
    """sort_order() lists the particles cell-major (as cell_start says), by index inside a cell,
    and each particle's cell contains it (to 1e-9 cells: rounding may put a particle lying
    on a cell face on either side)."""
    n = len(x)
    perm = grid.sort_order().to_numpy()[:n]
    assert np.array_equal(np.sort(perm), np.arange(n))
    start = grid.cell_start.to_numpy()
    assert start[0] == 0 and start[-1] == n and (np.diff(start) >= 0).all()
    cell = np.searchsorted(start, np.arange(n), side="right") - 1   # cell of sorted slot k
    key = cell.astype(np.int64) * n + perm
    assert (np.diff(key) > 0).all()
    res = grid.res
    coords = np.stack([cell // (res[1] * res[2]), (cell // res[2]) % res[1], cell % res[2]], axis=1)
    lo, hi = cell_coords_np(x[perm], -1e-9), cell_coords_np(x[perm], 1e-9)
    assert ((lo <= coords) & (coords <= hi)).all()


@ti.kernel
def advect(x: ti.template(), v: ti.template(), n: ti.template(), dt: float):
    for i in range(n[None]):
        x[i] += dt * v[i]


@ti.data_oriented
class SumProbe:
    """Density and a gradient sum via for_all_neighbors: a task writing a scalar, one a vector."""

    def __init__(self, particles: FluidParticles, grid: NeighborGrid):
        self.p = particles
        self.grid = grid
        self.grad = ti.Vector.field(3, ti.f64, shape=particles.n_max)

    @ti.func
    def _density_task(self, i, j, rho: ti.template()):
        rho += self.p.mass * cubic_w((self.p.x[i] - self.p.x[j]).norm(), self.grid.h)

    @ti.func
    def _grad_task(self, i, j, g: ti.template()):
        g += self.p.mass * cubic_grad_w(self.p.x[i] - self.p.x[j], self.grid.h)

    @ti.kernel
    def run(self):
        for i in range(self.p.n[None]):
            rho = self.p.mass * cubic_w(0.0, self.grid.h)
            self.grid.for_all_neighbors(i, self._density_task, rho)
            self.p.rho[i] = rho
            g = ti.Vector([0.0, 0.0, 0.0])
            self.grid.for_all_neighbors(i, self._grad_task, g)
            self.grad[i] = g


@pytest.fixture(scope="module")
def particles():
    p = FluidParticles(N_MAX, particle_radius=H / 4)
    p.tag = ti.field(ti.i32, shape=N_MAX)                   # original particle ids
    p.frame = ti.Matrix.field(2, 2, ti.f64, shape=N_MAX)    # a matrix-valued extra field
    p.register(p.tag, "tag")
    p.register(p.frame, "frame")
    return p


@pytest.fixture(scope="module")
def grid():
    return NeighborGrid(DMIN, DMAX, H, N_MAX, max_neighbors=MAX_NB)


def load(particles: FluidParticles, x: np.ndarray, v=None) -> None:
    particles.from_numpy(x, v)
    tag = np.zeros(N_MAX, dtype=np.int32)
    tag[:len(x)] = np.arange(len(x))
    particles.tag.from_numpy(tag)


def test_test_set_covers_the_edge_cases():
    x = make_points(0)
    codes = brute_codes(x)
    has_nbr = np.bincount(codes // len(x), minlength=len(x)) > 0
    outside = ((x < DMIN) | (x > DMAX)).any(axis=1)
    inside_nbr = np.zeros(len(x), bool)
    i, j = np.divmod(codes, len(x))
    inside_nbr[i[~outside[j]]] = True
    assert (outside & inside_nbr).sum() > 20          # outside particles with neighbours inside
    in_cell0 = ((x >= DMIN) & (x < DMIN + H)).all(axis=1)
    assert in_cell0.sum() >= 100 and has_nbr[in_cell0].all()  # cell 0 populated and connected
    assert (x == DMAX).any(axis=1).sum() >= 90        # particles on the max faces
    assert (cell_coords_np(x) == 0).all(axis=1).sum() > 100


@pytest.mark.parametrize("seed", [0, 1])
def test_lists_match_brute_force(particles, grid, seed):
    x = make_points(seed)
    load(particles, x)
    grid.build(particles.x, particles.n)
    assert np.array_equal(grid_codes(grid, len(x)), brute_codes(x))
    assert_cell_sorted(grid, x)
    first = grid.neighbors.to_numpy()
    grid.build(particles.x, particles.n)  # lists are reproducible, order included
    assert np.array_equal(grid.neighbors.to_numpy(), first)


def test_build_with_python_int_count(particles, grid):
    x = make_points(2)
    load(particles, x)
    grid.build(particles.x, 700)  # only the first 700 particles take part
    assert np.array_equal(grid_codes(grid, 700), brute_codes(x[:700]))


def test_periodic_reorder_keeps_neighbour_sets(particles, grid):
    rng = np.random.default_rng(3)
    x0 = make_points(3)
    n = len(x0)
    v = rng.normal(scale=0.5, size=x0.shape)
    load(particles, x0, v)
    frame = np.zeros((N_MAX, 2, 2))
    frame[:n] = rng.normal(size=(n, 2, 2))
    particles.frame.from_numpy(frame)
    particles.rho.from_numpy(np.arange(N_MAX, dtype=np.float64))
    ref = {name: a.copy() for name, a in particles.to_numpy(("x", "v", "rho", "frame")).items()}
    for step in range(3):
        advect(particles.x, particles.v, particles.n, 0.02)
        grid.build(particles.x, particles.n)
        xs = ref["x"] + 0.02 * (step + 1) * ref["v"]
        assert_cell_sorted(grid, particles.to_numpy("x")["x"])
        particles.reorder(grid.sort_order())
        grid.build(particles.x, particles.n)
        out = particles.to_numpy(("x", "v", "rho", "frame", "tag"))
        tag = out["tag"]
        # every per-particle field, registered extras included, followed its particle
        np.testing.assert_allclose(out["x"], xs[tag], rtol=0, atol=1e-12)
        for name in ("v", "rho", "frame"):
            assert np.array_equal(out[name], ref[name][tag]), name
        # particles now in cell order, and the same neighbour sets up to relabelling
        assert_cell_sorted(grid, out["x"])
        assert np.array_equal(grid.sort_order().to_numpy()[:n], np.arange(n))
        counts = grid.num_neighbors.to_numpy()[:n]
        nbrs = grid.neighbors.to_numpy()[:n, :MAX_NB]
        mask = np.arange(MAX_NB)[None, :] < counts[:, None]
        relabelled = np.sort(np.repeat(tag, counts) * n + tag[nbrs[mask]])
        assert np.array_equal(relabelled, brute_codes(xs))


def test_for_all_neighbors_density_and_gradient(particles, grid):
    probe = SumProbe(particles, grid)
    x = make_points(4)
    load(particles, x)
    grid.build(particles.x, particles.n)
    probe.run()
    i, j = np.divmod(brute_codes(x), len(x))
    m = particles.mass
    rho_ref = m * cubic_w_np(0.0, H) + np.bincount(
        i, weights=m * cubic_w_np(np.linalg.norm(x[i] - x[j], axis=1), H), minlength=len(x))
    grad_pairs = m * cubic_grad_w_np(x[i] - x[j], H)
    grad_ref = np.stack([np.bincount(i, weights=grad_pairs[:, d], minlength=len(x))
                         for d in range(3)], axis=1)
    np.testing.assert_allclose(particles.to_numpy("rho")["rho"], rho_ref, rtol=1e-12)
    scale = np.abs(grad_ref).max()
    np.testing.assert_allclose(probe.grad.to_numpy()[:len(x)], grad_ref, rtol=0, atol=1e-12 * scale)
    assert np.abs(grad_ref).max() > 0.0


def test_overflow_names_max_neighbors_and_needed_count(particles):
    small = NeighborGrid(DMIN, DMAX, H, N_MAX, max_neighbors=4)
    rng = np.random.default_rng(5)
    lattice = np.stack(np.meshgrid(*[np.arange(0.05, b, 0.15) for b in DMAX], indexing="ij"), -1)
    lattice = lattice.reshape(-1, 3)  # spacing 0.15 > h: no neighbours among these

    def with_cluster(size):  # `size` particles within 0.02 of each other, > h from the lattice
        return np.concatenate([lattice, 0.5 + 0.075 + rng.uniform(-0.01, 0.01, size=(size, 3))])

    def most_neighbours(x):
        return np.bincount(brute_codes(x) // len(x), minlength=len(x)).max()

    full = with_cluster(5)  # exactly max_neighbors neighbours each: fits
    assert most_neighbours(full) == 4
    load(particles, full)
    small.build(particles.x, particles.n)
    assert np.array_equal(grid_codes(small, len(full)), brute_codes(full))
    for size in (6, 12):
        over = with_cluster(size)
        needed = most_neighbours(over)
        assert needed == size - 1
        load(particles, over)
        with pytest.raises(ValueError, match=rf"{needed} neighbours.*max_neighbors=4.*max_neighbors >= {needed}"):
            small.build(particles.x, particles.n)


def test_particles_io_and_mass(particles):
    # SPlisHSPlasH 2.19: V = (2r)^3, m = rho0 V
    assert particles.mass == pytest.approx(1000.0 * (2.0 * H / 4) ** 3, rel=1e-15)
    x = make_points(6)[:50]
    v = -x
    load(particles, x, v)
    particles.pressure.fill(3.0)
    out = particles.to_numpy()
    assert set(out) == {"x", "v", "rho", "pressure", "rho_b", "grad_rho_b"}
    assert particles.num_active == 50 and out["x"].shape == (50, 3)
    assert np.array_equal(out["x"], x) and np.array_equal(out["v"], v)
    assert (out["pressure"] == 3.0).all() and (out["rho_b"] == 0.0).all()
    load(particles, x)  # a fresh load zeroes the other fields
    assert (particles.to_numpy("pressure")["pressure"] == 0.0).all()


@pytest.mark.parametrize("call, match", [
    (lambda p, g: p.from_numpy(np.zeros((N_MAX + 1, 3))), "n_max"),
    (lambda p, g: p.from_numpy(np.zeros((4, 2))), r"shape \(N, 3\)"),
    (lambda p, g: p.from_numpy(np.full((4, 3), np.nan)), "finite"),
    (lambda p, g: p.register(ti.field(ti.f64, shape=7)), "n_max"),
    (lambda p, g: p.register(p.x), "already registered"),
    (lambda p, g: p.to_numpy(("x", "nope")), "nope"),
    (lambda p, g: g.build(p.x, N_MAX + 1), "n="),
    (lambda p, g: NeighborGrid(DMIN, DMIN, H, 10), "domain_min < domain_max"),
    (lambda p, g: NeighborGrid(DMIN, DMAX, 0.0, 10), "support_radius"),
    (lambda p, g: NeighborGrid(DMIN, DMAX, H, 10, max_neighbors=0), "max_neighbors"),
    (lambda p, g: NeighborGrid(DMIN, DMAX, 1e-4, 10), "shrink the domain"),
    (lambda p, g: NeighborGrid(DMIN, DMAX, H, 10).build(p.x, p.n), "n_max >= 3000"),
    (lambda p, g: FluidParticles(10, 0.0), "particle_radius"),
])
def test_bad_input_is_named(particles, grid, call, match):
    with pytest.raises(ValueError, match=match):
        call(particles, grid)
