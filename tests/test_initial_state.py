"""The state at t = 0 (issue 11, class 11): frame 0 carries density, rho_B and pressure whether or
not the scene settles first; the settling steps report their progress and give every particle its
own initial velocity back. Three Simulations in all (one compile each)."""
import meshio
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.runner import run
from taichi_tube.sim import Simulation
from taichi_tube.sph.kernel import cubic_w_np

R = 0.02
COLUMN = f"""
simulation:
  particle_radius: {R}
  end_time: 1.0
  time_step: {{initial: 0.004, max: 0.004}}
  precision: f64
  relax_steps: 0
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.4, 0.3, 0.4]}}
solids:
  - {{name: tank, shape: box, center: [0.2, 0.4, 0.2], half_extents: [0.2, 0.4, 0.2], container: true}}
output: {{fps: 10, fields: [velocity, density, pressure, rho_b]}}
"""


def _scene(tmp_path, text, name="column"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return load_scene(path)


def _frame0(out):
    return meshio.read(sorted(out.glob("fluid_*.vtu"))[0])


def test_frame_zero_has_the_initial_density_and_boundary_density(tmp_path):
    """Without settling steps frame 0 used to hold rho = rho_B = 0. Expected rho for particles
    farther than h from every wall: rho0 V sum_j W(x_i - x_j) summed by brute force over the
    lattice (no boundary term); next to the floor rho_B > 0, in the interior rho_B = 0."""
    scene = _scene(tmp_path, COLUMN)
    out = tmp_path / "out"
    run(scene, out_dir=out, steps=1, progress=False, log=lambda line: None)
    frame = _frame0(out)
    x, rho, rho_b = frame.points, frame.point_data["density"], frame.point_data["rho_b"]
    h, rho0 = scene.support_radius, scene.fluid.density0
    distance = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    expected = rho0 * scene.particle_volume * cubic_w_np(distance, h).sum(axis=1)
    wall = np.minimum.reduce([x[:, 0], 0.4 - x[:, 0], x[:, 2], 0.4 - x[:, 2], x[:, 1]])
    interior = wall > h
    assert interior.sum() > 10
    assert rho[interior] == pytest.approx(expected[interior], rel=1e-6)
    assert np.all(rho_b[interior] < 1e-6)                                    # the wall is out of reach
    assert np.all(rho_b[x[:, 1] < 1.5 * scene.particle_diameter] > 0.0)      # the bottom layer sees the floor


def test_settling_reports_progress_and_gives_each_particle_its_own_velocity_back(tmp_path):
    """Two blocks thrown at each other along z, particles re-sorted every 2 steps: the progress
    callable hears of each of the 6 settling steps, and after them each particle must again move
    with its own block."""
    text = (COLUMN.replace("relax_steps: 0", "relax_steps: 6\n  sort_every: 2")
            .replace("    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.3, 0.4]}",
                     "    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.2, 0.16], velocity: [0.0, 0.0, 1.0]}\n"
                     "    - {min: [0.0, 0.0, 0.24], max: [0.4, 0.2, 0.4], velocity: [0.0, 0.0, -1.0]}"))
    calls = []
    sim = Simulation(_scene(tmp_path, text, "blocks"), relax_progress=calls.append)
    assert calls == [1] * 6
    d = sim.particles.to_numpy(["x", "v"])
    expected = np.where(d["x"][:, 2] < 0.2, 1.0, -1.0)       # the cell order is x-major: the
    assert d["v"][:, 2] == pytest.approx(expected)           # sort interleaves blocks apart in z


def test_fluid_sampled_inside_a_walls_rest_distance_settles_instead_of_blowing_up(tmp_path):
    """Issue 11: a tank sampled 1.1 r from its walls. With wall_offset 0 a lattice layer reaches
    rest density at 1.75 r from a face (brute-force lattice sum + Eq. 8 for a plane, below), so at
    1.1 r it starts about 24 % compressed: the first step threw particles at 30 m/s. Such a scene
    must settle first (and say so), then stay below free fall from its own depth, sqrt(2 g 0.3).
    Settled means at rest: its frame 0 (the exported pressure, Simulation.pressure_for_export) must
    hold the hydrostatic pressure (a settling that reset the warm start gave p = 0; a fixed 100
    settling steps left the fluid, thrown 0.2 m up off the walls, still falling: 0.1 of hydrostatic
    at frame 0, then mean v_y -0.18 m/s; settled until at rest, 0.73). Interior particles must
    carry about rho0 g depth, depth below the highest particle plus a radius: on average within 40 %
    (one particle's value scatters by tens of percent, the solver's tolerance is an average, and
    the interior mean of one step's field swings between 0.69 and 1.12 of hydrostatic from step to
    step in a settled column of this size: the warm start restarts particles predicted under-dense
    from zero, sph/dfsph.py)."""
    from taichi_tube.reference.ground_truth import rho_b_plane
    from taichi_tube.sim import INITIAL_COMPRESSION_LIMIT
    d, h = 2 * R, 4 * R
    g = np.arange(-4, 5) * d
    layer = np.stack(np.meshgrid(g, np.arange(5) * d, g, indexing="ij"), axis=-1).reshape(-1, 3)
    lattice = d ** 3 * cubic_w_np(np.linalg.norm(layer, axis=1), h).sum()
    rest = lambda gap: lattice + float(np.ravel(rho_b_plane(gap * R, h))[0]) - 1.0     # noqa: E731
    assert abs(rest(1.75)) < 0.01 and rest(1.1) > 0.2
    text = (COLUMN.replace("min: [0.0, 0.0, 0.0], max: [0.4, 0.3, 0.4]",
                           "min: [-0.018, -0.018, -0.018], max: [0.418, 0.3, 0.418]")       # layers 1.1 r off
            .replace("solids:", "boundary: {method: tube_maps, wall_offset: 0.0}\nsolids:"))
    scene = _scene(tmp_path, text, "close")
    sim = Simulation(scene)
    assert any("settled automatically" in line for line in sim.skipped)
    sim.pressure_for_export()
    frame0 = sim.particles.to_numpy(["x", "rho", "pressure"])
    assert frame0["rho"].max() / scene.fluid.density0 - 1.0 < INITIAL_COMPRESSION_LIMIT
    x, p = frame0["x"], frame0["pressure"]
    depth = x[:, 1].max() + R - x[:, 1]
    wall = np.minimum.reduce([x[:, 0], 0.4 - x[:, 0], x[:, 2], 0.4 - x[:, 2], x[:, 1]])
    deep = (wall > h) & (depth > h)
    assert deep.sum() > 5
    hydrostatic = scene.fluid.density0 * 9.81 * depth[deep]
    assert p[deep].mean() == pytest.approx(hydrostatic.mean(), rel=0.4)
    for _ in range(20):
        sim.step()
    assert sim.health.max_speed < np.sqrt(2 * 9.81 * 0.3)


def test_auto_settle_false_starts_as_sampled(tmp_path):
    """simulation.auto_settle false (an imported SPlisHSPlasH scene): no settling whatever the compression, so the
    compression is not even measured (no Simulation built: the check is called on a stand-in whose integrator
    fails if used); true with relax_steps 0 does measure it."""
    from types import SimpleNamespace

    class Measured(Exception):
        pass

    def measure():
        raise Measured

    def stand_in(auto_settle):
        simulation = SimpleNamespace(relax_steps=0, auto_settle=auto_settle)
        return SimpleNamespace(scene=SimpleNamespace(simulation=simulation), integrator=SimpleNamespace(check=measure))
    Simulation._settle_if_compressed(stand_in(False))
    with pytest.raises(Measured):
        Simulation._settle_if_compressed(stand_in(True))
    assert _scene(tmp_path, COLUMN).simulation.auto_settle is True          # the default
