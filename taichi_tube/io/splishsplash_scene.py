"""A SPlisHSPlasH 2.19 scene (JSON) as our scene (YAML): ``taichi-tube import scene.json [-o scene.yaml]``.

What is carried over, with SPlisHSPlasH's defaults where the scene gives no value (its SceneLoader.cpp and
Simulation.cpp, read back from pysplishsplash 2.19.0: dt 0.001 s, CFL factor 0.5, max step 0.005 s, min 1e-4 s,
DFSPH maxError 0.01 %, maxErrorV 0.1 %, 100 iterations each, boundary method 2, density0 1000, XSPH 0):
- Configuration: particleRadius, gravitation, timeStepSize, cflMethod (0: fixed steps), cflFactor (its step is
  cflFactor 0.4 (2r) / v: our cfl = 0.4 cflFactor; cfl_wall 1, as it has no wall limit), cfl{Max,Min}TimeStepSize,
  stopAt, dataExportFPS, the DFSPH
  tolerances and divergence solver, boundaryHandlingMethod (0 akinci, 1 density_maps with its 26-point rule and
  cubic Lagrange cells, 2 volume_maps, 3 tube_maps at the bodies' tubeMapOrder) with its wall placement
  (boundary.wall_offset 0);
- Materials: density0 and the XSPH filter's coefficient (one fluid);
- FluidBlocks: the box scale * start + translation .. scale * end + translation, initialVelocity (denseMode 0:
  our lattice is SPlisHSPlasH's);
- FluidModels: the particle file (.bgeo, or any point file meshio reads) placed by R(axis, angle) (scale * x) +
  translation, as single particles;
- RigidBodies: OBJ meshes placed the same way (a mesh whose vertices are its bounding box's 8 corners, such as
  UnitBox.obj, becomes an analytic box), mapInvert as container, isDynamic with density, velocity, restitution and
  friction.
The fluid starts as sampled, as there (simulation.auto_settle false: no settling of a fluid that starts
compressed, e.g. a FluidBlock 2r off a volume-map floor, 33 % there).
Every other key, and every value that cannot be carried (another simulation method, a second fluid, a viscosity
model other than XSPH), is one line of :attr:`Imported.not_carried`, written as comments atop the YAML.
"""
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from taichi_tube.config.loading import name_from_stem

DFSPH = 4
BOUNDARY_METHODS = {0: "akinci", 1: "density_maps", 2: "volume_maps", 3: "tube_maps"}
SIMULATION_METHODS = {0: "WCSPH", 1: "PCISPH", 2: "PBF", 3: "IISPH", 4: "DFSPH", 5: "Projective Fluids", 6: "ICSPH"}
DEFAULT_END_TIME = 1.0          # SPlisHSPlasH runs until stopped; ours needs an end
DEFAULT_TUBE_MAP_ORDER = 2
DENSITY_MAP_NODES = 26          # SPlisHSPlasH's order-50 Gauss-Legendre rule (README: Boundary methods)
# why a key is not carried over (default: "not used by taichi_tube")
REASONS = {
    "numberOfStepsPerRenderUpdate": "a GUI setting", "cameraPosition": "a GUI setting", "cameraLookat": "a GUI setting",
    "pause": "a GUI setting", "pauseAt": "a GUI setting", "renderWalls": "a GUI setting", "color": "a GUI setting",
    "colorMapType": "a GUI setting", "colorField": "a GUI setting", "renderMinValue": "a GUI setting",
    "renderMaxValue": "a GUI setting", "renderMaxVelocity": "a GUI setting",
    "particleAttributes": "our frames carry output.fields", "enablePartioExport": "we write .vtu series",
    "enableVTKExport": "we write .vtu series", "enableRigidBodyExport": "we write solid series",
    "enableRigidBodyVTKExport": "we write solid series", "enableStateExport": "see output.checkpoint_every",
    "stateExportFPS": "see output.checkpoint_every", "enableZSort": "we sort by cell every simulation.sort_every steps",
    "kernel": "ours is the cubic spline", "gradKernel": "ours is the cubic spline's gradient",
    "minIterations": "ours is fixed at 2", "isWall": "every solid is a wall here",
    "mapThickness": "our solids have no shell thickness", "mapResolution": "our grids are spaced by map_spacing / grid",
    "samplingMode": "our boundary particles are Poisson-disk samples", "collisionObjectType": "our contacts use the SDF",
    "collisionObjectScale": "our contacts use the SDF", "invertSDF": "mapInvert sets container",
    "id": "our solids are named by their mesh file", "tubeMapOrder": "boundary.order is one for all solids",
}


class SceneImportError(ValueError):
    """A scene that cannot be converted at all (not JSON, 2D, no fluid)."""


@dataclass
class Imported:
    scene: dict
    not_carried: list[str] = field(default_factory=list)

    def yaml_text(self, source) -> str:
        head = [f"# Imported from {source} (a SPlisHSPlasH scene) by `taichi-tube import`.",
                "# boundary.wall_offset 0 is SPlisHSPlasH's wall placement (ours: 0.8, see the README)."]
        head += ["# not carried over:"] + [f"#   {line}" for line in self.not_carried] if self.not_carried else []
        body = yaml.safe_dump(self.scene, sort_keys=False, default_flow_style=None, width=120)
        return "\n".join(head) + "\n" + body


class _Keys:
    """One JSON mapping at ``where``: :meth:`take` the keys carried over; :meth:`rest` lists the others."""

    def __init__(self, where: str, data: dict, lines: list[str]):
        if not isinstance(data, dict):
            raise SceneImportError(f"{where}: expected a JSON object, got {type(data).__name__}")
        self.where, self.data, self.lines, self.used = where, data, lines, set()

    def take(self, key, default=None):
        self.used.add(key)
        return self.data.get(key, default)

    def drop(self, key, reason):
        """A key read but not carried over, with its reason."""
        self.used.add(key)
        if key in self.data:
            self.lines.append(f"{self.where}.{key} = {_short(self.data[key])}: {reason}")

    def rest(self):
        for key, value in self.data.items():
            if key not in self.used:
                self.lines.append(f"{self.where}.{key} = {_short(value)}: {REASONS.get(key, 'not used by taichi_tube')}")


def _short(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10 ** 6).strip()
    text = text[:-4].strip() if text.endswith("...") else text
    return text if len(text) <= 60 else text[:57] + "..."


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` radians about ``axis`` (normalised), as Eigen's AngleAxis."""
    a = np.asarray(axis, dtype=np.float64)
    norm = np.linalg.norm(a)
    if norm == 0 or angle == 0:
        return np.eye(3)
    x, y, z = a / norm
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def euler_xyz_deg(rotation) -> list[float]:
    """Angles (degrees) about the fixed x, y, z axes with rotation_matrix_xyz_deg(angles) = ``rotation``."""
    r = np.asarray(rotation)
    ay = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1 - 1e-12:
        ax, az = math.atan2(r[2, 1], r[2, 2]), math.atan2(r[1, 0], r[0, 0])
    else:                                            # gimbal lock: x and z turn about one axis; put it all in x
        ax, az = math.atan2(-r[1, 2], r[1, 1]), 0.0
    return [round(float(np.degrees(v)), 9) + 0.0 for v in (ax, ay, az)]         # + 0.0: no -0.0


def _vec(v) -> list[float]:
    return [float(c) for c in v]


def _placement(body: _Keys):
    """(R, scale, translation) of a FluidModel or RigidBody: x -> R (scale * x) + translation."""
    axis, angle = body.take("rotationAxis"), body.take("rotationAngle")
    rotation = np.eye(3) if axis is None or angle is None else axis_angle_matrix(axis, float(angle))
    if axis is not None and angle and abs(np.linalg.norm(axis) - 1) > 1e-9:
        body.lines.append(f"{body.where}.rotationAxis = {_short(axis)}: normalised (SPlisHSPlasH 2.19 builds its "
                          f"AngleAxis from the axis as given)")
    return rotation, np.asarray(body.take("scale", [1, 1, 1]), dtype=np.float64), \
        np.asarray(body.take("translation", [0, 0, 0]), dtype=np.float64)


def read_particles(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Positions (N, 3) and velocities (or None) of a particle file: .bgeo, or what meshio reads."""
    if path.suffix == ".bgeo":
        from taichi_tube.io.bgeo import read_bgeo
        data = read_bgeo(path)
        return data["position"], data.get("velocity")
    import meshio
    mesh = meshio.read(path)
    return np.asarray(mesh.points, dtype=np.float64), mesh.point_data.get("velocity")


def _mesh_path(path: Path, out_dir: Path) -> str:
    """The mesh file as the YAML names it: relative to the YAML's folder when that climbs at most one folder
    (a models/ folder beside the scenes), else absolute."""
    relative = os.path.relpath(path, out_dir)
    return relative if not relative.startswith(os.path.join("..", "..")) else str(path)


def _box_corners(vertices) -> tuple[np.ndarray, np.ndarray] | None:
    """(min, max) of a mesh whose distinct vertices are exactly its bounding box's 8 corners, else None."""
    v = np.unique(np.round(np.asarray(vertices, dtype=np.float64), 9), axis=0)
    lo, hi = v.min(axis=0), v.max(axis=0)
    on_corner = np.all(np.isclose(v, lo) | np.isclose(v, hi), axis=1)
    return (lo, hi) if len(v) == 8 and on_corner.all() else None


def convert(json_path, yaml_path=None) -> Imported:
    """The scene of SPlisHSPlasH's ``json_path`` in our YAML vocabulary; mesh paths relative to ``yaml_path``'s
    folder (default: the working directory)."""
    import json
    json_path = Path(json_path)
    try:
        doc = json.loads(json_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SceneImportError(f"{json_path}: cannot read it as JSON ({err})") from None
    lines: list[str] = []
    top = _Keys("scene", doc, lines)
    conf = _Keys("Configuration", top.take("Configuration", {}), lines)
    if conf.take("sim2D"):
        raise SceneImportError(f"{json_path}: a 2D scene (Configuration.sim2D); taichi_tube simulates 3D only")
    base = json_path.parent
    out_dir = (Path(yaml_path).parent if yaml_path else Path.cwd()).absolute()
    bodies, orders = _rigid_bodies(top.take("RigidBodies", []), base, out_dir, lines)
    fluid, viscosity = _fluid(top, base, lines)
    simulation = _simulation(conf, lines)
    simulation["viscosity"] = viscosity
    scene = {"name": name_from_stem(json_path.stem), "simulation": simulation, "fluid": fluid,
             "solids": bodies, "boundary": _boundary(conf, orders, lines),
             "output": {"fps": float(conf.take("dataExportFPS", 25.0))}}
    conf.rest()
    top.rest()
    return Imported(scene, lines)


def _simulation(conf: _Keys, lines) -> dict:
    method = conf.take("simulationMethod", DFSPH)
    if method != DFSPH:
        lines.append(f"Configuration.simulationMethod = {method} ({SIMULATION_METHODS.get(method, '?')}): runs as DFSPH, "
                     f"the one solver here")
    cfl_method = conf.take("cflMethod", 1)
    if cfl_method not in (0, 1):
        lines.append(f"Configuration.cflMethod = {cfl_method}: runs as 1 (CFL step size; no iteration-count control)")
    factor = float(conf.take("cflFactor", 0.5))
    if 0.4 * factor > 1:
        lines.append(f"Configuration.cflFactor = {factor}: our cfl is at most 1 (its 0.4 cflFactor); set to 1")
    ts_min, ts_max = float(conf.take("cflMinTimeStepSize", 1e-4)), float(conf.take("cflMaxTimeStepSize", 0.005))
    dt = float(conf.take("timeStepSize", 0.001))
    adaptive = cfl_method != 0
    # cfl_wall 1: SPlisHSPlasH's step has no separate limit on motion along wall normals (ours, 0.12 by default,
    # keeps impacts under 5 % compression; an imported scene keeps SPlisHSPlasH's step sequence).
    time_step = {"initial": dt, "min": min(ts_min, dt), "max": max(ts_max, dt), "cfl": min(0.4 * factor, 1.0),
                 "cfl_wall": 1.0, "adaptive": adaptive}
    dfsph = _Keys("Configuration.DFSPH", conf.take("DFSPH", {}), lines)
    solver = {"max_iterations": int(dfsph.take("maxIterations", 100)), "max_error": float(dfsph.take("maxError", 0.01)),
              "max_iterations_v": int(dfsph.take("maxIterationsV", 100)),
              "max_error_v": float(dfsph.take("maxErrorV", 0.1)),
              "divergence_solver": bool(dfsph.take("enableDivergenceSolver",
                                                   conf.take("enableDivergenceSolver", True)))}
    if dfsph.data.get("minIterations", 2) == 2:
        dfsph.used.add("minIterations")
    dfsph.rest()
    end = conf.take("stopAt")
    if end is None or end <= 0:
        lines.append(f"Configuration.stopAt: not given (SPlisHSPlasH runs until stopped): end_time {DEFAULT_END_TIME} s "
                     f"(give --end-time or --steps)")
    return {"particle_radius": float(conf.take("particleRadius", 0.025)),
            "end_time": float(end) if end and end > 0 else DEFAULT_END_TIME, "time_step": time_step,
            "gravity": _vec(conf.take("gravitation", [0, -9.81, 0])), "solver": solver,
            "auto_settle": False}


def _boundary(conf: _Keys, orders, lines) -> dict:
    code = conf.take("boundaryHandlingMethod", 2)
    if code not in BOUNDARY_METHODS:
        raise SceneImportError(f"Configuration.boundaryHandlingMethod = {code}: unknown; SPlisHSPlasH 2.19 has 0-3")
    method = BOUNDARY_METHODS[code]
    out = {"method": method, "wall_offset": 0.0}
    if method == "tube_maps":
        out["order"] = max(orders, default=DEFAULT_TUBE_MAP_ORDER)
        if len(set(orders)) > 1:
            lines.append(f"RigidBodies[*].tubeMapOrder = {sorted(set(orders))}: one order for all solids here, "
                         f"{out['order']}")
    elif orders:
        lines.append(f"RigidBodies[*].tubeMapOrder = {sorted(set(orders))}: boundary method {method} has no order")
    if method == "density_maps":
        out.update(quadrature_nodes=DENSITY_MAP_NODES, map_interpolation="cubic_lagrange")
    return out


def _fluid(top: _Keys, base: Path, lines) -> tuple[dict, dict]:
    """(fluid section, simulation.viscosity)"""
    materials = {}
    for i, m in enumerate(top.take("Materials", [])):
        materials.setdefault(m.get("id", "Fluid"), (i, m))
    blocks, particles, ids = [], [], []
    for i, raw in enumerate(top.take("FluidBlocks", [])):
        b = _Keys(f"FluidBlocks[{i}]", raw, lines)
        scale = np.asarray(b.take("scale", [1, 1, 1]), dtype=np.float64)
        shift = np.asarray(b.take("translation", [0, 0, 0]), dtype=np.float64)
        ends = [scale * np.asarray(b.take(k, [0, 0, 0]), dtype=np.float64) + shift for k in ("start", "end")]
        block = {"min": _vec(np.minimum(*ends)), "max": _vec(np.maximum(*ends))}
        velocity = b.take("initialVelocity")
        if velocity is not None and any(velocity):
            block["velocity"] = _vec(velocity)
        mode = b.take("denseMode", 0)
        if mode != 0:
            lines.append(f"FluidBlocks[{i}].denseMode = {mode}: sampled as denseMode 0 (a lattice of spacing 2r)")
        ids.append(b.take("id", "Fluid"))
        b.rest()
        blocks.append(block)
    for i, raw in enumerate(top.take("FluidModels", [])):
        m = _Keys(f"FluidModels[{i}]", raw, lines)
        rotation, scale, shift = _placement(m)
        ids.append(m.take("id", "Fluid"))
        velocity = m.take("initialVelocity")
        path = base / m.take("particleFile", "")
        try:
            x, v = read_particles(path)
        except Exception as err:
            lines.append(f"FluidModels[{i}].particleFile = {path.name}: cannot be read ({err}); left out")
            m.rest()
            continue
        x = (rotation @ (scale * x).T).T + shift
        if velocity is not None and any(velocity):
            v = np.broadcast_to(np.asarray(velocity, dtype=np.float64), x.shape)
        elif v is not None:
            v = (rotation @ np.asarray(v, dtype=np.float64).T).T
        particles += [{"position": _vec(p)} | ({"velocity": _vec(u)} if u is not None and np.any(u) else {})
                      for p, u in zip(x, v if v is not None else [None] * len(x))]
        m.rest()
    fluid, viscosity = {"density0": 1000.0}, {"method": "none"}
    used = list(dict.fromkeys(ids)) or ["Fluid"]
    if len(used) > 1:
        lines.append(f"FluidBlocks/FluidModels ids = {used}: one fluid here, with material {used[0]!r}'s values")
    index, material = materials.get(used[0], (None, {}))
    if index is not None:
        fluid["density0"], viscosity = _material(_Keys(f"Materials[{index}]", material, lines))
    for other, (j, _) in materials.items():
        if other != used[0]:
            lines.append(f"Materials[{j}] (id {other!r}): a second fluid's material; one fluid here")
    if blocks:
        fluid["blocks"] = blocks
    if particles:
        fluid["particles"] = particles
    return fluid, viscosity


def _material(m: _Keys) -> tuple[float, dict]:
    """(density0, simulation.viscosity) of the fluid's material."""
    density0 = float(m.take("density0", 1000.0))
    m.take("id")
    xsph = _Keys(f"{m.where}.XSPH", m.take("XSPH", {}), m.lines)
    coefficient = float(xsph.take("xsph", 0.0))
    xsph.drop("xsphBoundary", "our XSPH filter sums fluid neighbours only")
    xsph.rest()
    viscosity = {"method": "xsph", "coefficient": coefficient} if coefficient > 0 else {"method": "none"}
    method = m.take("viscosityMethod", 1)
    if method != 0:
        m.lines.append(f"{m.where}.viscosityMethod = {method}: a viscosity model we do not have (ours: the XSPH "
                       f"filter, {m.where}.XSPH.xsph)")
    m.rest()
    return density0, viscosity


def _rigid_bodies(raw_bodies, base: Path, out_dir: Path, lines) -> tuple[list[dict], list[int]]:
    """(solids, the bodies' tubeMapOrder values). Meshes are read unchecked here (the scene's validation checks
    them, naming the solid)."""
    import trimesh
    solids, orders = [], []
    for i, raw in enumerate(raw_bodies):
        b = _Keys(f"RigidBodies[{i}]", raw, lines)
        file = b.take("geometryFile")
        if file is None:
            lines.append(f"RigidBodies[{i}]: no geometryFile (a particle-sampled body); left out")
            b.rest()
            continue
        path = (base / file).resolve()
        rotation, scale, shift = _placement(b)
        container = bool(b.take("mapInvert", False))
        name = name_from_stem(f"{path.stem}_{i}")
        try:
            vertices = trimesh.load(str(path), force="mesh").vertices
        except Exception as err:                    # trimesh raises many kinds on a missing or corrupt file
            lines.append(f"RigidBodies[{i}].geometryFile = {file}: cannot be read ({err}); left out")
            b.rest()
            continue
        corners = _box_corners(vertices)
        angles = None if np.allclose(rotation, np.eye(3)) else euler_xyz_deg(rotation)
        if corners is not None and np.all(scale > 0):
            lo, hi = corners
            solid = {"name": name, "shape": "box", "center": _vec(rotation @ (scale * (lo + hi) / 2) + shift),
                     "half_extents": _vec(scale * (hi - lo) / 2)}
        else:
            # repair: SPlisHSPlasH's SDF accepts open meshes (its sphere.obj has 116 open edges), ours needs them closed
            solid = {"name": name, "shape": "mesh", "file": _mesh_path(path, out_dir), "scale": _vec(scale),
                     "translation": _vec(shift), "repair": True}
        if angles is not None:
            solid["rotation_deg"] = angles
        if container:
            solid["container"] = True
        if b.take("isDynamic", False):
            dynamic = {"density": float(b.take("density", 1000.0))}
            if "density" not in raw:
                lines.append(f"RigidBodies[{i}].density: not given; 1000 kg/m^3 here")
            for ours, theirs in (("velocity", "velocity"), ("angular_velocity", "angularVelocity")):
                if b.take(theirs) is not None and any(b.data[theirs]):
                    dynamic[ours] = _vec(b.data[theirs])
            for key in ("restitution", "friction"):
                if b.take(key) is not None:
                    dynamic[key] = float(b.data[key])
            solid["dynamic"] = dynamic
        else:
            for key in ("density", "velocity", "restitution", "friction"):
                b.drop(key, "a static solid's")
        if b.take("tubeMapOrder") is not None:
            orders.append(int(b.data["tubeMapOrder"]))
        b.rest()
        solids.append(solid)
    return solids, orders
