# A curved blade rotating in a tank of water (the paper's Fig. 17: SPlisHSPlasH's rotating-blade
# sample with the blade made curved). The blade is a box mesh bent once by a constant-law bend
# (baked at load: the bent blade is a rigid mesh, its grid built once and cached), then turned
# about the vertical axis through the tank's centre by a rotate motion (tip speed ~1 m/s).
simulation:
  particle_radius: 0.01
  end_time: 1.5
  time_step: {initial: 0.002, max: 0.004, cfl: 0.4}
  relax_steps: 200        # settle the lattice at rest before t = 0 (the blade's motion starts at t = 0)
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.7, 0.3, 0.7]}
solids:
  - {name: tank, shape: box, center: [0.35, 0.3, 0.35], half_extents: [0.35, 0.3, 0.35], container: true}
  - name: blade
    shape: mesh
    procedural: {kind: box, extents: [0.5, 0.12, 0.05], subdivisions: 4}
    translation: [0.35, 0.15, 0.35]
    deformation:
      # the length axis x bends toward +z with curvature 3 / m: the tips turn by 0.75 rad
      - {type: bend, axis: [1, 0, 0], direction: [0, 0, 1], amplitude: 3.0, law: {type: constant}}
    motion: {type: rotate, axis: [0, 1, 0], angular_velocity: 4.0, center: [0.35, 0.15, 0.35]}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
