# Stress: dam_cylinder with the cylinder as a triangle mesh (a procedural cylinder, 0.7 m tall, through
# the tank's floor and lid).
simulation:
  particle_radius: 0.0125
  end_time: 1.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.5, 0.5]}
solids:
  - {name: tank, shape: box, center: [0.6, 0.3, 0.25], half_extents: [0.6, 0.3, 0.25], container: true}
  - name: pillar
    shape: mesh
    procedural: {kind: cylinder, radius: 0.1, height: 0.7, sections: 64}
    rotation_deg: [90, 0, 0]
    translation: [0.75, 0.3, 0.25]
boundary: {method: tube_maps, order: 2}
