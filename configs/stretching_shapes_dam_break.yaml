# Curved shapes bouncing and stretching between a dam break and the far wall (the paper's Figs. 1
# and 5: bouncing, stretching letters). A capsule, a torus and a sphere (procedural meshes) each
# squash and stretch along the vertical, volume-preserving (stretch with preserve_volume: the
# horizontal directions scale by 1/sqrt(s)), in step with an up-and-down keyframed motion: squashed
# at the bottom of each bounce, stretched at the top. Their grids are refreshed every step.
simulation:
  particle_radius: 0.008
  end_time: 1.0
  time_step: {initial: 0.001, max: 0.004, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.45, 0.32]}
solids:
  - {name: tank, shape: box, center: [0.8, 0.4, 0.16], half_extents: [0.8, 0.4, 0.16], container: true}
  - name: capsule
    shape: mesh
    procedural: {kind: capsule, radius: 0.05, height: 0.1, count: [24, 24]}
    rotation_deg: [90, 0, 0]            # axis vertical
    translation: [0.75, 0.14, 0.16]
    deformation:
      - {type: stretch, axis: [0, 1, 0], amplitude: 0.25, preserve_volume: true,
         law: {type: sine, frequency: 2.0, phase: -1.5708}}    # squashed at t = 0, 0.5 s: the bottoms
    motion:
      type: keyframes
      keys:
        - {time: 0.0, translation: [0, 0, 0]}
        - {time: 0.25, translation: [0, 0.12, 0]}
        - {time: 0.5, translation: [0, 0, 0]}
        - {time: 0.75, translation: [0, 0.12, 0]}
        - {time: 1.0, translation: [0, 0, 0]}
  - name: torus
    shape: mesh
    procedural: {kind: torus, major_radius: 0.08, minor_radius: 0.04, sections: [48, 24]}
    translation: [1.05, 0.2, 0.16]      # in the x-y plane: an "O" seen through the front wall
    deformation:
      - {type: stretch, axis: [0, 1, 0], amplitude: 0.2, preserve_volume: true,
         law: {type: sine, frequency: 2.0, phase: 1.5708}}     # stretched at t = 0: the top
    motion:
      type: keyframes
      keys:
        - {time: 0.0, translation: [0, 0.1, 0]}
        - {time: 0.25, translation: [0, 0, 0]}
        - {time: 0.5, translation: [0, 0.1, 0]}
        - {time: 0.75, translation: [0, 0, 0]}
        - {time: 1.0, translation: [0, 0.1, 0]}
  - name: sphere
    shape: mesh
    procedural: {kind: icosphere, radius: 0.07, subdivisions: 3}
    translation: [1.33, 0.1, 0.16]
    deformation:
      - {type: stretch, axis: [0, 1, 0], amplitude: 0.3, preserve_volume: true,
         law: {type: sine, frequency: 2.0, phase: -1.5708}}
    motion:
      type: keyframes
      keys:
        - {time: 0.0, translation: [0, 0, 0]}
        - {time: 0.25, translation: [0, 0.14, 0]}
        - {time: 0.5, translation: [0, 0, 0]}
        - {time: 0.75, translation: [0, 0.14, 0]}
        - {time: 1.0, translation: [0, 0, 0]}
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
