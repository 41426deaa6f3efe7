"""The stress suite at full size (issue 11): every scene of taichi_tube/stress/scenes.py run to its end
time and measured from the particles and the geometry, one table row per scene.

    python tools/stress.py [--only NAME ...] [--size full|ci] [--steps N] [--end-time T]
                           [--set KEY.PATH=VALUE ...] [--precision f32|f64] [--csv DIR] [--save FILE]
    python tools/stress.py --table FILE ...

Columns: particles, steps, simulated time, completed, NaN (a non-finite value in the state), the
fluid's max |v| against the scene's speed scale U = max(sqrt(|v0|^2 + 2 |g| H), fastest prescribed
solid surface) and their ratio (runaway: beyond RUNAWAY_RATIO), max and mean per-particle
compression max(rho / rho0 - 1, 0) (the mean over particles, averaged over steps), the most particles
at one step in an obstacle's material (SolidSet.query phi < 0), beyond a thin dividing wall, and outside
a container, how deep the deepest of them got (in particle radii), the mean and max |v| at the end, and
the largest rise of the energy (kinetic + potential) over its initial value in units of M U^2 / 2,
the density solver's iterations per step (mean, most); then the energy change at four instants of each run. --csv writes each scene's energy series
(t, E [J]); --save writes the results as JSON, and --table prints one table from saved files (a suite
split over several invocations). Scenes sharing solids and particle radius share one build (Simulation.restart); --only
runs a subset (the names are printed by --list). tests/test_stress.py runs the same scenes at the
``ci`` size.
"""
import argparse
import dataclasses
import json
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402


def main(argv=None):
    from taichi_tube.stress import scenes
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", choices=list(scenes.BY_NAME),
                    help="scenes to run (default: all)")
    ap.add_argument("--list", action="store_true", help="print the scene names and exit")
    ap.add_argument("--size", choices=("full", "ci"), default="full")
    ap.add_argument("--steps", type=int, help="steps per scene instead of its end time")
    ap.add_argument("--end-time", type=float, help="simulated seconds per scene instead of its own")
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE", help="override in every scene")
    ap.add_argument("--precision", choices=("f32", "f64"), default="f32", help="f32: the simulator's default")
    ap.add_argument("--arch", choices=("cpu", "cuda"), default="cpu")
    ap.add_argument("--csv", type=pathlib.Path, help="folder for <scene>_energy.csv")
    ap.add_argument("--save", type=pathlib.Path, help="write the results to this JSON file")
    ap.add_argument("--table", type=pathlib.Path, nargs="+", metavar="FILE", help="print the table of saved results")
    args = ap.parse_args(argv)
    if args.list:
        print("\n".join(scenes.BY_NAME))
        return 0
    from taichi_tube.stress import suite
    if args.table:
        print(suite.table([suite.StressResult(**item) for path in args.table for item in json.loads(path.read_text())]))
        return 0
    runtime.init(arch=args.arch, precision=args.precision)
    entries = [scenes.BY_NAME[name] for name in args.only] if args.only else list(scenes.SCENES)
    start = time.perf_counter()
    results = suite.run_all(entries, size=args.size, steps=args.steps, end_time=args.end_time, extra=args.set,
                            log=lambda line: print(f"[{time.perf_counter() - start:7.1f} s] {line}", flush=True))
    print(f"\nstress suite, size {args.size}, {args.precision}, {runtime.arch()}, "
          f"{time.perf_counter() - start:.0f} s wall\n")
    print(suite.table(results))
    if args.save:
        args.save.write_text(json.dumps([dataclasses.asdict(r) for r in results], default=float))
    if args.csv:
        args.csv.mkdir(parents=True, exist_ok=True)
        for r in results:
            rows = "".join(f"{t:.6g},{e:.9g}\n" for t, e in r.energy)
            (args.csv / f"{r.name}_energy.csv").write_text("t_s,energy_J\n" + rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
