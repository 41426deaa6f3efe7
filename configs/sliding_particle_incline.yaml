# The paper's Fig. 4: one particle slides down an inclined plane (a box tilted by 20 degrees), started
# at rest 0.15 h above its top face. With no friction or viscosity it should keep a steady distance to
# the face and gain speed at g sin(20 deg) = 3.36 m/s^2 (tools/trajectories.py slide): an implicit
# boundary is smooth along the face, boundary particles are bumps.
simulation:
  particle_radius: 0.025
  end_time: 0.8
  time_step: {initial: 0.001, max: 0.001, adaptive: false}
  viscosity: {method: none}
fluid:
  particles:
    - {position: [-1.4048, 0.5271, 0.0]}
solids:
  # top face through the origin, normal (sin 20, cos 20, 0): downhill is +x
  - {name: incline, shape: box, center: [-0.0855, -0.2349, 0.0], half_extents: [2.0, 0.25, 0.5],
     rotation_deg: [0.0, 0.0, -20.0]}
boundary: {method: tube_maps, order: 2}
output: {fps: 100}
