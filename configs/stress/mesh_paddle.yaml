# Stress: paddle as a triangle mesh (a procedural box mesh), spinning at 10 rev/s (tips 9.4 m/s).
simulation:
  particle_radius: 0.0125
  end_time: 0.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
  relax_steps: 300
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.6, 0.25, 0.6]}
solids:
  - {name: tank, shape: box, center: [0.3, 0.2, 0.3], half_extents: [0.3, 0.2, 0.3], container: true}
  - name: paddle
    shape: mesh
    procedural: {kind: box, extents: [0.3, 0.16, 0.04]}
    translation: [0.3, 0.12, 0.3]
    motion: {type: rotate, axis: [0.0, 1.0, 0.0], angular_velocity: 62.83185307179586, center: [0.3, 0.12, 0.3]}
boundary: {method: tube_maps, order: 2}
