# Stress: 0.3 m of water at rest for 10 s in the lower half of a spherical container (R = 0.3 m).
simulation:
  particle_radius: 0.0125
  end_time: 10.0
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
  relax_steps: 300
fluid:
  blocks:
    - {min: [-0.3, -0.3, -0.3], max: [0.3, 0.0, 0.3]}
solids:
  - {name: bowl, shape: sphere, center: [0.0, 0.0, 0.0], radius: 0.3, container: true}
boundary: {method: tube_maps, order: 2}
