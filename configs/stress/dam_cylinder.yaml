# Stress: a dam break past a vertical cylinder of radius R = 2 h (h / R = 0.5, h = 4 r = 0.05 m).
simulation:
  particle_radius: 0.0125
  end_time: 1.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.5, 0.5]}
solids:
  - {name: tank, shape: box, center: [0.6, 0.3, 0.25], half_extents: [0.6, 0.3, 0.25], container: true}
  - {name: pillar, shape: cylinder, center: [0.75, 0.0, 0.25], axis: [0.0, 1.0, 0.0], radius: 0.1}
boundary: {method: tube_maps, order: 2}
