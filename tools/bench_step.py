"""Milliseconds per step of a dam break, phase by phase, against SPlisHSPlasH on the same scene.

    python tools/bench_step.py [--radius 0.015] [--steps 100] [--methods 1 3] [--repeats 3]

The scene (both simulators): a box tank [0,3]x[0,2]x[0,1] m, a fluid block [0,1.2]x[0,1.2]x[0,1] m
sampled as SPlisHSPlasH samples it (about 48.7k particles at r = 0.015), DFSPH with maxError
0.05 %, maxErrorV 0.1 %, XSPH 0.01, a fixed time step of 2 ms, the first `--steps` steps of the
collapse. Ours runs in f32 on the CPU with Tube Maps order 2 (the tank is six planes); SPlisHSPlasH
(pip package pysplishsplash, tools/splishsplash.py) runs with the boundary methods given by
--methods (1 density maps, 3 tube maps; 0 Akinci). Only the stepping loop is timed: our kernels
are compiled in warm-up steps first, and SPlisHSPlasH's map construction is reported apart.
Best of --repeats; OMP_NUM_THREADS and Taichi's CPU threads both 2.
"""
import argparse
import pathlib
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import splishsplash  # noqa: E402  (tools/splishsplash.py)

from taichi_tube import load_scene, runtime  # noqa: E402

TANK = ((0.0, 0.0, 0.0), (3.0, 2.0, 1.0))
BLOCK = ((0.0, 0.0, 0.0), (1.2, 1.2, 1.0))
DT = 0.002
WARMUP = 5
PHASES = ("neighbors", "boundary", "density", "divergence", "pressure", "forces", "advect", "reactions",
          "check")


def our_scene_yaml(radius):
    (tx0, ty0, tz0), (tx1, ty1, tz1) = TANK
    center = [(tx0 + tx1) / 2, (ty0 + ty1) / 2, (tz0 + tz1) / 2]
    half = [(tx1 - tx0) / 2, (ty1 - ty0) / 2, (tz1 - tz0) / 2]
    return f"""
name: bench_dam_break
simulation:
  particle_radius: {radius}
  end_time: 10.0
  time_step: {{initial: {DT}, min: {DT}, max: {DT}, adaptive: false}}
  precision: f32
  solver: {{max_error: 0.05, max_error_v: 0.1}}
  viscosity: {{method: xsph, coefficient: 0.01}}
fluid:
  blocks:
    - {{min: {list(BLOCK[0])}, max: {list(BLOCK[1])}}}
solids:
  - {{name: tank, shape: box, center: {center}, half_extents: {half}, container: true}}
boundary: {{method: tube_maps, order: 2}}
"""


def bench_ours(radius, steps, repeats):
    runtime.init(precision="f32", cpu_threads=2)
    from taichi_tube.sim import Simulation
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "bench_dam_break.yaml"
        path.write_text(our_scene_yaml(radius))
        scene = load_scene(path)
    best = None
    sim = Simulation(scene)
    for _ in range(WARMUP):
        sim.step()
    for _ in range(repeats):
        sim = Simulation(scene)          # same kernels: compiled once, reused from the offline cache
        for _ in range(WARMUP):
            sim.step()
        sim.timings.clear()
        start = time.perf_counter()
        for _ in range(steps):
            sim.step()
        wall = time.perf_counter() - start
        if best is None or wall < best[0]:
            best = (wall, dict(sim.timings), sim.particles.num_active,
                    sim.counters["pressure_iterations"] / steps, sim.counters["divergence_iterations"] / steps)
    wall, timings, n, iters, iters_v = best
    return dict(particles=n, ms_per_step=1e3 * wall / steps, phases={k: 1e3 * v / steps for k, v in timings.items()},
                iterations=iters, iterations_v=iters_v)


def bench_theirs(radius, steps, method, repeats, cache=None):
    scene = splishsplash.dam_break_scene(particle_radius=radius, tank_min=TANK[0], tank_max=TANK[1],
                                         block_min=BLOCK[0], block_max=BLOCK[1], boundary_method=method,
                                         time_step=DT, max_error=0.05, max_error_v=0.1, xsph=0.01)
    with tempfile.TemporaryDirectory(prefix="bench_cache_") as tmp:     # the map is built once, then loaded
        runs = [splishsplash.run_scene(scene, steps, threads=2, cache_dir=cache or tmp) for _ in range(repeats)]
    best = min(runs, key=lambda r: r["ms_per_step"])
    best["init_s"]["boundary"] = runs[0]["init_s"]["boundary"]          # the run that built the map
    return dict(particles=best["n_fluid_particles"], ms_per_step=best["ms_per_step"],
                init_boundary_s=best["init_s"]["boundary"], timers=best.get("timers", {}),
                iterations=best.get("counters", {}).get("DFSPH - iterations"),
                iterations_v=best.get("counters", {}).get("DFSPH - iterationsV"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=0.015)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--methods", type=int, nargs="*", default=[1, 3])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache", help="folder for SPlisHSPlasH's map cache, kept between runs (the n = 50 density "
                                    "map of this tank takes minutes to build); default: a temporary folder")
    args = ap.parse_args(argv)

    ours = bench_ours(args.radius, args.steps, args.repeats)
    print(f"taichi_tube (Taichi {runtime.precision()}, CPU, 2 threads): {ours['particles']} particles, "
          f"{args.steps} steps of {DT * 1e3:g} ms, best of {args.repeats}")
    print(f"  {'phase':<12}{'ms/step':>10}")
    for name in PHASES:
        if name in ours["phases"]:
            print(f"  {name:<12}{ours['phases'][name]:10.2f}")
    print(f"  {'total':<12}{ours['ms_per_step']:10.2f}   ({ours['particles'] * 1e3 / ours['ms_per_step'] / 1e6:.2f} "
          f"M particle-steps/s; DFSPH iterations {ours['iterations']:.1f}, divergence {ours['iterations_v']:.1f})")
    if not args.methods:
        return 0
    if not splishsplash.available():
        print("SPlisHSPlasH: not installed (pip install pysplishsplash==2.19.0); no comparison")
        return 0
    print("\nSPlisHSPlasH 2.19.0 (OMP_NUM_THREADS=2), same scene:")
    print(f"  {'method':<22}{'particles':>10}{'ms/step':>10}{'ours / theirs':>15}{'map build s':>13}{'iters':>7}")
    for method in args.methods:
        theirs = bench_theirs(args.radius, args.steps, method, args.repeats, args.cache)
        it = theirs["iterations"]
        print(f"  {splishsplash.BOUNDARY_METHODS[method]:<22}{theirs['particles']:>10}{theirs['ms_per_step']:10.2f}"
              f"{ours['ms_per_step'] / theirs['ms_per_step']:15.2f}{theirs['init_boundary_s']:13.2f}"
              f"{(f'{it:.1f}' if it is not None else '-'):>7}")
        if theirs["timers"]:
            top = sorted(theirs["timers"].items(), key=lambda kv: -kv[1]["total_ms"])[:6]
            print("    their phases (ms/step): " + ", ".join(f"{k} {v['total_ms'] / args.steps:.2f}" for k, v in top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
