"""Runaway detection (taichi_tube/health.py, issue 11 class 1): a blown-up run stops with a
SimulationError naming the step, the cause and the fix, its frames stay readable and its manifest
says it failed and why; every run's summary (the manifest's) records its max speed, density errors,
push-outs and clamped steps. Two Simulations in all (one compile each)."""
import json
import math

import meshio
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube import health
from taichi_tube.runner import run
from taichi_tube.sim import Simulation, SimulationError

THROWN = """
simulation:
  particle_radius: 0.02
  end_time: 1.0
  precision: f64
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.2, 0.2, 0.2], velocity: [0.0, -1000.0, 0.0]}
solids:
  - {name: tank, shape: box, center: [0.2, 0.3, 0.2], half_extents: [0.2, 0.3, 0.2], container: true}
output: {fps: 10000}
"""


def _scene(tmp_path, text, name="scene"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return load_scene(path)


def _quiet(line):
    pass


def test_block_thrown_at_1000_m_s_starts_with_a_cfl_step_does_not_run_away_and_reports_its_health(tmp_path):
    """The first step used time_step.initial (1 ms: the block moved 1 m into the floor, reached
    3,200 m/s); it must obey CFL, dt <= cfl 2r / 1000 m/s. Then the block splashes on the floor
    without gaining more than its own speed (bound: 2x the impact speed). The run's summary (the
    manifest's, test_step_clamped... reads it there) holds the fastest speed of every step, read off
    the particles here, and density errors 0 <= mean <= max. No particle is below the floor (or out of
    the tank) after any step: the push-out acts at the surface (before, up to 14 of the 64 sat up to
    0.11 r inside the floor, in the layer where the model's wall ramp lies)."""
    scene = _scene(tmp_path, THROWN)
    sim = Simulation(scene)
    ts = scene.simulation.time_step
    assert sim.dt <= ts.cfl * scene.particle_diameter / 1000.0 * (1 + 1e-9)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.4, 0.6, 0.4])      # the tank's inside
    fastest, outside = 0.0, 0
    for _ in range(100):
        sim.step()
        state = sim.particles.to_numpy(["x", "v"])
        fastest = max(fastest, float(np.linalg.norm(state["v"], axis=1).max()))
        outside = max(outside, int(np.any((state["x"] < lo) | (state["x"] > hi), axis=1).sum()))
    summary = sim.summary()
    assert fastest >= 1000.0
    assert summary["max_speed"] == pytest.approx(fastest, rel=1e-9)
    assert summary["max_speed"] < 2 * 1000.0
    assert outside == 0
    assert 0.0 <= summary["mean_density_error"] <= summary["max_density_error"]
    assert summary["steps_clamped_to_time_step_min"] == 0


def test_step_clamped_to_time_step_min_stops_the_run_leaving_complete_frames(tmp_path):
    """time_step.min = 1 ms while the block hits the floor at 50 m/s (CFL wants 0.3 ms): clamped
    steps, particles several diameters a step. The run must stop naming the step and the key,
    the frames written so far must be readable and the manifest must say it failed and why."""
    scene = _scene(tmp_path, THROWN.replace("-1000.0", "-50.0").replace(
        "  precision: f64", "  precision: f64\n  time_step: {initial: 0.001, min: 0.001, max: 0.005}"))
    out = tmp_path / "out"
    with pytest.raises(SimulationError, match=r"step \d+ \(t = .*time_step\.min") as err:
        run(scene, out_dir=out, progress=False, log=_quiet)
    manifest = json.loads((out / "manifest.json").read_text())
    summary = manifest["config"]["summary"]
    assert summary["status"] == f"failed: {err.value}"
    assert summary["steps_clamped_to_time_step_min"] >= health.PINNED_STEPS
    assert summary["max_speed"] >= 50.0 and summary["max_density_error"] >= summary["mean_density_error"] >= 0.0
    assert "pushed_out_particles" in summary
    frames = sorted(out.glob("fluid_*.vtu"))
    assert len(frames) == summary["frames"] >= 1
    for frame in frames:
        assert np.isfinite(meshio.read(frame).points).all()


def _health(tmp_path, text=THROWN):
    scene = _scene(tmp_path, text)
    return scene, health.RunHealth(scene, None)


def test_speed_beyond_what_the_scene_can_give_is_a_runaway(tmp_path):
    """Scale: sqrt(v0^2 + 2 g H) with H the domain's height (derived domain: the tank padded by
    max(2h, 10 %) of its largest extent, 0.6 m -> 0.72 m), v0 = 1000 m/s."""
    scene, guard = _health(tmp_path)
    lo, hi = scene.domain_bounds()
    height = hi[1] - lo[1]
    assert height == pytest.approx(0.6 + 2 * max(2 * scene.support_radius, 0.06))
    scale = math.sqrt(1000.0 ** 2 + 2 * 9.81 * height)
    assert guard.after_step(7, 0.01, 0.99 * health.SPEED_FACTOR * scale, 0.0, 0.0, 0.0) is None
    message = guard.after_step(8, 0.02, 1.01 * health.SPEED_FACTOR * scale, 0.0, 0.0, 0.0)
    assert message.startswith("step 8 (t = 0.02 s): runaway") and "m/s" in message
    # a solid moving at 500 m/s raises the bound by the factor times its speed
    assert guard.after_step(9, 0.03, 1.01 * health.SPEED_FACTOR * scale, 500.0, 0.0, 0.0) is None


def test_lasting_compression_is_a_runaway_a_passing_one_is_not(tmp_path):
    scene, guard = _health(tmp_path)
    limit = max(health.DENSITY_FACTOR * scene.simulation.solver.max_error / 100, health.DENSITY_FLOOR)
    for step in range(health.DENSITY_STEPS - 1):
        assert guard.after_step(step, 0.0, 1.0, 0.0, 0.2, 1.5 * limit) is None
    assert guard.after_step(99, 0.0, 1.0, 0.0, 0.2, 0.5 * limit) is None        # relieved: count restarts
    for step in range(health.DENSITY_STEPS - 1):
        assert guard.after_step(step, 0.0, 1.0, 0.0, 0.2, 1.5 * limit) is None
    message = guard.after_step(200, 0.5, 1.0, 0.0, 0.2, 1.5 * limit)
    assert "step 200" in message and "compression" in message and "max_iterations" in message
