"""A settled column where two solids meet (issue 11, class 3): water in a cylinder container standing on
a floor plane, two separate solids whose junction (a 90-degree circular edge) no tank table knows.

One scene (r = 2 cm, h = 8 cm, f64, ~260 particles), 300 damped settling steps and 0.1 s after them.
At the particles within the boundary's reach of both solids, below the surface layer:
  * the model's rho_B equals Monte Carlo of Eq. 8 with the exact SDF of the union (the fluid is the
    cylinder's inside above the floor: outside it Phi = -|(max(rho - R, 0), max(-y, 0))| in the
    meridian plane) within 4 standard errors plus MODEL_BOUND;
  * the density with Eq. 8 as the boundary term, rho/rho0 - (rho_B - Eq. 8), is 1 within 2 % (the
    issue's bound).
Without the junction correction (tools/mutations.py "no junction correction") the model over-counts
by +0.02..0.03 there (measured), beyond the first bound.
"""
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.reference.ground_truth import rho_b_monte_carlo
from taichi_tube.sim import Simulation

RADIUS = 0.16                     # the container (m), axis y through the origin; the floor is y = 0
MC_SAMPLES = 200_000              # per particle: standard error ~0.002
MODEL_BOUND = 0.005               # rho_B - Eq. 8 beyond Monte Carlo noise (the planar junction model)
DENSITY_BOUND = 0.02              # issue 11: the max density error at junctions after settling
PICK = 8                          # junction particles checked against Eq. 8 (the deepest into the junction)

SCENE = f"""
simulation:
  particle_radius: 0.02
  end_time: 0.1
  time_step: {{initial: 0.002, max: 0.004}}
  precision: f64
  relax_steps: 300
fluid:
  blocks:
    - {{min: [-{RADIUS}, 0.0, -{RADIUS}], max: [{RADIUS}, 0.24, {RADIUS}]}}
solids:
  - {{name: wall, shape: cylinder, center: [0.0, 0.0, 0.0], axis: [0, 1, 0], radius: {RADIUS}, container: true}}
  - {{name: floor, shape: plane, point: [0.0, 0.0, 0.0], normal: [0, 1, 0]}}
"""


def _union_phi(delta):
    """Exact SDF of the union of the two solids, each shrunk by the model's wall offset delta."""
    def phi(x):
        radial = RADIUS + delta - np.hypot(x[:, 0], x[:, 2])          # > 0 inside the container
        height = x[:, 1] + delta                                        # > 0 above the floor
        outside = np.hypot(np.minimum(radial, 0.0), np.minimum(height, 0.0))
        return np.where((radial > 0) & (height > 0), np.minimum(radial, height), -outside)
    return phi


@pytest.fixture(scope="module")
def settled(tmp_path_factory):
    path = tmp_path_factory.mktemp("junction") / "scene.yaml"
    path.write_text(SCENE)
    scene = load_scene(path)
    sim = Simulation(scene)
    while sim.time < scene.simulation.end_time - 1e-9:
        sim.step()
    n = sim.particles.num_active
    out = sim.particles.to_numpy(["rho", "rho_b"])
    out["x"] = sim.parts.boundary.evaluated_at.to_numpy()[:n]
    return scene, sim.parts.boundary, out


def test_settled_junction_of_two_solids_matches_eq8(settled):
    scene, boundary, out = settled
    h, x = scene.support_radius, out["x"]
    wall, floor = RADIUS - np.hypot(x[:, 0], x[:, 2]), x[:, 1]
    junction = (wall < boundary.reach) & (floor < boundary.reach) & (x[:, 1] < x[:, 1].max() - h)
    assert junction.sum() >= PICK
    pick = np.flatnonzero(junction)[np.argsort(np.maximum(wall, floor)[junction])[:PICK]]
    rng = np.random.default_rng(7)
    phi = _union_phi(boundary.delta)
    for i in pick:
        truth, stderr = rho_b_monte_carlo(phi, x[i], h, MC_SAMPLES, rng, factor=scene.boundary.factor)
        error = out["rho_b"][i] - truth
        assert abs(error) <= 4.0 * stderr + MODEL_BOUND, (x[i] / h, out["rho_b"][i], truth, stderr)
        density = out["rho"][i] / scene.fluid.density0 - error
        assert abs(density - 1.0) <= DENSITY_BOUND, (x[i] / h, density)
