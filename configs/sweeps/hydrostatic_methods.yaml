# Boundary methods x particle radius on water at rest in a spherical bowl (configs/hydrostatic_sphere.yaml):
# run time against the fluid's mean compression at the end (10 runs).
#   taichi-tube sweep configs/sweeps/hydrostatic_methods.yaml [--scheduler tcp://HOST:8786]
scenes: [../hydrostatic_sphere.yaml]
set: [simulation.end_time=0.5]
runs:                                   # a whole boundary: section per run (order is a tube_maps key only)
  - {boundary: {method: planar}}
  - {boundary: {method: tube_maps, order: 1}}
  - {boundary: {method: tube_maps, order: 2}}
  - {boundary: {method: density_maps}}
  - {boundary: {method: volume_maps}}
grid:
  simulation.particle_radius: [0.02, 0.015]
error: {metric: density_error}
