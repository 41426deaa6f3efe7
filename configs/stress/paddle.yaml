# Stress: a paddle (0.3 x 0.16 x 0.04 m) spinning at 10 rev/s about the vertical axis in 0.25 m of
# water: its tips move at 9.4 m/s.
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
    shape: box
    center: [0.3, 0.12, 0.3]
    half_extents: [0.15, 0.08, 0.02]
    motion: {type: rotate, axis: [0.0, 1.0, 0.0], angular_velocity: 62.83185307179586, center: [0.3, 0.12, 0.3]}
boundary: {method: tube_maps, order: 2}
