"""The ``validate`` command's human summary of a scene."""
from taichi_tube.config.loading import load_scene
from taichi_tube.config.schema import METHOD_KEYS
from taichi_tube.config.resources import estimate, summary_line


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def _describe_motion(motion, shape=None) -> str:
    if shape == "soft":
        return "moved by its XPBD dynamics"
    if motion is None or motion.type == "static":
        return "static"
    if motion.type == "translate":
        return f"translate v={_vec(motion.velocity)} m/s"
    if motion.type == "rotate":
        return f"rotate {motion.angular_velocity:g} rad/s about {_vec(motion.axis)} through {_vec(motion.center)}"
    return f"keyframes ({len(motion.keys)} keys, {motion.keys[0].time}..{motion.keys[-1].time} s)"


def _describe_dynamic(solid) -> str:
    d = solid.dynamic
    mass = solid.body_density() * solid.mass_properties().volume
    return (f"dynamic: density {solid.body_density():.4g} kg/m^3, mass {mass:.4g} kg, restitution {d.restitution:g}, "
            f"friction {d.friction:g}")


def _describe_shape(solid) -> str:
    if solid.shape == "soft":
        body, m = solid.body(), solid.material
        return (f"soft ({len(body.tets)} tets, {len(body.surface_faces)} surface triangles, density {m.density:g} "
                f"kg/m^3, E {m.youngs_modulus:g} Pa, {solid.substeps} substeps, coupling {solid.coupling.rule})")
    if solid.shape != "mesh":
        return solid.shape
    origin = (str(solid.file) if solid.file is not None else f"procedural {solid.procedural.kind}"
              if solid.procedural is not None else "from its frames")
    text = f"mesh {origin} ({len(solid.load()[1])} triangles)"
    if solid.deformation is not None:
        text += (f", deforming ({solid.deformation_model().describe()}, refreshed every step)" if solid.deforms
                 else f", statically deformed ({', '.join(d.type for d in solid.deformation)}, baked at load)")
    return text


def validate(path, overrides: list[str] | None = None) -> str:
    """Load the scene and return a human summary; raises :class:`ConfigError` like load_scene."""
    s = load_scene(path, overrides)
    sim = s.simulation
    lo, hi = s.domain_bounds()
    lines = [
        f"{s.source}: scene {s.name!r} is valid",
        f"  particles: radius {sim.particle_radius:g} m, support radius h {s.support_radius:g} m, "
        f"mass {s.particle_mass:g} kg (rho0 {s.fluid.density0:g} kg/m^3), ~{s.n_fluid_particles()} fluid particles",
        f"  time: end {sim.end_time:g} s, dt {sim.time_step.initial:g} s"
        f"{' adaptive' if sim.time_step.adaptive else ''} (CFL estimate {s.time_step_estimate():g} s), "
        f"{sim.precision} on {sim.arch}",
        f"  domain: {_vec(lo)} .. {_vec(hi)} ({'derived' if sim.domain is None else 'given'})",
    ]
    for i, (b, c) in enumerate(zip(s.fluid.blocks, s.block_particle_counts())):
        lines.append(f"  fluid.blocks[{i}]: {_vec(b.min)} .. {_vec(b.max)}, {c[0]}x{c[1]}x{c[2]} particles")
    if s.fluid.particles:
        lines.append(f"  fluid.particles: {len(s.fluid.particles)} single particles")
    for s_ in s.solids:
        lines.append(f"  solid {s_.name!r}: {_describe_shape(s_)}{' (container)' if s_.container else ''}, "
                     f"{_describe_dynamic(s_) if s_.dynamic is not None else _describe_motion(s_.motion, s_.shape)}")
    b = s.boundary
    own = "".join(f", {key.replace('_', ' ')} {getattr(b, key)}" for key, methods in METHOD_KEYS.items()
                  if b.method in methods)                  # the method's own settings only
    lines.append(f"  boundary: {b.method}{own}, curvature threshold {b.curvature_threshold:g}")
    fields = ", ".join(s.output.fields) or "none"
    every = s.output.checkpoint_every
    checkpoints = "" if every is None else f", a checkpoint every {every} frames (newest {s.output.checkpoint_keep} kept)"
    lines.append(f"  output: {s.output_directory} at {s.output.fps:g} fps, fields {fields}{checkpoints}")
    lines.append(summary_line(estimate(s)))
    lines += [f"  warning: {w}" for w in s.warnings()]
    return "\n".join(lines)
