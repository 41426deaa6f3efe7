# Stress: a 0.2 m cube of water thrown down at 8 m/s onto a fixed sphere (R = 0.1 m) in a closed tank.
simulation:
  particle_radius: 0.0075
  end_time: 0.5
  time_step: {initial: 0.0005, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.2, 0.42, 0.2], max: [0.4, 0.62, 0.4], velocity: [0.0, -8.0, 0.0]}
solids:
  - {name: tank, shape: box, center: [0.3, 0.35, 0.3], half_extents: [0.3, 0.35, 0.3], container: true}
  - {name: ball, shape: sphere, center: [0.3, 0.2, 0.3], radius: 0.1}
boundary: {method: tube_maps, order: 2}
