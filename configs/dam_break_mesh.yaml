# A dam break against a static triangle-mesh solid: a torus (procedural mesh) lying in the path.
# Its distance, normals and curvature come from a narrow-band grid built once in Taichi.
simulation:
  particle_radius: 0.015
  end_time: 1.5
  time_step: {initial: 0.001, max: 0.005, cfl: 0.4}
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.5, 0.7, 0.6]}
solids:
  - {name: tank, shape: box, center: [1.0, 0.6, 0.3], half_extents: [1.0, 0.6, 0.3], container: true}
  - name: ring
    shape: mesh
    procedural: {kind: torus, major_radius: 0.18, minor_radius: 0.07, sections: [96, 48]}
    rotation_deg: [90, 0, 0]
    translation: [1.2, 0.1, 0.3]
boundary: {method: tube_maps, order: 2}
output: {fps: 25}
