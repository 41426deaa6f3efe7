# A sphere mesh (icosphere) pulsating in a box tank of water at rest: R(t) = R (1 + 0.2 sin(2 pi 2 t)).
# The clean test of a per-step geometry refresh: the mesh's SDF grid and curvature are rebuilt
# every step from the deformed vertices, and the surface velocity (radial, up to 0.25 m/s) drives
# the fluid through the boundary; nothing else moves.
simulation:
  particle_radius: 0.008
  end_time: 1.0
  time_step: {initial: 0.002, max: 0.004, cfl: 0.4}
  relax_steps: 200        # settle the lattice at rest before t = 0 (the sphere held as at t = 0)
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.5, 0.34, 0.5]}
solids:
  - {name: tank, shape: box, center: [0.25, 0.3, 0.25], half_extents: [0.25, 0.3, 0.25], container: true}
  - name: ball
    shape: mesh
    procedural: {kind: icosphere, radius: 0.08, subdivisions: 3}
    translation: [0.25, 0.16, 0.25]
    deformation:
      - {type: pulsate, amplitude: 0.2, law: {type: sine, frequency: 2.0}}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
