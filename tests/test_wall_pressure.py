"""The exported pressure next to walls (sph/wall_pressure.py) in a settled column: hydrostatic within
5 % where the solver's own field reads 1.5x and more, the kernel equal to its formula evaluated by brute
force, the interior untouched, and the export writing both fields.

One scene per module (f64): 0.146 m of water at rest in a 0.2 m square box tank, r = 1 cm (729
particles), 300 damped settling steps, then every step of SAMPLE_FROM..SAMPLE_TO s sampled. The
pressure of one step scatters by about 15 % per particle, and the whole field alternates by about
+-5 % from one step to the next (1.07, 0.97, 1.07, ... x rho0 g depth in the interior: the solver's
warm start), so the profile is averaged over every step of the window. Depth is below the free surface
of the fluid's volume at rest density over the tank's floor, N (2r)^3 / A, from the particle count
alone. Measured: the solver's field at wall particles (rho_B > 0) 1.55 x rho0 g depth at faces, 1.9 at
edges, 2.3 in corners, the next layer (rho_B ~ 0.003) 0.87; the interior (rho_B = 0) 1.02; exported at
the walls 1.03-1.04 (the donors' own bias, a layer or two off the wall).
"""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from taichi_tube.config import Scene
from taichi_tube.sph.kernel import cubic_w_np
from taichi_tube.sph.wall_pressure import REACH, WallPressure
from taichi_tube.sim import Simulation

R = 0.01
SIDE = 0.2
G = 9.81
SAMPLE_FROM, SAMPLE_TO = 0.3, 0.8
TOLERANCE = 0.05                   # the bound on the profile at walls
SCENE = {"name": "wall_pressure", "simulation": {"particle_radius": R, "end_time": SAMPLE_TO, "precision": "f64",
                                                 "time_step": {"initial": 0.002, "max": 0.004}, "relax_steps": 300},
         "fluid": {"blocks": [{"min": [0.0, 0.0, 0.0], "max": [SIDE, SIDE, SIDE]}]},
         "solids": [{"name": "tank", "shape": "box", "center": [SIDE / 2, SIDE, SIDE / 2],
                     "half_extents": [SIDE / 2, SIDE, SIDE / 2], "container": True}]}


class Column:
    """The settled column, sampled: per sample the evaluation positions, rho, rho_B, solver and exported p."""

    def __init__(self):
        self.scene = Scene.model_validate(SCENE)
        self.sim = sim = Simulation(self.scene)
        self.wall = WallPressure(sim.particles, sim.parts.grid, sim.parts.boundary, self.scene.simulation.gravity)
        self.samples = []
        while sim.time < SAMPLE_TO - 1e-9:
            sim.step()
            if sim.time >= SAMPLE_FROM - 1e-9:
                sim.pressure_for_export()
                exported = self.wall.compute()
                d = sim.particles.to_numpy(["rho", "rho_b", "pressure"])
                d["x"] = sim.parts.boundary.evaluated_at.to_numpy()[:sim.particles.num_active]
                d["exported"] = exported
                self.samples.append(d)
        n = sim.particles.num_active
        self.surface = n * (2 * R) ** 3 / SIDE ** 2          # the water's height at rest density

    def depth(self, d):
        return self.surface - d["x"][:, 1]


@pytest.fixture(scope="module")
def column():
    return Column()


def _wall_profile(column, field):
    """Per lattice layer (height above the floor in bins of 2 r) deeper than h: the mean of ``field`` over the
    wall particles (rho_B > 0) over rho0 g times their mean depth, averaged over the samples."""
    h = column.scene.support_radius
    ratios = {}
    for d in column.samples:
        depth = column.depth(d)
        wall = (d["rho_b"] > 0) & (depth > h)
        layers = np.floor(d["x"][:, 1] / (2 * R)).astype(int)
        for k in np.unique(layers[wall]):
            here = wall & (layers == k)
            ratios.setdefault(int(k), []).append(d[field][here].mean() / (1000.0 * G * depth[here].mean()))
    return {k: np.mean(v) for k, v in sorted(ratios.items())}


def _off(profile):
    return max(abs(ratio - 1.0) for ratio in profile.values())


def test_exported_pressure_at_walls_is_hydrostatic(column):
    """Every layer from the floor up to depth h, at the walls: exported within 5 % of rho0 g depth; the
    solver's own field at the same particles is not (so the test fails on it)."""
    exported, solver = _wall_profile(column, "exported"), _wall_profile(column, "pressure")
    assert len(exported) >= 5
    assert _off(exported) <= TOLERANCE, exported
    assert _off(solver) > TOLERANCE and solver[0] > 1.0 + 5 * TOLERANCE, solver      # the floor layer: 1.5x


def test_exported_pressure_is_the_formula(column):
    """The kernel against the docstring's formula by brute force (scipy pairs within REACH h), last sample:
    p~_i = max(0, sum_j W(x_ij, 2h) [p_j + rho_j g . x_ij] / sum_j W(x_ij, 2h)) over donors rho_B,j = 0, for
    rho_B,i > 0; p_i elsewhere and where no donor is found."""
    d = column.samples[-1]
    x, p, rho, rho_b = d["x"], d["pressure"], d["rho"], d["rho_b"]
    reach = REACH * column.scene.support_radius
    pairs = cKDTree(x).query_pairs(reach, output_type="ndarray")
    i, j = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    w = cubic_w_np(np.linalg.norm(x[i] - x[j], axis=1), reach) * (rho_b[j] == 0)
    g = np.array([0.0, -G, 0.0])
    num = np.bincount(i, w * (p[j] + rho[j] * ((x[i] - x[j]) @ g)), len(x))
    den = np.bincount(i, w, len(x))
    expected = np.where((rho_b > 0) & (den > 0), np.maximum(num / np.where(den > 0, den, 1.0), 0.0), p)
    assert np.count_nonzero(rho_b > 0) > 100 and np.all(den[rho_b > 0] > 0)
    assert d["exported"] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_interior_pressure_is_the_solver_s(column):
    """Where the boundary does not reach (rho_B = 0) the export is the solver's pressure, bit for bit."""
    for d in column.samples:
        inner = d["rho_b"] == 0
        assert inner.sum() > 100
        assert np.array_equal(d["exported"][inner], d["pressure"][inner])


def test_export_writes_corrected_and_solver_pressure(column, tmp_path):
    """A frame written by the run's exporter holds ``pressure`` = the corrected field and ``solver_pressure``
    = the solver's, at the particles in their order."""
    import meshio
    from taichi_tube.io.vtk import OutputDirectory
    from taichi_tube.runner import _Exporter
    sim, scene = column.sim, column.sim.scene
    sim.scene = scene.model_copy(update={"output": scene.output.model_copy(
        update={"fields": ["pressure", "solver_pressure"], "write_solids": False})})
    try:
        out = OutputDirectory(tmp_path)
        out.start(["fluid"])
        _Exporter(sim, out).write()
    finally:
        sim.scene = scene
    frame = meshio.read(sorted(tmp_path.glob("fluid_*.vtu"))[0])
    sim.pressure_for_export()
    assert np.allclose(frame.point_data["solver_pressure"], sim.particles.to_numpy("pressure")["pressure"])
    assert np.allclose(frame.point_data["pressure"], column.wall.compute())
    assert not np.allclose(frame.point_data["pressure"], frame.point_data["solver_pressure"])
