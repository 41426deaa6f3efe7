"""A settled column where two solids meet (issue 11, class 3): water in a cylinder container standing on
a floor plane, two separate solids whose junction (a 90-degree circular edge) no tank table knows.

One scene (r = 2 cm, h = 8 cm, f64, ~260 particles), 300 damped settling steps and 0.1 s after them.
At the particles within the boundary's reach of both solids, below the surface layer:
  * the model's rho_B equals Monte Carlo of Eq. 8 with the exact SDF of the union (the fluid is the
    cylinder's inside above the floor: outside it Phi = -|(max(rho - R, 0), max(-y, 0))| in the
    meridian plane) within 4 standard errors plus MODEL_BOUND;
  * the density with Eq. 8 as the boundary term, rho/rho0 - (rho_B - Eq. 8), is 1 within 2 % (the
    issue's bound);
  * each solid's contact carries its own share: its closed-form value minus half of C, and its
    gradient minus dC/d(its distance) along its normal, the derivative of rho_B with respect to that
    solid's own displacement (virtual work: what the coupler turns into the solid's force).
Without the junction correction (tools/mutations.py "no junction correction") the model over-counts
by +0.02..0.03 there (measured), beyond the first bound.
"""
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.boundary import tube
from taichi_tube.boundary.junction_correction import opening_angle, pair_correction_np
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
    n, b = sim.particles.num_active, sim.parts.boundary
    out = sim.particles.to_numpy(["rho", "rho_b", "grad_rho_b"])
    out["x"] = b.evaluated_at.to_numpy()[:n]
    out.update(count=b.contact_count.to_numpy()[:n], solid=b.contact_solid.to_numpy()[:n],
               rho_share=b.contact_rho.to_numpy()[:n], grad_share=b.contact_grad.to_numpy()[:n])
    return scene, b, out


def _junction(scene, boundary, x):
    """(junction particle mask, distance to the wall, to the floor)."""
    wall, floor = RADIUS - np.hypot(x[:, 0], x[:, 2]), x[:, 1]
    junction = (wall < boundary.reach) & (floor < boundary.reach) & (x[:, 1] < x[:, 1].max() - scene.support_radius)
    return junction, wall, floor


def test_settled_junction_of_two_solids_matches_eq8(settled):
    scene, boundary, out = settled
    h, x = scene.support_radius, out["x"]
    junction, wall, floor = _junction(scene, boundary, x)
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


def test_each_solid_gets_its_share_of_the_junction(settled):
    scene, boundary, out = settled
    h, b = scene.support_radius, scene.boundary
    x = out["x"]
    junction, wall, floor = _junction(scene, boundary, x)
    idx = np.flatnonzero(junction)
    assert np.all(out["count"][idx] == 2) and np.all(np.sort(out["solid"][idx, :2], axis=1) == [0, 1])
    radial = np.stack([x[idx, 0], 0.0 * idx, x[idx, 2]], axis=1) / np.hypot(x[idx, 0], x[idx, 2])[:, None]
    normals = {0: -radial, 1: np.tile([0.0, 1.0, 0.0], (len(idx), 1))}          # into the fluid
    distance = {0: wall[idx], 1: floor[idx]}
    curvature = {0: -0.5 / RADIUS, 1: 0.0}                                       # H seen from the fluid
    c, dc_dwall, dc_dfloor = pair_correction_np(wall[idx] + boundary.delta, floor[idx] + boundary.delta,
                                                opening_angle(normals[0], normals[1]), h)
    dc = {0: dc_dwall, 1: dc_dfloor}
    for slot in range(2):
        solid = out["solid"][idx, slot]
        for o in (0, 1):
            rows = solid == o
            value, slope = tube.rho_b_and_derivative(distance[o][rows], curvature[o], 0.0, h, order=b.order,
                                                     factor=b.factor, curvature_threshold=b.curvature_threshold,
                                                     wall_offset=b.wall_offset)
            np.testing.assert_allclose(out["rho_share"][idx[rows], slot], value - 0.5 * c[rows], rtol=0, atol=1e-9)
            expected = (slope - dc[o][rows])[:, None] * normals[o][rows]
            np.testing.assert_allclose(out["grad_share"][idx[rows], slot], expected, rtol=0, atol=1e-6 / h)
    np.testing.assert_allclose(out["grad_share"][idx, :2].sum(axis=1), out["grad_rho_b"][idx], rtol=0, atol=1e-9)
