"""The stress scenes: YAML files in configs/stress/ plus overrides, one list for the tool and the tests.

``full`` size is the file as written; ``ci`` size makes the particles larger until the scene has at
most about CI_PARTICLES (the radius scaled by the cube root of the count ratio: the lattice's count
goes with r^-3; scenes sharing a build share the largest such radius), same solids, same motions,
run for CI_STEPS steps.
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_tube.config import load_scene
from taichi_tube.sim import restart_key
from taichi_tube.solids.animated import PrescribedMotion

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs" / "stress"
CI_PARTICLES = 800
CI_STEPS = 60
SPEED_SAMPLES = 16       # instants over the run at which a moving solid's surface speed is sampled


@dataclass(frozen=True)
class StressScene:
    name: str
    file: str                          # in configs/stress/
    overrides: tuple = ()              # key.path=value, as --set
    thin: str | None = None            # a box solid thinner than r dividing the tank: fluid beyond it leaked


def _dam(dt_ms, cfl):
    return StressScene(f"dam_break_dt{dt_ms}_cfl{cfl}", "dam_break.yaml",
                       (f"simulation.time_step.max={dt_ms / 1000}", f"simulation.time_step.cfl={cfl}"))


SCENES = (
    _dam(5, 0.4), _dam(5, 0.9), _dam(10, 0.4), _dam(10, 0.9),
    StressScene("full_tank", "full_tank.yaml"),
    StressScene("column_box", "column_box.yaml"),
    StressScene("column_cylinder", "column_cylinder.yaml"),
    StressScene("column_sphere", "column_sphere.yaml"),
    StressScene("paddle", "paddle.yaml"),
    StressScene("pillar_orbit", "pillar_orbit.yaml"),
    StressScene("thin_plate", "thin_plate.yaml", thin="plate"),
    StressScene("throw_sphere", "throw_sphere.yaml"),
    StressScene("dam_cylinder", "dam_cylinder.yaml"),
    StressScene("mesh_paddle", "mesh_paddle.yaml"),
    StressScene("mesh_throw_sphere", "mesh_throw_sphere.yaml"),
    StressScene("mesh_dam_cylinder", "mesh_dam_cylinder.yaml"),
)
BY_NAME = {s.name: s for s in SCENES}


def load(entries, size: str = "full", extra=()) -> list:
    """The validated scenes of ``entries`` at ``size`` ("full" or "ci"), with ``extra`` overrides last. At
    "ci" size, scenes that share a build at full size (sim.restart_key) get one radius, the largest any
    of them needs, so they share it at "ci" size too."""
    if size not in ("full", "ci"):
        raise ValueError(f"size: 'full' or 'ci', got {size!r}")
    overrides = [[*entry.overrides, f"name={entry.name}", *extra] for entry in entries]
    scenes = [load_scene(CONFIG_DIR / entry.file, over) for entry, over in zip(entries, overrides)]
    if size == "full":
        return scenes
    radius = {}
    for scene in scenes:
        needed = scene.simulation.particle_radius * max(scene.n_fluid_particles() / CI_PARTICLES, 1.0) ** (1.0 / 3.0)
        key = restart_key(scene)
        radius[key] = max(radius.get(key, 0.0), needed)
    return [load_scene(CONFIG_DIR / entry.file, over + [f"simulation.particle_radius={radius[restart_key(scene)]:.6g}"])
            for entry, over, scene in zip(entries, overrides, scenes)]


def _up(scene) -> np.ndarray:
    g = np.asarray(scene.simulation.gravity, dtype=np.float64)
    return -g / np.linalg.norm(g)


def drop_height(scene, x0) -> float:
    """H: the fluid's highest initial point (positions ``x0``) above the lowest point of the containers
    (of the fluid when there is none), along -g."""
    up = _up(scene)
    flo, fhi = np.min(x0, axis=0), np.max(x0, axis=0)
    containers = [s.bounds(flo, fhi) for s in scene.solids if s.container]
    bottom = min((float(np.min(_corners(lo, hi) @ up)) for lo, hi in containers), default=float(np.min(x0 @ up)))
    return float(np.max(x0 @ up)) - bottom


def solid_speed(scene, x0) -> float:
    """The fastest prescribed surface speed: each moving solid's velocity at the corners of its box,
    sampled at SPEED_SAMPLES instants of the run (rotations: the corner farthest from the axis)."""
    flo, fhi = np.min(x0, axis=0), np.max(x0, axis=0)
    fastest = 0.0
    for solid in scene.solids:
        motion = PrescribedMotion(solid.motion)
        if not motion.moving:
            continue
        corners = _corners(*solid.bounds(flo, fhi))
        for t in np.linspace(0.0, scene.simulation.end_time, SPEED_SAMPLES):
            (R, c), (v, w) = motion.pose(t), motion.velocity(t)
            p = corners @ R.T + c
            fastest = max(fastest, float(np.max(np.linalg.norm(v + np.cross(w, p - c), axis=1))))
    return fastest


def speed_scale(scene, x0, v0) -> float:
    """U = max(sqrt(|v0|^2 + 2 |g| H), the fastest solid surface): the largest speed the scene's gravity,
    initial velocities and prescribed solids can give the fluid (a splash may exceed it a little)."""
    g = float(np.linalg.norm(scene.simulation.gravity))
    fall = np.sqrt(float(np.max(np.sum(v0 * v0, axis=1))) + 2.0 * g * drop_height(scene, x0))
    return max(fall, solid_speed(scene, x0))


def thin_wall(scene, entry: StressScene):
    """(centre, unit normal toward the far side, half thickness) of the entry's thin box solid, the far
    side the one the fluid does not start on; None without a thin wall."""
    if entry.thin is None:
        return None
    solid = next((s for s in scene.solids if s.name == entry.thin), None)
    if solid is None or solid.shape != "box":
        raise ValueError(f"stress scene {entry.name!r}: thin = {entry.thin!r} must name a box solid of the scene")
    axis = int(np.argmin(solid.half_extents))
    normal = solid.rotation()[:, axis]
    center = np.asarray(solid.center, dtype=np.float64)
    start = np.mean([np.add(b.min, b.max) / 2 for b in scene.fluid.blocks], axis=0)
    if (start - center) @ normal > 0:
        normal = -normal
    return center, normal, float(solid.half_extents[axis])


def _corners(lo, hi) -> np.ndarray:
    return np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)], dtype=np.float64)
