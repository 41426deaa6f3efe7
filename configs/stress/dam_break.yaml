# Stress: a violent dam break, a 0.5 m column released at one end of a closed 1 m tank; it hits the
# far wall, runs up to the lid and falls back (taichi_tube/stress/scenes.py runs it at dt max 5 and
# 10 ms and CFL 0.4 and 0.9). The tank is the one of full_tank and column_box: at the suite's CI size
# the three share one build (Simulation.restart).
simulation:
  particle_radius: 0.015
  end_time: 2.0
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.5, 0.4]}
solids:
  - {name: tank, shape: box, center: [0.5, 0.3, 0.2], half_extents: [0.5, 0.3, 0.2], container: true}
boundary: {method: tube_maps, order: 2}
