# Benchmark: a quasi-2D dam break slab (issue 12 item 3), the scene a new user would try first: a thin box
# tank 6 particle diameters deep in z, a 0.2 x 0.2 m column (5 layers deep) at one end, about 8,000 particles of r = 2.5 mm,
# adaptive dt up to 2 ms, Tube Maps order 2, DFSPH to 0.05 % mean density error. Nothing here is tuned.
simulation:
  particle_radius: 0.0025
  end_time: 1.0
  time_step: {initial: 0.0005, max: 0.002, cfl: 0.4}
  solver: {max_error: 0.05, max_error_v: 0.1}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.205, 0.205, 0.03]}
solids:
  - {name: tank, shape: box, center: [0.4, 0.2, 0.015], half_extents: [0.4, 0.2, 0.015], container: true}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
