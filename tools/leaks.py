"""The paper's Fig. 15 (left) lesson, measured: how many fluid particles pass through a thin deforming
obstacle with each boundary method, density and volume maps at few quadrature nodes (matched to Tube
Maps' run time) against Tube Maps.

    python tools/leaks.py [--scene configs/thin_obstacle_leak.yaml]
                          [--methods tube_maps density_maps:8 volume_maps:8] [--csv PATH]

The scene throws a block of water at a plate (the solid named "plate": a procedural box mesh whose
thin axis is x, flapping by a bend). A particle *passed through* when it went from in front of the
plate (x below its front face minus the bend's largest sway and one particle radius) to behind it (x
beyond the back face plus the same margin) without leaving the plate's face, (y, z) inside it inset by
the support radius h, at any step in between: water going round the edges leaves the face on its way
(flags per particle, registered with the particles so the neighbour search's reordering carries them,
set by a small kernel after each step). Also printed: the particles the push-out ever moved out of the
plate (BoundaryMethod.leak_counts: they got inside it), the boundary phase and the geometry phase
(the plate's refresh, with a map method's rebuild) in ms per step, and the step's wall time, all
over the steps after the first (which compiles the kernels).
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

from trajectories import boundary_of  # noqa: E402
from taichi_tube import load_scene, runtime  # noqa: E402


def plate_region(scene):
    """(x front limit, x back limit, y-z centre, y-z half sizes) of the plate named "plate"."""
    plate = next(s for s in scene.solids if s.name == "plate")
    if plate.procedural is None or plate.procedural.kind != "box":
        raise SystemExit("leaks.py: the solid 'plate' must be a procedural box mesh (thin along x)")
    extents = np.asarray(plate.procedural.extents, dtype=float) * np.asarray(plate.scale, dtype=float)
    center = np.asarray(plate.translation, dtype=float)
    sway = 0.0
    for d in plate.deformation or []:
        if d.type == "bend":                        # sagitta of an arc of curvature a over the plate
            sway = max(sway, abs(d.amplitude) * max(extents[1], extents[2]) ** 2 / 8.0)
    margin = 0.5 * extents[0] + sway + scene.simulation.particle_radius
    inset = 0.5 * extents[1:] - scene.support_radius
    return center[0] - margin, center[0] + margin, center[1:], inset


def count_leaks(scene):
    import taichi as ti
    from taichi_tube.sim import Simulation
    front_x, back_x, yz_center, yz_half = plate_region(scene)
    sim = Simulation(scene)
    plate = sim.parts.solids.names.index("plate")
    particles = sim.particles
    armed = ti.field(ti.i8, particles.n_max)      # flags that follow the particles through reorders
    passed = ti.field(ti.i8, particles.n_max)
    was_front = ti.field(ti.i8, particles.n_max)
    for flag in (armed, passed, was_front):
        particles.register(flag)

    @ti.kernel
    def mark(front_x: float, back_x: float, cy: float, cz: float, hy: float, hz: float):
        for i in range(particles.n[None]):
            x = particles.x[i]
            if ti.abs(x[1] - cy) >= hy or ti.abs(x[2] - cz) >= hz:
                armed[i] = ti.i8(0)                   # off the plate's face: going round an edge
            elif x[0] < front_x:
                armed[i] = ti.i8(1)
                was_front[i] = ti.i8(1)
            if armed[i] == 1 and x[0] > back_x:
                passed[i] = ti.i8(1)

    sim.parts.boundary.reset_leak_counts()
    sim.step()                                  # the first step compiles the kernels: not timed
    mark(front_x, back_x, *yz_center, *yz_half)
    sim.timings.clear()
    clock = time.perf_counter()
    steps = 0
    while sim.time < scene.simulation.end_time:
        sim.step()
        steps += 1
        mark(front_x, back_x, *yz_center, *yz_half)
    wall = time.perf_counter() - clock
    n = particles.num_active
    pushed, moves = sim.parts.boundary.leak_counts()
    return {"passed through": int(passed.to_numpy()[:n].sum()), "of particles": n,
            "ever in front": int(was_front.to_numpy()[:n].sum()),
            "pushed out of plate (moves)": moves[plate], "pushed out (distinct, any solid)": pushed,
            "boundary ms/step": 1e3 * sim.timings["boundary"] / steps,
            "geometry ms/step": 1e3 * sim.timings.get("geometry", 0.0) / steps,
            "step ms": 1e3 * wall / steps, "steps": steps}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "configs" / "thin_obstacle_leak.yaml"))
    ap.add_argument("--methods", nargs="+", default=["tube_maps", "density_maps:8", "volume_maps:8"])
    ap.add_argument("--precision", default="f32")
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    runtime.init(arch="cpu", precision=args.precision)
    from taichi_tube.boundary.factory import METHODS
    rows = []
    for spec in args.methods:
        label, boundary = boundary_of(spec)
        if boundary["method"] not in METHODS:
            print(f"skipped {spec}: boundary.method {boundary['method']!r} is not in this build", flush=True)
            continue
        sets = [f"boundary.{k}={v}" for k, v in boundary.items()] + [f"simulation.precision={args.precision}"]
        row = count_leaks(load_scene(args.scene, sets))
        rows.append((label, row))
        print(f"{label}: {row}", flush=True)
    keys = list(rows[0][1]) if rows else []
    print(f"\n{pathlib.Path(args.scene).name}, {args.precision}:\n")
    print("| method | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for label, row in rows:
        print(f"| {label} | " + " | ".join(f"{row[k]:.3g}" if isinstance(row[k], float) else str(row[k])
                                         for k in keys) + " |")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=["method", *keys])
            writer.writeheader()
            writer.writerows({"method": label, **row} for label, row in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
