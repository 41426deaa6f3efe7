"""Run the reference simulator SPlisHSPlasH 2.19.0 (PyPI `pysplishsplash`) side by side with ours.

    python tools/splishsplash.py dam-break --radius 0.015 --steps 100 --method 1 [--repeat 3]

* `dam_break_scene(...)` builds a SPlisHSPlasH scene (a JSON-able dict): DFSPH, fixed time step,
  XSPH viscosity, a box tank (the wheel's UnitBox.obj, isWall, mapInvert) and an
  optional static sphere obstacle (the wheel's sphere.obj).
* `run_scene(scene, steps)` runs it headless in a child process (the bundled GL libraries are
  LD_PRELOADed for that process only, and a crash cannot take the caller down), in a fresh temporary
  folder, and returns particle counts, the wall time of the stepping loop alone, SPlisHSPlasH's own
  phase timers, and the initialisation / map construction time separately.
* `fluid_block_positions(...)` is the numpy twin of SPlisHSPlasH's FluidBlocks sampling (denseMode 0,
  Simulator/SimulatorBase.cpp::createFluidBlocks), so our simulator can start from the same particles.

Kernel: 2.19.0 runs 3D scenes with its "Precomputed cubic spline" (kernel 4: a table of the cubic
spline, sigma = 8 / (pi h^3), h = 4r, set in SimulatorBase::buildModel); a `kernel` key in the scene is
not honoured (it reads back as 4), so we set none. Its AVX fluid-fluid sums use the exact cubic.

Facts about 2.19.0 that a fair comparison must match (see tests/test_splishsplash.py):
fluid particles sit on a grid of spacing 2r starting one diameter 2r inside the block's min corner,
round(L/2r) - 1 per axis; every particle has volume (2r)^3 and mass density0 * (2r)^3 (no 0.8 factor).
"""
import argparse
import importlib.util
import json
import math
import os
import pathlib
import subprocess
import sys
import sysconfig
import tempfile
import time

import numpy as np

BOUNDARY_METHODS = {0: "Akinci 2012 (boundary particles)", 1: "Koschier 2017 (density maps)",
                    2: "Bender 2019 (volume maps)", 3: "Nogina & Sellan 2026 (tube maps)"}
DFSPH = 4                 # Configuration.simulationMethod
NO_VISCOSITY = 0          # Materials.viscosityMethod; XSPH is a separate, always-present filter
_LOOP_STOP = 1.0e30       # STOP_AT while we drive the steps ourselves


# ----------------------------------------------------------------------------- installation

def available() -> bool:
    """True when pysplishsplash is importable by this interpreter (we never import it here)."""
    return importlib.util.find_spec("pysplishsplash") is not None


def _require():
    if not available():
        raise RuntimeError("pysplishsplash is not installed; `pip install pysplishsplash==2.19.0` "
                           "(a benchmark-only dependency)")


def data_dir() -> pathlib.Path:
    """The wheel's data folder (<venv>/bin/data: Scenes/ and models/)."""
    _require()
    path = pathlib.Path(sysconfig.get_path("scripts")) / "data"
    if not (path / "models" / "UnitBox.obj").is_file():
        raise RuntimeError(f"pysplishsplash's data folder is not at {path}; reinstall the wheel")
    return path


def _preload() -> str:
    """LD_PRELOAD value: its bundled libGLdispatch and libGLX (import segfaults here without them)."""
    _require()
    libs = pathlib.Path(importlib.util.find_spec("pysplishsplash").origin).parent / "pysplishsplash.libs"
    found = [sorted(libs.glob(f"{name}-*.so*")) for name in ("libGLdispatch", "libGLX")]
    if not all(found):
        raise RuntimeError(f"pysplishsplash's bundled libGLdispatch/libGLX are missing from {libs}")
    return ":".join(str(f[0]) for f in found)


# ----------------------------------------------------------------------------- scenes

def _vec3(name, value):
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be three finite numbers, got {value!r}")
    return v


def clip_block(block_min, block_max, tank_min, tank_max):
    """The fluid block clipped to the tank's interior; ValueError when nothing is left."""
    lo = np.maximum(_vec3("block_min", block_min), _vec3("tank_min", tank_min))
    hi = np.minimum(_vec3("block_max", block_max), _vec3("tank_max", tank_max))
    if np.any(hi <= lo):
        raise ValueError(f"fluid block [{block_min}, {block_max}] does not overlap the tank "
                         f"[{tank_min}, {tank_max}]; move the block inside the tank")
    return lo, hi


def fluid_block_counts(block_min, block_max, particle_radius):
    """Particles per axis of a denseMode-0 FluidBlock: round(L / 2r) - 1 (SimulatorBase.cpp:1452)."""
    diam = 2.0 * particle_radius
    length = _vec3("block_max", block_max) - _vec3("block_min", block_min)
    return np.array([int(round(L / diam)) - 1 for L in length])


def fluid_block_positions(block_min, block_max, particle_radius):
    """SPlisHSPlasH's denseMode-0 block sampling: min + 2r * (1 + (j, k, l)), x-major order."""
    counts = fluid_block_counts(block_min, block_max, particle_radius)
    if np.any(counts <= 1):
        raise ValueError(f"fluid block [{block_min}, {block_max}] is too thin for particle_radius="
                         f"{particle_radius}: SPlisHSPlasH drops blocks with <= 1 particle per axis")
    axes = [np.asarray(block_min, float)[a] + 2.0 * particle_radius * np.arange(1, n + 1)
            for a, n in enumerate(counts)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def default_map_resolution(lo, hi, support_radius, cell):
    """Cells per axis so that a map cell is about `cell` support radii; the map's own domain is the
    mesh box grown by 8 h per side (SimulatorBase.cpp:2402)."""
    extent = np.asarray(hi, float) - np.asarray(lo, float) + 16.0 * support_radius
    return [max(1, int(math.ceil(e / (cell * support_radius)))) for e in extent]


def _rigid_body(mesh, center, scale, *, is_wall, invert, resolution, tube_map_order):
    return {"geometryFile": str(mesh), "translation": [float(c) for c in center],
            "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": [float(s) for s in scale],
            "isDynamic": False, "isWall": is_wall, "mapInvert": invert, "mapThickness": 0.0,
            "mapResolution": [int(n) for n in resolution], "tubeMapOrder": int(tube_map_order),
            "samplingMode": 0}


def dam_break_scene(*, particle_radius, tank_min, tank_max, block_min, block_max, boundary_method,
                    time_step, max_error=0.05, max_error_v=0.1, end_time=None, sphere=None,
                    min_iterations=2, max_iterations=100, max_iterations_v=100,
                    divergence_solver=True, xsph=0.01, xsph_boundary=0.0, density0=1000.0,
                    gravity=(0.0, -9.81, 0.0), map_cell=1.0, map_resolution=None,
                    tube_map_order=2, tank_tube_map_order=0, z_sort=True):
    """SPlisHSPlasH scene dict for a dam break in a box tank [tank_min, tank_max] (fluid inside).

    boundary_method: 0 Akinci 2012, 1 Koschier 2017 density maps, 2 Bender 2019 volume maps,
    3 Nogina & Sellan 2026 tube maps: the sphere gets order `tube_map_order` (0 planar, 1, 2), the
    flat-faced tank `tank_tube_map_order` (0, as the shipped DamBreakModelDragons_NoginaSellan2026
    scene does for its box). Fixed time step (cflMethod 0).
    max_error [%] and max_error_v [%/s]: DFSPH's average density / divergence error tolerances.
    xsph: XSPH velocity filter coefficient in the fluid (viscosityMethod 0, i.e. no other viscosity);
    xsph_boundary: the same filter against the walls. sphere: None or (center, radius), a static
    obstacle. map_resolution: cells per axis of every map (the tank's), else derived from map_cell
    (cell size in support radii h = 4r). end_time: stopAt, only meaningful for runSimulation.
    """
    if not particle_radius > 0:
        raise ValueError(f"particle_radius must be > 0, got {particle_radius}")
    if not time_step > 0:
        raise ValueError(f"time_step must be > 0 (it is fixed, cflMethod 0), got {time_step}")
    if boundary_method not in BOUNDARY_METHODS:
        raise ValueError(f"boundary_method must be one of {sorted(BOUNDARY_METHODS)} "
                         f"({BOUNDARY_METHODS}), got {boundary_method!r}")
    for name, order in (("tube_map_order", tube_map_order), ("tank_tube_map_order", tank_tube_map_order)):
        if order not in (0, 1, 2):
            raise ValueError(f"{name} must be 0, 1 or 2, got {order!r}")
    if not map_cell > 0:
        raise ValueError(f"map_cell (map cell size in support radii) must be > 0, got {map_cell}")
    t_lo, t_hi = _vec3("tank_min", tank_min), _vec3("tank_max", tank_max)
    if np.any(t_hi <= t_lo):
        raise ValueError(f"tank_max must exceed tank_min in every axis, got {tank_min}, {tank_max}")
    b_lo, b_hi = clip_block(block_min, block_max, t_lo, t_hi)
    fluid_block_positions(b_lo, b_hi, particle_radius)          # raises if the block is empty
    h = 4.0 * particle_radius
    models = data_dir() / "models"

    def resolution(lo, hi):
        return map_resolution if map_resolution is not None else default_map_resolution(lo, hi, h, map_cell)

    bodies = [_rigid_body(models / "UnitBox.obj", (t_lo + t_hi) / 2, t_hi - t_lo, is_wall=True,
                          invert=True, resolution=resolution(t_lo, t_hi), tube_map_order=tank_tube_map_order)]
    if sphere is not None:
        center, radius = _vec3("sphere center", sphere[0]), float(sphere[1])
        if not radius > 0:
            raise ValueError(f"sphere radius must be > 0, got {radius}")
        bodies.append(_rigid_body(models / "sphere.obj", center, (radius,) * 3, is_wall=False,
                                  invert=False, resolution=resolution(center - radius, center + radius),
                                  tube_map_order=tube_map_order))
    config = {
        "particleRadius": float(particle_radius), "simulationMethod": DFSPH,
        "gravitation": [float(g) for g in _vec3("gravity", gravity)],
        "timeStepSize": float(time_step), "cflMethod": 0,
        "boundaryHandlingMethod": int(boundary_method), "enableZSort": bool(z_sort),
        "numberOfStepsPerRenderUpdate": 1,
        "DFSPH": {"minIterations": int(min_iterations), "maxIterations": int(max_iterations),
                  "maxError": float(max_error), "maxIterationsV": int(max_iterations_v),
                  "maxErrorV": float(max_error_v), "enableDivergenceSolver": bool(divergence_solver)},
    }
    if end_time is not None:
        config["stopAt"] = float(end_time)
    return {
        "Configuration": config,
        "Materials": [{"id": "Fluid", "density0": float(density0), "viscosityMethod": NO_VISCOSITY,
                       "XSPH": {"xsph": float(xsph), "xsphBoundary": float(xsph_boundary)}}],
        "RigidBodies": bodies,
        "FluidBlocks": [{"denseMode": 0, "start": [float(x) for x in b_lo], "end": [float(x) for x in b_hi],
                         "translation": [0, 0, 0], "scale": [1, 1, 1]}],
    }


# ----------------------------------------------------------------------------- running

def run_scene(scene: dict, steps: int | None, *, threads: int = 2, timeout: float = 3600.0,
              positions: bool = False, cache_dir=None, boundary_density: bool = False,
              end_time: float | None = None, sample_every: float | None = None, trajectory_every: int = 0) -> dict:
    """Run `scene` for exactly `steps` time steps (or, with steps None, until its clock reaches `end_time`)
    in a child process; return its numbers.

    Keys: n_fluid_particles, n_boundary_particles (Akinci only), particle_mass, particle_volume,
    density0, support_radius, time_step, sim_time; loop_s (wall time of the stepping loop only) and
    ms_per_step, step_ms_min, step_ms_median; init_s {"setup", "boundary", "total"} (boundary: map
    construction / boundary sampling, run by SPlisHSPlasH's deferred init); timers {phase: {calls,
    total_ms}} accumulated during the loop, init_timers the same before it; logged_ms: one-off
    "time <phase>: <ms>" log lines ("Density Map Construction", "Tube Map Construction", ...) summed
    over the bodies; counters {name: mean per call} (e.g. "DFSPH - iterations"); effective: the
    parameters read back from SPlisHSPlasH (proof that the scene keys took effect); maps: per map
    built, in log order, {"domain_min", "domain_max", "resolution" (cells per axis)} as logged
    (what a scene without "mapResolution" really got).
    positions=True adds x0, the fluid positions after initialisation (z-sort applied if enabled),
    and x, the positions after the last step, as (n, 3) arrays.
    boundary_density=True adds rho_b, an (n_bodies, n) array of each body's getBoundaryDensity(0, i)
    (rho_B / rho0) after the last step, i.e. computed at the positions that step started from
    (density-map methods 1 and 3); for volume maps (method 2) boundary_volume, (n_bodies, n), and
    boundary_xj, (n_bodies, n, 3): each body's getBoundaryVolume(0, i) and getBoundaryXj(0, i), the
    boundary particle's volume V_B [m^3] and position x_b (0 and the origin where it has none).
    cache_dir: None runs with --no-cache (every map is built); a folder becomes the scene's Cache/
    (a symlink), so a rerun of the same scene loads its maps / boundary samples from there instead.
    trajectory_every=k > 0 adds trajectory, the fluid positions after every k-th step, a float32
    (steps // k, n, 3) array, and trajectory_steps, those steps (1-based); the copies are left out of
    loop_s (which is then the sum of the steps' own times).
    sample_every [s] adds "series": {"t" (k,), "x" (k, n, 3) float32: the fluid positions at t = 0 and after
    the first step at or past each multiple of sample_every, "bodies" (k, n_bodies, 3): each boundary model's
    rigid body position (its centre of mass for a dynamic one), "step_dt", "step_ms" (each timeStepNoGUI's
    wall time), "iterations", "iterations_v" (per step, from its "DFSPH - iterations(V)" counters)}.
    """
    _require()
    if steps is None:
        if end_time is None or not end_time > 0:
            raise ValueError(f"give steps (a positive int) or end_time > 0, got steps None, end_time {end_time!r}")
    elif not isinstance(steps, int) or steps < 1 or end_time is not None:
        raise ValueError(f"steps must be a positive int (and end_time None), got {steps!r}, {end_time!r}")
    if sample_every is not None and not sample_every > 0:
        raise ValueError(f"sample_every must be > 0 seconds, got {sample_every!r}")
    if not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive int (OMP_NUM_THREADS), got {threads!r}")
    if not isinstance(trajectory_every, int) or trajectory_every < 0:
        raise ValueError(f"trajectory_every must be an int >= 0 (0: none), got {trajectory_every!r}")
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    env["LD_PRELOAD"] = ":".join(p for p in (_preload(), os.environ.get("LD_PRELOAD", "")) if p)
    with tempfile.TemporaryDirectory(prefix="splishsplash_") as tmp:
        folder = pathlib.Path(tmp)
        (folder / "scene.json").write_text(json.dumps(scene, indent=1))
        cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), "_worker", str(folder),
               str(steps) if steps is not None else f"t{end_time!r}"]
        if sample_every is not None:
            cmd.append(f"--sample-every={sample_every!r}")
        if positions:
            cmd.append("--positions")
        if boundary_density:
            cmd.append("--boundary-density")
        if trajectory_every:
            cmd.append(f"--trajectory-every={trajectory_every}")
        if cache_dir is not None:
            cache = pathlib.Path(cache_dir).resolve()
            if not cache.is_dir():
                raise ValueError(f"cache_dir {cache} is not a folder; create it or pass None")
            (folder / "Cache").symlink_to(cache, target_is_directory=True)
            cmd.append("--cache")
        proc = subprocess.run(cmd, env=env, cwd=folder, capture_output=True, text=True, timeout=timeout)
        result_file = folder / "result.json"
        if proc.returncode != 0 or not result_file.is_file():
            tail = (proc.stdout + proc.stderr)[-3000:]
            why = f"signal {-proc.returncode}" if proc.returncode < 0 else f"code {proc.returncode}"
            raise RuntimeError(f"SPlisHSPlasH child exited with {why} (no result); output tail:\n{tail}")
        result = json.loads(result_file.read_text())
        if positions:
            result["x0"] = np.load(folder / "x0.npy")
            result["x"] = np.load(folder / "x.npy")
        if trajectory_every:
            result["trajectory"] = np.load(folder / "trajectory.npy")
        if sample_every is not None:
            with np.load(folder / "series.npz") as series:
                result["series"] = dict(series)
        if boundary_density:
            for key in ("rho_b", "boundary_volume", "boundary_xj"):
                if (folder / f"{key}.npy").is_file():
                    result[key] = np.load(folder / f"{key}.npy")
    return result


def _worker(folder: pathlib.Path, steps: int | None, want_positions: bool, use_cache: bool, want_rho_b: bool = False,
            end_time: float | None = None, sample_every: float | None = None, trajectory_every: int = 0):
    """Child process: init, deferred init (maps), then exactly `steps` timeStepNoGUI() calls (or until the clock
    reaches `end_time`), sampling the fluid and the bodies every `sample_every` seconds and the fluid after every
    `trajectory_every`-th step (run_scene)."""
    import pysplishsplash as sph

    T, C = sph.Utilities.Timing, sph.Utilities.Counting

    def timers():
        return {t.name: {"calls": int(t.counter), "total_ms": float(t.totalTime)} for t in T.m_averageTimes.values()}

    def fluid_positions(fm):
        return np.array([fm.getPosition(i) for i in range(fm.numActiveParticles())], dtype=float)

    t0 = time.perf_counter()
    base = sph.Exec.SimulatorBase()
    # stopAt 1e-12 with the clock at 2e-12: runSimulation() does its deferred init (boundary maps,
    # neighbour sort, solver init) and returns before the first step; we then step ourselves.
    base.init(["splishsplash", "--no-gui"] + ([] if use_cache else ["--no-cache"])
              + ["--stopAt", "1e-12", "--output-dir", str(folder / "output"), str(folder / "scene.json")],
              "splishsplash")
    base.initSimulation()
    t1 = time.perf_counter()
    tm = sph.TimeManager.getCurrent()
    tm.setTime(2e-12)
    base.runSimulation()
    tm.setTime(0.0)
    base.setValueFloat(base.STOP_AT, _LOOP_STOP)
    t2 = time.perf_counter()
    sim = sph.Simulation.getCurrent()
    fm = sim.getFluidModel(0)
    method = sim.getValueInt(sim.BOUNDARY_HANDLING_METHOD)
    if want_rho_b and method not in (1, 2, 3):
        raise ValueError(f"boundary_density needs a map method (1, 2 or 3), the scene has {method}")
    if want_positions:
        np.save(folder / "x0.npy", fluid_positions(fm))
    before = timers()
    bodies = [sim.getBoundaryModel(k).getRigidBodyObject() for k in range(sim.numberOfBoundaryModels())]
    samples = {"t": [], "x": [], "bodies": []}

    def sample():
        samples["t"].append(float(tm.getTime()))
        samples["x"].append(np.array(fm.getFieldBuffer("position")[: fm.numActiveParticles()], dtype=np.float32))
        samples["bodies"].append(np.array([b.getPosition() for b in bodies], dtype=float).reshape(-1, 3))

    def count(name):
        c = C.m_averageCounts.get(name)
        return 0.0 if c is None else float(c.sum)

    step_s, step_dt, iterations, trajectory = [], [], [], []
    if sample_every is not None:
        sample()
    loop_s = 0.0
    while (len(step_s) < steps) if steps is not None else (tm.getTime() < end_time - 1e-12):
        counts, clock = (count("DFSPH - iterations"), count("DFSPH - iterationsV")), tm.getTime()
        t = time.perf_counter()
        base.timeStepNoGUI()
        step_s.append(time.perf_counter() - t)
        loop_s += step_s[-1]
        step_dt.append(float(tm.getTime() - clock))
        iterations.append((count("DFSPH - iterations") - counts[0], count("DFSPH - iterationsV") - counts[1]))
        if sample_every is not None and tm.getTime() >= sample_every * len(samples["t"]) - 1e-12:
            sample()
        if trajectory_every and len(step_s) % trajectory_every == 0:
            trajectory.append(np.array(fm.getFieldBuffer("position"), dtype=np.float32)[:fm.numActiveParticles()])
    steps = len(step_s)
    if trajectory_every:
        np.save(folder / "trajectory.npy", np.stack(trajectory) if trajectory else np.zeros((0, 0, 3), np.float32))
    if sample_every is not None:
        np.savez(folder / "series.npz", t=np.array(samples["t"]), x=np.stack(samples["x"]),
                 bodies=np.stack(samples["bodies"]), step_dt=np.array(step_dt), step_ms=1e3 * np.array(step_s),
                 iterations=np.array(iterations)[:, 0], iterations_v=np.array(iterations)[:, 1])
    if want_positions:
        np.save(folder / "x.npy", fluid_positions(fm))
    if want_rho_b:
        models = [sim.getBoundaryModel(k) for k in range(sim.numberOfBoundaryModels())]
        n = fm.numActiveParticles()
        if method == 2:     # volume maps: each fluid particle's boundary particle, volume and position
            np.save(folder / "boundary_volume.npy",
                    np.array([[m.getBoundaryVolume(0, i) for i in range(n)] for m in models], dtype=float))
            np.save(folder / "boundary_xj.npy",
                    np.array([[m.getBoundaryXj(0, i) for i in range(n)] for m in models], dtype=float))
        else:
            np.save(folder / "rho_b.npy", np.array([[m.getBoundaryDensity(0, i) for i in range(n)] for m in models],
                                                   dtype=float))

    after = timers()
    loop_timers = {k: {"calls": v["calls"] - before.get(k, {"calls": 0})["calls"],
                       "total_ms": v["total_ms"] - before.get(k, {"total_ms": 0.0})["total_ms"]}
                   for k, v in after.items()}
    logged, maps = {}, []
    for log in (folder / "output" / "log").glob("*"):
        for line in log.read_text(errors="replace").splitlines():
            if "time " in line and line.rstrip().endswith(" ms"):
                name, _, value = line.split("time ", 1)[1].rpartition(": ")
                logged[name] = logged.get(name, 0.0) + float(value[:-3])     # summed over bodies
            for key, tag in (("domain_min", "Domain - min: "), ("domain_max", "Domain - max: "),
                             ("resolution", "Set SDF resolution: ")):
                if tag in line:       # logged in this order for every map built (SimulatorBase.cpp)
                    if key == "domain_min":
                        maps.append({})
                    values = line.split(tag, 1)[1].split(",")
                    maps[-1][key] = [int(v) if key == "resolution" else float(v) for v in values]
    n_boundary = 0
    if method == 0:
        n_boundary = sum(sim.getBoundaryModel(k).numberOfParticles() for k in range(sim.numberOfBoundaryModels()))
    ts, xsph = sim.getTimeStep(), fm.getXSPH()
    dfsph = sim.getValueInt(sim.SIMULATION_METHOD) == DFSPH       # its tolerances exist only then
    result = {
        "n_fluid_particles": int(fm.numActiveParticles()), "n_boundary_particles": int(n_boundary),
        "particle_mass": float(fm.getMass(0)), "particle_volume": float(fm.getVolume(0)),
        "density0": float(fm.getDensity0()), "particle_radius": float(sim.getParticleRadius()),
        "support_radius": float(sim.getSupportRadius()), "time_step": float(tm.getTimeStepSize()),
        "steps": steps, "sim_time": float(tm.getTime()),
        "trajectory_steps": list(range(trajectory_every, steps + 1, trajectory_every)) if trajectory_every else [],
        "threads": int(os.environ.get("OMP_NUM_THREADS", "0")),
        "loop_s": loop_s, "ms_per_step": 1e3 * loop_s / steps,
        "step_ms_min": 1e3 * min(step_s), "step_ms_median": 1e3 * float(np.median(step_s)),
        "init_s": {"setup": t1 - t0, "boundary": t2 - t1, "total": t2 - t0},
        "timers": {k: v for k, v in loop_timers.items() if v["calls"] > 0},
        "init_timers": before, "logged_ms": logged, "maps": maps,
        "counters": {name: c.sum / c.numberOfCalls for name, c in C.m_averageCounts.items() if c.numberOfCalls},
        "effective": {
            "boundaryHandlingMethod": method, "simulationMethod": sim.getValueInt(sim.SIMULATION_METHOD),
            "kernel": sim.getValueInt(sim.KERNEL_METHOD), "cflMethod": sim.getValueInt(sim.CFL_METHOD),
            "enableZSort": bool(sim.getValueBool(sim.ENABLE_Z_SORT)),
            "maxError": ts.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR) if dfsph else None,
            "maxErrorV": ts.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR_V) if dfsph else None,
            "xsph": xsph.getValueFloat(sph.XSPH.FLUID_COEFFICIENT),
            "xsphBoundary": xsph.getValueFloat(sph.XSPH.BOUNDARY_COEFFICIENT),
            "viscosityMethod": fm.getValueInt(fm.VISCOSITY_METHOD),
        },
    }
    (folder / "result.json").write_text(json.dumps(result, indent=1))
    sys.stdout.flush()
    os._exit(0)        # skip SPlisHSPlasH's teardown: the numbers are written, nothing else is needed


# ----------------------------------------------------------------------------- CLI

def _report(method, runs):
    best, first = min(runs, key=lambda r: r["ms_per_step"]), runs[0]     # the first run built the maps
    dm = {k: v for k, v in first["logged_ms"].items() if "Construction" in k}
    dm.update({k: v["total_ms"] for k, v in first["init_timers"].items() if "Construction" in k})
    lines = [f"method {method} ({BOUNDARY_METHODS[method]}): {best['n_fluid_particles']} fluid particles"
             + (f", {best['n_boundary_particles']} boundary particles" if best["n_boundary_particles"] else ""),
             f"  ms/step best of {len(runs)}: {best['ms_per_step']:.2f}  (all: "
             + ", ".join(f"{r['ms_per_step']:.2f}" for r in runs) + f"; best run's single steps: min {best['step_ms_min']:.2f}, median {best['step_ms_median']:.2f})",
             f"  init (first run): setup {first['init_s']['setup']:.2f} s, boundary/maps {first['init_s']['boundary']:.2f} s"
             + ("  [" + ", ".join(f"{k} {v:.0f} ms" for k, v in dm.items()) + "]" if dm else ""),
             "  per step: " + ", ".join(f"{k} {v['total_ms'] / best['steps']:.2f} ms"
                                        for k, v in sorted(best["timers"].items(), key=lambda kv: -kv[1]["total_ms"])),
             "  " + ", ".join(f"{k}: {v:.4g}" for k, v in best["counters"].items()),
             f"  mass {best['particle_mass']:.6g} kg, volume {best['particle_volume']:.6g} m^3"]
    return "\n".join(lines)


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "_worker":
        flags = dict(a[2:].split("=", 1) for a in argv[3:] if "=" in a)
        timed = argv[2].startswith("t")
        _worker(pathlib.Path(argv[1]), None if timed else int(argv[2]), "--positions" in argv[3:],
                "--cache" in argv[3:], "--boundary-density" in argv[3:], float(argv[2][1:]) if timed else None,
                float(flags["sample-every"]) if "sample-every" in flags else None,
                int(flags.get("trajectory-every", 0)))
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    db = sub.add_parser("dam-break", help="dam break in a box tank, optional sphere obstacle")
    db.add_argument("--radius", type=float, default=0.015, help="particle radius r [m] (h = 4r)")
    db.add_argument("--steps", type=int, default=100)
    db.add_argument("--method", type=int, nargs="+", default=[1], choices=sorted(BOUNDARY_METHODS),
                    help="boundary handling method(s): " + ", ".join(f"{k} {v}" for k, v in BOUNDARY_METHODS.items()))
    db.add_argument("--dt", type=float, default=0.002, help="fixed time step [s]")
    db.add_argument("--tank-min", type=float, nargs=3, default=[0, 0, 0])
    db.add_argument("--tank-max", type=float, nargs=3, default=[3, 2, 1])
    db.add_argument("--block-min", type=float, nargs=3, default=[0, 0, 0])
    db.add_argument("--block-max", type=float, nargs=3, default=[1.2, 1.2, 1])
    db.add_argument("--sphere", type=float, nargs=4, metavar=("CX", "CY", "CZ", "R"), default=None)
    db.add_argument("--max-error", type=float, default=0.05, help="DFSPH density error [%%]")
    db.add_argument("--max-error-v", type=float, default=0.1, help="DFSPH divergence error [%%/s]")
    db.add_argument("--xsph", type=float, default=0.01, help="XSPH coefficient (fluid)")
    db.add_argument("--map-cell", type=float, default=1.0, help="map cell size in support radii")
    db.add_argument("--map-resolution", type=int, nargs=3, default=None)
    db.add_argument("--tube-order", type=int, default=2, choices=(0, 1, 2), help="tube map order, sphere")
    db.add_argument("--tank-tube-order", type=int, default=0, choices=(0, 1, 2), help="tube map order, tank")
    db.add_argument("--no-z-sort", action="store_true")
    db.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS of the child")
    db.add_argument("--repeat", type=int, default=1, help="runs per method; the best is reported")
    db.add_argument("--cache", type=pathlib.Path, default=None,
                    help="keep SPlisHSPlasH's Cache/ (maps, boundary samples) in this folder across calls; "
                         "default: a temporary one shared by the --repeat runs of one method")
    db.add_argument("--json", type=pathlib.Path, default=None, help="also write all runs to this file")
    args = ap.parse_args(argv)
    if not available():
        sys.exit("pysplishsplash is not installed: pip install pysplishsplash==2.19.0")
    everything = {}
    for method in args.method:
        scene = dam_break_scene(
            particle_radius=args.radius, tank_min=args.tank_min, tank_max=args.tank_max,
            block_min=args.block_min, block_max=args.block_max, boundary_method=method, time_step=args.dt,
            max_error=args.max_error, max_error_v=args.max_error_v, xsph=args.xsph,
            sphere=None if args.sphere is None else (args.sphere[:3], args.sphere[3]),
            map_cell=args.map_cell, map_resolution=args.map_resolution, tube_map_order=args.tube_order,
            tank_tube_map_order=args.tank_tube_order,
            z_sort=not args.no_z_sort)
        with tempfile.TemporaryDirectory(prefix="splishsplash_cache_") as tmp_cache:
            # the first run builds the maps; repeats of the same scene load them from the cache
            cache = args.cache if args.cache is not None else (tmp_cache if args.repeat > 1 else None)
            if args.cache is not None:
                args.cache.mkdir(parents=True, exist_ok=True)
            runs = [run_scene(scene, args.steps, threads=args.threads, cache_dir=cache) for _ in range(args.repeat)]
        everything[method] = {"scene": scene, "runs": runs}
        print(_report(method, runs), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(everything, indent=1))


if __name__ == "__main__":
    main()
