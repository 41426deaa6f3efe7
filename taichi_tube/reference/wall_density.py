"""The boundary model's rho_B at fluid particles against Monte Carlo of Eq. 8
(:func:`~taichi_tube.reference.ground_truth.rho_b_monte_carlo`), with particles grouped by how many
walls lie near them: a box tank's faces count one by one, so a particle near two faces is at an
edge and near three at a corner. Used by tools/hydrostatic.py and tests/test_boundary_physics.py.
"""
import numpy as np

from taichi_tube.geometry import shapes
from taichi_tube.boundary.tank_faces import box_tank_faces
from taichi_tube.reference.ground_truth import rho_b_monte_carlo

CLASSES = {0: "interior", 1: "one wall", 2: "edge (2 walls)", 3: "corner (3 walls)"}


def wall_entries(solid_shapes) -> list:
    """The walls a particle can be near: a box container's six faces, any other shape whole."""
    return [e for s in solid_shapes
            for e in (box_tank_faces(s) if isinstance(s, shapes.Box) and s.container else [s])]


def walls_near(x, entries, distance) -> np.ndarray:
    """Per point of x (N, 3): how many entries lie closer than ``distance``, at most 3 (a CLASSES key)."""
    if not entries:
        return np.zeros(len(x), dtype=int)
    phi = np.stack([e.phi(x) for e in entries])
    return np.minimum((phi < distance).sum(axis=0), 3)


def eq8_phi(solid_shapes, delta=0.0):
    """Signed distance of the union of the solids as Eq. 8 sees them, (N, 3) -> (N,).

    With ``boundary.wall_offset`` the model evaluates Eq. 8 for each solid shrunk by delta =
    w h / factor (boundary/tube.py: shrunk_surface; TubeMapsBoundary.delta): a box container's
    faces move out by delta, its edges staying sharp as Tube Maps' faces and junction correction
    have them; any other shape gets phi + delta (exact for planes, spheres and cylinders).

    The minimum over separate solids is the union's SDF in the fluid and inside one solid away from
    the others; where solids overlap behind a junction (its vertex region) it is minus the larger
    depth, not minus the distance to the fluid: at a 90-degree junction of two solids that lowers
    Eq. 8 by 2e-4 at 0.41 h from both walls (a settled particle) and 1.6e-3 at 0.3 h (measured)."""
    def shrunk(s):
        if isinstance(s, shapes.Box) and s.container:
            return shapes.Box(s.center, s.half_extents + delta, s.rotation, container=True).phi
        return lambda points: s.phi(points) + delta

    parts = [shrunk(s) for s in solid_shapes]
    return lambda points: np.min([f(points) for f in parts], axis=0)


def model_minus_eq8(x, rho_b, phi_fn, h, n_samples, rng, factor=5.0) -> tuple[np.ndarray, np.ndarray]:
    """rho_B of the model minus Monte Carlo of Eq. 8 (rho0 = 1) at each point of x (N, 3), and the
    Monte Carlo standard errors: (errors (N,), stderr (N,))."""
    truth, stderr = np.empty(len(x)), np.empty(len(x))
    for k, point in enumerate(x):
        truth[k], stderr[k] = rho_b_monte_carlo(phi_fn, point, h, n_samples, rng, factor=factor)
    return np.asarray(rho_b, dtype=np.float64) - truth, stderr
