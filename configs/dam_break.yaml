# Dam break in a box tank: the README's main job.
simulation:
  particle_radius: 0.015
  end_time: 2.0
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.6, 0.8, 0.6]}
solids:
  - {name: tank, shape: box, center: [1.0, 0.75, 0.3], half_extents: [1.0, 0.75, 0.3], container: true}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
