"""The scenes of tools/bench_suite.py, defined once and written for both simulators.

A :class:`BenchScene` is a box tank, one fluid block (sampled alike by both: SPlisHSPlasH's denseMode-0
lattice, tools/splishsplash.py fluid_block_positions, which our Scene.block_particle_counts copies),
the time stepping, and at most one obstacle: an analytic sphere or vertical cylinder (ours analytic, theirs
a fine triangle mesh of the same surface, written as an OBJ) or a mesh solid (our `shape: mesh` entry; theirs
the same placed triangles). :func:`our_yaml` gives our scene file, :func:`their_scene` SPlisHSPlasH's scene dict
(tools/splishsplash.py dam_break_scene plus the obstacle bodies and, for an adaptive step, its CFL keys).

Both: DFSPH, maxError 0.05 %, maxErrorV 0.1 %/s, XSPH 0.01, density 1000, h = 4 r, gravity -9.81 y.
Ours: Tube Maps order 2 (analytic solids exact, the mesh through its narrow-band grid).
Theirs: the boundary method and tube-map order of the variant (the tank and the obstacle alike), map cells of
one support radius (map_cell 1, as tools/bench_step.py).
"""
import dataclasses
import pathlib
import sys

import numpy as np
import yaml

TOOLS = pathlib.Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:
    sys.path.insert(0, str(TOOLS))
import splishsplash as sps  # noqa: E402  (tools/splishsplash.py)

MAX_ERROR, MAX_ERROR_V, XSPH = 0.05, 0.1, 0.01        # % and %/s, as tools/bench_step.py
CFL = 0.4                                              # ours: dt = cfl 2r / v_max; theirs: cflFactor 0.4 2r / v_max
EXPORT_FPS = 25.0                                      # frames per simulated second, whole-command runs
SPHERE_SUBDIVISIONS = 5                                # icosphere of 20480 faces: chord error 3e-4 R
CYLINDER_SECTIONS = 256                                # chord error R (1 - cos(pi / 256)) = 8e-5 R
MAP_CELL = 1.0                                         # SPlisHSPlasH map cell, support radii


@dataclasses.dataclass(frozen=True)
class BenchScene:
    name: str
    about: str
    radius: float                                      # particle radius r [m]
    tank: tuple                                        # ((x0, y0, z0), (x1, y1, z1)), fluid inside
    block: tuple                                       # the fluid block's corners
    dt: float = 0.002                                  # fixed step, or the adaptive step's maximum [s]
    adaptive: bool = False
    sphere: tuple | None = None                        # ((cx, cy, cz), R)
    cylinder: tuple | None = None                      # ((cx, cz), R): vertical, floor to ceiling
    mesh: dict | None = None                           # our `shape: mesh` solid entry, name included

    def particles(self) -> int:
        """Fluid particles of the block, SPlisHSPlasH's count (ours is the same: tests/test_bench_suite.py)."""
        return int(np.prod(sps.fluid_block_counts(*self.block, self.radius)))

    def with_particles(self, target: int) -> "BenchScene":
        """The same scene at the particle radius whose block holds about ``target`` particles (N ~ r^-3),
        named <first word of the name>_<count>."""
        scaled = dataclasses.replace(self, radius=self.radius * (self.particles() / target) ** (1.0 / 3.0))
        return dataclasses.replace(scaled, name=f"{self.name.split('_')[0]}_{_count_label(scaled.particles())}")


def _count_label(n: int) -> str:
    return f"{n / 1e3:.0f}k" if n < 1e6 else f"{n / 1e6:.1f}M"


TANK = ((0.0, 0.0, 0.0), (3.0, 2.0, 1.0))              # tools/bench_step.py's dam break
BLOCK = ((0.0, 0.0, 0.0), (1.2, 1.2, 1.0))
BULK = BenchScene("bulk_49k", "bulk dam break of tools/bench_step.py", 0.015, TANK, BLOCK)
# The quasi-2D slab: 4 particles across a 5-diameter gap in z, so every particle is within h = 4 r of a z wall;
# 50 x 40 x 4 = 8000 particles.
SLAB = BenchScene("slab_8k", "quasi-2D dam break slab, every particle within h of a wall", 0.0025,
                  ((0.0, 0.0, 0.0), (0.6, 0.3, 0.025)), ((0.0, 0.0, 0.0), (0.255, 0.205, 0.025)), adaptive=True)
SPHERE = dataclasses.replace(BULK, name="sphere_49k", about="bulk dam break hitting a sphere (ours analytic, "
                             "theirs an icosphere mesh)", sphere=((1.6, 0.25, 0.5), 0.2))
CYLINDER = dataclasses.replace(BULK, name="cylinder_49k", about="bulk dam break hitting a vertical cylinder (ours "
                               "analytic, theirs a mesh)", cylinder=((1.6, 0.5), 0.15))
# configs/dam_break_mesh.yaml (tank, block, torus) at the particle radius that gives about 50k particles.
_MESH_TORUS = {"name": "ring", "shape": "mesh",
               "procedural": {"kind": "torus", "major_radius": 0.18, "minor_radius": 0.07, "sections": [96, 48]},
               "rotation_deg": [90, 0, 0], "translation": [1.2, 0.1, 0.3]}
MESH = BenchScene("mesh_50k", "configs/dam_break_mesh.yaml (torus mesh) at about 50k particles", 0.015,
                  ((0.0, 0.0, 0.0), (2.0, 1.2, 0.6)), ((0.0, 0.0, 0.0), (0.5, 0.7, 0.6)),
                  mesh=_MESH_TORUS).with_particles(50_000)
# Near-solid share for the skip table's boundary rows: a block on the floor of a wide tank (about 5 % of the
# particles within h of the floor, none near another wall), and a slab 8 diameters thick (about 60 %).
NEAR_5 = BenchScene("near5_40k", "block on the floor of a wide tank: ~5 % of the particles within h of a solid",
                    0.015, ((0.0, 0.0, 0.0), (3.0, 2.0, 3.0)), ((1.0, 0.0, 1.0), (2.0, 1.2, 2.0)))
NEAR_60 = BenchScene("near60_7k", "slab 8 diameters thick: ~60 % of the particles within h of a solid", 0.0025,
                     ((0.0, 0.0, 0.0), (0.6, 0.3, 0.04)), ((0.0, 0.0, 0.0), (0.2, 0.14, 0.04)), adaptive=True)

SUITE = {s.name: s for s in (SLAB, BULK, BULK.with_particles(200_000), SPHERE, CYLINDER, MESH)}
SKIP_SCENES = {s.name: s for s in (NEAR_5, NEAR_60)}
SCALE_POINTS = (10_000, 50_000, 200_000, 400_000)


def _box(lo, hi) -> dict:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return {"center": [float(c) for c in (lo + hi) / 2], "half_extents": [float(e) for e in (hi - lo) / 2]}


def our_solids(scene: BenchScene) -> list[dict]:
    solids = [{"name": "tank", "shape": "box", **_box(*scene.tank), "container": True}]
    if scene.sphere is not None:
        center, radius = scene.sphere
        solids.append({"name": "sphere", "shape": "sphere", "center": list(center), "radius": radius})
    if scene.cylinder is not None:
        (cx, cz), radius = scene.cylinder
        solids.append({"name": "cylinder", "shape": "cylinder", "center": [cx, 0.0, cz], "axis": [0.0, 1.0, 0.0],
                       "radius": radius})
    if scene.mesh is not None:
        solids.append(dict(scene.mesh))
    return solids


def our_scene_dict(scene: BenchScene, steps: int = 100) -> dict:
    """Our scene (config/schema.py Scene) as a dict; end_time covers ``steps`` steps of the largest dt."""
    # cfl_wall 1: SPlisHSPlasH's CFL step alone (no wall-normal limit), so both take the same step sequence and
    # ms per step compares like with like (our default 0.12 takes more, easier steps near walls).
    step = ({"initial": min(0.001, scene.dt), "min": 1e-5, "max": scene.dt, "cfl": CFL, "cfl_wall": 1.0,
             "adaptive": True}
            if scene.adaptive else {"initial": scene.dt, "min": scene.dt, "max": scene.dt, "adaptive": False})
    return {
        "name": scene.name,
        "simulation": {"particle_radius": scene.radius, "end_time": round((steps + 1) * scene.dt, 9),
                       "time_step": step, "precision": "f32",
                       "solver": {"max_error": MAX_ERROR, "max_error_v": MAX_ERROR_V},
                       "viscosity": {"method": "xsph", "coefficient": XSPH}},
        "fluid": {"blocks": [{"min": list(scene.block[0]), "max": list(scene.block[1])}]},
        "solids": our_solids(scene),
        "boundary": {"method": "tube_maps", "order": 2},
        "output": {"fps": EXPORT_FPS},
    }


def our_yaml(scene: BenchScene, steps: int = 100) -> str:
    return yaml.safe_dump(our_scene_dict(scene, steps), sort_keys=False)


def obstacle_mesh(scene: BenchScene):
    """The obstacle as world-space (vertices, faces) for SPlisHSPlasH, or None: the analytic sphere and
    cylinder meshed finely (the cylinder 4 h past the tank's floor and ceiling), the mesh solid as our
    config places it."""
    from taichi_tube.geometry.transforms import transform_vertices
    from taichi_tube.io.meshes import procedural_mesh
    if scene.sphere is not None:
        center, radius = scene.sphere
        v, f = procedural_mesh("icosphere", radius=radius, subdivisions=SPHERE_SUBDIVISIONS)
        return v + np.asarray(center), f
    if scene.cylinder is not None:
        (cx, cz), radius = scene.cylinder
        (_, y0, _), (_, y1, _) = scene.tank
        margin = 16.0 * scene.radius
        v, f = procedural_mesh("cylinder", radius=radius, height=y1 - y0 + 2 * margin, sections=CYLINDER_SECTIONS)
        return transform_vertices(v, (1.0, 1.0, 1.0), (90.0, 0.0, 0.0), (cx, (y0 + y1) / 2, cz)), f
    if scene.mesh is not None:
        from taichi_tube.config.mesh import MeshSolidConfig
        return MeshSolidConfig.model_validate(scene.mesh).load()
    return None


def write_obj(path, vertices, faces) -> pathlib.Path:
    path = pathlib.Path(path)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def their_scene(scene: BenchScene, method: int, order: int, folder, export: bool = False) -> dict:
    """SPlisHSPlasH's scene dict; the obstacle's OBJ is written into ``folder``. ``export``: VTK frames of the
    fluid at EXPORT_FPS (the whole-command runs; ours writes its frames at the same rate)."""
    out = sps.dam_break_scene(particle_radius=scene.radius, tank_min=scene.tank[0], tank_max=scene.tank[1],
                              block_min=scene.block[0], block_max=scene.block[1], boundary_method=method,
                              time_step=min(0.001, scene.dt) if scene.adaptive else scene.dt,
                              max_error=MAX_ERROR, max_error_v=MAX_ERROR_V, xsph=XSPH, map_cell=MAP_CELL,
                              tube_map_order=order, tank_tube_map_order=order)
    config = out["Configuration"]
    if scene.adaptive:        # SPlisHSPlasH's CFL: dt = cflFactor 0.4 2r / v_max (Simulation.cpp), capped
        config.update(cflMethod=1, cflFactor=CFL / 0.4, cflMaxTimeStepSize=scene.dt, cflMinTimeStepSize=1e-5)
    if export:
        config.update(enableVTKExport=True, dataExportFPS=EXPORT_FPS, particleAttributes="velocity;density")
    mesh = obstacle_mesh(scene)
    if mesh is not None:
        vertices, faces = mesh
        path = write_obj(pathlib.Path(folder) / f"{scene.name}_obstacle.obj", vertices, faces)
        resolution = sps.default_map_resolution(vertices.min(axis=0), vertices.max(axis=0), 4.0 * scene.radius,
                                                MAP_CELL)
        out["RigidBodies"].append(sps._rigid_body(path.resolve(), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), is_wall=False,
                                                  invert=False, resolution=resolution, tube_map_order=order))
    return out


def parse_variant(text: str) -> tuple[int, int]:
    """'3:2' -> (3, 2) (tube maps, order 2); '1' -> (1, 0) (density maps; the order is unused)."""
    method, _, order = text.partition(":")
    try:
        m, o = int(method), int(order or 0)
    except ValueError:
        raise ValueError(f"SPlisHSPlasH variant {text!r}: give METHOD[:ORDER], e.g. 3:2 or 1") from None
    if m not in sps.BOUNDARY_METHODS or o not in (0, 1, 2):
        raise ValueError(f"SPlisHSPlasH variant {text!r}: method one of {sorted(sps.BOUNDARY_METHODS)}, order 0-2")
    return m, o


def variant_label(method: int, order: int) -> str:
    return {0: "akinci", 1: "density maps", 2: "volume maps"}.get(method, f"tube maps o{order}")
