# A dam break hitting a vertical solid cylinder in a box tank.
simulation:
  particle_radius: 0.025
  end_time: 1.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.5, 0.8, 0.8]}
solids:
  - {name: tank, shape: box, center: [1.0, 0.6, 0.4], half_extents: [1.0, 0.6, 0.4], container: true}
  - {name: pillar, shape: cylinder, center: [1.2, 0.0, 0.4], axis: [0.0, 1.0, 0.0], radius: 0.12}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
