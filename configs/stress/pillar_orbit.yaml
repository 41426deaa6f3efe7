# Stress: a vertical pillar (R = 0.04 m) orbiting the tank's axis at 10 rev/s on a 0.12 m circle
# (7.5 m/s) through 0.25 m of water.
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
  - name: pillar
    shape: cylinder
    center: [0.42, 0.0, 0.3]
    axis: [0.0, 1.0, 0.0]
    radius: 0.04
    motion: {type: rotate, axis: [0.0, 1.0, 0.0], angular_velocity: 62.83185307179586, center: [0.3, 0.0, 0.3]}
boundary: {method: tube_maps, order: 2}
