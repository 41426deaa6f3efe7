"""Buoyancy of a fixed, fully submerged obstacle in water at rest (issue 7), ours and SPlisHSPlasH's.

    python tools/buoyancy.py ours --radius 0.01 0.0075 --shape sphere cube [--order 2] [--set key=value ...]
    python tools/buoyancy.py splishsplash --radius 0.01 0.0075 --shape sphere cube --method 1 3 [--order 2]

The scene: a box tank 0.5 x 0.5 m (x, z), 0.6 m high, water 0.42 m deep with the obstacle in place; a
fixed sphere R = 0.1 m centred at (0.25, 0.2, 0.25), or an axis-aligned cube of side 0.2 m centred
there (top at 0.3 m: fully submerged). Both simulators start from the same particles: SPlisHSPlasH's
FluidBlocks lattice (spacing 2r, 2r from the walls, round(0.5 / 2r) - 1 per horizontal axis) with the
points closer than r to the obstacle left out (taichi_tube.scene.initial_particles), and as many layers
as bring the water level, (N m / rho0 + V) / A with V the obstacle's volume and A = 0.25 m^2, nearest
to 0.42 m. (The buoyancy of a fully submerged body does not depend on the depth.)

Both run --relax-steps damped settling steps (step at --dt, then v = 0), then --end-time seconds at
time step --dt (ours: adaptive with --dt as its initial and largest step; SPlisHSPlasH: fixed, its
TimeStepDFSPH driven directly), DFSPH 0.05 % / 0.1 %/s, XSPH 0.01. The fluid's force on each solid
is averaged (weighted by dt) over the steps ending in [--t-from, --end-time]:
  ours          Simulation.solid_forces() after every step (boundary reactions of both DFSPH solves);
  SPlisHSPlasH  BoundaryModel::addForce sums only for *dynamic* bodies (BoundaryModel.h), so both
                bodies are declared dynamic (density 1000) but the rigid-body simulator never steps:
                after every fluid step, BoundarySimulator::updateBoundaryForces hands each body its
                sum (getForceAndTorque, then clearForceAndTorque) as v += F dt / m, and F = m v / dt is
                read back before v is zeroed. The Python getForceAndTorque(f, t) fills copies of its
                arguments, so it cannot be read directly (checked in every run: it reads zero).
Reported: mean force on the obstacle and the tank, rho0 g V (the analytic V; for SPlisHSPlasH also the
mesh's own V), relative error, the fluid's weight N m g and (F_obstacle + F_tank)_y / weight - 1,
particles, steps, wall time; "at rest": max density error, max speed, particles inside a solid /
pushed out; where the first particle layer sits: mean Phi / r of the particles of the first peak of
the Phi histogram (Phi < peak + r) next to the obstacle (cube: its faces away from edges) and next to
the tank floor, over the averaging window.

One row per run is appended to outputs/buoyancy/{ours,splishsplash}.csv; the per-step forces go to
outputs/buoyancy/series/<run>.csv. Run one simulation at a time on a shared machine.
"""
import argparse
import csv
import json
import math
import os
import pathlib
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import splishsplash as sps  # noqa: E402  (its child-process machinery: LD_PRELOAD, data folder, bodies)

OUT = ROOT / "outputs" / "buoyancy"
TANK = (0.5, 0.6, 0.5)                    # x, y, z extent; the tank spans [0, TANK]
LEVEL = 0.42                              # water depth with the obstacle in place [m]
CENTER = (0.25, 0.2, 0.25)
SPHERE_R = 0.1
CUBE_SIDE = 0.2
RHO0, G = 1000.0, 9.81
VOLUME = {"sphere": 4.0 / 3.0 * math.pi * SPHERE_R ** 3, "cube": CUBE_SIDE ** 3}
SAMPLE_EVERY = 10                         # steps between position samples (layer histogram, Phi checks)
HIST_BIN = 0.05                           # histogram bin of Phi / r


# ----------------------------------------------------------------------------- the scene

def _scene_yaml(radius, shape, order, ytop, dt, end_time, relax_steps):
    obstacle = (f"{{name: sphere, shape: sphere, center: {list(CENTER)}, radius: {SPHERE_R}}}" if shape == "sphere"
                else f"{{name: cube, shape: box, center: {list(CENTER)}, half_extents: {[CUBE_SIDE / 2] * 3}}}")
    hx, hy, hz = (e / 2 for e in TANK)
    return f"""# tools/buoyancy.py: a fixed {shape} in water at rest, r = {radius}
simulation:
  particle_radius: {radius}
  end_time: {end_time}
  time_step: {{initial: {dt}, max: {dt}}}
  relax_steps: {relax_steps}
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [{TANK[0]}, {ytop:.9g}, {TANK[2]}]}}
solids:
  - {{name: tank, shape: box, center: [{hx}, {hy}, {hz}], half_extents: [{hx}, {hy}, {hz}], container: true}}
  - {obstacle}
boundary: {{method: tube_maps, order: {order}}}
output: {{fps: 1}}
"""


def build_scene(radius, shape, order=2, dt=0.004, end_time=1.5, relax_steps=300, overrides=()):
    """The validated scene whose water level (N m / rho0 + V) / A is nearest LEVEL, its YAML path and
    the level. The lattice has a layer every 2r from y = 2r up; layers are added until the level passes."""
    from taichi_tube import load_scene
    from taichi_tube.scene import initial_particles
    d = 2.0 * radius
    folder = OUT / "scenes"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{shape}_r{radius:g}.yaml"
    area = TANK[0] * TANK[2]

    def level(layers):
        path.write_text(_scene_yaml(radius, shape, order, d * (layers + 1), dt, end_time, relax_steps))
        scene = load_scene(path, list(overrides))
        n = len(initial_particles(scene)[0])
        return (n * scene.particle_volume + VOLUME[shape]) / area, scene

    layers = int(LEVEL / d)               # an underestimate: points near the obstacle are left out
    best = level(layers)
    while True:
        nxt = level(layers + 1)
        if abs(nxt[0] - LEVEL) >= abs(best[0] - LEVEL):
            break
        best, layers = nxt, layers + 1
    level(layers)                         # leave the chosen scene in the file
    return best[1], path, best[0]


def obstacle_shape(shape):
    from taichi_tube.geometry import shapes
    if shape == "sphere":
        return shapes.Sphere(center=CENTER, radius=SPHERE_R)
    return shapes.Box(center=CENTER, half_extents=[CUBE_SIDE / 2] * 3)


def near_obstacle_phi(shape, x, r):
    """Phi / r to the obstacle of particles within 6 r of it (cube: only those next to a face,
    at least h = 4 r from its edges, so that the layer is the flat face's)."""
    phi = obstacle_shape(shape).phi(x)
    keep = phi < 6.0 * r
    if shape == "cube":
        q = np.abs(x - np.asarray(CENTER))
        in_face = np.sort(q, axis=1)[:, 1] < CUBE_SIDE / 2 - 4.0 * r        # the two smaller offsets
        keep &= in_face
    return phi[keep] / r


def near_floor_phi(x, r):
    """Phi / r to the tank floor of particles within 6 r of it, 8 r from the side walls and the obstacle."""
    h8 = 8.0 * r
    keep = (x[:, 1] < 6.0 * r) & np.all((x[:, [0, 2]] > h8) & (x[:, [0, 2]] < np.array([TANK[0], TANK[2]]) - h8),
                                         axis=1)
    return x[keep, 1] / r


def first_layer(samples):
    """(peak, mean) of Phi / r in the first layer: the mode of the histogram within 3 r (3 bins
    smoothed), then the mean of the samples below peak + 1 (the next layer sits about 2 r farther)."""
    values = np.concatenate(samples) if samples else np.array([])
    values = values[values < 6.0]
    if values.size == 0:
        return math.nan, math.nan
    hist, edges = np.histogram(values, bins=np.arange(min(values.min(), 0.0), 6.0 + HIST_BIN, HIST_BIN))
    smooth = np.convolve(hist, np.ones(3) / 3.0, mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    within = centres < 3.0
    peak = float(centres[within][np.argmax(smooth[within])])
    return peak, float(values[values < peak + 1.0].mean())


# ----------------------------------------------------------------------------- bookkeeping

def _append_csv(name, row):
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / name
    if path.exists() and path.read_text().split("\n", 1)[0] != ",".join(row):
        path.rename(path.with_name(f"{path.stem}_{int(path.stat().st_mtime)}.csv"))   # other columns: keep aside
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
    return path


def _write_series(run_id, t, dt, f_obstacle, f_tank):
    folder = OUT / "series"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{run_id}.csv"
    data = np.column_stack([t, dt, f_obstacle, f_tank])
    np.savetxt(path, data, delimiter=",", fmt="%.7g",
               header="t,dt,Fx_obstacle,Fy_obstacle,Fz_obstacle,Fx_tank,Fy_tank,Fz_tank", comments="")
    return path


def _window_mean(t, dt, forces, t_from):
    t, dt, forces = np.asarray(t), np.asarray(dt), np.asarray(forces)
    sel = t > t_from + 1e-9
    if not sel.any():
        raise ValueError(f"no step ends after t = {t_from} s; raise --end-time above --t-from")
    return (forces[sel] * dt[sel, None]).sum(axis=0) / dt[sel].sum(), int(sel.sum())


def summarise(row, t, dt, f_obstacle, f_tank, t_from, weight, expected):
    fo, n_window = _window_mean(t, dt, f_obstacle, t_from)
    ft, _ = _window_mean(t, dt, f_tank, t_from)
    row.update({
        "F_obstacle_x": fo[0], "F_obstacle_y": fo[1], "F_obstacle_z": fo[2],
        "F_tank_x": ft[0], "F_tank_y": ft[1], "F_tank_z": ft[2],
        "expected_N": expected, "error_pct": 100.0 * (fo[1] / expected - 1.0),
        "weight_N": weight, "sum_check_pct": 100.0 * ((fo[1] + ft[1]) / -weight - 1.0) if weight else math.nan,
        "window_steps": n_window,
        "F_obstacle_y_std": float(np.std(np.asarray(f_obstacle)[np.asarray(t) > t_from + 1e-9, 1])),
    })
    return row


HEADER = (f"{'run':<26}{'N':>8}{'steps':>7}{'Fy obst':>9}{'Fx,Fz obst':>14}{'rho0gV':>8}{'err %':>8}"
          f"{'Fy tank':>9}{'weight':>8}{'sum %':>7}{'rho err %':>14}{'|v| max':>12}{'inside':>7}"
          f"{'layer obst':>11}{'layer floor':>12}{'wall s':>8}")


def format_row(row):
    return (f"{row['run']:<26}{row['particles']:>8d}{row['steps']:>7d}{row['F_obstacle_y']:9.2f}"
            f"{row['F_obstacle_x']:7.2f},{row['F_obstacle_z']:6.2f}{row['expected_N']:8.2f}{row['error_pct']:+8.2f}"
            f"{row['F_tank_y']:9.1f}{row['weight_N']:8.1f}{row['sum_check_pct']:+7.2f}"
            f"{row['max_density_error_pct']:7.2f}/{row['max_density_error_window_pct']:<6.2f}"
            f"{row['max_speed']:6.2f}/{row['max_speed_window']:<5.2f}{row['inside_or_pushed']:7d}"
            f"{row['layer_obstacle_mean']:11.2f}{row['layer_floor_mean']:12.2f}{row['wall_s']:8.0f}")


# ----------------------------------------------------------------------------- ours

def run_ours(radius, shape, order, args):
    from taichi_tube import runtime
    scene, path, level = build_scene(radius, shape, order, args.dt, args.end_time, args.relax_steps, args.set)
    runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision)
    from taichi_tube.sim import Simulation
    t0 = time.perf_counter()
    sim = Simulation(scene)                          # includes the damped settling steps
    t_setup = time.perf_counter() - t0
    p, rho0, r = sim.particles, scene.fluid.density0, radius
    tank, obstacle = scene.solids[0].build_shape(), obstacle_shape(shape)
    t, dts, fo, ft = [], [], [], []
    max_err = max_err_window = max_speed = max_speed_window = 0.0
    min_phi = math.inf
    layer_o, layer_f, mean_speeds = [], [], []
    t1 = time.perf_counter()
    while sim.time < scene.simulation.end_time - 1e-12:
        dt = sim.step()
        force, _ = sim.solid_forces()
        t.append(sim.time)
        dts.append(dt)
        ft.append(force[0])
        fo.append(force[1])
        d = p.to_numpy(["rho", "v"])
        err = float(d["rho"].max() / rho0 - 1.0)
        speed = np.linalg.norm(d["v"], axis=1)
        max_err, max_speed = max(max_err, err), max(max_speed, float(speed.max()))
        if sim.time > args.t_from + 1e-9:
            max_err_window, max_speed_window = max(max_err_window, err), max(max_speed_window, float(speed.max()))
            mean_speeds.append(float(speed.mean()))
        if sim.steps % SAMPLE_EVERY == 0:
            x = p.to_numpy(["x"])["x"]
            min_phi = min(min_phi, float(min(tank.phi(x).min(), obstacle.phi(x).min())) / r)
            if sim.time > args.t_from + 1e-9:
                layer_o.append(near_obstacle_phi(shape, x, r))
                layer_f.append(near_floor_phi(x, r))
    wall = time.perf_counter() - t1
    weight = p.mass * p.num_active * abs(scene.simulation.gravity[1])
    run_id = f"ours_{shape}_r{radius:g}_o{order}" + "".join(f"_{s.replace('=', '-')}" for s in args.set)
    peak_o, mean_o = first_layer(layer_o)
    peak_f, mean_f = first_layer(layer_f)
    row = {"run": run_id, "shape": shape, "radius": radius, "order": order, "overrides": " ".join(args.set),
           "particles": p.num_active, "level_m": level, "steps": sim.steps, "relax_steps": args.relax_steps,
           "dt": args.dt, "end_time": args.end_time, "t_from": args.t_from, "scene": str(path.relative_to(ROOT))}
    summarise(row, t, dts, fo, ft, args.t_from, weight, RHO0 * G * VOLUME[shape])
    row.update({"max_density_error_pct": 100 * max_err, "max_density_error_window_pct": 100 * max_err_window,
                "max_speed": max_speed, "max_speed_window": max_speed_window,
                "mean_speed_window": float(np.mean(mean_speeds)), "min_phi_over_r": min_phi,
                "inside_or_pushed": int(sim.counters["pushed_out"]),
                "layer_obstacle_peak": peak_o, "layer_obstacle_mean": mean_o,
                "layer_floor_peak": peak_f, "layer_floor_mean": mean_f,
                "mean_pressure_iterations": sim.counters["pressure_iterations"] / max(sim.steps, 1),
                "setup_s": t_setup, "wall_s": wall, "command": shlex.join(sys.argv)})
    _write_series(run_id, t, dts, fo, ft)
    _append_csv("ours.csv", row)
    return row


# ----------------------------------------------------------------------------- SPlisHSPlasH

def obstacle_mesh(shape, spec, folder):
    """(mesh path, scale, mesh volume at that scale): the cube is the wheel's UnitBox.obj scaled to
    the side; the sphere is `spec`: 'sphere.obj' (the wheel's, 760 faces, 2.2 % less volume than the
    sphere) or 'icosphere:N' (trimesh, vertices on the sphere; N = 5: 20480 faces, -0.05 %)."""
    import trimesh
    models = sps.data_dir() / "models"
    if shape == "cube":
        path, scale = models / "UnitBox.obj", CUBE_SIDE
    elif spec == "sphere.obj":
        path, scale = models / "sphere.obj", SPHERE_R
    elif spec.startswith("icosphere:"):
        n = int(spec.split(":", 1)[1])
        path = pathlib.Path(folder) / f"icosphere_{n}.obj"
        if not path.exists():
            trimesh.creation.icosphere(subdivisions=n, radius=1.0).export(path)
        scale = SPHERE_R
    else:
        raise ValueError(f"--sphere-mesh must be 'sphere.obj' or 'icosphere:N', got {spec!r}")
    volume = float(trimesh.load(path, force="mesh").volume) * scale ** 3
    return path, scale, volume


def splishsplash_scene(radius, shape, method, order, particle_file, mesh, scale, args):
    """Scene dict: DFSPH at fixed dt, the tank (UnitBox, isWall, mapInvert) and the obstacle, both
    dynamic (so that their forces are summed, see the module doc) but never stepped."""
    h = 4.0 * radius
    lo, hi = np.zeros(3), np.asarray(TANK)
    base = sps.dam_break_scene(particle_radius=radius, tank_min=lo, tank_max=hi, block_min=lo, block_max=hi,
                               boundary_method=method, time_step=args.dt, z_sort=True)
    c = np.asarray(CENTER)
    half = (SPHERE_R if shape == "sphere" else CUBE_SIDE / 2) * np.ones(3)
    tank = sps._rigid_body(sps.data_dir() / "models" / "UnitBox.obj", (lo + hi) / 2, hi - lo, is_wall=True,
                           invert=True, resolution=sps.default_map_resolution(lo, hi, h, args.tank_map_cell),
                           tube_map_order=args.tank_order)
    body = sps._rigid_body(mesh, c, (scale,) * 3, is_wall=False, invert=False,
                           resolution=sps.default_map_resolution(c - half, c + half, h, args.map_cell),
                           tube_map_order=order)
    for b in (tank, body):
        b.update(isDynamic=True, density=RHO0)
    del base["FluidBlocks"]
    base["RigidBodies"] = [tank, body]
    base["FluidModels"] = [{"id": "Fluid", "particleFile": str(particle_file), "translation": [0, 0, 0],
                            "scale": [1, 1, 1]}]
    return base


def _write_pda(path, points):
    """ASCII Partio particle file with positions only."""
    lines = ["ATTRIBUTES", " position", "TYPES", " V", f"NUMBER_OF_PARTICLES: {len(points)}", "BEGIN DATA"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
    pathlib.Path(path).write_text("\n".join(lines) + "\n")


def run_splishsplash(radius, shape, method, order, args):
    from taichi_tube.scene import initial_particles
    scene, _, level = build_scene(radius, shape, 2, args.dt, args.end_time, args.relax_steps)
    x0 = initial_particles(scene)[0]
    # its map files are named by mesh, r, scale, resolution and inversion (SimulatorBase::initDensityMap)
    cache = OUT / "splishsplash_cache" / (f"m{method}" + (f"_o{order}" if method == 3 else ""))
    cache.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads))
    env["LD_PRELOAD"] = ":".join(p for p in (sps._preload(), os.environ.get("LD_PRELOAD", "")) if p)
    with tempfile.TemporaryDirectory(prefix="buoyancy_sps_") as tmp:
        folder = pathlib.Path(tmp)
        mesh, scale, mesh_volume = obstacle_mesh(shape, args.sphere_mesh, cache)
        _write_pda(folder / "fluid.pda", x0)
        ss = splishsplash_scene(radius, shape, method, order, folder / "fluid.pda", mesh, scale, args)
        (folder / "scene.json").write_text(json.dumps(ss, indent=1))
        (folder / "Cache").symlink_to(cache.resolve(), target_is_directory=True)
        job = {"relax_steps": args.relax_steps, "end_time": args.end_time, "t_from": args.t_from,
               "shape": shape, "radius": radius}
        (folder / "job.json").write_text(json.dumps(job))
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(pathlib.Path(__file__).resolve()), "_worker", str(folder)],
                              env=env, cwd=folder, capture_output=True, text=True, timeout=args.timeout)
        total = time.perf_counter() - t0
        if proc.returncode != 0 or not (folder / "result.json").is_file():
            why = f"signal {-proc.returncode}" if proc.returncode < 0 else f"code {proc.returncode}"
            raise RuntimeError(f"SPlisHSPlasH child exited with {why}; output tail:\n{(proc.stdout + proc.stderr)[-3000:]}")
        res = json.loads((folder / "result.json").read_text())
        series = np.load(folder / "series.npy")
    t, dts, fo, ft = series[:, 0], series[:, 1], series[:, 2:5], series[:, 5:8]
    run_id = f"sps_{shape}_r{radius:g}_m{method}" + (f"_o{order}" if method == 3 else "")
    row = {"run": run_id, "shape": shape, "radius": radius, "method": method,
           "order": order if method == 3 else "", "tank_order": args.tank_order if method == 3 else "",
           "particles": res["n"], "level_m": level, "steps": len(t), "relax_steps": args.relax_steps,
           "dt": args.dt, "end_time": args.end_time, "t_from": args.t_from,
           "mesh": f"{mesh.name} x {scale:g}", "maps": json.dumps(res["maps"])}
    weight = res["mass"] * res["n"] * G
    summarise(row, t, dts, fo, ft, args.t_from, weight, RHO0 * G * VOLUME[shape])
    row.update({"expected_mesh_N": RHO0 * G * mesh_volume,
                "error_vs_mesh_pct": 100.0 * (row["F_obstacle_y"] / (RHO0 * G * mesh_volume) - 1.0),
                "python_getForceAndTorque": res["python_getForceAndTorque"],
                "max_density_error_pct": res["max_density_error_pct"],
                "max_density_error_window_pct": res["max_density_error_window_pct"],
                "max_speed": res["max_speed"], "max_speed_window": res["max_speed_window"],
                "mean_speed_window": res["mean_speed_window"], "min_phi_over_r": res["min_phi_over_r"],
                "inside_or_pushed": res["inside"],
                "layer_obstacle_peak": res["layer_obstacle"][0], "layer_obstacle_mean": res["layer_obstacle"][1],
                "layer_floor_peak": res["layer_floor"][0], "layer_floor_mean": res["layer_floor"][1],
                "init_s": res["init_s"], "relax_s": res["relax_s"], "wall_s": res["loop_s"], "total_s": total,
                "map_cell_h": args.map_cell, "tank_map_cell_h": args.tank_map_cell,
                "command": shlex.join(sys.argv)})
    _write_series(run_id, t, dts, fo, ft)
    _append_csv("splishsplash.csv", row)
    return row


def _worker(folder: pathlib.Path):
    """Child process (GL libraries preloaded): init, settle, step, record forces and checks."""
    import pysplishsplash as sph
    job = json.loads((folder / "job.json").read_text())
    shape, r = job["shape"], job["radius"]
    t0 = time.perf_counter()
    base = sph.Exec.SimulatorBase()
    base.init(["splishsplash", "--no-gui", "--stopAt", "1e-12", "--output-dir", str(folder / "output"),
               str(folder / "scene.json")], "splishsplash")
    base.initSimulation()
    tm = sph.TimeManager.getCurrent()
    tm.setTime(2e-12)
    base.runSimulation()                  # deferred init (maps), returns before the first step
    tm.setTime(0.0)
    init_s = time.perf_counter() - t0
    sim = sph.Simulation.getCurrent()
    fm, ts, coupler = sim.getFluidModel(0), sim.getTimeStep(), base.getBoundarySimulator()
    bodies = [sim.getBoundaryModel(k) for k in range(sim.numberOfBoundaryModels())]
    rigid = [bm.getRigidBodyObject() for bm in bodies]
    masses = [float(rb.getMass()) for rb in rigid]
    dt = float(tm.getTimeStepSize())
    zero = np.zeros(3, dtype=np.float32)

    def fields(name):
        return np.asarray(fm.getFieldBuffer(name))[: fm.numActiveParticles()]

    def take_forces():
        """The forces summed during the last step: F = m v / dt after updateBoundaryForces."""
        coupler.updateBoundaryForces()
        out = []
        for rb, m in zip(rigid, masses):
            out.append(m * np.asarray(rb.getVelocity(), dtype=float) / dt)
            rb.setVelocity(zero)
            rb.setAngularVelocity(zero)
        return out

    python_reads = math.nan
    for k in range(job["relax_steps"]):
        ts.step()
        if k == 0:
            f_py, t_py = np.zeros(3, np.float32), np.zeros(3, np.float32)
            bodies[1].getForceAndTorque(f_py, t_py)          # the binding fills copies: stays zero
            python_reads = float(np.abs(f_py).sum())
        take_forces()
        fields("velocity")[:] = 0.0
    tm.setTime(0.0)
    relax_s = time.perf_counter() - t0 - init_s
    tank, obstacle = _tank_shape(), obstacle_shape(shape)
    series, layer_o, layer_f, mean_speeds = [], [], [], []
    max_err = max_err_window = max_speed = max_speed_window = 0.0
    min_phi, inside = math.inf, 0
    rho0 = float(fm.getDensity0())
    loop_start = time.perf_counter()
    for steps in range(1, int(round(job["end_time"] / dt)) + 1):
        ts.step()
        f_tank, f_obstacle = take_forces()
        t = steps * dt                    # (its clock is float32)
        series.append([t, dt, *f_obstacle, *f_tank])
        err = float(fields("density").max() / rho0 - 1.0)
        speed = np.linalg.norm(fields("velocity"), axis=1)
        max_err, max_speed = max(max_err, err), max(max_speed, float(speed.max()))
        if t > job["t_from"] + 1e-6:
            max_err_window, max_speed_window = max(max_err_window, err), max(max_speed_window, float(speed.max()))
            mean_speeds.append(float(speed.mean()))
        if steps % SAMPLE_EVERY == 0:
            x = fields("position").astype(float)
            phi = np.minimum(tank.phi(x), obstacle.phi(x))
            min_phi = min(min_phi, float(phi.min()) / r)
            inside = max(inside, int((phi < 0).sum()))
            if t > job["t_from"] + 1e-6:
                layer_o.append(near_obstacle_phi(shape, x, r))
                layer_f.append(near_floor_phi(x, r))
    loop_s = time.perf_counter() - loop_start
    maps = []
    for log in (folder / "output" / "log").glob("*"):
        for line in log.read_text(errors="replace").splitlines():
            if "Set SDF resolution: " in line:
                maps.append([int(v) for v in line.split("Set SDF resolution: ", 1)[1].split(",")])
            if "time " in line and "Construction" in line and line.rstrip().endswith(" ms"):
                maps.append(line.split("time ", 1)[1].strip())
    np.save(folder / "series.npy", np.array(series))
    result = {"n": int(fm.numActiveParticles()), "mass": float(fm.getMass(0)), "masses": masses,
              "python_getForceAndTorque": python_reads, "max_density_error_pct": 100 * max_err,
              "max_density_error_window_pct": 100 * max_err_window, "max_speed": max_speed,
              "max_speed_window": max_speed_window, "mean_speed_window": float(np.mean(mean_speeds)),
              "min_phi_over_r": min_phi, "inside": inside, "layer_obstacle": first_layer(layer_o),
              "layer_floor": first_layer(layer_f), "init_s": init_s, "relax_s": relax_s, "loop_s": loop_s,
              "maps": maps}
    (folder / "result.json").write_text(json.dumps(result))
    sys.stdout.flush()
    os._exit(0)                           # skip SPlisHSPlasH's teardown


def _tank_shape():
    from taichi_tube.geometry import shapes
    half = np.asarray(TANK) / 2
    return shapes.Box(center=half, half_extents=half, container=True)


# ----------------------------------------------------------------------------- CLI

def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_worker":
        _worker(pathlib.Path(argv[1]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--radius", type=float, nargs="+", default=[0.01, 0.0075], help="particle radii r [m]")
    common.add_argument("--shape", nargs="+", choices=("sphere", "cube"), default=["sphere"])
    common.add_argument("--order", type=int, nargs="+", choices=(0, 1, 2), default=[2],
                        help="Tube Maps order of the obstacle (0 = planar); SPlisHSPlasH: method 3 only")
    common.add_argument("--dt", type=float, default=0.004, help="time step [s] (ours: initial and largest)")
    common.add_argument("--end-time", type=float, default=1.5)
    common.add_argument("--t-from", type=float, default=1.0, help="average the forces over [t_from, end_time]")
    common.add_argument("--relax-steps", type=int, default=300, help="damped settling steps before t = 0")
    ours = sub.add_parser("ours", parents=[common], help="taichi_tube")
    ours.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                      help="scene override, e.g. boundary.wall_offset=1 or simulation.precision=f64")
    ss = sub.add_parser("splishsplash", parents=[common], help="SPlisHSPlasH 2.19.0")
    ss.add_argument("--method", type=int, nargs="+", choices=(1, 2, 3), default=[1, 3],
                    help="1 density maps, 2 volume maps, 3 tube maps")
    ss.add_argument("--tank-order", type=int, choices=(0, 1, 2), default=0, help="method 3: the tank's order")
    ss.add_argument("--map-cell", type=float, default=0.5, help="obstacle map cell [h]")
    ss.add_argument("--tank-map-cell", type=float, default=1.0, help="tank map cell [h]")
    ss.add_argument("--sphere-mesh", default="icosphere:5", help="'icosphere:N' or 'sphere.obj'")
    ss.add_argument("--threads", type=int, default=2)
    ss.add_argument("--timeout", type=float, default=7200.0)
    args = ap.parse_args(argv)
    print(HEADER, flush=True)
    for shape in args.shape:
        for radius in args.radius:
            if args.command == "ours":
                for order in args.order:
                    print(format_row(run_ours(radius, shape, order, args)), flush=True)
            else:
                for method in args.method:
                    for order in (args.order if method == 3 else [args.order[0]]):
                        print(format_row(run_splishsplash(radius, shape, method, order, args)), flush=True)
    print(f"rows appended to {OUT}/{'ours' if args.command == 'ours' else 'splishsplash'}.csv", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
