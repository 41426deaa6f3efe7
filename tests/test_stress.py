"""The stress suite at CI size (marker ``stress``): the scenes of taichi_tube/stress/scenes.py with larger
particles (about CI_PARTICLES in the largest scene sharing a build) for CI_STEPS steps each, measured
from the particles and the geometry (stress/probe.py), the same runs tools/stress.py makes at full size.

CI runs the scenes that share one build (the box tank of dam_break, full_tank, column_box: one compile,
Simulation.restart between them); TAICHI_TUBE_STRESS=all runs every scene at CI size (one build per
group of scenes: 30-60 s each, mesh scenes 150 s, about 13 min in all on a loaded 2-core machine).

Bounds, each from the physics, not from a run: no NaN and the run completes; no particle in a solid's
material, beyond a thin dividing wall or outside the tank at any step (phi < 0 from SolidSet.query);
the fluid's speed below RUNAWAY_RATIO times the scene's speed scale U = max(sqrt(|v0|^2 + 2 |g| H),
fastest solid surface); without moving solids the energy (kinetic + potential) never rises above its
start by more than ENERGY_SLACK M U^2 / 2 (the fluid only dissipates); at CFL 0.4 no particle
compressed by more than MAX_COMPRESSION (issue 11's bound).

Defects these runs show whose fix is not on this branch are KNOWN: the test reports them as xfail with
the reason while they fail, and passes once they are fixed.
"""
import os

import numpy as np
import pytest

from taichi_tube.stress import scenes, suite

pytestmark = pytest.mark.stress

SHARED_BUILD = ("dam_break_dt5_cfl0.4", "dam_break_dt5_cfl0.9", "dam_break_dt10_cfl0.4", "dam_break_dt10_cfl0.9",
                "full_tank", "column_box")
NAMES = list(scenes.BY_NAME) if os.environ.get("TAICHI_TUBE_STRESS") == "all" else list(SHARED_BUILD)
ENERGY_SLACK = 0.01
MAX_COMPRESSION = 0.05
# measured with TAICHI_TUBE_STRESS=all (tools/stress.py --size ci --steps 60 prints the same runs)
KNOWN = {"in_walls": {}, "compression": {}, "energy": {}}


def _check(ok, known, name, message):
    """Assert ``ok``; a failure of a KNOWN defect is an xfail with its reason."""
    if not ok and name in KNOWN[known]:
        pytest.xfail(KNOWN[known][name])
    assert ok, message


@pytest.fixture(scope="module")
def results():
    runs = suite.run_all([scenes.BY_NAME[name] for name in NAMES], size="ci", steps=scenes.CI_STEPS, log=print)
    print(suite.table(runs))
    return {r.name: r for r in runs}


def _scene(name):
    return scenes.load([scenes.BY_NAME[name]], "ci")[0]


def test_ci_scenes_share_one_build():
    """The CI list builds once: every scene of SHARED_BUILD has the same restart key at CI size."""
    from taichi_tube.sim import restart_key
    assert len({restart_key(s) for s in scenes.load([scenes.BY_NAME[n] for n in SHARED_BUILD], "ci")}) == 1


@pytest.mark.parametrize("name", NAMES)
def test_completes_without_nan(results, name):
    r = results[name]
    assert r.completed and not r.non_finite and r.steps == scenes.CI_STEPS, r.status


@pytest.mark.parametrize("name", NAMES)
def test_no_particle_in_solids_through_walls_or_out_of_the_tank(results, name):
    r = results[name]
    counts = (r.inside_solids, r.through_wall, r.outside_tank)
    _check(counts == (0, 0, 0), "in_walls", name, (counts, min(r.deepest_in_solid, r.deepest_out_of_tank)))


@pytest.mark.parametrize("name", NAMES)
def test_speed_within_the_scene_s_scale(results, name):
    r = results[name]
    assert r.max_speed <= suite.RUNAWAY_RATIO * r.speed_scale, (r.max_speed, r.speed_scale)


@pytest.mark.parametrize("name", NAMES)
def test_energy_does_not_rise_without_moving_solids(results, name):
    if any(s.motion is not None for s in _scene(name).solids):
        pytest.skip("a prescribed motion works on the fluid")
    r = results[name]
    _check(r.energy_gain <= ENERGY_SLACK, "energy", name, np.array(r.energy)[:, 1])


@pytest.mark.parametrize("name", [n for n in NAMES if _scene(n).simulation.time_step.cfl == 0.4])
def test_compression_bounded_at_cfl_0_4(results, name):
    r = results[name]
    _check(r.max_compression <= MAX_COMPRESSION, "compression", name, r.max_compression)
