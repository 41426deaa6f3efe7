# Stress: 0.3 m of water at rest for 10 s in a vertical cylinder (R = 0.2 m) standing on a floor
# plane: a curved wall and a concave junction of two solids with no correction between them.
simulation:
  particle_radius: 0.01
  end_time: 10.0
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
  relax_steps: 300
fluid:
  blocks:
    - {min: [-0.2, 0.0, -0.2], max: [0.2, 0.3, 0.2]}
solids:
  - {name: wall, shape: cylinder, center: [0.0, 0.0, 0.0], axis: [0.0, 1.0, 0.0], radius: 0.2, container: true}
  - {name: floor, shape: plane, point: [0.0, 0.0, 0.0], normal: [0.0, 1.0, 0.0]}
boundary: {method: tube_maps, order: 2}
