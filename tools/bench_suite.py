"""Issue 12's suite: the same scenes in both simulators, same machine, same run, at equal reached density error.

    python tools/bench_suite.py [--only slab_8k bulk_49k ...] [--steps 100] [--repeats 3] [--theirs 3:0 3:1 3:2 1]
                                [--equal-error] [--no-wall] [--cache DIR] [--save DIR]
    python tools/bench_suite.py --scale 10000 50000 200000 400000 [--steps 50]
    python tools/bench_suite.py --skip-table [--only ROW ...]
    python tools/bench_suite.py --precision f32 f64

Scenes (tools/bench_scenes.py, geometry defined once, written for both): slab_8k (quasi-2D slab, adaptive dt
<= 2 ms), bulk_49k and bulk_206k (tools/bench_step.py's dam break), sphere_49k and cylinder_49k (the bulk dam
break hitting an obstacle: ours analytic, theirs a fine mesh), mesh_55k (configs/dam_break_mesh.yaml's torus at
about 50k particles). SPlisHSPlasH 2.19.0 runs through tools/splishsplash.py in the variants --theirs
(METHOD[:ORDER]: 3 Tube Maps at order 0/1/2, 1 density maps; their maps cached in --cache, built once).

Per scene and simulator, every measurement in a child process of its own (OMP_NUM_THREADS / Taichi's CPU threads
= --threads):
* ms per step (best of --repeats runs of steps 1..--steps from the scene's initial state), by phase: ours from the
  Simulation's phase timers (kernels compiled in --warmup steps first, then Simulation.restart), theirs from its
  own Timing output; pressure (and divergence) iterations per step; the mean time step.
* reached density error: in one extra run, after every --error-every-th step, the fluid's positions are
  taken and rho recomputed from them by OUR neighbour, boundary and density passes (tools/solver_effort.py
  reached_error: max(rho / rho0 - 1, 0) per particle), for both simulators alike; their positions are loaded into
  a Simulation of the same scene whose wall sits where SPlisHSPlasH's does (boundary.wall_offset
  --their-wall-offset, 0 = SPlisHSPlasH 2.19's gamma; ours runs at its configured 0.8). Reported: the mean over
  particles and steps, and the per-step max averaged over steps.
* --equal-error: ours again with simulation.solver.max_error changed (the solver's tolerance, set on the built
  solver between runs) until its reached mean error is within 10 % of each SPlisHSPlasH variant's; the ms per
  step and the ratio there.
* whole-command wall time of `python -m taichi_tube run SCENE --steps N` (frames at 25 fps, manifest, report.png)
  and of SPlisHSPlasH's child (start-up, maps, the steps, VTK frames at 25 fps): cold (ours: a fresh
  TAICHI_TUBE_CACHE_DIR and HOME, so kernels compile and mesh grids are built; theirs: an empty map cache) and
  warm (the same caches again).
* peak RSS of the measuring child (resource.getrusage).
--scale: ours only, the bulk dam break at each particle count: ms per step, ms per million particle-steps, peak
RSS, and bytes per particle held by Taichi fields, by owner (particles, grid, boundary, solver, ...).
--skip-table: per optional phase (SKIP_ROWS), what the run records when it is skipped and the measured saving.
--precision: ours on the bulk dam break in each precision: ms per step and reached error.
Prints Markdown tables; --save DIR writes results.json and one CSV per table.
"""
import argparse
import csv
import dataclasses
import json
import math
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

TOOLS = pathlib.Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path.insert(0, str(TOOLS))
sys.path.insert(0, str(REPO))
import bench_scenes as bs  # noqa: E402
import splishsplash as sps  # noqa: E402

MATCH = 0.10                 # equal error: |ours / theirs - 1| <= MATCH
ERROR_FLOOR = 1e-6           # % : reached errors below this count as this (logarithms; fluid at rest reaches 0)
SEARCH_RUNS = 6              # ours' max_error settings tried per target at most
TRAJECTORY_BYTES = 256e6     # SPlisHSPlasH positions kept for the error, at most (float32)


# ============================================================================ ours, in a child process
def _field_bytes(parts) -> dict:
    """Bytes of every Taichi field reachable from the scene's parts, by holder: the Parts attribute and the
    attribute of it that leads to the field (``solver.stiffness``, ``grid.cell_start``); a field reached twice
    counts once, for the first holder."""
    import taichi as ti
    from taichi.lang.util import to_numpy_type
    seen, holders = set(), {}

    def walk(obj, holder, depth):
        if id(obj) in seen or depth > 4:
            return
        seen.add(id(obj))
        if isinstance(obj, (ti.ScalarField, ti.MatrixField)):
            components = obj.n * obj.m if isinstance(obj, ti.MatrixField) else 1
            size = math.prod(obj.shape) * components * np.dtype(to_numpy_type(obj.dtype)).itemsize
            holders[holder] = holders.get(holder, 0) + size
            return
        if isinstance(obj, dict):
            items = obj.items()
        elif isinstance(obj, (list, tuple)):
            items = enumerate(obj)
        else:
            items = vars(obj).items() if hasattr(obj, "__dict__") else ()
        for name, value in items:
            if not isinstance(value, (int, float, str, bytes, np.ndarray)):
                walk(value, f"{holder}.{name}" if depth == 0 else holder, depth + 1)

    for owner, value in vars(parts).items():
        walk(value, owner, 0)
    return holders


def _run_steps(sim, steps, error_steps=()):
    """``steps`` steps from the state sim stands in: the steps' own wall time (the error passes after the
    steps in error_steps left out), ms per step by phase, iterations and mean dt, and the reached error
    (mean, max) and the share of particles near a solid after those steps."""
    from solver_effort import reached_error
    sim.timings.clear()
    sim.counters.clear()
    wall, simulated, errors, near = 0.0, 0.0, [], []
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        simulated += sim.step()
        wall += time.perf_counter() - t0
        if k in error_steps:
            e = reached_error(sim)
            errors.append((float(e.mean()), float(e.max())))
            near.append(sim.parts.boundary.count_near() / max(sim.particles.num_active, 1))
    return {"ms_per_step": 1e3 * wall / steps, "phases": {k: 1e3 * v / steps for k, v in sim.timings.items()},
            "iterations": sim.counters["pressure_iterations"] / steps,
            "iterations_v": sim.counters["divergence_iterations"] / steps, "mean_dt_ms": 1e3 * simulated / steps,
            "errors": errors, "near_fraction": float(np.mean(near)) if near else None}


def _restart(sim, scene) -> bool:
    """Back to the scene's initial state (Simulation.restart) where it can be: not with dynamic, soft or
    deforming solids, whose runs then go on from where the last one stopped."""
    parts = sim.parts
    if parts.rigid is not None or parts.soft is not None or parts.deforming is not None:
        return False
    sim.restart(scene)
    return True


def _error_summary(errors, skip_first):
    e = np.asarray(errors[skip_first:] or errors, dtype=float).reshape(-1, 2)
    return {"error_mean_pct": 100 * float(e[:, 0].mean()), "error_max_pct": 100 * float(e[:, 1].mean())}


def _best_of(sim, scene, steps, repeats):
    runs = []
    for _ in range(repeats):
        _restart(sim, scene)
        runs.append(_run_steps(sim, steps))
    return min(runs, key=lambda r: r["ms_per_step"])


def _set_max_error(sim, max_error):
    """The density solver's tolerance [%] on the built solver (sph/dfsph.py reads cfg.max_error per solve)."""
    solver = sim.parts.solver
    solver.cfg = solver.cfg.model_copy(update={"max_error": float(max_error)})


def _log_error(point):
    return math.log(max(point["error_mean_pct"], ERROR_FLOOR))


def _mismatch(point, target):
    """|ours / target - 1| of a measured point."""
    return abs(max(point["error_mean_pct"], ERROR_FLOOR) / max(target, ERROR_FLOOR) - 1)


def _next_max_error(points, target):
    """The next tolerance to try: log-log interpolation of (max_error -> reached error) through the two
    points nearest the target, or proportional from the nearest one (at most 8x per try)."""
    goal = math.log(max(target, ERROR_FLOOR))
    ranked = sorted(points.items(), key=lambda kv: abs(_log_error(kv[1]) - goal))
    (e1, p1) = ranked[0]
    slope = 1.0
    if len(ranked) > 1:
        (e2, p2) = ranked[1]
        if e1 != e2:
            measured = (_log_error(p1) - _log_error(p2)) / (math.log(e1) - math.log(e2))
            slope = measured if measured > 0.05 else slope
    return float(np.clip(e1 * math.exp((goal - _log_error(p1)) / slope), e1 / 8, e1 * 8))


def _equal_error(sim, scene, spec, error_steps, points, target):
    """Ours at the tolerance whose reached mean error is within MATCH of target [%]."""
    for _ in range(SEARCH_RUNS):
        near = min(points, key=lambda e: _mismatch(points[e], target))
        if _mismatch(points[near], target) <= MATCH:
            break
        e = _next_max_error(points, target)
        _set_max_error(sim, e)
        _restart(sim, scene)
        run = _run_steps(sim, spec["steps"], error_steps)
        points[e] = {**run, **_error_summary(run.pop("errors"), spec["skip"])}
    near = min(points, key=lambda e: _mismatch(points[e], target))
    _set_max_error(sim, near)
    timed = _best_of(sim, scene, spec["steps"], spec["repeats"])
    reached = points[near]["error_mean_pct"]
    # DFSPH takes at least its minimum iterations: fluid that reaches less error there cannot be loosened to match
    status = "yes" if _mismatch(points[near], target) <= MATCH else "ours tighter" if reached < target else "NO"
    return {"target_pct": target, "max_error": near, "error_mean_pct": reached, "matched": status,
            "ms_per_step": timed["ms_per_step"],
            "iterations": timed["iterations"]}


def _evaluate_theirs(scene_path, sets, trajectory, skip_first):
    """Reached error of SPlisHSPlasH's positions, by our passes, in a Simulation of the same scene."""
    from solver_effort import reached_error
    from taichi_tube import load_scene
    from taichi_tube.sim import Simulation
    sim = Simulation(load_scene(scene_path, sets), relax=False)
    errors = []
    for x in np.load(trajectory):
        sim.particles.from_numpy(x)
        e = reached_error(sim)
        errors.append((float(e.mean()), float(e.max())))
    return _error_summary(errors, skip_first)


def ours_child(spec_path):
    """`bench_suite.py _ours SPEC.json`: measure one scene of ours; the result JSON beside the spec."""
    spec = json.loads(pathlib.Path(spec_path).read_text())
    from taichi_tube import load_scene, runtime
    scene = load_scene(spec["scene"], spec["sets"])
    runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision, cpu_threads=spec["threads"])
    from taichi_tube.sim import Simulation
    t0 = time.perf_counter()
    sim = Simulation(scene)
    for _ in range(spec["warmup"]):
        sim.step()
    build_s = time.perf_counter() - t0
    error_steps = set(spec["error_steps"])
    result = {"particles": int(sim.particles.num_active), "build_and_warmup_s": build_s, "skipped": sim.skipped,
              "restartable": _restart(sim, scene), **_best_of(sim, scene, spec["steps"], spec["repeats"])}
    if error_steps:
        _restart(sim, scene)
        run = _run_steps(sim, spec["steps"], error_steps)
        result.update(_error_summary(run["errors"], spec["skip"]), near_fraction=run["near_fraction"])
    result["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    result["field_bytes"] = _field_bytes(sim.parts)
    result["theirs_errors"] = [_evaluate_theirs(spec["scene"], spec["sets"] + ev["sets"], ev["trajectory"],
                                                spec["skip"]) for ev in spec["evaluate"]]
    targets = [e["error_mean_pct"] for e in result["theirs_errors"]] if spec["equal_error"] else []
    if targets and error_steps:
        points = {bs.MAX_ERROR: {k: result[k] for k in ("error_mean_pct", "ms_per_step", "iterations")}}
        result["equal_error"] = [_equal_error(sim, scene, spec, error_steps, points, t) for t in targets]
        result["search"] = {str(e): {k: p[k] for k in ("error_mean_pct", "ms_per_step", "iterations")}
                            for e, p in sorted(points.items())}
    pathlib.Path(spec["out"]).write_text(json.dumps(result, indent=1))


def run_ours(scene_path, sets, args, tmp, *, error_steps=(), evaluate=(), equal_error=False):
    """Measure ours in a child (its own Taichi session and peak RSS); the child's result dict."""
    folder = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="ours_"))
    spec = {"scene": str(scene_path), "sets": list(sets), "steps": args.steps, "repeats": args.repeats,
            "warmup": args.warmup, "threads": args.threads, "skip": args.skip, "error_steps": sorted(error_steps),
            "evaluate": list(evaluate), "equal_error": equal_error, "out": str(folder / "result.json")}
    (folder / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run([sys.executable, __file__, "_ours", str(folder / "spec.json")], capture_output=True,
                          text=True, timeout=args.timeout)
    if done.returncode != 0:
        raise RuntimeError(f"ours on {scene_path} {sets} failed (exit {done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads((folder / "result.json").read_text())


# ============================================================================ theirs
def sample_steps(particles, steps, every=None):
    """The steps after which positions are taken: every k-th, k so that SPlisHSPlasH's float32 positions
    stay under TRAJECTORY_BYTES."""
    k = every or max(1, math.ceil(particles * 12 * steps / TRAJECTORY_BYTES))
    return list(range(k, steps + 1, k))


def run_theirs(scene, variant, args, tmp, cache, steps_for_error):
    """SPlisHSPlasH on scene: best of --repeats, plus one run that keeps the positions for the error."""
    method, order = variant
    folder = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="theirs_"))
    config = bs.their_scene(scene, method, order, folder)
    every = steps_for_error[0] if steps_for_error else 0
    runs = [sps.run_scene(config, args.steps, threads=args.threads, cache_dir=cache, timeout=args.timeout)
            for _ in range(args.repeats)]
    best = min(runs, key=lambda r: r["ms_per_step"])
    out = {"particles": best["n_fluid_particles"], "ms_per_step": best["ms_per_step"],
           "phases": {k: v["total_ms"] / args.steps for k, v in best["timers"].items()},
           "iterations": best["counters"].get("DFSPH - iterations"),
           "iterations_v": best["counters"].get("DFSPH - iterationsV"),
           "mean_dt_ms": 1e3 * best["sim_time"] / args.steps, "init_boundary_s": runs[0]["init_s"]["boundary"]}
    if every:
        traced = sps.run_scene(config, args.steps, threads=args.threads, cache_dir=cache, timeout=args.timeout,
                               trajectory_every=every)
        np.save(folder / "trajectory.npy", traced["trajectory"])
        out["trajectory"] = str(folder / "trajectory.npy")
    return out


# ============================================================================ whole commands
def _timed(fn):
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def whole_ours(scene_path, sets, steps, tmp):
    """Wall seconds of `python -m taichi_tube run` cold (a fresh kernel cache and HOME: kernels compiled,
    mesh grids built, matplotlib's font cache made) and warm (the same caches again)."""
    env = {"cache": pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="ticache_")),
           "home": pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="home_"))}
    cold = warm_run(scene_path, sets, steps, tmp, env)["warm_s"]
    return {"cold_s": cold, "warm_s": warm_run(scene_path, sets, steps, tmp, env)["warm_s"]}


def warm_run(scene_path, sets, steps, tmp, env):
    """Wall seconds of `python -m taichi_tube run` with the kernel cache and HOME of ``env`` (shared, so
    warm after a first run), and its manifest."""
    out = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="run_"))
    cmd = [sys.executable, "-m", "taichi_tube", "run", str(scene_path), "--steps", str(steps), "--out", str(out),
           "--no-progress", "--overwrite"] + [a for s in sets for a in ("--set", s)]
    seconds, done = _timed(lambda: subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=dict(
        os.environ, TAICHI_TUBE_CACHE_DIR=str(env["cache"]), HOME=str(env["home"]))))
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    return {"warm_s": seconds, "manifest": json.loads((out / "manifest.json").read_text())}


def whole_theirs(scene, variant, steps, tmp, threads, timeout, cache, cold=True):
    """Wall seconds of SPlisHSPlasH's child (start-up, maps, steps, VTK frames): warm with the suite's map
    cache ``cache`` (filled by the per-step runs), cold (unless ``cold`` is False) with an empty one."""
    folder = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="theirs_whole_"))
    config = bs.their_scene(scene, *variant, folder, export=True)
    out = {"warm_s": _timed(lambda: sps.run_scene(config, steps, threads=threads, cache_dir=cache,
                                                   timeout=timeout))[0]}
    if cold:
        empty = folder / "cache"
        empty.mkdir()
        out["cold_s"] = _timed(lambda: sps.run_scene(config, steps, threads=threads, cache_dir=empty,
                                                     timeout=timeout))[0]
    return out


# ============================================================================ the suite
def write_scene(scene, steps, tmp):
    path = pathlib.Path(tmp) / f"{scene.name}.yaml"
    path.write_text(bs.our_yaml(scene, steps))
    return path


def suite(args, tmp, log):
    names = args.only or list(bs.SUITE)
    unknown = [n for n in names if n not in bs.SUITE]
    if unknown:
        raise SystemExit(f"--only: unknown scene(s) {unknown}; the suite has {list(bs.SUITE)}")
    variants = [bs.parse_variant(v) for v in args.theirs] if sps.available() else []
    if args.theirs and not variants:
        log("SPlisHSPlasH: not installed (pip install pysplishsplash==2.19.0); ours only")
    cache = pathlib.Path(args.cache) if args.cache else pathlib.Path(tmp) / "splishsplash_cache"
    cache.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        scene = bs.SUITE[name]
        path = write_scene(scene, args.steps, tmp)
        steps = sample_steps(scene.particles(), args.steps, args.error_every)
        theirs = {}
        for v in variants:
            log(f"{name}: SPlisHSPlasH {bs.variant_label(*v)}")
            theirs[v] = run_theirs(scene, v, args, tmp, cache, steps)
        log(f"{name}: ours" + (", and at equal reached error" if args.equal_error else ""))
        evaluate = [{"trajectory": t["trajectory"], "sets": [f"boundary.wall_offset={args.their_wall_offset}"]}
                    for t in theirs.values()]
        ours = run_ours(path, [], args, tmp, error_steps=steps, evaluate=evaluate, equal_error=args.equal_error)
        for t, e in zip(theirs.values(), ours.pop("theirs_errors")):
            t.update(e)
        if not args.no_wall:
            log(f"{name}: whole commands, cold and warm")
            ours.update(whole_ours(path, [], args.steps, tmp))
            for v, t in theirs.items():
                t.update(whole_theirs(scene, v, args.steps, tmp, args.threads, args.timeout, cache,
                                      cold=v[0] != 1 or args.cold_density_maps))
        results.append({"scene": name, "about": scene.about, "particles": scene.particles(), "ours": ours,
                        "theirs": {bs.variant_label(*v): t for v, t in theirs.items()}})
    return results


def _f(value, digits=2):
    return "-" if value is None else f"{value:.{digits}f}"


def suite_tables(results, steps):
    rows = []
    for r in results:
        o = r["ours"]
        rows.append([r["scene"], r["particles"], "ours (tube maps o2)", _f(o["ms_per_step"]), "1.00",
                     _f(o["iterations"], 1), _f(o.get("error_mean_pct"), 4), _f(o.get("error_max_pct"), 3),
                     _f(o["mean_dt_ms"], 3), _f(o.get("warm_s"), 1), _f(o.get("cold_s"), 1),
                     _f(o["peak_rss_bytes"] / 2**20, 0), _f(o["build_and_warmup_s"], 1)])
        for label, t in r["theirs"].items():
            rows.append([r["scene"], t["particles"], f"SPlisHSPlasH {label}", _f(t["ms_per_step"]),
                         _f(o["ms_per_step"] / t["ms_per_step"]), _f(t["iterations"], 1),
                         _f(t.get("error_mean_pct"), 4), _f(t.get("error_max_pct"), 3), _f(t["mean_dt_ms"], 3),
                         _f(t.get("warm_s"), 1), _f(t.get("cold_s"), 1), "-", _f(t["init_boundary_s"], 1)])
    tables = [("suite", ["scene", "particles", "simulator", "ms/step", "ours/this", "iters", "err mean %",
                         "err max %", "dt ms", "warm s", "cold s", "peak RSS MB", "build / map s"], rows)]
    phase_rows = []
    for r in results:
        phase_rows.append([r["scene"], "ours", ", ".join(f"{k} {v:.2f}" for k, v in r["ours"]["phases"].items())])
        for label, t in r["theirs"].items():
            top = sorted(((k, v) for k, v in t["phases"].items() if k != "SimStep"), key=lambda kv: -kv[1])
            phase_rows.append([r["scene"], label, ", ".join(f"{k} {v:.2f}" for k, v in top[:7])])
    tables.append(("phases", ["scene", "simulator", f"ms/step by phase ({steps} steps)"], phase_rows))
    eq_rows = []
    for r in results:
        for match, (label, t) in zip(r["ours"].get("equal_error", []), r["theirs"].items()):
            eq_rows.append([r["scene"], label, _f(t["error_mean_pct"], 4), _f(t["ms_per_step"]),
                            _f(match["max_error"], 4), _f(match["error_mean_pct"], 4), match["matched"],
                            _f(match["ms_per_step"]), _f(match["iterations"], 1),
                            _f(match["ms_per_step"] / t["ms_per_step"])])
    if eq_rows:
        tables.append(("equal_error", ["scene", "SPlisHSPlasH", "their err mean %", "their ms/step",
                                       "our max_error %", "our err mean %", "within 10 %", "our ms/step",
                                       "our iters", "ours/theirs"], eq_rows))
    return tables


# ============================================================================ scale, precision
def scale(args, tmp, log):
    results = []
    for target in args.scale:
        scene = bs.BULK.with_particles(target)
        log(f"scale: {scene.name} (r = {scene.radius:.5g} m)")
        ours = run_ours(write_scene(scene, args.steps, tmp), [], args, tmp)
        results.append({"scene": scene.name, "radius": scene.radius, **ours})
    return results


def scale_table(results):
    rows = []
    small = results[0]
    for r in results:
        n = r["particles"]
        marginal = ((r["peak_rss_bytes"] - small["peak_rss_bytes"]) / (n - small["particles"])
                    if n > small["particles"] else None)
        fields = sum(r["field_bytes"].values())
        owners = {}
        for holder, size in r["field_bytes"].items():
            owners[holder.split(".")[0]] = owners.get(holder.split(".")[0], 0) + size
        top = sorted(r["field_bytes"].items(), key=lambda kv: -kv[1])[:4]
        rows.append([r["scene"], n, _f(r["ms_per_step"]), _f(1e6 * r["ms_per_step"] / n, 1),
                     _f(r["peak_rss_bytes"] / 2**20, 0), _f(r["peak_rss_bytes"] / n, 0), _f(marginal, 0),
                     _f(fields / n, 0), ", ".join(f"{k} {v / n:.0f}" for k, v in sorted(owners.items(),
                                                                                         key=lambda kv: -kv[1])),
                     ", ".join(f"{k} {v / n:.0f}" for k, v in top)])
    return [("scale", ["scene", "particles", "ms/step", "ms per M particle-steps", "peak RSS MB", "RSS B/particle",
                       "marginal RSS B/particle", "field B/particle", "by owner", "largest fields"], rows)]


def precision(args, tmp, log):
    scene = bs.SUITE[args.only[0]] if args.only else bs.BULK
    path = write_scene(scene, args.steps, tmp)
    steps = sample_steps(scene.particles(), args.steps, args.error_every)
    results = []
    for p in args.precision:
        log(f"precision {p}: {scene.name}")
        results.append({"scene": scene.name, "precision": p,
                        **run_ours(path, [f"simulation.precision={p}"], args, tmp, error_steps=steps)})
    return results


def precision_table(results):
    base = results[0]
    rows = [[r["scene"], r["precision"], _f(r["ms_per_step"]), _f(r["ms_per_step"] / base["ms_per_step"]),
             _f(r["iterations"], 1), _f(r["error_mean_pct"], 4), _f(r["error_mean_pct"] - base["error_mean_pct"], 4),
             _f(r["error_max_pct"], 3)] for r in results]
    return [("precision", ["scene", "precision", "ms/step", f"ratio to {base['precision']}", "iters", "err mean %",
                           f"err mean - {base['precision']}", "err max %"], rows)]


# ============================================================================ the skip table
@dataclasses.dataclass(frozen=True)
class SkipRow:
    """One optional phase: on a scene that has it (``on`` overrides) and without it (``off``: None when the
    phase exists only where the scene has the feature, so its own timer is the saving); ``whole``: measured
    through the CLI (export, report), the rest by the phase timers of a measuring child."""
    phase: str
    scene: str                    # a suite / skip scene name, or a configs/ YAML path
    phases: tuple                 # our timers that hold its cost
    when: str                     # when the code skips it
    log: str = ""                 # how the run's skipped lines (log and manifest) begin when it is skipped
    on: tuple = ()
    off: tuple | None = None
    whole: bool = False


SKIP_ROWS = [
    SkipRow("solid motion", "sphere_49k", ("solids",), "every solid static (scene.py: PrescribedMotions dropped)",
            "solid motion:",
            on=("solids[1].motion={type: rotate, axis: [0, 1, 0], angular_velocity: 1.0, center: [1.6, 0.25, 0.5]}",),
            off=()),
    SkipRow("geometry refresh", "configs/stretching_shapes_dam_break.yaml", ("geometry",),
            "no prescribed deformation (DeformingMeshes empty)", "geometry refresh:"),
    SkipRow("boundary, 5 % near", "near5_40k", ("boundary",), "per particle: no contact within h (+ margin)"),
    SkipRow("boundary, 60 % near", "near60_7k", ("boundary",), "per particle: no contact within h (+ margin)"),
    SkipRow("divergence solve", "bulk_49k", ("divergence",), "simulation.solver.divergence_solver: false",
            "divergence solver:", off=("simulation.solver.divergence_solver=false",)),
    SkipRow("viscosity", "bulk_49k", ("forces",), "simulation.viscosity.method: none", "viscosity:",
            off=("simulation.viscosity.method=none",)),
    SkipRow("reactions + rigid solver", "configs/floating_box.yaml", ("coupling",),
            "no dynamic or soft solid (no RigidBodies; forces on solids only on request)", "rigid bodies:",
            on=("simulation.relax_steps=0",)),
    SkipRow("soft solver", "configs/soft_float.yaml", ("coupling", "softbody", "soft_surface"),
            "no soft solid (no XPBD solver)", "soft bodies:", on=("simulation.relax_steps=0",)),
    SkipRow("export fields", "slab_8k", ("export",), "output.fields: [] (positions only)", off=("output.fields=[]",),
            whole=True),
    SkipRow("wall-pressure export", "slab_8k", ("export",), "no 'pressure' in output.fields, or no solid",
            off=("output.fields=[velocity, density, rho_b]",), whole=True),
    SkipRow("solid frames", "slab_8k", ("export",), "output.write_solids: false (static solids: one frame anyway)",
            off=("output.write_solids=false",), whole=True),
    SkipRow("report.png", "slab_8k", (), "output.report: false", off=("output.report=false",), whole=True),
]
NOT_TOGGLEABLE = ["edge corrections (boundary junction corrections at sharp edges): no config key turns them off; "
                  "they run inside the boundary phase, so their cost is part of its rows"]


def _skip_scene(row, steps, tmp):
    if row.scene in bs.SUITE or row.scene in bs.SKIP_SCENES:
        return write_scene({**bs.SUITE, **bs.SKIP_SCENES}[row.scene], steps, tmp)
    return REPO / row.scene


def _skip_lines(skipped, start):
    return "; ".join(line for line in skipped if start and line.startswith(start)) or "-"


def skip_table(args, tmp, log):
    """Each row's runs; whole-command rows share one kernel cache and HOME, primed by a first (discarded) run
    per scene, and their runs with the phase on once per scene."""
    rows = [r for r in SKIP_ROWS if not args.only or r.phase in args.only or r.scene in args.only]
    env = {"cache": pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="ticache_")),
           "home": pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="home_"))}
    warm_on, seen_lines, out = {}, [], []
    for row in rows:
        path = _skip_scene(row, args.steps, tmp)
        log(f"skip table: {row.phase} on {row.scene}")
        if row.whole:
            key = (row.scene, row.on)
            if key not in warm_on:
                warm_run(path, list(row.on), args.steps, tmp, env)          # compiles, fills the caches
                warm_on[key] = warm_run(path, list(row.on), args.steps, tmp, env)
            on, off = warm_on[key], warm_run(path, list(row.on) + list(row.off), args.steps, tmp, env)
            cost = lambda m: sum(m["timings"].get(p, 0.0) for p in row.phases)   # noqa: E731 (seconds, whole run)
            out.append({"phase": row.phase, "scene": row.scene, "when": row.when, "whole": True,
                        "on_warm_s": on["warm_s"], "off_warm_s": off["warm_s"],
                        "phase_on_s": cost(on["manifest"]) if row.phases else None,
                        "phase_off_s": cost(off["manifest"]) if row.phases else None,
                        "recorded": f"config output.* in the manifest; outputs: "
                                    f"{', '.join(sorted(off['manifest'].get('outputs', {})))}"})
            continue
        on = run_ours(path, list(row.on), args, tmp, error_steps=[args.steps] if "boundary" in row.phases else ())
        seen_lines += on["skipped"]
        entry = {"phase": row.phase, "scene": row.scene, "when": row.when, "whole": False, "log": row.log,
                 "particles": on["particles"], "on_ms": on["ms_per_step"],
                 "phase_ms": sum(on["phases"].get(p, 0.0) for p in row.phases), "near_fraction": on.get("near_fraction")}
        if row.off is not None:
            off = run_ours(path, list(row.on) + list(row.off), args, tmp)
            seen_lines += off["skipped"]
            entry.update(off_ms=off["ms_per_step"], phase_off_ms=sum(off["phases"].get(p, 0.0) for p in row.phases),
                         recorded=_skip_lines(off["skipped"], row.log))
        out.append(entry)
    for entry in out:            # a phase only scenes with the feature have: the line every other scene logs
        if "recorded" not in entry:
            entry["recorded"] = (_skip_lines(dict.fromkeys(seen_lines), entry["log"]) if entry["log"] else
                                 "nothing (per particle, inside the boundary phase; the manifest's summary has "
                                 "particles_near_boundary_last_step)")
    return out


def skip_tables(results):
    rows = []
    for r in results:
        if r["whole"]:
            saving = r["on_warm_s"] - r["off_warm_s"]
            rows.append([r["phase"], r["scene"], r["when"], r["recorded"], "-",
                         f"{_f(r['phase_on_s'], 3)} s -> {_f(r['phase_off_s'], 3)} s" if r["phase_on_s"] is not None
                         else "-", f"{_f(r['on_warm_s'], 1)} -> {_f(r['off_warm_s'], 1)} s ({saving:+.1f} s)"])
            continue
        near = r["near_fraction"]
        phase = f"{r['phase_ms']:.2f} ms/step" + (f" ({100 * near:.0f} % near; ns per particle "
                                                   f"{1e6 * r['phase_ms'] / r['particles']:.0f}, per near particle "
                                                   f"{1e6 * r['phase_ms'] / max(near * r['particles'], 1):.0f})"
                                                   if near is not None else "")
        total = (f"{r['on_ms']:.2f} -> {r['off_ms']:.2f} ms/step ({r['on_ms'] - r['off_ms']:+.2f})"
                 if "off_ms" in r else f"{r['on_ms']:.2f} ms/step with it; saving = its phase time")
        rows.append([r["phase"], r["scene"], r["when"], r["recorded"], r["particles"], phase, total])
    return [("skip", ["optional phase", "scene", "skipped when", "recorded when skipped (log / manifest)",
                      "particles", "its cost (phase timers)", "saving (whole step / whole command)"], rows)]


# ============================================================================ output
def markdown(title, header, rows):
    lines = [f"\n### {title}", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def save(folder, results, tables):
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.json").write_text(json.dumps(results, indent=1, default=str))
    for title, header, rows in tables:
        with open(folder / f"{title}.csv", "w", newline="") as f:
            csv.writer(f).writerows([header] + rows)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_ours"]:
        return ours_child(argv[1])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--scale", type=int, nargs="+", metavar="N", help="particle counts of the bulk dam break")
    mode.add_argument("--skip-table", action="store_true")
    mode.add_argument("--precision", nargs="+", choices=["f32", "f64"])
    ap.add_argument("--only", nargs="+", help="suite scenes (or skip-table phases / scenes, or --precision's scene)")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the best is reported")
    ap.add_argument("--warmup", type=int, default=5, help="our steps before timing (kernels compiled)")
    ap.add_argument("--skip", type=int, default=0, help="error samples left out of the averages (the first ones)")
    ap.add_argument("--error-every", type=int, help="steps between error samples (default: every step, "
                                                    "thinned so SPlisHSPlasH's kept positions stay under 256 MB)")
    ap.add_argument("--theirs", nargs="*", default=["3:0", "3:1", "3:2", "1"], metavar="METHOD[:ORDER]",
                    help="SPlisHSPlasH variants: 3:ORDER tube maps, 1 density maps, 2 volume maps, 0 Akinci; "
                         "--theirs with no value: ours only")
    ap.add_argument("--their-wall-offset", type=float, default=0.0,
                    help="boundary.wall_offset of the Simulation that measures SPlisHSPlasH's particles")
    ap.add_argument("--equal-error", action="store_true", help="also ours at each variant's reached error")
    ap.add_argument("--no-wall", action="store_true", help="no whole-command (cold / warm) runs")
    ap.add_argument("--cache", help="SPlisHSPlasH's map cache, kept (their density maps take minutes to build)")
    ap.add_argument("--cold-density-maps", action="store_true",
                    help="also time SPlisHSPlasH's density-map variants with an empty map cache (the map is built "
                         "again: minutes per scene; without it their build time is the 'map s' column)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per child process")
    ap.add_argument("--save", help="folder for results.json and the tables' CSV files")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or not 0 <= args.skip < args.steps:
        ap.error("--steps and --repeats must be >= 1, --skip in [0, --steps)")

    def log(line):
        print(f"[{time.strftime('%H:%M:%S')}] {line}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="bench_suite_") as tmp:
        if args.scale:
            results = scale(args, tmp, log)
            tables = scale_table(results)
        elif args.skip_table:
            results = {"rows": skip_table(args, tmp, log), "not_toggleable": NOT_TOGGLEABLE}
            tables = skip_tables(results["rows"])
        elif args.precision:
            results = precision(args, tmp, log)
            tables = precision_table(results)
        else:
            results = suite(args, tmp, log)
            tables = suite_tables(results, args.steps)
    print(f"{args.steps} steps, best of {args.repeats}, {args.threads} threads, {time.strftime('%Y-%m-%d %H:%M')}")
    for table in tables:
        print(markdown(*table))
    if args.skip_table:
        print("\nnot toggleable: " + "; ".join(NOT_TOGGLEABLE))
    if args.save:
        save(args.save, results, tables)
    return 0


if __name__ == "__main__":
    sys.exit(main())
