# Stress: a dam break against a divider plate 5 mm thick, half a particle radius, spanning the tank
# wall to wall and floor to lid (it reaches into the walls): water found beyond it went through.
simulation:
  particle_radius: 0.01
  end_time: 1.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.3, 0.4, 0.3]}
solids:
  - {name: tank, shape: box, center: [0.5, 0.25, 0.15], half_extents: [0.5, 0.25, 0.15], container: true}
  - {name: plate, shape: box, center: [0.6, 0.25, 0.15], half_extents: [0.0025, 0.3, 0.2]}
boundary: {method: tube_maps, order: 2}
