# The paper's Fig. 15 (left) lesson: a block of water thrown at a thin deforming obstacle (a plate 2 r
# thick, half the support radius, flapping by a sine bend). Implicit maps integrated with too few
# quadrature nodes miss such a thin solid and the water passes through; tools/leaks.py counts the
# particles that cross the plate per boundary method.
simulation:
  particle_radius: 0.008
  end_time: 0.3
  time_step: {initial: 0.001, max: 0.002, cfl: 0.4}
  relax_steps: 0          # the block is thrown at t = 0
fluid:
  blocks:
    - {min: [0.25, 0.15, 0.15], max: [0.42, 0.35, 0.35], velocity: [3.0, 0.0, 0.0]}
solids:
  - {name: tank, shape: box, center: [0.5, 0.3, 0.25], half_extents: [0.5, 0.3, 0.25], container: true}
  - name: plate
    shape: mesh
    procedural: {kind: box, extents: [0.016, 0.36, 0.36], subdivisions: 6}
    translation: [0.55, 0.25, 0.25]
    deformation:
      # the vertical axis bends toward +-x with curvature up to 2 / m: the middle sways by about 3 cm
      - {type: bend, axis: [0, 1, 0], direction: [1, 0, 0], amplitude: 2.0, law: {type: sine, frequency: 3.0}}
boundary: {method: tube_maps, order: 2}
output: {fps: 50}
