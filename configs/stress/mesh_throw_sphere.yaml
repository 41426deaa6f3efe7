# Stress: throw_sphere with the sphere as a triangle mesh (a procedural icosphere).
simulation:
  particle_radius: 0.0075
  end_time: 0.5
  time_step: {initial: 0.0005, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.2, 0.42, 0.2], max: [0.4, 0.62, 0.4], velocity: [0.0, -8.0, 0.0]}
solids:
  - {name: tank, shape: box, center: [0.3, 0.35, 0.3], half_extents: [0.3, 0.35, 0.3], container: true}
  - name: ball
    shape: mesh
    procedural: {kind: icosphere, radius: 0.1, subdivisions: 4}
    translation: [0.3, 0.2, 0.3]
boundary: {method: tube_maps, order: 2}
