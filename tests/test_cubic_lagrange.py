"""The 32-node cubic serendipity element (geometry/cubic_lagrange.py, Discregrid's, SPlisHSPlasH's map
interpolation) and density maps with boundary.map_interpolation: cubic_lagrange (boundary/body_maps.py).

Expected values are analytic (polynomials) or the exact integral of Eq. 8 (reference.ground_truth); the
sphere's tolerance is derived: interpolating the exact profile's node values errs by E (measured here
with the element's numpy twin, itself checked against the polynomials), and the quadrature's node
errors e add at most Lambda e (Lambda = max sum |N_k|, the element's Lebesgue constant; for the
gradient max sum |grad N_k|).

Wrong models these tests were run against (a copy of the tree, patched), and what failed:
- the corner weight's constant 19 -> 18 in the numpy twin: the serendipity-space test (the cubic not
  reproduced); the edge nodes of NODES at +-1/2 instead of +-1/3: the same;
- the same constant in the Taichi weight: the map's cubic test (values) and the sphere test (the map is
  not the element of its node values);
- the edge nodes built at 1/4 and 3/4 of the edge (body_maps._position): the cubic test, and the sphere
  test's node check (the nodes' values are Eq. 8 elsewhere: 5.9 off);
- the gradient scaled by 1/dx instead of 2/dx: the cubic test's gradient and the sphere test's gradient;
- the edge nodes' t swapped in the interpolation's rows: the cubic test and the sphere test;
- map_interpolation missing from config/schema.py's METHOD_KEYS: the config test.
"""
import itertools

import numpy as np
import pytest
import taichi as ti

from taichi_tube import config, runtime
from taichi_tube.boundary.body_maps import BodyMapBoundary
from taichi_tube.boundary.density_maps import DensityMapsBoundary
from taichi_tube.geometry import cubic_lagrange as cl
from taichi_tube.reference import ground_truth as gt
from taichi_tube.solids.solid_set import SolidSet
from taichi_tube.sph.particles import FluidParticles

R = 0.0125
H = 4 * R
N = 400
NODES = 16                      # quadrature nodes per axis (small: build time; the map has ~7 nodes per cell)
WALL_OFFSET = 0.8
DELTA = WALL_OFFSET * H / 5.0
BALL_RADIUS = 0.25              # h/R = 0.2
# a box whose three axes hold different numbers of cells (8, 5, 7 corners), so a swapped axis shows
BOX_LO, BOX_HI, SPACING = np.array([-0.3, -0.2, -0.25]), np.array([0.35, 0.15, 0.3]), 0.1

# the serendipity space: every monomial x^i y^j z^k whose superlinear degree (the sum of the exponents
# above 1) is <= 3; 32 of them, matching the 32 nodes
MONOMIALS = [e for e in itertools.product(range(4), repeat=3) if sum(k for k in e if k > 1) <= 3]


def _polynomial(coefficients, exponents, x):
    """sum_c c x^e and its gradient, x (..., 3)."""
    x = np.asarray(x, dtype=np.float64)
    value = np.zeros(x.shape[:-1])
    grad = np.zeros(x.shape)
    for c, e in zip(coefficients, exponents):
        terms = [x[..., d] ** e[d] for d in range(3)]
        value += c * terms[0] * terms[1] * terms[2]
        for d in range(3):
            if e[d]:
                others = np.prod([terms[k] for k in range(3) if k != d], axis=0)
                grad[..., d] += c * e[d] * x[..., d] ** (e[d] - 1) * others
    return value, grad


def _solid(**kwargs):
    scene = config.Scene.model_validate({"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": [9.0, 9.0, 9.0]}]},
                                         "solids": [kwargs]})
    return scene.solids[0]


def test_element_reproduces_the_serendipity_space_and_no_more():
    assert len(MONOMIALS) == cl.NUM_NODES == len(cl.NODES)
    rng = np.random.default_rng(3)
    xi = rng.uniform(-1.0, 1.0, (200, 3))
    N, dN = cl.shape_functions(xi)
    coefficients = rng.normal(size=len(MONOMIALS))
    nodes, _ = _polynomial(coefficients, MONOMIALS, cl.NODES)
    exact, exact_grad = _polynomial(coefficients, MONOMIALS, xi)
    np.testing.assert_allclose(N @ nodes, exact, atol=1e-12)
    np.testing.assert_allclose(np.einsum("pkd,k->pd", dN, nodes), exact_grad, atol=1e-11)
    np.testing.assert_allclose(cl.shape_functions(cl.NODES)[0], np.eye(cl.NUM_NODES), atol=1e-14)   # 1 at its node
    # x^2 y^2 (superlinear degree 4) is outside: it is not reproduced
    square, _ = _polynomial([1.0], [(2, 2, 0)], cl.NODES)
    assert np.abs(N @ square - _polynomial([1.0], [(2, 2, 0)], xi)[0]).max() > 0.05


@ti.data_oriented
class PolynomialMap(BodyMapBoundary):
    """A body-frame map whose node values are a polynomial (every node in the band), probed directly."""

    name = "polynomial_test"

    def __init__(self, particles, solids, coefficients, exponents):
        super().__init__(particles, solids, H)
        self.terms = tuple((float(c), tuple(int(k) for k in e)) for c, e in zip(coefficients, exponents))
        self._init_maps(SPACING, delta=10.0, reach=10.0, interpolation="cubic_lagrange", boxes=[(BOX_LO, BOX_HI)])

    @ti.func
    def _node_value(self, o, x_b):
        value = 0.0 * x_b[0]
        for t in ti.static(self.terms):
            value += t[0] * x_b[0] ** t[1][0] * x_b[1] ** t[1][1] * x_b[2] ** t[1][2]
        return value, 0.0 * x_b

    @ti.kernel
    def probe(self, x: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(x.shape[0]):
            value, grad = self._interpolate(0, ti.Vector([x[i, 0], x[i, 1], x[i, 2]]))
            out[i, 0] = value
            for d in ti.static(range(3)):
                out[i, 1 + d] = grad[d]


def test_map_reproduces_a_cubic_through_its_node_layout(rng):
    """Node positions (corners, edge nodes at 1/3 and 2/3), their rows and the element's weights and
    gradient in Taichi: a random serendipity polynomial comes back exactly anywhere in the map."""
    particles = FluidParticles(4, R)
    solids = SolidSet([_solid(name="ball", shape="sphere", center=[0.0, 0.0, 0.0], radius=0.1)], H)
    coefficients = rng.normal(size=len(MONOMIALS))
    grid = PolynomialMap(particles, solids, coefficients, MONOMIALS)
    assert grid.shapes == [(8, 5, 7)] and grid.band_nodes.to_numpy()[0] == grid.node_begin[1]
    upper = BOX_LO + SPACING * (np.array(grid.shapes[0]) - 1)
    x = BOX_LO + rng.uniform(0.0, 1.0, (500, 3)) * (upper - BOX_LO)
    x[:8] = BOX_LO + SPACING * np.array([[1, 2, 3], [7 - 1e-9, 4 - 1e-9, 6 - 1e-9], [0, 0, 0], [3.5, 1, 2], [2, 1.5, 4], [1, 3, 2.5],
                                         [6.9999, 3.5, 5.25], [1 / 3, 2 / 3, 1]])   # nodes, edges, the far face
    out = np.zeros((len(x), 4))
    grid.probe(x, out)
    exact, exact_grad = _polynomial(coefficients, MONOMIALS, x)
    scale = np.abs(exact).max()
    np.testing.assert_allclose(out[:, 0], exact, atol=1e-11 * scale)
    np.testing.assert_allclose(out[:, 1:], exact_grad, atol=1e-10 * np.abs(exact_grad).max())


def _sphere_truth(d):
    """Eq. 8 for the ball shrunk by delta, at distance d from its real surface."""
    return gt.rho_b_sphere(d + DELTA, BALL_RADIUS - DELTA, H)


def _slope(f, d, eps=1e-6):
    return (f(d + eps) - f(d - eps)) / (2.0 * eps)


def _ball(x):
    norm = np.linalg.norm(x, axis=-1)
    return norm - BALL_RADIUS, x / norm[..., None]


def _layout(shape):
    """Rows of a cubic_lagrange grid as boundary/body_maps.py documents them, re-derived: the corners
    (i, j, k) at (i s_y + j) s_z + k, then per axis a the edge nodes, 2 per edge from corner I (I_a < s_a - 1),
    at 2 ((I_x e_y + I_y) e_z + I_z) + t in the axis's block, e = s with e_a = s_a - 1, t = 0 / 1 at 1/3 / 2/3.
    Returns (node positions in cells (rows, 3), row_of(base (P, 3) ints) -> (P, 32) rows of each cell's nodes
    in the order of cubic_lagrange.NODES)."""
    shape = np.asarray(shape)
    grid = lambda s: np.stack(np.meshgrid(*[np.arange(k) for k in s], indexing="ij"), -1).reshape(-1, 3)
    positions, begin = [grid(shape).astype(float)], [0, int(np.prod(shape))]
    for a in range(3):
        edges = shape.copy()
        edges[a] -= 1
        for_edge = np.repeat(grid(edges).astype(float), 2, axis=0)
        for_edge[:, a] += np.tile([1.0 / 3.0, 2.0 / 3.0], len(for_edge) // 2)
        positions.append(for_edge)
        begin.append(begin[-1] + len(for_edge))

    def row_of(base):
        rows = np.empty((len(base), cl.NUM_NODES), dtype=np.int64)
        for k, (corner, a, t) in enumerate(zip(cl.CORNER, cl.EDGE_AXIS, cl.EDGE_T)):
            I = base + np.array(corner)
            if a < 0:
                rows[:, k] = (I[:, 0] * shape[1] + I[:, 1]) * shape[2] + I[:, 2]
            else:
                e = shape.copy()
                e[a] -= 1
                rows[:, k] = begin[1 + a] + 2 * ((I[:, 0] * e[1] + I[:, 1]) * e[2] + I[:, 2]) + t
        return rows
    return np.concatenate(positions), row_of


def test_sphere_cubic_lagrange_map_matches_eq8():
    rng = np.random.default_rng(11)          # its own: the session's generator's state depends on test order
    particles = FluidParticles(N, R)
    solids = SolidSet([_solid(name="ball", shape="sphere", center=[0.0, 0.0, 0.0], radius=BALL_RADIUS)], H)
    boundary = DensityMapsBoundary(particles, solids, H, quadrature_nodes=NODES, wall_offset=WALL_OFFSET,
                                   interpolation="cubic_lagrange")
    dx = boundary.spacing
    lower = boundary.map_lower.to_numpy()[0]
    cells, row_of = _layout(boundary.shapes[0])
    nodes = lower + dx * cells
    values = boundary.node_rho.to_numpy()[:len(nodes)]
    assert len(nodes) == boundary.node_begin[1]
    # every band node (corners and edge nodes, where the layout puts them) holds Eq. 8 to the n = 16
    # quadrature's accuracy (as tests/test_density_maps.py)
    d_nodes, _ = _ball(nodes)
    band = (d_nodes > -boundary.band_inside) & (d_nodes < boundary.reach)
    node_error = np.abs(values[band] - _sphere_truth(d_nodes[band])).max()
    assert node_error < 0.016                             # measured 0.0144 (at the corners alone 0.0094)

    directions = rng.normal(size=(N, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    d = rng.uniform(-0.15, 1.1, N) * H
    x = (BALL_RADIUS + d)[:, None] * directions
    particles.from_numpy(x)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    # per particle: the element (numpy twin) of its cell's 32 node values, exactly
    q = (x - lower) / dx
    base = np.floor(q).astype(np.int64)
    N_, dN = cl.shape_functions(2.0 * (q - base) - 1.0)
    own = values[row_of(base)]
    np.testing.assert_allclose(out["rho_b"], np.einsum("pk,pk->p", N_, own), atol=1e-12)
    np.testing.assert_allclose(out["grad_rho_b"], np.einsum("pkd,pk->pd", dN, own) * 2.0 / dx, atol=1e-9)
    # against Eq. 8: the element of the exact node values errs by E; the node errors add at most
    # Lambda e (Lambda = max sum |N_k| = 5.75, at the cell's centre)
    truth_nodes = _sphere_truth(_ball(nodes[row_of(base)].reshape(-1, 3))[0]).reshape(own.shape)
    exact, slope = _sphere_truth(d), _slope(_sphere_truth, d)
    interp = np.abs(np.einsum("pk,pk->p", N_, truth_nodes) - exact).max()
    weights, _ = cl.shape_functions(rng.uniform(-1.0, 1.0, (20000, 3)))
    lebesgue = np.abs(weights).sum(axis=1).max()
    tol_value = interp + lebesgue * node_error            # 0.097 (E 0.0139, e 0.0144); measured 0.0138
    assert np.abs(out["rho_b"] - exact).max() < tol_value
    assert tol_value < 0.1 * exact.max()                  # a wrong model (30 % off) fails
    grad_error = np.linalg.norm(out["grad_rho_b"] - slope[:, None] * directions, axis=1)
    # not derived: E_g + Lambda_g e (~20) would test nothing; the gradient is the element's own
    # derivative of the node values, checked exactly above
    assert grad_error.max() < 0.05 * np.abs(slope).max()  # measured 2.5 of 72.8 (3.4 %)


def test_map_interpolation_is_a_density_maps_key():
    base = {"name": "t", "simulation": {"particle_radius": R, "end_time": 1.0},
            "fluid": {"particles": [{"position": [0.0, 0.0, 0.0]}]}}
    scene = config.Scene.model_validate(dict(base, boundary={"method": "density_maps",
                                                             "map_interpolation": "cubic_lagrange"}))
    assert scene.boundary.map_interpolation == "cubic_lagrange"
    with pytest.raises(Exception, match="map_interpolation"):
        config.Scene.model_validate(dict(base, boundary={"method": "tube_maps", "map_interpolation": "cubic_lagrange"}))
    with pytest.raises(Exception, match="map_interpolation"):
        config.Scene.model_validate(dict(base, boundary={"method": "density_maps", "map_interpolation": "trilinear"}))
