# The paper's Fig. 6: one particle rolls down a solid cylinder (h/R = 0.2). The particle starts
# 3 degrees off the top at the distance where its density is rho0 (d = 0.145 h).
simulation:
  particle_radius: 0.025
  end_time: 1.0
  time_step: {initial: 0.001, max: 0.001, adaptive: false}
  viscosity: {method: none}
fluid:
  particles:
    - {position: [0.026927, 0.513795, 0.0]}
solids:
  - {name: cylinder, shape: cylinder, center: [0.0, 0.0, 0.0], axis: [0.0, 0.0, 1.0], radius: 0.5}
boundary: {method: tube_maps, order: 2}
output: {fps: 100}
