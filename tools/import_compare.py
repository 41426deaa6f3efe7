"""Imported SPlisHSPlasH scenes run on both simulators long enough to compare a flow quantity and the step time.

    python tools/import_compare.py [--only GridModel_NoginaSellan2026 DamBreakModel ...] [--end-time 1.0]
                                   [--sample-every 0.01] [--times 0.25 0.5 0.75 1.0] [--warmup 5]
                                   [--threads 2] [--timeout 1200] [--out outputs/import_compare]

Each scene of the pysplishsplash wheel's bin/data/Scenes named in --only is converted by `taichi-tube import`
(tools/import_table.py's path), then run, one simulation at a time, back to back:
1. ours: the imported YAML in a child process (`_ours`), until the clock reaches --end-time;
2. theirs, as imported: SPlisHSPlasH on the same JSON with what the importer could not carry over and that
   changes the physics switched off (the Materials' viscosityMethod set to 0, none: ours has no "Standard"
   viscosity), so both sides run the same model;
3. theirs, as shipped: the JSON unchanged (its viscosity on), to show what that difference is worth.
Both sides sample the fluid (and the dynamic bodies' centres) at t = 0 and after the first step at or past each
multiple of --sample-every; each quantity (QUANTITIES: the surge front, the fluid's centre of mass, a body's
centre, all lengths in m) is compared at --times (linear interpolation between samples) and as its largest gap
over the run, in particle radii. ms/step is the median of the steps' wall times, ours after --warmup steps (the
first steps compile Taichi kernels), theirs over all (its own timing of timeStepNoGUI), both on --threads threads
(ours: Taichi's CPU thread pool, TI_CPU_MAX_NUM_THREADS; theirs: OpenMP's, OMP_NUM_THREADS); the load average of
the machine is printed beside each scene. On a machine busier than its cores, use --threads 1: OpenMP's barriers
spin, and SPlisHSPlasH on 2 threads ran 6-15 times slower than on 1 at a load of 8 on 2 cores.
Writes OUT/<scene>.yaml, OUT/<scene>_series.csv (the quantities at every sample of each side),
OUT/import_compare.json, and prints the tables (markdown).
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import sysconfig
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from import_table import absolute_files  # noqa: E402

DEFAULT_SCENES = ["GridModel_NoginaSellan2026", "DoubleDamBreak", "DamBreakModel", "DamBreakWithObjects"]
SPS_METHODS = {0: "akinci", 1: "density_maps", 2: "volume_maps", 3: "tube_maps"}


# ----------------------------------------------------------------------------- quantities (pure numpy)

def front(x, direction, q=99.0) -> float:
    """The surge front along ``direction``: the q-th percentile of the particles' coordinate x . d (the largest
    coordinate, less the few splashed particles ahead of the front)."""
    d = np.asarray(direction, dtype=np.float64)
    return float(np.percentile(np.asarray(x, dtype=np.float64) @ (d / np.linalg.norm(d)), q))


def inner_front(x, normal, q=1.0) -> float:
    """How far the fluid nearest a plane through the origin with ``normal`` is from it: the q-th percentile of
    |x . n| (two columns running at each other across that plane: half the gap between their fronts)."""
    n = np.asarray(normal, dtype=np.float64)
    return float(np.percentile(np.abs(np.asarray(x, dtype=np.float64) @ (n / np.linalg.norm(n))), q))


def centre(x, axis) -> float:
    """The fluid's centre of mass along ``axis`` (equal masses)."""
    return float(np.asarray(x, dtype=np.float64)[:, axis].mean())


def max_gap(t_a, q_a, t_b, q_b) -> float:
    """The largest |q_a - q_b| over the samples of a inside b's time span (b interpolated linearly)."""
    t_a, q_a = np.asarray(t_a), np.asarray(q_a)
    inside = (t_a >= t_b[0]) & (t_a <= t_b[-1])
    return float(np.abs(q_a[inside] - np.interp(t_a[inside], t_b, q_b)).max())


def _body(k, axis):
    return lambda x, bodies: float(bodies[k, axis])


QUANTITIES = {      # scene -> [(label, f(fluid positions (n, 3), bodies' centres (n_bodies, 3)) -> m)]
    "DamBreakModel": [("surge front x (99th pct)", lambda x, b: front(x, (1, 0, 0))),
                      ("fluid centre y", lambda x, b: centre(x, 1))],
    "DoubleDamBreak": [("fronts to mid plane x+z=0 (1st pct)", lambda x, b: inner_front(x, (1, 0, 1))),
                       ("fluid centre y", lambda x, b: centre(x, 1))],
    "GridModel_NoginaSellan2026": [("fluid centre x (down the slope)", lambda x, b: centre(x, 0)),
                                   ("fluid centre y", lambda x, b: centre(x, 1))],
    "DamBreakWithObjects": [("surge front x (99th pct)", lambda x, b: front(x, (1, 0, 0))),
                            ("sphere centre x", _body(1, 0)), ("sphere centre y", _body(1, 1)),
                            ("cylinder centre y", _body(2, 1)), ("torus centre y", _body(3, 1))],
}


def curves(scene, series) -> dict[str, np.ndarray]:
    """Each quantity of ``scene`` at every sample of ``series`` ({"t", "x", "bodies"})."""
    return {label: np.array([f(x, b) for x, b in zip(series["x"], series["bodies"])])
            for label, f in QUANTITIES[scene]}


# ----------------------------------------------------------------------------- the two simulators

def as_imported(doc: dict) -> dict:
    """The SPlisHSPlasH scene as our import runs it: its materials' viscosity off (viscosityMethod 0)."""
    for material in doc.get("Materials", []):
        material["viscosityMethod"] = 0
    return doc


def _ours_worker(yaml_path, end_time, sample_every, out_npz):
    """Child process: our Simulation of the imported YAML until ``end_time``, sampled as SPlisHSPlasH's."""
    from taichi_tube.config import load_scene
    from taichi_tube.sim import Simulation
    scene = load_scene(yaml_path)
    start = time.perf_counter()
    sim = Simulation(scene)
    build_s = time.perf_counter() - start
    rigid, n_solids = sim.parts.rigid, sim.parts.solids.num_solids
    samples = {"t": [], "x": [], "bodies": []}

    def sample():
        bodies = np.full((n_solids, 3), np.nan)
        if rigid is not None:
            bodies[rigid.index] = rigid.x
        samples["t"].append(sim.time)
        samples["x"].append(sim.fields("position")["position"].astype(np.float32))
        samples["bodies"].append(bodies)

    sample()
    while sim.time < end_time - 1e-12:
        sim.step()
        if sim.time >= sample_every * len(samples["t"]) - 1e-12:
            sample()
    h = sim.history.columns()
    summary = sim.summary()
    np.savez(out_npz, t=np.array(samples["t"]), x=np.stack(samples["x"]), bodies=np.stack(samples["bodies"]),
             step_dt=h["dt"], step_ms=h["wall_ms"], iterations=h["pressure_iterations"],
             iterations_v=h["divergence_iterations"])
    b = scene.boundary
    info = {"particles": int(summary["particles"]), "build_s": build_s, "skipped": sim.skipped,
            "boundary": b.method + (f" order {b.order}" if b.method == "tube_maps" else "")
            + f", wall_offset {b.wall_offset}",
            "dt": scene.simulation.time_step.model_dump(), "max_error": scene.simulation.solver.max_error,
            "max_error_v": scene.simulation.solver.max_error_v, "viscosity": scene.simulation.viscosity.method,
            "pushed_out_particles": summary["pushed_out_particles"],
            "particles_inside_solids_at_end": summary["particles_inside_solids_at_end"]}
    pathlib.Path(out_npz).with_suffix(".json").write_text(json.dumps(info))


def run_ours(yaml_path, end_time, sample_every, out: pathlib.Path, timeout, threads) -> tuple[dict, dict]:
    """(series, info) of our run in a child process (its own Taichi runtime on ``threads`` CPU threads; a crash
    stays there)."""
    npz = out / f"{yaml_path.stem}_ours.npz"
    cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), "_ours", str(yaml_path), repr(end_time),
           repr(sample_every), str(npz)]
    env = dict(os.environ, TI_CPU_MAX_NUM_THREADS=str(threads))
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if done.returncode != 0 or not npz.is_file():
        raise RuntimeError(f"our run of {yaml_path} failed (code {done.returncode}):\n{done.stderr[-2000:]}")
    with np.load(npz) as series:
        return dict(series), json.loads(npz.with_suffix(".json").read_text())


def run_theirs(sps, doc, args) -> dict:
    return sps.run_scene(doc, None, end_time=args.end_time, sample_every=args.sample_every, timeout=args.timeout,
                         threads=args.threads)


# ----------------------------------------------------------------------------- one scene

def step_stats(series, skip) -> dict:
    ms = series["step_ms"][skip:]
    return {"steps": int(len(series["step_ms"])), "ms_median": float(np.median(ms)), "ms_mean": float(ms.mean()),
            "first_step_s": float(series["step_ms"][0]) / 1e3, "dt_mean": float(series["step_dt"].mean()),
            "iterations": float(series["iterations"].mean()), "iterations_v": float(series["iterations_v"].mean())}


def compare(stem, scenes_dir: pathlib.Path, out: pathlib.Path, args, sps) -> dict:
    from taichi_tube.io.splishsplash_scene import convert
    path = scenes_dir / f"{stem}.json"
    yaml_path = out / f"{stem}.yaml"
    imported = convert(path, yaml_path)
    yaml_path.write_text(imported.yaml_text(path.name))
    doc = absolute_files(json.loads(path.read_text()), path.parent)
    load = [os.getloadavg()[0]]
    start = time.perf_counter()
    ours, info = run_ours(yaml_path, args.end_time, args.sample_every, out, args.timeout, args.threads)
    ours_s = time.perf_counter() - start
    load.append(os.getloadavg()[0])
    runs = {"imported": run_theirs(sps, as_imported(json.loads(json.dumps(doc))), args),
            "shipped": run_theirs(sps, doc, args)}
    load.append(os.getloadavg()[0])
    r = runs["imported"]["particle_radius"]
    eff = runs["imported"]["effective"]
    row = {"scene": stem, "load": load, "ours_wall_s": ours_s, "ours": {**info, **step_stats(ours, args.warmup)},
           "theirs": {"particles": runs["imported"]["n_fluid_particles"],
                      "boundary": SPS_METHODS[eff["boundaryHandlingMethod"]], "cflMethod": eff["cflMethod"],
                      "max_error": eff["maxError"], "max_error_v": eff["maxErrorV"],
                      "viscosity_method": {k: v["effective"]["viscosityMethod"] for k, v in runs.items()},
                      **step_stats(runs["imported"]["series"], 0),
                      "shipped": step_stats(runs["shipped"]["series"], 0)},
           "radius": r, "quantities": {}}
    q_ours, q = curves(stem, ours), {k: curves(stem, v["series"]) for k, v in runs.items()}
    t_ours, t = ours["t"], {k: v["series"]["t"] for k, v in runs.items()}
    def at(tt, qq):
        return [float(np.interp(ti, tt, qq)) for ti in args.times]

    for label in q_ours:
        row["quantities"][label] = {
            "ours": at(t_ours, q_ours[label]), "imported": at(t["imported"], q["imported"][label]),
            "shipped": at(t["shipped"], q["shipped"][label]),
            "max_gap_r": max_gap(t_ours, q_ours[label], t["imported"], q["imported"][label]) / r,
            "max_gap_shipped_r": max_gap(t["shipped"], q["shipped"][label], t["imported"], q["imported"][label]) / r}
    _write_series(out / f"{stem}_series.csv", t_ours, q_ours, t, q)
    return row


def _write_series(path, t_ours, q_ours, t, q):
    """Every sample of each side: side, t, one column per quantity."""
    labels = list(q_ours)
    lines = ["side,t," + ",".join(labels)]
    for side, tt, qq in [("ours", t_ours, q_ours)] + [(f"splishsplash_{k}", t[k], q[k]) for k in t]:
        lines += [f"{side},{ti:.6g}," + ",".join(f"{qq[label][i]:.6g}" for label in labels) for i, ti in enumerate(tt)]
    path.write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- tables

def tables(rows, times, threads) -> str:
    head = ["scene", "load (1 min)", "particles ours/theirs", "t_end s", "steps ours/theirs",
            f"ms/step ours/theirs ({threads} thread{'s' if threads > 1 else ''})",
            "iterations p+v ours/theirs"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        o, s = row["ours"], row["theirs"]
        lines.append(f"| {row['scene']} | {' / '.join(f'{v:.1f}' for v in row['load'])} | {o['particles']} / "
                     f"{s['particles']} | {row['t_end']:g} | {o['steps']} / {s['steps']} | {o['ms_median']:.1f} / "
                     f"{s['ms_median']:.1f} | {o['iterations']:.1f}+{o['iterations_v']:.1f} / "
                     f"{s['iterations']:.1f}+{s['iterations_v']:.1f} |")
    head = ["scene", "quantity [m]"] + [f"t = {ti:g} s ours / theirs / theirs+visc" for ti in times] + \
        ["max gap / r", "viscosity's gap / r"]
    lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        for label, v in row["quantities"].items():
            cells = [f"{a:.3f} / {b:.3f} / {c:.3f}" for a, b, c in zip(v["ours"], v["imported"], v["shipped"])]
            lines.append(f"| {row['scene']} | {label} | " + " | ".join(cells)
                         + f" | {v['max_gap_r']:.1f} | {v['max_gap_shipped_r']:.1f} |")
    head = ["scene", "ours: boundary", "ours: dt (cfl, max)", "ours: max_error % / _v", "theirs: boundary",
            "theirs: cflMethod", "theirs: maxError % / V", "ours: first step s, mean dt", "theirs: mean dt"]
    lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        o, s = row["ours"], row["theirs"]
        lines.append(f"| {row['scene']} | {o['boundary']} | cfl {o['dt']['cfl']:g}, max {o['dt']['max']:g}"
                     f"{'' if o['dt']['adaptive'] else ' (fixed)'} | {o['max_error']:g} / {o['max_error_v']:g} | "
                     f"{s['boundary']} | {s['cflMethod']} | {s['max_error']:.3g} / {s['max_error_v']:.3g} | "
                     f"{o['first_step_s']:.1f}, {o['dt_mean'] * 1e3:.2f} ms | {s['dt_mean'] * 1e3:.2f} ms |")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_ours":
        _ours_worker(argv[1], float(argv[2]), float(argv[3]), argv[4])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default=str(pathlib.Path(sysconfig.get_path("scripts")) / "data" / "Scenes"))
    ap.add_argument("--only", nargs="+", default=DEFAULT_SCENES, choices=sorted(QUANTITIES))
    ap.add_argument("--end-time", type=float, default=1.0, help="simulated seconds")
    ap.add_argument("--sample-every", type=float, default=0.01, help="seconds between samples")
    ap.add_argument("--times", type=float, nargs="+", default=None, help="table times (default: end/4 .. end)")
    ap.add_argument("--warmup", type=int, default=5, help="our first steps left out of ms/step (compiles)")
    ap.add_argument("--threads", type=int, default=2, help="CPU threads of either side")
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per run of either side")
    ap.add_argument("--out", default="outputs/import_compare")
    args = ap.parse_args(argv)
    args.times = args.times or [args.end_time * k / 4 for k in (1, 2, 3, 4)]
    if not all(0 <= ti <= args.end_time for ti in args.times):
        ap.error(f"--times must lie in [0, --end-time {args.end_time}], got {args.times}")
    from import_table import _splishsplash
    sps = _splishsplash()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for stem in args.only:
        row = compare(stem, pathlib.Path(args.scenes), out, args, sps)
        row["t_end"] = args.end_time
        rows.append(row)
        print(f"{stem}: ours {row['ours_wall_s']:.0f} s", flush=True)
    (out / "import_compare.json").write_text(json.dumps(rows, indent=1))
    print(f"command: {' '.join(['python', 'tools/import_compare.py'] + argv)}")
    print(tables(rows, args.times, args.threads))
    return 0


if __name__ == "__main__":
    sys.exit(main())
