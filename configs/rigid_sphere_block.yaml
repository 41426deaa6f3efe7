# A rigid sphere (R = 0.1 m, density 500) dropped from 0.2 m above a block of water at rest in a
# tank (paper Fig. 13): it plunges, bobs and floats at half its height. Its trajectory (position,
# orientation, velocity, the fluid's force and torque) is in outputs/rigid_sphere_block/rigid_bodies.csv.
simulation:
  particle_radius: 0.0125
  end_time: 2.5
  time_step: {initial: 0.002, max: 0.004, cfl: 0.4}
  relax_steps: 150        # settle the block before the sphere is let go at t = 0
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.6, 0.3, 0.6]}
solids:
  - {name: tank, shape: box, center: [0.3, 0.4, 0.3], half_extents: [0.3, 0.4, 0.3], container: true}
  - name: ball
    shape: sphere
    center: [0.3, 0.6, 0.3]
    radius: 0.1
    dynamic: {density: 500, restitution: 0.1, friction: 0.4}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
