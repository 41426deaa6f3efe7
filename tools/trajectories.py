"""Trajectories per boundary method (the paper's Figs. 4, 6 and 13): how smooth a lone particle moves along
a wall, and how far a dropped rigid sphere's path strays from the density-map reference.

    python tools/trajectories.py slide [--methods ...]   # configs/sliding_particle_incline.yaml (Fig. 4)
    python tools/trajectories.py roll  [--methods ...]   # configs/rolling_particle_cylinder.yaml (Fig. 6)
    python tools/trajectories.py drop  [--methods ...] [--end-time 1.5]   # configs/rigid_sphere_block.yaml (Fig. 13)
    [--csv PATH] [--precision f64]

Methods as tools/bench_boundary.py names them: tube_maps (order 2), tube_maps:0 / tube_maps:1 (its
orders; 0 is the planar baseline), density_maps:N, volume_maps:N, akinci; a method this build lacks is
skipped with a line saying so.

slide: one particle, no viscosity, slides down a box tilted by 20 degrees. After it has settled
  (t > --settle, default 0.3 s: the drop from 0.15 h onto the face and its bounce are over): its distance d to the face (mean, std, largest step-to-step change, all
  / h) and its speed along the slope: its jitter (RMS of the speed's second difference per step), the RMS
  of its residual from a straight-line fit, and that fit's slope against the frictionless g sin(20 deg).
roll: one particle rolls down a solid cylinder (h/R = 0.2). The map and particle methods need a
  bounded solid, so every method gets the same capsule (the cylinder, 3 m long, the particle at its
  middle). Polar angle from the top between 5 and 40 degrees (a frictionless point leaves at 48.2): d
  (mean, std, largest step change, / h), and the jitter of its speed along the arc.
drop: the rigid sphere (R = 0.1 m, density 500) dropped into a block of water; per method the height y(t)
  of its body frame (SolidSet.pose: for an analytic sphere, its centre's displacement from the start),
  its lowest and final value, the largest and mean |y - y_ref| over the run (/ particle radius r) with the
  reference density_maps:50 (the first density-map entry of --methods), the time until |y - y_ref| first
  exceeds r, the same two gaps up to --window seconds, and the boundary phase's ms per step.
  The flow is chaotic once the sphere nears the floor, so the default methods run the reference twice: the
  second run ("rerun") differs from the first only by the order in which threads add float atomics, and its
  gap is the floor below which no method can be told apart from the reference. --paths writes every y(t).
"""
import argparse
import csv
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_boundary import method_case  # noqa: E402
from taichi_tube import load_scene, runtime  # noqa: E402

SCENES = {"slide": ROOT / "configs" / "sliding_particle_incline.yaml",
          "roll": ROOT / "configs" / "rolling_particle_cylinder.yaml",
          "drop": ROOT / "configs" / "rigid_sphere_block.yaml"}
DEFAULT_METHODS = {"slide": ["tube_maps", "tube_maps:0", "density_maps:50", "density_maps:8", "volume_maps:16",
                             "akinci"],
                   "roll": ["tube_maps", "tube_maps:0", "density_maps:50", "density_maps:8", "volume_maps:16",
                            "akinci"],
                   "drop": ["density_maps:50", "density_maps:50", "tube_maps", "density_maps:8", "volume_maps:16",
                            "volume_maps:8", "akinci"]}
INCLINE_DEG = 20.0
CAPSULE_HALF_LENGTH = 1.5


def boundary_of(spec):
    """(label, boundary overrides) of a method entry; tube_maps:K is Tube Maps at order K."""
    name, _, n = spec.partition(":")
    if name == "tube_maps" and n:
        return f"tube_maps order {n}" + (" (planar)" if n == "0" else ""), {"method": "tube_maps", "order": int(n)}
    label, boundary, _ = method_case(spec)
    return label, boundary


def load(kind, boundary, precision, extra=()):
    sets = [f"boundary.{key}={value}" for key, value in boundary.items()]
    sets += [f"simulation.precision={precision}", "output.write_solids=false", *extra]
    scene = load_scene(SCENES[kind], sets)
    if kind == "roll":          # the infinite cylinder as a capsule: bounded, for every method alike
        c = scene.solids[0]
        axis = np.asarray(c.axis, dtype=float) / np.linalg.norm(c.axis)
        center = np.asarray(c.center, dtype=float)
        data = scene.model_dump()
        data["solids"][0] = {"name": c.name, "shape": "capsule", "radius": c.radius,
                             "a": (center - CAPSULE_HALF_LENGTH * axis).tolist(),
                             "b": (center + CAPSULE_HALF_LENGTH * axis).tolist()}
        scene = type(scene).model_validate(data)
    return scene


def particle_path(scene):
    """Times and positions of particle 0 at every step."""
    from taichi_tube.sim import Simulation
    sim = Simulation(scene)
    t, x = [], []
    while sim.time < scene.simulation.end_time:
        sim.step()
        t.append(sim.time)
        x.append(sim.particles.x.to_numpy()[0])        # one particle: a 3-float read per step
    return np.array(t), np.array(x), scene.support_radius


def slide_stats(scene, settle):
    box = scene.solids[0]
    R = box.rotation()
    n, tangent = R[:, 1], R[:, 0]
    t, x, h = particle_path(scene)
    d = (x - np.asarray(box.center)) @ n - box.half_extents[1]
    s = (x - np.asarray(box.center)) @ tangent
    v = speed_of(s, t)
    keep = t[1:] > settle
    dr, ts, vs = d[1:][keep] / h, t[1:][keep], v[keep]
    fit = np.polyfit(ts, vs, 1)
    g = np.linalg.norm(scene.simulation.gravity) * np.sin(np.radians(INCLINE_DEG))
    return {"mean d/h": dr.mean(), "std d/h": dr.std(), "max step d/h": np.max(np.abs(np.diff(dr))),
            "speed jitter": jitter(vs), "speed residual rms": np.sqrt(np.mean((vs - np.polyval(fit, ts)) ** 2)),
            "accel / g sin": fit[0] / g, "steps": len(t)}


def speed_of(s, t):
    """Speed over each step, (s[k] - s[k-1]) / (t[k] - t[k-1]), k >= 1: the velocity the symplectic step
    moved with, so a steady acceleration gives a straight line exactly (np.gradient's one-sided ends
    would show as a kink)."""
    return np.diff(s) / np.diff(t)


def jitter(v):
    """RMS of the speed's second difference per step [m/s]: ~ v'' dt^2 for a smooth motion, the size of
    the kicks for a bumpy one."""
    return float(np.sqrt(np.mean(np.diff(v, 2) ** 2)))


def roll_stats(scene, settle):
    capsule = scene.solids[0]
    a, b = np.asarray(capsule.a), np.asarray(capsule.b)
    axis = (b - a) / np.linalg.norm(b - a)
    center = 0.5 * (a + b)
    up = -np.asarray(scene.simulation.gravity) / np.linalg.norm(scene.simulation.gravity)
    t, x, h = particle_path(scene)
    rel = x - center
    radial = rel - np.outer(rel @ axis, axis)
    dist = np.linalg.norm(radial, axis=1)
    d = dist - capsule.radius
    angle = np.degrees(np.arccos(np.clip(radial @ up / dist, -1, 1)))
    keep = (angle > 5) & (angle < 40)
    if keep.sum() < 8:
        return {"mean d/h": np.nan, "std d/h": np.nan, "max step d/h": np.nan, "speed jitter": np.nan,
                "note": f"never rolled 5..40 degrees (max {angle.max():.1f})", "steps": len(t)}
    arc = capsule.radius * np.radians(angle)
    speed = speed_of(arc, t)
    keep = keep[1:]
    dr, vs = d[1:][keep] / h, speed[keep]
    return {"mean d/h": dr.mean(), "std d/h": dr.std(), "max step d/h": np.max(np.abs(np.diff(dr))),
            "speed jitter": jitter(vs), "steps": len(t)}


def drop_path(scene):
    """Times, the sphere's centre heights, and the boundary phase's seconds per step."""
    from taichi_tube.sim import Simulation
    sim = Simulation(scene)
    ball = sim.parts.solids.names.index("ball")
    sim.step()                                  # the first step compiles the kernels: not timed
    t, y = [sim.time], [sim.parts.solids.pose(ball)[1][1]]
    sim.timings.clear()
    clock = time.perf_counter()
    while sim.time < scene.simulation.end_time:
        sim.step()
        t.append(sim.time)
        y.append(sim.parts.solids.pose(ball)[1][1])
    wall = time.perf_counter() - clock
    steps = len(t) - 1
    return np.array(t), np.array(y), sim.timings["boundary"] / steps, wall / steps


def write_paths(path, paths):
    """One CSV of every method's sphere height y(t), on the reference's times (linear interpolation)."""
    labels = list(paths)
    t_ref = paths[labels[0]][0]
    columns = [np.interp(t_ref, *paths[label]) for label in labels]
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t", *labels])
        writer.writerows(zip(t_ref, *columns))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("experiment", choices=list(SCENES))
    ap.add_argument("--methods", nargs="+", default=None)
    ap.add_argument("--precision", default=None, help="f64 for slide/roll, f32 for drop by default")
    ap.add_argument("--settle", type=float, default=0.3, help="slide: seconds left out at the start")
    ap.add_argument("--end-time", type=float, default=None, help="simulation.end_time override")
    ap.add_argument("--window", type=float, default=0.5, help="drop: seconds of the plunge the windowed gaps cover")
    ap.add_argument("--csv", default=None)
    ap.add_argument("--paths", default=None, help="drop: CSV of every method's y(t)")
    args = ap.parse_args(argv)
    precision = args.precision or ("f32" if args.experiment == "drop" else "f64")
    runtime.init(arch="cpu", precision=precision)
    from taichi_tube.boundary.factory import METHODS
    extra = [f"simulation.end_time={args.end_time}"] if args.end_time else []
    rows = []
    reference = None
    seen = set()
    for spec in args.methods or DEFAULT_METHODS[args.experiment]:
        label, boundary = boundary_of(spec)
        label += " (rerun)" if spec in seen else ""
        seen.add(spec)
        if boundary["method"] not in METHODS:
            print(f"skipped {spec}: boundary.method {boundary['method']!r} is not in this build", flush=True)
            continue
        scene = load(args.experiment, boundary, precision, extra)
        if args.experiment == "slide":
            row = slide_stats(scene, args.settle)
        elif args.experiment == "roll":
            row = roll_stats(scene, args.settle)
        else:
            t, y, boundary_s, step_s = drop_path(scene)
            if reference is None and boundary["method"] == "density_maps":
                reference = (label, t, y)
            row = {"boundary ms/step": 1e3 * boundary_s, "step ms": 1e3 * step_s, "steps": len(t),
                   "lowest y": y.min(), "final y": y[-1], "_path": (t, y)}
        rows.append((label, row))
        print(f"{label}: {({k: v for k, v in row.items() if not k.startswith('_')})}", flush=True)
    if args.experiment == "drop" and reference is not None:
        ref_label, t_ref, y_ref = reference
        r = load("drop", {}, precision).simulation.particle_radius
        paths = {}
        for label, row in rows:
            t, y = row.pop("_path")
            paths[label] = (t, y)
            common = (t >= t_ref[0]) & (t <= t_ref[-1])
            tc = t[common]
            gap = np.abs(y[common] - np.interp(tc, t_ref, y_ref)) / r
            early = tc <= args.window
            row[f"max |y - y({ref_label})| / r"] = gap.max()
            row["mean |y - y_ref| / r"] = gap.mean()
            row[f"max gap / r, t <= {args.window:g} s"] = gap[early].max()
            row[f"mean gap / r, t <= {args.window:g} s"] = gap[early].mean()
            row["within r until (s)"] = float(tc[np.argmax(gap > 1.0)]) if (gap > 1.0).any() else float(tc[-1])
        if args.paths:
            write_paths(args.paths, paths)
    else:
        for _, row in rows:
            row.pop("_path", None)
    keys = [k for k in rows[0][1] if k != "note"] if rows else []
    print(f"\n{args.experiment} ({SCENES[args.experiment].name}, {precision}):\n")
    print("| method | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for label, row in rows:
        cells = [f"{row[k]:.3g}" if isinstance(row.get(k), float) else str(row.get(k, "-")) for k in keys]
        print(f"| {label} | " + " | ".join(cells) + (f" ({row['note']})" if "note" in row else "") + " |")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=["method", *keys, "note"])
            writer.writeheader()
            writer.writerows({"method": label, **row} for label, row in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
