"""The 32-node cubic serendipity ("cubic Lagrange") hexahedron of Discregrid, which SPlisHSPlasH's maps
are interpolated with: values alone at the cell's 8 corners and at 2 nodes on each of its 12 edges (at
1/3 and 2/3), the gradient being the element's own derivative. Used by the body-frame node grids
(boundary/body_maps.py, ``boundary.map_interpolation: cubic_lagrange``) beside the Hermite scheme of
geometry/hermite.py.

On the reference cell [-1, 1]^3 (Discregrid's shape_function; Ciarlet, The Finite Element Method for
Elliptic Problems, the 32-node serendipity element), a corner p (p_i = +-1) weighs
    N_p = (1/64) (1 + p_x x)(1 + p_y y)(1 + p_z z) (9 (x^2 + y^2 + z^2) - 19),
an edge node along axis a at x_a = p_a = +-1/3, the other two coordinates p_b, p_c = +-1,
    N_p = (9/64) (1 - x_a^2)(1 + 9 p_a x_a)(1 + p_b x_b)(1 + p_c x_c).
N_p is 1 at node p and 0 at the other 31, and the 32 weights span the serendipity space: every
polynomial of total degree <= 3 plus x y z and the x_a^2 x_b x_c, x_a^3 x_b x_c terms, so a cubic is
reproduced exactly (values and gradient). Unlike a tensor (tricubic) Lagrange element it has no
interior or face nodes, and x^2 y^2 is not reproduced.

:data:`NODES` fixes the order of the 32 nodes (corners, then edge nodes along x, y, z); the Taichi
:func:`weight` and the numpy twin :func:`shape_functions` follow it.
"""
import itertools

import numpy as np
import taichi as ti


def _nodes():
    """(32, 3) reference coordinates, and per node its edge axis (-1: a corner)."""
    corners = [(c, -1) for c in itertools.product((-1.0, 1.0), repeat=3)]
    edges = []
    for axis in range(3):
        for t in (-1.0 / 3.0, 1.0 / 3.0):
            for b, c in itertools.product((-1.0, 1.0), repeat=2):
                p = [b, c]
                p.insert(axis, t)
                edges.append((tuple(p), axis))
    both = corners + edges
    return np.array([p for p, _ in both]), tuple(a for _, a in both)


NODES, EDGE_AXIS = _nodes()
NUM_NODES = 32
# on a grid of cells: node k lies at corner CORNER[k] (0/1 per axis) of its cell, or on the edge from
# that corner along EDGE_AXIS[k] (CORNER 0 on that axis), the edge's node EDGE_T[k] (0: at 1/3, 1: 2/3)
CORNER = tuple(tuple(0 if d == a else int(v > 0) for d, v in enumerate(p)) for p, a in zip(NODES, EDGE_AXIS))
EDGE_T = tuple(int(p[a] > 0) if a >= 0 else 0 for p, a in zip(NODES, EDGE_AXIS))
_NODE_TUPLES = tuple(tuple(float(v) for v in p) for p in NODES)     # compile-time constants for weight


@ti.func
def weight(xi, node: ti.template()):
    """(N, dN/dxi) of node ``node`` (an index into NODES, compile time) at reference coordinates xi."""
    p = ti.static(_NODE_TUPLES[node])
    a = ti.static(EDGE_AXIS[node])
    w = 0.0 * xi[0]
    dw = 0.0 * xi
    if ti.static(a < 0):
        lin = ti.Vector([1.0 + p[0] * xi[0], 1.0 + p[1] * xi[1], 1.0 + p[2] * xi[2]])
        q = 9.0 * xi.norm_sqr() - 19.0
        w = lin[0] * lin[1] * lin[2] * q / 64.0
        for d in ti.static(range(3)):
            others = lin[(d + 1) % 3] * lin[(d + 2) % 3]
            dw[d] = others * (p[d] * q + 18.0 * xi[d] * lin[d]) / 64.0
    else:
        b, c = ti.static((a + 1) % 3, (a + 2) % 3)
        u = xi[a]
        e = (1.0 - u * u) * (1.0 + 9.0 * p[a] * u)
        de = -2.0 * u * (1.0 + 9.0 * p[a] * u) + 9.0 * p[a] * (1.0 - u * u)
        lb, lc = 1.0 + p[b] * xi[b], 1.0 + p[c] * xi[c]
        w = 9.0 / 64.0 * e * lb * lc
        dw[a] = 9.0 / 64.0 * de * lb * lc
        dw[b] = 9.0 / 64.0 * e * p[b] * lc
        dw[c] = 9.0 / 64.0 * e * lb * p[c]
    return w, dw


def shape_functions(xi):
    """numpy twin of :func:`weight` for all 32 nodes: xi (..., 3) -> N (..., 32), dN/dxi (..., 32, 3)."""
    xi = np.asarray(xi, dtype=np.float64)[..., None, :]               # (..., 1, 3) against NODES (32, 3)
    p = NODES
    lin = 1.0 + p * xi                                                # (..., 32, 3)
    q = 9.0 * np.sum(xi * xi, axis=-1) - 19.0                         # (..., 1)
    corner = np.prod(lin, axis=-1) * q / 64.0
    d_corner = np.stack([np.prod(np.delete(lin, d, axis=-1), axis=-1) * (p[:, d] * q + 18.0 * xi[..., d] * lin[..., d])
                         for d in range(3)], axis=-1) / 64.0
    N = np.empty(np.broadcast_shapes(xi.shape[:-2] + (32,)))
    dN = np.empty(N.shape + (3,))
    is_corner = np.array([a < 0 for a in EDGE_AXIS])
    N[..., is_corner] = corner[..., is_corner]
    dN[..., is_corner, :] = d_corner[..., is_corner, :]
    for a in range(3):
        k = np.array([e == a for e in EDGE_AXIS])
        b, c = (a + 1) % 3, (a + 2) % 3
        u, s = xi[..., 0, a][..., None], 9.0 * p[k, a]
        e = (1.0 - u * u) * (1.0 + s * u)
        de = -2.0 * u * (1.0 + s * u) + s * (1.0 - u * u)
        lb, lc = lin[..., k, b], lin[..., k, c]
        N[..., k] = 9.0 / 64.0 * e * lb * lc
        dN[..., k, a] = 9.0 / 64.0 * de * lb * lc
        dN[..., k, b] = 9.0 / 64.0 * e * p[k, b] * lc
        dN[..., k, c] = 9.0 / 64.0 * e * lb * p[k, c]
    return N, dN
