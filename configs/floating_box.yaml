# A 0.4 x 0.4 x 0.2 m box of density 500 floating in a tank (Archimedes: draft 0.100 m; at density
# 200, --set solids[1].dynamic.density=200: 0.040 m). It starts at the Archimedes draft below the
# water's nominal surface, held while the water settles; tools/floating.py measures where it settles.
simulation:
  particle_radius: 0.01
  end_time: 3.0
  time_step: {initial: 0.002, max: 0.004, cfl: 0.4}
  relax_steps: 200        # settle the lattice around the held box before t = 0
fluid:
  blocks:
    - {min: [-0.35, 0.0, -0.35], max: [0.35, 0.26, 0.35]}
solids:
  - {name: tank, shape: box, center: [0.0, 0.3, 0.0], half_extents: [0.35, 0.3, 0.35], container: true}
  - name: box
    shape: box
    center: [0.0, 0.25, 0.0]       # bottom 0.100 m below the nominal surface at y = 0.25
    half_extents: [0.2, 0.1, 0.2]
    dynamic: {density: 500, restitution: 0.0, friction: 0.4}
boundary: {method: tube_maps, order: 2}
output: {fps: 20}
