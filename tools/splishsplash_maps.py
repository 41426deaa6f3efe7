"""SPlisHSPlasH 2.19.0's boundary maps on one mesh obstacle: build times, and rho_B at chosen points.

    python tools/splishsplash_maps.py times --mesh icosphere:4 icosphere:5 dragon --radius 0.025 --resolution 20 20 20
    python tools/splishsplash_maps.py times --mesh icosphere:5 --h-over-r 0.1 --cell 0.5
    python tools/splishsplash_maps.py accuracy --subdivisions 5 --h-over-r 0.1 --cell 0.5

The body is one static rigid body with the fluid outside (isWall false, mapInvert false, mapThickness
0, no translation, scale 1). Every map is built from scratch in a fresh child process
(tools/splishsplash.py's run_scene, --no-cache).

* `map_construction_times(mesh, r, resolution, methods)`: SPlisHSPlasH's own timers, "SDF Construction"
  and the map's ("Density Map Construction" for method 1, "Volume Map Construction" 2, "Tube Map
  Construction" 3), plus the wall time of the boundary initialisation around them, one run per method.
* `boundary_density_at(mesh, r, resolution, method, order, points)`: the per-particle rho_B / rho0 that
  method 1 (Koschier 2017) or 3 (Nogina & Sellan 2026, `tubeMapOrder`) hands the density sum, at
  fluid particles placed on `points` with an ASCII Partio .pda file (z-sort off, so particle i is
  point i). The value is the one computed in step 0 of a WCSPH run with zero gravity, zero velocity
  and a 1e-7 s time step, so no particle moves measurably before or during that step: both are
  checked (positions read back after initialisation and after the step). WCSPH computes rho_B
  first thing in its step, as DFSPH does; the two give identical values at step 0 (checked).
* `boundary_volume_at(mesh, r, resolution, points)`: method 2's (Bender 2019 volume maps) per-particle
  boundary particle, its volume V_B (getBoundaryVolume) and position x_b (getBoundaryXj), read the same
  way (tools/volume_map_fidelity.py compares them with ours).
* `accuracy_table(...)`: those values around a unit icosphere against the exact sphere integral
  (taichi_tube.reference.ground_truth.rho_b_sphere), d measured from the true sphere.

Facts of 2.19.0 this relies on (read from its log, see run_scene's "maps"; SimulatorBase.cpp):
a rigid body without "mapResolution" gets 20 x 20 x 20 cells; a map's domain is the mesh box grown
by 8 h (+ mapThickness) per side; maps are Discregrid cubic Lagrange grids, 32 nodes per cell
(8 corners, 2 per edge). Koschier 2017 (TimeStep.cpp) reads its map only where the mesh SDF is in
(0.1 r, h) and takes a value <= 1e-6 (cubic-interpolation undershoot) as 0; where the SDF is
<= 0.1 r it sets rho_B = 0 and moves the particle along the normal by min(-SDF, 50 r dt), i.e. onto
the surface when 0 < SDF <= 0.1 r. In 2.19.0 rho_B is the plain integral of gamma(Phi) W,
gamma(s) = 1 - 5 s / h (s < h / 5), with no 0.8 factor.
"""
import argparse
import json
import math
import pathlib
import sys
import tempfile

import numpy as np

if str(pathlib.Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import splishsplash as sps  # noqa: E402  (the sibling runner: child process, LD_PRELOAD, timers)

DEFAULT_MAP_RESOLUTION = (20, 20, 20)   # BoundaryParameterObject's default (logged "Set SDF resolution")
MAP_MARGIN_H = 8.0                      # map domain = mesh box + 8 h per side (SimulatorBase.cpp)
MAP_PHASES = {1: "Density Map Construction", 2: "Volume Map Construction", 3: "Tube Map Construction"}
SDF_PHASE = "SDF Construction"
WCSPH = 0                               # Configuration.simulationMethod
PROBE_TIME_STEP = 1e-7                  # [s]; a particle moves ~ a dt^2 in the step that reads rho_B
DENSITY_METHODS = (1, 3)                # the methods with a per-particle rho_B
VARIANTS = ((1, 0), (3, 0), (3, 1), (3, 2))   # (method, tubeMapOrder); the order is unused by method 1


# ----------------------------------------------------------------------------- meshes and grids

def icosphere_obj(subdivisions: int, folder, radius: float = 1.0) -> pathlib.Path:
    """Write trimesh's icosphere (20 * 4^subdivisions faces, vertices on the sphere) as OBJ."""
    import trimesh
    if not isinstance(subdivisions, int) or not 0 <= subdivisions <= 8:
        raise ValueError(f"subdivisions must be an int in [0, 8], got {subdivisions!r}")
    path = pathlib.Path(folder) / f"icosphere_{subdivisions}.obj"
    trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius).export(path)
    return path


def resolve_mesh(spec: str, folder) -> pathlib.Path:
    """'icosphere:N' (written to folder), 'dragon' (the wheel's Dragon_50k.obj) or an OBJ/PLY path."""
    if spec.startswith("icosphere:"):
        return icosphere_obj(int(spec.split(":", 1)[1]), folder)
    if spec == "dragon":
        return sps.data_dir() / "models" / "Dragon_50k.obj"
    path = pathlib.Path(spec)
    if not path.is_file():
        raise ValueError(f"mesh {spec!r} is neither 'icosphere:N', 'dragon' nor an existing file")
    return path


def mesh_info(mesh_path):
    """(box min, box max, number of faces) of the mesh file."""
    import trimesh
    mesh = trimesh.load(mesh_path, force="mesh")
    return mesh.bounds[0], mesh.bounds[1], len(mesh.faces)


def map_domain(mesh_path, support_radius):
    """The map's box: the mesh box grown by 8 h per side (mapThickness 0)."""
    lo, hi, _ = mesh_info(mesh_path)
    return lo - MAP_MARGIN_H * support_radius, hi + MAP_MARGIN_H * support_radius


def resolution_for_cell(mesh_path, support_radius, cell):
    """Cells per axis so that every map cell is <= cell * h (cell in support radii)."""
    if not cell > 0:
        raise ValueError(f"cell (map cell size in support radii h) must be > 0, got {cell}")
    lo, hi, _ = mesh_info(mesh_path)
    return sps.default_map_resolution(lo, hi, support_radius, cell)


def map_nodes(resolution) -> int:
    """Nodes of a cubic Lagrange grid of n cells per axis: the (n+1)^3 corners and 2 nodes per edge."""
    n = np.asarray(resolution, dtype=np.int64)
    corners = np.prod(n + 1)
    edges = sum(n[a] * np.prod(np.delete(n + 1, a)) for a in range(3))
    return int(corners + 2 * edges)


def _resolution(resolution):
    """None (SPlisHSPlasH's default), n, or (nx, ny, nz) -> None or a list of three positive ints."""
    if resolution is None:
        return None
    res = [int(resolution)] * 3 if np.ndim(resolution) == 0 else [int(n) for n in resolution]
    if len(res) != 3 or min(res) < 1:
        raise ValueError(f"resolution must be None, a positive int or three positive ints, got {resolution!r}")
    return res


# ----------------------------------------------------------------------------- scenes

def write_pda(path, points) -> pathlib.Path:
    """ASCII Partio particle file with one attribute, position (Partio's PDA reader/writer format)."""
    pts = np.asarray(points, dtype=float)
    lines = ["ATTRIBUTES", " position", "TYPES", " V", f"NUMBER_OF_PARTICLES: {len(pts)}", "BEGIN DATA"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in pts]
    pathlib.Path(path).write_text("\n".join(lines) + "\n")
    return pathlib.Path(path)


def obstacle_scene(mesh_path, particle_radius, resolution, method, tube_map_order, particle_file,
                   *, time_step=PROBE_TIME_STEP, density0=1000.0) -> dict:
    """SPlisHSPlasH scene: the mesh as a static obstacle, fluid particles read from particle_file,
    WCSPH, zero gravity, fixed time step, no z-sort. resolution None leaves "mapResolution" out."""
    if not particle_radius > 0:
        raise ValueError(f"particle_radius must be > 0, got {particle_radius}")
    if method not in MAP_PHASES:
        raise ValueError(f"method must be a map method, one of {sorted(MAP_PHASES)} "
                         f"({ {k: sps.BOUNDARY_METHODS[k] for k in MAP_PHASES} }), got {method!r}")
    if tube_map_order not in (0, 1, 2):
        raise ValueError(f"tube_map_order must be 0, 1 or 2, got {tube_map_order!r}")
    res = _resolution(resolution)
    body = sps._rigid_body(pathlib.Path(mesh_path).resolve(), (0, 0, 0), (1, 1, 1), is_wall=False,
                           invert=False, resolution=res or DEFAULT_MAP_RESOLUTION,
                           tube_map_order=tube_map_order)
    if res is None:
        del body["mapResolution"]
    return {
        "Configuration": {"particleRadius": float(particle_radius), "simulationMethod": WCSPH,
                          "gravitation": [0.0, 0.0, 0.0], "timeStepSize": float(time_step), "cflMethod": 0,
                          "boundaryHandlingMethod": int(method), "enableZSort": False,
                          "numberOfStepsPerRenderUpdate": 1},
        "Materials": [{"id": "Fluid", "density0": float(density0), "viscosityMethod": sps.NO_VISCOSITY}],
        "RigidBodies": [body],
        "FluidModels": [{"id": "Fluid", "particleFile": str(pathlib.Path(particle_file).resolve()),
                         "translation": [0, 0, 0], "scale": [1, 1, 1]}],
    }


def _run(mesh_path, particle_radius, resolution, method, tube_map_order, points, *, threads, boundary_density):
    with tempfile.TemporaryDirectory(prefix="splishsplash_maps_") as tmp:
        pda = write_pda(pathlib.Path(tmp) / "points.pda", points)
        scene = obstacle_scene(mesh_path, particle_radius, resolution, method, tube_map_order, pda)
        return sps.run_scene(scene, 1, threads=threads, positions=boundary_density,
                             boundary_density=boundary_density)


def _map_readback(result):
    if len(result["maps"]) != 1 or "resolution" not in result["maps"][0]:
        raise RuntimeError(f"expected one map in SPlisHSPlasH's log, found {result['maps']}")
    return result["maps"][0]


# ----------------------------------------------------------------------------- measurements

def map_construction_times(mesh_path, particle_radius, resolution=None, methods=(1, 2, 3),
                           tube_map_order=2, *, threads=2) -> dict:
    """Build the maps of `mesh_path` at particle radius r (h = 4r), one fresh run per method.

    resolution: None (SPlisHSPlasH's default, 20^3), n or (nx, ny, nz) cells per axis.
    Returns {"mesh", "n_faces", "particle_radius", "support_radius", "resolution" (as SPlisHSPlasH
    logged it), "domain_min", "domain_max", "cell" (m per axis), "cell_over_h", "n_nodes",
    "methods": {method: {"SDF Construction": ms, <its map phase>: ms, "boundary_init_ms": wall time of
    SPlisHSPlasH's deferred initialisation, which builds the map (SDF and map included)}}}.
    """
    if not methods or any(m not in MAP_PHASES for m in methods):
        raise ValueError(f"methods must be a non-empty subset of {sorted(MAP_PHASES)}, got {methods!r}")
    h = 4.0 * particle_radius
    lo, hi, n_faces = mesh_info(mesh_path)
    probe = (hi + h)[None, :]                      # one fluid particle, in the map, clear of the mesh
    out = {"mesh": str(mesh_path), "n_faces": n_faces, "particle_radius": particle_radius, "support_radius": h,
           "methods": {}}
    for method in methods:
        res = _run(mesh_path, particle_radius, resolution, method, tube_map_order, probe,
                   threads=threads, boundary_density=False)
        grid = _map_readback(res)
        phase = MAP_PHASES[method]
        # the SDF time is a log line for volume maps, an averaged timer for the other two
        timed = dict(res["logged_ms"], **{k: v["total_ms"] for k, v in res["init_timers"].items()})
        if phase not in timed or SDF_PHASE not in timed:
            raise RuntimeError(f"SPlisHSPlasH timed no {phase!r} / {SDF_PHASE!r} for method {method}: {timed}")
        out["methods"][method] = {SDF_PHASE: timed[SDF_PHASE], phase: timed[phase],
                                  "boundary_init_ms": 1e3 * res["init_s"]["boundary"]}
        cell = (np.array(grid["domain_max"]) - grid["domain_min"]) / grid["resolution"]
        out.update(resolution=grid["resolution"], domain_min=grid["domain_min"], domain_max=grid["domain_max"],
                   cell=cell.tolist(), cell_over_h=(cell / h).tolist(), n_nodes=map_nodes(grid["resolution"]))
    return out


def boundary_density_at(mesh_path, particle_radius, resolution, method, tube_map_order, points,
                        *, threads=2) -> np.ndarray:
    """SPlisHSPlasH's rho_B / rho0 of method 1 or 3 at points (N, 3) around the mesh, shape (N,)."""
    return _boundary_density(mesh_path, particle_radius, resolution, method, tube_map_order, points,
                             threads=threads)[0]


def _boundary_density(mesh_path, particle_radius, resolution, method, tube_map_order, points, *, threads=2):
    """(rho_B (N,), map build ms, the map as logged) -- see boundary_density_at."""
    if method not in DENSITY_METHODS:
        raise ValueError(f"method must be 1 (Koschier 2017) or 3 (Nogina & Sellan 2026), the methods "
                         f"with a per-particle boundary density; got {method!r}")
    res = _probe(mesh_path, particle_radius, resolution, method, tube_map_order, points, threads=threads)
    return res["rho_b"][0], res["logged_ms"].get(MAP_PHASES[method], math.nan), _map_readback(res)


def boundary_volume_at(mesh_path, particle_radius, resolution, points, *, threads=2):
    """SPlisHSPlasH's volume map (method 2, Bender 2019) at points (N, 3) around the mesh: (V_B (N,) [m^3],
    x_b (N, 3), the boundary particle each fluid particle sees, map build ms, the map as logged); V_B = 0
    where the SDF is outside (0, h). Its rho_B / rho0 is V_B W(x - x_b)."""
    res = _probe(mesh_path, particle_radius, resolution, 2, 0, points, threads=threads)
    return (res["boundary_volume"][0], res["boundary_xj"][0], res["logged_ms"].get(MAP_PHASES[2], math.nan),
            _map_readback(res))


def _probe(mesh_path, particle_radius, resolution, method, tube_map_order, points, *, threads):
    """One step of the obstacle scene with fluid particles on points, checked to be the points in order and
    not to have moved while the boundary values were read; run_scene's result."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError(f"points must be a finite (N, 3) array with N >= 1, got shape {pts.shape}")
    lo, hi = map_domain(mesh_path, 4.0 * particle_radius)
    if np.any(pts < lo) or np.any(pts > hi):
        raise ValueError(f"points must lie in the map's domain [{lo}, {hi}] (mesh box + 8 h): "
                         "outside it SPlisHSPlasH reads rho_B = 0")
    res = _run(mesh_path, particle_radius, resolution, method, tube_map_order, pts, threads=threads,
               boundary_density=True)
    # particle i must be point i (z-sort off keeps the file's order), stored in float32
    scale = max(1.0, float(np.abs(pts).max()))
    placed = np.abs(res["x0"] - pts).max(axis=1)
    if res["x0"].shape != pts.shape or np.any(placed > 1e-6 * scale):
        raise RuntimeError(f"SPlisHSPlasH's particles are not the points in order (worst offset "
                           f"{placed.max():.3g} m); is z-sort on?")
    moved = np.abs(res["x"] - res["x0"]).max(axis=1)
    if method == 1:     # Koschier 2017 moves a particle with SDF <= 0.1 r onto the surface, rho_B = 0
        moved[res["rho_b"][0] == 0.0] = 0.0
    if np.any(moved > 1e-4 * particle_radius):
        raise RuntimeError(f"particle {int(moved.argmax())} moved {moved.max():.3g} m in the step that read "
                           f"the boundary values (tolerance 1e-4 r = {1e-4 * particle_radius:.3g} m)")
    return res


def sphere_points(d_over_h, n_dirs, support_radius, sphere_radius=1.0, seed=0):
    """Points at distance d = d_over_h * h from a sphere centred at the origin, along n_dirs random
    unit directions: (n_dirs * len(d_over_h), 3), direction-major; and the directions."""
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n_dirs, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radii = sphere_radius + np.asarray(d_over_h, dtype=float) * support_radius
    return (dirs[:, None, :] * radii[None, :, None]).reshape(-1, 3), dirs


def convex_mesh_distance(mesh_path, points):
    """Signed distance of points outside a convex mesh, as its largest face-plane distance (exact
    where the nearest mesh point is inside a face, a lower bound otherwise)."""
    import trimesh
    mesh = trimesh.load(mesh_path, force="mesh")
    normals = mesh.face_normals
    offsets = np.einsum("ij,ij->i", normals, mesh.triangles[:, 0])
    pts = np.asarray(points, dtype=float)
    best = np.full(len(pts), -np.inf)
    for start in range(0, len(normals), 1 << 15):          # face chunks bound the (N, F) memory
        block = slice(start, start + (1 << 15))
        best = np.maximum(best, (pts @ normals[block].T - offsets[block]).max(axis=1))
    return best


def accuracy_table(subdivisions=5, h_over_R=0.1, cell=0.5, d_over_h=np.linspace(0.0, 1.0, 21), n_dirs=8,
                   seed=0, variants=VARIANTS, *, threads=2) -> dict:
    """rho_B of SPlisHSPlasH's variants around a unit icosphere vs the exact unit-sphere integral.

    h = h_over_R (R = 1), r = h / 4, map cells <= cell * h. Returns {"h", "r", "resolution",
    "cell" (m per axis), "n_faces", "d_over_h", "directions" (n_dirs, 3), "exact" (n_d,),
    "mesh_d" (n_dirs, n_d): the points' distance to the icosphere, whose faces lie inside the true
    sphere, "exact_at_mesh_d":
    the exact sphere value at that distance (what a perfect map of the mesh's own SDF would give, to
    first order), "variants": {(method, order): {"values": (n_dirs, n_d), "error": values - exact,
    "map_ms"}}}.
    """
    from taichi_tube.reference.ground_truth import rho_b_sphere
    if not 0 < h_over_R < 1:
        raise ValueError(f"h_over_R (support radius / sphere radius) must be in (0, 1), got {h_over_R}")
    h = float(h_over_R)
    d_over_h = np.asarray(d_over_h, dtype=float)
    pts, dirs = sphere_points(d_over_h, n_dirs, h, 1.0, seed)
    exact = rho_b_sphere(d_over_h * h, 1.0, h)
    out = {"h": h, "r": h / 4, "d_over_h": d_over_h, "directions": dirs, "exact": exact, "variants": {}}
    with tempfile.TemporaryDirectory(prefix="splishsplash_sphere_") as tmp:
        mesh = icosphere_obj(subdivisions, tmp)
        resolution = resolution_for_cell(mesh, h, cell)
        out["n_faces"] = mesh_info(mesh)[2]
        out["mesh_d"] = convex_mesh_distance(mesh, pts).reshape(n_dirs, len(d_over_h))
        out["exact_at_mesh_d"] = rho_b_sphere(out["mesh_d"].ravel(), 1.0, h).reshape(out["mesh_d"].shape)
        for method, order in variants:
            values, map_ms, grid = _boundary_density(mesh, h / 4, resolution, method, order, pts, threads=threads)
            values = values.reshape(n_dirs, len(d_over_h))
            out["variants"][(method, order)] = {"values": values, "error": values - exact, "map_ms": map_ms}
            span = np.array(grid["domain_max"]) - grid["domain_min"]
            out.update(resolution=grid["resolution"], cell=(span / grid["resolution"]).tolist())
    return out


# ----------------------------------------------------------------------------- CLI

def _label(method, order):
    return "density map (1)" if method == 1 else f"tube map (3), order {order}"


def _times_table(rows, header=True):
    lines = [f"{'mesh':<20}{'faces':>8}{'r':>8}  {'cells':<12}{'cell/h':>7}{'nodes':>10}  {'map':<8}"
             f"{'SDF ms':>9}{'map ms':>11}{'init ms':>10}"] if header else []
    for row in rows:
        for method, v in row["methods"].items():
            lines.append(f"{pathlib.Path(row['mesh']).name:<20}{row['n_faces']:>8}{row['particle_radius']:>8.4g}  "
                         f"{'x'.join(map(str, row['resolution'])):<12}{max(row['cell_over_h']):>7.3f}"
                         f"{row['n_nodes']:>10}  {MAP_PHASES[method].split()[0]:<8}{v[SDF_PHASE]:>9.1f}"
                         f"{v[MAP_PHASES[method]]:>11.1f}{v['boundary_init_ms']:>10.0f}")
    return "\n".join(lines)


def _error_row(key, abs_error, far):
    """max and mean |error| over all d/h, then over the d/h in `far`."""
    e = abs_error
    return f"{_label(*key):<26}{e.max():>11.4f}{e.mean():>11.4f}{e[:, far].max():>12.4f}{e[:, far].mean():>13.4f}"


def _accuracy_report(table):
    d = table["d_over_h"]
    far = d >= 0.05 - 1e-12
    lines = [f"unit sphere, icosphere with {table['n_faces']} faces; h = {table['h']:.4g} (h/R), r = {table['r']:.4g}, "
             f"map {'x'.join(map(str, table['resolution']))} cells of {max(table['cell']) / table['h']:.3f} h, "
             f"{table['variants'][next(iter(table['variants']))]['values'].shape[0]} directions x {len(d)} d/h in "
             f"[{d.min():g}, {d.max():g}]; |error| of rho_B/rho0 against the exact sphere integral",
             f"{'variant':<26}{'max [0,1]':>11}{'mean [0,1]':>11}{'max [.05,1]':>12}{'mean [.05,1]':>13}"
             f"{'map ms':>9}  worst on [.05,1] (direction, d/h)"]
    for key, v in table["variants"].items():
        e = np.abs(v["error"])
        worst = np.unravel_index(np.argmax(np.where(far, e, -1.0)), e.shape)
        lines.append(_error_row(key, e, far) + f"{v['map_ms']:>9.0f}  ({worst[0]}, {d[worst[1]]:.2f})")
    offset = (table["mesh_d"] - d * table["h"]) / table["h"]
    facet = table["exact_at_mesh_d"] - table["exact"]
    lines.append(f"the icosphere's faces: mesh SDF - true d = {offset.min():.4f} .. {offset.max():.4f} h at these "
                 f"points, which alone shifts the exact value by {facet.min():.4f} .. {facet.max():.4f}; "
                 "|value - exact at the mesh SDF|:")
    for key, v in table["variants"].items():
        lines.append(_error_row(key, np.abs(v["values"] - table["exact_at_mesh_d"]), far))
    lines.append("mean signed error (value - exact at the true d) over the directions, per d/h:")
    lines.append(f"{'d/h':>6}{'exact':>9}" + "".join(f"{_label(*k):>28}" for k in table["variants"]))
    for j, dj in enumerate(d):
        lines.append(f"{dj:>6.3f}{table['exact'][j]:>9.4f}"
                     + "".join(f"{v['error'][:, j].mean():>28.4f}" for v in table["variants"].values()))
    return "\n".join(lines)


def _jsonable(value):
    if isinstance(value, dict):
        return {(f"{k[0]}:{k[1]}" if isinstance(k, tuple) else k): _jsonable(v) for k, v in value.items()}
    return value.tolist() if isinstance(value, np.ndarray) else value


def _parse_variant(text):
    method, _, order = text.partition(":")
    return int(method), int(order or 0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    t = sub.add_parser("times", help="map construction times, one fresh run per mesh and method")
    t.add_argument("--mesh", nargs="+", default=["icosphere:5"], help="icosphere:N, dragon, or a mesh file")
    size = t.add_mutually_exclusive_group()
    size.add_argument("--radius", type=float, default=None, help="particle radius r [m] (h = 4r); default 0.025")
    size.add_argument("--h-over-r", type=float, default=None,
                      help="h / R with R = half the mesh's longest box side (1 for the icospheres)")
    grid = t.add_mutually_exclusive_group()
    grid.add_argument("--resolution", type=int, nargs=3, default=None,
                      help="map cells per axis (default: SPlisHSPlasH's, 20 20 20)")
    grid.add_argument("--cell", type=float, default=None, help="map cell size in support radii h")
    t.add_argument("--methods", type=int, nargs="+", default=[1, 2, 3], choices=sorted(MAP_PHASES))
    t.add_argument("--tube-order", type=int, default=2, choices=(0, 1, 2))
    t.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS of the child")
    a = sub.add_parser("accuracy", help="rho_B around a unit icosphere vs the exact sphere integral")
    a.add_argument("--subdivisions", type=int, default=5)
    a.add_argument("--h-over-r", type=float, default=0.1, help="h / R (R = 1)")
    a.add_argument("--cell", type=float, default=0.5, help="map cell size in support radii h")
    a.add_argument("--n-d", type=int, default=21, help="d/h values in [0, 1]")
    a.add_argument("--directions", type=int, default=8)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--variants", nargs="+", default=[f"{m}:{o}" for m, o in VARIANTS],
                   help="method:tubeMapOrder, e.g. 1 3:0 3:1 3:2 (leave out 1 to skip the slow density map)")
    a.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS of the child")
    a.add_argument("--json", type=pathlib.Path, default=None, help="also write the table (all values) here")
    args = ap.parse_args(argv)
    if not sps.available():
        sys.exit("pysplishsplash is not installed: pip install pysplishsplash==2.19.0")
    if args.command == "times":
        rows = []
        with tempfile.TemporaryDirectory(prefix="splishsplash_meshes_") as tmp:
            for spec in args.mesh:
                mesh = resolve_mesh(spec, tmp)
                lo, hi, _ = mesh_info(mesh)
                r = args.radius if args.h_over_r is None else args.h_over_r * 0.5 * float(np.max(hi - lo)) / 4
                r = 0.025 if r is None else r
                res = args.resolution if args.cell is None else resolution_for_cell(mesh, 4 * r, args.cell)
                rows.append(map_construction_times(mesh, r, res, tuple(args.methods), args.tube_order,
                                                   threads=args.threads))
                print(_times_table(rows[-1:], header=len(rows) == 1), flush=True)
    else:
        table = accuracy_table(args.subdivisions, args.h_over_r, args.cell, np.linspace(0.0, 1.0, args.n_d),
                               args.directions, args.seed, [_parse_variant(v) for v in args.variants],
                               threads=args.threads)
        print(_accuracy_report(table))
        if args.json is not None:
            args.json.write_text(json.dumps(_jsonable(table), indent=1))


if __name__ == "__main__":
    main()
