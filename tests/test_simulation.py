"""The simulator end to end: stability of fluid at rest, conservation, failure on non-finite state,
and the command line writing a ParaView series that meshio reads back."""
import json

import meshio
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.__main__ import main
from taichi_tube.sim import Simulation, SimulationError

TANK_SCENE = """
simulation:
  particle_radius: 0.03
  end_time: 1.0
  time_step: {initial: 0.002, max: 0.004}
  precision: f64
  relax_steps: 300
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.42, 0.48, 0.42]}
solids:
  - {name: tank, shape: box, center: [0.21, 0.4, 0.21], half_extents: [0.21, 0.4, 0.21], container: true}
output: {fps: 10}
"""


@pytest.fixture(scope="module")
def column(tmp_path_factory):
    """A column of water at rest in a box tank, run for 1 s; per-step extremes are recorded."""
    path = tmp_path_factory.mktemp("column") / "column.yaml"
    path.write_text(TANK_SCENE)
    scene = load_scene(path)
    sim = Simulation(scene)
    tank = scene.solids[0].build_shape()
    history, forces = [], []
    while sim.time < scene.simulation.end_time:
        sim.step()
        forces.append(sim.solid_forces()[0][0])
        if sim.steps % 10 == 0:
            d = sim.particles.to_numpy(["x", "v", "rho"])
            history.append(dict(t=sim.time, max_speed=np.linalg.norm(d["v"], axis=1).max(),
                                mean_speed=np.linalg.norm(d["v"], axis=1).mean(),
                                max_density=d["rho"].max(), min_phi=tank.phi(d["x"]).min()))
    sim.mean_tank_force = np.mean(forces[len(forces) // 2:], axis=0)      # second half of the run
    return scene, sim, history


def test_column_stays_at_rest(column):
    scene, sim, history = column
    rho0 = scene.fluid.density0
    assert max(h["max_density"] for h in history) / rho0 - 1.0 < 0.01      # density error < 1 %
    assert min(h["min_phi"] for h in history) > 0.0                        # nobody crossed the wall
    free_fall = np.sqrt(2 * 9.81 * 0.48)                                  # 3.1 m/s from the column's height
    assert max(h["max_speed"] for h in history) < 0.25 * free_fall        # bounded: nothing falls or jets
    assert np.mean([h["mean_speed"] for h in history]) < 0.05 * free_fall
    assert sim.counters["pushed_out"] == 0


def test_fluid_at_rest_pushes_its_weight_on_the_tank(column):
    """Momentum balance: averaged over time, the walls carry the fluid's weight and no net side force."""
    _, sim, _ = column
    force = sim.mean_tank_force
    weight = sim.particles.mass * sim.particles.num_active * 9.81
    assert force[1] == pytest.approx(-weight, rel=0.05)
    assert np.hypot(force[0], force[2]) < 0.02 * weight


def test_mass_is_conserved(column):
    scene, sim, _ = column
    from taichi_tube.scene import initial_particles
    x0, _, _ = initial_particles(scene)
    assert sim.particles.num_active == len(x0)
    x = sim.particles.to_numpy(["x"])["x"]
    assert np.isfinite(x).all()
    assert sim.particles.mass * len(x) == pytest.approx(scene.particle_mass * len(x0), rel=1e-12)


def test_per_pair_kernel_cache_is_w_and_grad_w_of_the_pair(column):
    """The solver's per-pair cache of the last step (sph/dfsph.py): W_ij and s_ij with V grad W_ij = s_ij (x_i - x_j),
    at the positions the density phase saw (the boundary's evaluated_at), against the numpy kernels pair by pair."""
    from taichi_tube.sph.kernel import cubic_grad_w_np, cubic_w_np
    _, sim, _ = column
    n, grid, solver = sim.particles.num_active, sim.parts.grid, sim.parts.solver
    x = sim.parts.boundary.evaluated_at.to_numpy()[:n]
    count = grid.num_neighbors.to_numpy()[:n]
    slots = np.arange(grid.max_neighbors)[None, :] < count[:, None]
    i, k = np.nonzero(slots)
    j = grid.neighbors.to_numpy()[:n, :grid.max_neighbors][i, k]
    d = x[i] - x[j]
    assert len(i) > 10 * n
    assert solver.w.to_numpy()[i, k] == pytest.approx(cubic_w_np(np.linalg.norm(d, axis=1), solver.h), rel=1e-12)
    grad = solver.grad_w_scale.to_numpy()[i, k][:, None] * d
    expected = sim.particles.volume * cubic_grad_w_np(d, solver.h)
    assert np.abs(grad - expected).max() < 1e-12 * np.abs(expected).max()


def test_particles_near_the_tank_are_counted(column):
    """The summary's particles_near_boundary_last_step: those within the boundary's reach of some tank face
    (signed distance to the face plane) where the last update saw them, counted brute force."""
    scene, sim, _ = column
    boundary = sim.parts.boundary
    x = boundary.evaluated_at.to_numpy()[:sim.particles.num_active]
    lo, hi = (np.asarray(scene.solids[0].center) + s * np.asarray(scene.solids[0].half_extents) for s in (-1, 1))
    nearest_face = np.minimum(x - lo, hi - x).min(axis=1)
    assert 0 < boundary.count_near() == int(np.sum(nearest_face < boundary.reach)) < len(x)


def test_non_finite_state_stops_with_step_and_quantity(column):
    scene, sim, _ = column
    v = sim.particles.v.to_numpy()
    v[3] = [np.nan, 0.0, 0.0]
    sim.particles.v.from_numpy(v)
    with pytest.raises(SimulationError, match=r"step \d+ .*non-finite (velocity|position)"):
        for _ in range(3):
            sim.step()


def test_cli_run_writes_series_that_meshio_reads(tmp_path):
    scene = tmp_path / "tiny.yaml"
    scene.write_text(TANK_SCENE.replace("0.48, 0.42]", "0.24, 0.42]").replace("relax_steps: 300", "relax_steps: 2"))
    out = tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out), "--steps", "6", "--no-progress",
                 "--set", "output.fps=1000"]) == 0
    frames = sorted(out.glob("fluid_*.vtu"))
    assert len(frames) >= 2
    mesh = meshio.read(frames[-1])
    assert {"velocity", "density", "pressure", "rho_b"} <= set(mesh.point_data)
    assert np.isfinite(mesh.points).all() and len(mesh.points) > 0
    assert (out / "fluid.pvd").exists() and (out / "solid_tank.pvd").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["summary"]["steps"] == 6
    assert {"neighbors", "boundary", "pressure"} <= set(manifest["timings"])
    assert any("static" in line for line in manifest["skipped"])


def test_cli_bad_scene_fails_clearly_and_writes_nothing(tmp_path, capsys):
    scene = tmp_path / "bad.yaml"
    scene.write_text(TANK_SCENE.replace("particle_radius: 0.03", "particle_radius: -0.03"))
    out = tmp_path / "never"
    assert main(["run", str(scene), "--out", str(out), "--steps", "2", "--no-progress"]) == 2
    assert "simulation.particle_radius" in capsys.readouterr().err
    assert not out.exists()


def test_interrupted_run_leaves_complete_frames(tmp_path, monkeypatch):
    """Ctrl-C in the middle of a run: the frames written so far read back, the manifest says so."""
    scene = tmp_path / "tiny.yaml"
    scene.write_text(TANK_SCENE.replace("0.48, 0.42]", "0.24, 0.42]").replace("relax_steps: 300", "relax_steps: 0"))
    real_step = Simulation.step

    def step_then_interrupt(self):
        if self.steps == 4:
            raise KeyboardInterrupt
        return real_step(self)

    monkeypatch.setattr(Simulation, "step", step_then_interrupt)
    out = tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--set", "output.fps=1000"]) == 130
    frames = sorted(out.glob("fluid_*.vtu"))
    assert len(frames) == 5                              # one before each of the 5 step calls
    for frame in frames:
        assert len(meshio.read(frame).points) > 0
    assert json.loads((out / "manifest.json").read_text())["config"]["summary"]["status"] == "interrupted"
    assert not list(out.glob(".*"))                      # no temp files left behind
