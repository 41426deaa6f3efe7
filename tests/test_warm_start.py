"""The pressure solvers' warm start under adaptive stepping (sph/dfsph.py): the stored stiffness must
mean the same pressure after the step size changes, and a column settling onto its floor with an
adaptive step must not be thrown back up."""
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.sim import Simulation

G = 9.81
# A tall narrow column on the lattice (2r from the floor, looser than the fluid it becomes): it
# falls about 0.3 m into place and stops on the floor; adaptive dt with the default limits.
SETTLING = """
simulation:
  particle_radius: 0.02
  end_time: 0.6
  precision: f64
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.2, 1.0, 0.2]}
solids:
  - {name: tank, shape: box, center: [0.1, 1.0, 0.1], half_extents: [0.1, 1.0, 0.1], container: true}
"""
# SPlisHSPlasH 2.19.0 on the column settling scene of issue 11 (adaptive dt): its column's mean
# upward speed peaks at +0.31 m/s (ours +1.67 there before the warm start kept its meaning across dt).
SPLISHSPLASH_REBOUND = 0.31


def _scene(tmp_path, text, name):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return load_scene(path)


@pytest.fixture(scope="module")
def settling(tmp_path_factory):
    """The settling column run to its end time (one Simulation for the module: one compile), and the
    peak of its mean upward speed on the way."""
    sim = Simulation(_scene(tmp_path_factory.mktemp("settling"), SETTLING, "settling"))
    assert sim.scene.simulation.time_step.adaptive
    peak = -np.inf
    while sim.time < sim.scene.simulation.end_time:
        sim.step()
        peak = max(peak, float(sim.particles.to_numpy(["v"])["v"][:, 1].mean()))
    return sim, peak


def test_column_settling_with_adaptive_steps_is_not_thrown_back_up(settling):
    """Issue 11's rebound: the column's mean upward speed while it settles stays below what
    SPlisHSPlasH shows on issue 11's settling scene. Measured here (f64): +0.37 m/s with kappa dt^2
    stored (+0.42 in f32; the fall's faster particles shrink dt to 3.8 ms there), +0.38 with kappa
    stored but every particle warm-started, +0.25 without any warm start, +0.17 now (only particles
    predicted compressed keep theirs); SPlisHSPlasH 2.19 on this very scene, adaptive dt: +0.11 (tube
    maps), +0.05 (density maps). The rebound of this collapse is chaotic (f32 and f64 differ by 0.05-0.1)."""
    _, peak = settling
    assert peak < SPLISHSPLASH_REBOUND


def test_settled_column_stays_put_when_the_step_shrinks_fourfold(settling):
    """A column at rest carries its weight with the hydrostatic pressure whatever dt is. The settled
    column, damped to rest, takes steps of 4 ms, then steps of 1 ms: a warm start that kept kappa dt^2
    would start the 1 ms step at 0.5 * (4 ms / 1 ms)^2 = 8 times that pressure, which the solver (it
    only adds stiffness) never takes back: that alone lifts the column's mean velocity by
    (8 - 1) g dt = 0.069 m/s in the first step. The column's mean v_y must stay below that over the
    20 steps after the change (measured, f64: 0.042 m/s peak, 0.078 with kappa dt^2 stored)."""
    sim, _ = settling
    sim.particles.v.fill(0.0)
    sim.relax(100)                   # damped steps; the velocities (zero) are restored afterwards
    peak = 0.0
    for dt, steps in ((0.004, 20), (0.001, 20)):
        for _ in range(steps):
            sim.dt = dt
            sim.step()
            if dt == 0.001:
                peak = max(peak, abs(float(sim.particles.to_numpy(["v"])["v"][:, 1].mean())))
    assert peak < (8 - 1) * G * 0.001
