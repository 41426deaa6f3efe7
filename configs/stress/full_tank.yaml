# Stress: the closed tank of dam_break filled with water, no free surface: the pressure solve has
# nowhere to put an error; the fluid must stay at rest and at rest density.
simulation:
  particle_radius: 0.015
  end_time: 2.0
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
  relax_steps: 300
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [1.0, 0.6, 0.4]}
solids:
  - {name: tank, shape: box, center: [0.5, 0.3, 0.2], half_extents: [0.5, 0.3, 0.2], container: true}
boundary: {method: tube_maps, order: 2}
