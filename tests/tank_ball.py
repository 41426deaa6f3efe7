"""The scene the boundary methods' scene tests share (a box tank of water around a fixed, rotated ball;
f64) and the check of Newton's third law through the coupling: each step the forces and torques on the
solids are minus the boundary's on the fluid, to round-off (each contact acts on the line of action
through its particle)."""
import numpy as np

SCENE = """
simulation:
  particle_radius: 0.02
  end_time: 1.0
  time_step: {{initial: 0.002, max: 0.004}}
  precision: f64
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.4, 0.3, 0.4]}}
solids:
  - {{name: tank, shape: box, center: [0.2, 0.25, 0.2], half_extents: [0.2, 0.25, 0.2], container: true}}
  - {{name: ball, shape: sphere, center: [0.2, 0.15, 0.2], radius: 0.08,
     motion: {{type: keyframes, center: [0.2, 0.15, 0.2], keys: [{{time: 0.0, rotation_deg: [20.0, 30.0, 40.0]}}]}}}}
boundary: {boundary}
"""
THIRD_LAW_STEPS = 4
ROUND_OFF = 1e-9                 # relative, f64


def simulation(folder, boundary: str):
    """The tank + ball scene with boundary config ``boundary`` (a YAML flow mapping), as a Simulation."""
    from taichi_tube import load_scene
    from taichi_tube.sim import Simulation
    path = folder / "scene.yaml"
    path.write_text(SCENE.format(boundary=boundary))
    return Simulation(load_scene(path))


def assert_third_law(sim, steps=THIRD_LAW_STEPS):
    """Step ``steps`` times, checking the third law after each; returns which solids were loaded at some step."""
    loaded = np.zeros(sim.parts.solids.num_solids, dtype=bool)
    for step in range(steps):
        sim.step()
        force, torque = sim.solid_forces()
        fluid_force, fluid_torque = sim.parts.coupler.fluid_reaction()
        torque = torque + np.cross(sim.parts.solids.translation.to_numpy()[:len(force)], force)   # about the origin
        loaded |= np.linalg.norm(force, axis=1) > 0
        assert np.linalg.norm(force.sum(axis=0) + fluid_force) <= ROUND_OFF * np.linalg.norm(force, axis=1).sum(), step
        assert np.linalg.norm(torque.sum(axis=0) + fluid_torque) <= ROUND_OFF * np.linalg.norm(torque, axis=1).sum(), step
    return loaded
