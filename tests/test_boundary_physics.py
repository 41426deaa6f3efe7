"""Boundary physics that a wrong model fails (issue 7): Newton's third law between fluid and solids,
the force split between two solids that share particles, the buoyancy of a fixed submerged sphere,
and the boundary density of a settled column at walls, edges and corners against Eq. 8.

Two scenes, each run once per module (f64, r = 2 cm, h = 8 cm, water at rest in a box tank,
300 damped settling steps, then 2 s):
  lone sphere  one fixed sphere R = 0.10 m = 5 r in the middle of the water (2412 particles);
  sphere pair  two fixed spheres R = 0.10 m side by side, 0.75 h apart (3574 particles); they and
               the tank are posed by a keyframe rotation that leaves their shape in place, so each
               solid's origin, about which its torque is reported, is away from its centre.
Solids are more than twice the boundary's reach (1.2 h) apart, except the pair from each other:
a particle with contacts on two solids has them on both spheres of the pair (checked).
Forces are averaged (weighted by dt) over (WINDOW_FROM, END_TIME]: with wall_offset 0 the force
on a submerged sphere creeps up by 15 % over the first 0.9 s after settling; after that its
0.25 s means scatter by about 5 % and 1 s means by about 1 %.

The buoyancy bounds assert the physics (rho0 g V), not a model's number: with
boundary.wall_offset = 0 (SPlisHSPlasH's wall) the fluid's edge sits 0.65 r off a sphere
(rho0 g V x1.44) and the buoyancy and split tests fail, with 0.5 they fail too (x1.12); with the
default 0.8 every test here passes. tools/mutations.py
runs these tests against wrong models: each test fails under at least one (its docstring says which).
"""
import numpy as np
import pytest

from taichi_tube import load_scene
from taichi_tube.reference.wall_density import eq8_phi, model_minus_eq8, wall_entries, walls_near
from taichi_tube.sim import Simulation

G = 9.81
PARTICLE_RADIUS = 0.02                    # r; h = 4 r = 0.08 m
END_TIME = 2.0
WINDOW_FROM = 1.0
THIRD_LAW_STEPS = 40

R = 0.10                                  # both scenes' spheres: 5 r, 1.25 h
ROUND_OFF = 1e-9                          # third law, relative (f64)
WALL_TOLERANCE = 0.1                      # x r: where the fluid's edge may sit off the wall
BUOYANCY_TOLERANCE = (1.0 + WALL_TOLERANCE * PARTICLE_RADIUS / R) ** 3 - 1.0     # 6.1 %
SIDE_TOLERANCE = 0.05                     # x rho0 g V: side force on a submerged sphere
WEIGHT_TOLERANCE = 0.005                  # (tank + sphere) vertical force / fluid weight
PER_CLASS = 6                             # particles per wall class checked against Eq. 8
MC_SAMPLES = 200_000                      # per particle: standard error ~0.002 at rho_B ~ 0.4
MODEL_BOUND = {1: 0.003, 2: 0.003, 3: 0.003}    # rho_B - Eq. 8 beyond Monte Carlo noise, per class
DENSITY_TOLERANCE = 0.01                  # rho / rho0 - 1 of the fluid at rest
LONE_CENTER = (0.3, 0.3, 0.3)
PAIR_GAP = 0.06                           # 0.75 h between the pair's surfaces
PAIR_CENTERS = [(0.43 - R - PAIR_GAP / 2, 0.3, 0.3), (0.43 + R + PAIR_GAP / 2, 0.3, 0.3)]

COMMON = f"""
simulation:
  particle_radius: {PARTICLE_RADIUS}
  end_time: {END_TIME}
  time_step: {{initial: 0.002, max: 0.004}}
  precision: f64
  relax_steps: 300
"""

LONE_SPHERE = COMMON + f"""
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.6, 0.56, 0.6]}}
solids:
  - {{name: tank, shape: box, center: [0.3, 0.4, 0.3], half_extents: [0.3, 0.4, 0.3], container: true}}
  - {{name: ball, shape: sphere, center: {list(LONE_CENTER)}, radius: {R}}}
"""


def _posed(center, degrees):
    """A keyframe pose that rotates a solid about ``center`` by ``degrees`` (Euler xyz) and leaves
    its shape where it is (a sphere about its centre, the tank by 180 degrees about its axis)."""
    return (f"motion: {{type: keyframes, center: {list(center)}, "
            f"keys: [{{time: 0.0, rotation_deg: {list(degrees)}}}]}}")


PAIR = COMMON + f"""
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.86, 0.56, 0.6]}}
solids:
  - {{name: tank, shape: box, center: [0.43, 0.4, 0.3], half_extents: [0.43, 0.4, 0.3], container: true,
     {_posed((0.43, 0.4, 0.3), (0.0, 180.0, 0.0))}}}
  - {{name: left, shape: sphere, center: {list(PAIR_CENTERS[0])}, radius: {R},
     {_posed(PAIR_CENTERS[0], (20.0, 30.0, 40.0))}}}
  - {{name: right, shape: sphere, center: {list(PAIR_CENTERS[1])}, radius: {R},
     {_posed(PAIR_CENTERS[1], (-35.0, 10.0, 65.0))}}}
"""


def _buoyancy(rho0):
    """Archimedes: rho0 g V for a sphere of radius R fully submerged in water at rest."""
    return rho0 * G * 4.0 / 3.0 * np.pi * R ** 3


class Run:
    """One scene run to END_TIME: the force on every solid after every step, the state at the end."""

    def __init__(self, text, folder, watch_third_law=False):
        path = folder / "scene.yaml"
        path.write_text(text)
        self.scene = load_scene(path)
        self.sim = sim = Simulation(self.scene)
        self.third_law = []
        times, dts, forces = [], [], []
        while sim.time < END_TIME - 1e-9:
            dts.append(sim.step())
            times.append(sim.time)
            force, torque = sim.solid_forces()
            forces.append(force)
            if watch_third_law and sim.steps <= THIRD_LAW_STEPS:
                self.third_law.append(self._third_law_step(force, torque))
        self.times, self.dts, self.forces = np.array(times), np.array(dts), np.array(forces)
        n = sim.particles.num_active
        self.final = sim.particles.to_numpy(["rho", "rho_b"])
        self.final["x"] = sim.parts.boundary.evaluated_at.to_numpy()[:n]      # where rho and rho_B were evaluated
        self.rho0 = self.scene.fluid.density0
        self.weight = sim.particles.mass * n * G

    def _third_law_step(self, force, torque):
        """Both sides of Newton's third law this step, and which solids each particle has contacts on."""
        sim = self.sim
        fluid_force, fluid_torque = sim.parts.coupler.fluid_reaction()
        b, n = sim.parts.boundary, sim.particles.num_active
        slots = np.arange(b.contact_solid.shape[1]) < b.contact_count.to_numpy()[:n, None]
        solid = np.where(slots, b.contact_solid.to_numpy()[:n], -1)
        touches = np.stack([(solid == o).any(axis=1) for o in range(len(force))])     # (solids, particles)
        return dict(force=force, torque=torque, origins=sim.parts.solids.translation.to_numpy()[:len(force)],
                    fluid_force=fluid_force, fluid_torque=fluid_torque, touches=touches)

    def mean_force(self):
        """Time-averaged force on each solid over (WINDOW_FROM, END_TIME], (num_solids, 3)."""
        w = np.where(self.times > WINDOW_FROM, self.dts, 0.0)
        return np.einsum("t,tij->ij", w, self.forces) / w.sum()


@pytest.fixture(scope="module")
def lone_sphere(tmp_path_factory):
    return Run(LONE_SPHERE, tmp_path_factory.mktemp("lone_sphere"))


@pytest.fixture(scope="module")
def sphere_pair(tmp_path_factory):
    return Run(PAIR, tmp_path_factory.mktemp("sphere_pair"), watch_third_law=True)


def test_third_law_between_fluid_and_two_solids_sharing_particles(sphere_pair):
    """Every step, the forces on all solids (tank and pair) are minus the boundary's force on the
    fluid, and their torques (each reported about its solid's origin c, moved to the world origin
    by c x F) minus the boundary's torque on the fluid about the origin, to round-off in f64.
    Each contact pushes its solid along its line of action through the particle, so this holds
    pair by pair, whatever the model. The steps are checked with particles in contact with both
    spheres at once (the case a per-particle split must get right) and none touching the tank and
    a sphere. Fails when all of a particle's contacts go to one solid (no particle then touches
    both spheres) and when the fluid's rho_B is scaled without its contacts (rho_B x1.3 at _finish)."""
    assert len(sphere_pair.third_law) == THIRD_LAW_STEPS
    for step, s in enumerate(sphere_pair.third_law):
        force, origins = s["force"], s["origins"]
        torque = s["torque"] + np.cross(origins, force)                   # about the world origin
        assert np.count_nonzero(s["touches"][1] & s["touches"][2]) > 0, f"step {step}: no particle touches both"
        assert np.count_nonzero(s["touches"][0] & (s["touches"][1] | s["touches"][2])) == 0
        assert np.linalg.norm(force.sum(axis=0) + s["fluid_force"]) <= \
            ROUND_OFF * np.linalg.norm(force, axis=1).sum(), f"step {step}: forces"
        assert np.linalg.norm(torque.sum(axis=0) + s["fluid_torque"]) <= \
            ROUND_OFF * np.linalg.norm(torque, axis=1).sum(), f"step {step}: torques"
    assert np.all(np.linalg.norm(sphere_pair.third_law[0]["origins"], axis=1) > 0.1)   # torques about c != 0


def test_two_spheres_sharing_particles_split_the_force(sphere_pair):
    """Two equal spheres side by side, 0.75 h apart (the gap's particles have contacts on both):
    averaged over the window, each carries its own buoyancy and no net side force.

    Independent derivation: the scene is mirror-symmetric about the gap's mid-plane, and in water
    at rest the pressure is hydrostatic in the gap too, so each sphere's horizontal force is zero
    and its vertical force rho0 g V (Archimedes, per closed surface, whatever its neighbour).
    Bounds: vertical as the lone sphere's (BUOYANCY_TOLERANCE); horizontal SIDE_TOLERANCE = 5 % of
    rho0 g V, against measured |F_x|, |F_z| <= 1.2 % (wall_offset 0.8; <= 2 % at 0) while single
    0.25 s windows reach 6 %. Measured (wall_offset 0.8): vertical x1.007 (left), x0.976 (right).
    Giving all of a particle's contacts to its first solid hands the gap particles' push on the
    right sphere to the left one: the outer water then pushes them together with 0.39 and
    0.40 rho0 g V, and the vertical split becomes x1.04 / x0.94. rho_B x1.3: vertical x1.10."""
    mean = sphere_pair.mean_force()
    buoyancy = _buoyancy(sphere_pair.rho0)
    for name, f in zip(("left", "right"), mean[1:]):
        assert abs(f[0]) < SIDE_TOLERANCE * buoyancy and abs(f[2]) < SIDE_TOLERANCE * buoyancy, (name, f / buoyancy)
        assert f[1] == pytest.approx(buoyancy, rel=BUOYANCY_TOLERANCE), (name, f / buoyancy)


def test_fixed_submerged_sphere_feels_its_buoyancy(lone_sphere):
    """A fixed sphere fully submerged in water at rest: averaged over the window, its vertical
    force is rho0 g V within BUOYANCY_TOLERANCE, with no side force, and tank plus sphere carry
    the fluid's weight (momentum balance of fluid at rest, measured to 0.05 %).

    The bound: in SPH the fluid ends a little off the wall, and the sphere feels rho0 g V' for
    the sphere grown by that offset delta: V'/V = (1 + delta/R)^3. The model must put the fluid's
    edge on the wall to within WALL_TOLERANCE = r/10, which at R = 5 r gives 6.1 %: above the
    scatter of 1 s means (x0.976..1.007 over the three spheres at wall_offset 0.8, +-0.03 r) and
    below what rho_B x1.3 does (the edge moves out by 0.16 r: x1.0005 -> x1.097, wall_offset 0.8).
    Measured: x1.444 (delta = +0.65 r) with wall_offset 0, x1.0005 with 0.8; (tank + sphere) /
    weight = 1.0000 +- 0.0004."""
    mean = lone_sphere.mean_force()
    buoyancy = _buoyancy(lone_sphere.rho0)
    tank, ball = mean
    assert ball[1] == pytest.approx(buoyancy, rel=BUOYANCY_TOLERANCE), ball / buoyancy
    assert abs(ball[0]) < SIDE_TOLERANCE * buoyancy and abs(ball[2]) < SIDE_TOLERANCE * buoyancy, ball / buoyancy
    assert (tank + ball)[1] == pytest.approx(-lone_sphere.weight, rel=WEIGHT_TOLERANCE)


def test_settled_column_density_at_walls_edges_corners_matches_eq8(lone_sphere):
    """At the end of the run, particles classified by how many tank faces lie within the
    boundary's reach (1: a wall, 2: an edge, 3: a corner); in each class the PER_CLASS particles
    deepest into it (smallest largest distance to its faces). There:
      * the model's rho_B equals Monte Carlo of Eq. 8 with the exact SDF (box tank and sphere,
        shrunk by the wall offset) within 4 standard errors plus MODEL_BOUND of the class:
        faces, edges and corners are exact up to the junction tables' interpolation
        (boundary/junction_correction.py; before the corner term D the corner particles were off by
        -0.002..-0.006);
      * the fluid density with Eq. 8 for the boundary term, rho/rho0 - (rho_B - Eq. 8), is 1
        within the same bound plus DENSITY_TOLERANCE: the fluid really fills the space at rest;
      * the solver's own density below the surface layer is rho0 within DENSITY_TOLERANCE.
    Measured at wall_offset 0.8 (standard errors 0.0019): removing the junction correction
    over-counts +0.030..0.034 at the edge particles and +0.062..0.066 at the corners; rho_B x1.3
    is off by +0.07 or more at every class."""
    run = lone_sphere
    scene, boundary = run.scene, run.sim.parts.boundary
    h = scene.support_radius
    solids = [s.build_shape(h) for s in scene.solids]
    faces = wall_entries(solids[:1])
    x, rho_b, rho = run.final["x"], run.final["rho_b"], run.final["rho"] / run.rho0
    near = np.stack([f.phi(x) for f in faces])
    walls = walls_near(x, faces, boundary.reach)
    depth = np.where(near < boundary.reach, near, -np.inf).max(axis=0)     # largest distance to a near face
    below_surface = x[:, 1] < x[:, 1].max() - h
    rng = np.random.default_rng(2024)
    eq8 = eq8_phi(solids, boundary.delta)
    for k in (1, 2, 3):
        in_class = np.flatnonzero((walls == k) & below_surface)
        assert in_class.size >= PER_CLASS
        assert np.all(np.abs(rho[in_class] - 1.0) < DENSITY_TOLERANCE), (k, rho[in_class].min(), rho[in_class].max())
        pick = in_class[np.argsort(depth[in_class])[:PER_CLASS]]
        error, stderr = model_minus_eq8(x[pick], rho_b[pick], eq8, h, MC_SAMPLES, rng, factor=scene.boundary.factor)
        bound = 4.0 * stderr + MODEL_BOUND[k]
        assert np.all(np.abs(error) <= bound), (k, error, stderr)
        assert np.all(np.abs(rho[pick] - error - 1.0) <= bound + DENSITY_TOLERANCE), (k, rho[pick] - error - 1.0)
