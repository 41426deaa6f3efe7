# Water at rest in the lower half of a spherical container (a curved wall: h/R = 0.32).
simulation:
  particle_radius: 0.02
  end_time: 2.0
  time_step: {initial: 0.002, max: 0.004, cfl: 0.4}
  relax_steps: 300        # settle the lattice into the bowl before t = 0 (damped settling steps)
fluid:
  blocks:
    - {min: [-0.3, -0.3, -0.3], max: [0.3, 0.0, 0.3]}
solids:
  - {name: bowl, shape: sphere, center: [0.0, 0.0, 0.0], radius: 0.25, container: true}
boundary: {method: tube_maps, order: 2}
output: {fps: 10}
