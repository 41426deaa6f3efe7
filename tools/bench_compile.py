"""First-run (cold kernel cache) time of scenes with 1, 2 and 4 mesh solids and of the 5-step mesh smoke test.

    python tools/bench_compile.py [--baseline /tmp/taichi_tube_main] [--meshes 1 2 4] [--steps 3]

Each case runs in a subprocess, in the repository given (this one, and --baseline, a checkout of another
version, for a before/after table), twice: "cold" with a fresh Taichi offline cache (TAICHI_TUBE_CACHE_DIR,
which taichi_tube.runtime.init passes to ti.init as offline_cache_file_path) and "warm" with that cache
filled by the cold run.  Both runs get a fresh HOME, so the mesh grids' disk cache (~/.cache/taichi_tube)
is empty and every mesh grid is built in both; cold - warm is then the compile time.  Each run reports wall seconds and the CPU seconds
(user + system) of its process: on a shared machine the CPU time is the steadier measure of compile work.
Scenes: a box tank with a fluid block and N different procedural meshes (icosphere, torus, capsule,
cylinder) on its floor, f64 (the tests' precision), N steps through the CLI.  The smoke test is
SMOKE_TEST (pytest): a short mesh scene run end to end with export.
Seconds of the whole subprocess (Python start and imports included, about 2 s).
"""
import argparse
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
# The mesh smoke test: a short mesh scene run end to end with export (6 steps). Checkouts older than
# tests/test_export.py had tests/test_mesh_solid.py::test_mesh_scene_runs_end_to_end_and_exports_the_solid
# (5 steps): set this to that for such a baseline.
SMOKE_TEST = "tests/test_export.py"
MESHES = [
    "{kind: icosphere, radius: 0.08, subdivisions: 3}",
    "{kind: torus, major_radius: 0.08, minor_radius: 0.03, sections: [48, 24]}",
    "{kind: capsule, radius: 0.05, height: 0.08, count: [24, 24]}",
    "{kind: cylinder, radius: 0.06, height: 0.1, sections: 32}",
]


def scene_text(num_meshes: int) -> str:
    solids = ["  - {name: tank, shape: box, center: [0.0, 0.4, 0.0], half_extents: [0.6, 0.4, 0.3], "
              "container: true}"]
    for m in range(num_meshes):
        x = -0.45 + 0.3 * m
        solids.append(f"  - {{name: mesh{m}, shape: mesh, procedural: {MESHES[m % len(MESHES)]}, "
                      f"rotation_deg: [90, 0, 0], translation: [{x:.2f}, 0.12, 0.0], cache: false}}")
    return "\n".join([
        "simulation: {particle_radius: 0.02, end_time: 1.0, precision: f64}",
        "fluid:",
        "  blocks: [{min: [-0.5, 0.3, -0.25], max: [0.5, 0.55, 0.25]}]",
        "solids:",
        *solids,
        "boundary: {method: tube_maps, order: 2}",
        "output: {fps: 1000, write_solids: false}",
        ""])


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_run(cmd, repo, cache_dir, tmp):
    """(wall, CPU) seconds of cmd run in repo with the Taichi offline cache at cache_dir and a fresh HOME."""
    home = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="home"))
    env = dict(os.environ, TAICHI_TUBE_CACHE_DIR=str(cache_dir), HOME=str(home))
    cpu0, t0 = _children_cpu(), time.perf_counter()
    done = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True)
    seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed in {repo} (exit {done.returncode}):\n"
                         f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return seconds, cpu


def cold_and_warm(cmd, repo, tmp):
    cache = pathlib.Path(tempfile.mkdtemp(dir=tmp, prefix="ticache"))
    return timed_run(cmd, repo, cache, tmp), timed_run(cmd, repo, cache, tmp)


def cases(num_meshes, steps, tmp):
    for n in num_meshes:
        scene = pathlib.Path(tmp) / f"meshes_{n}.yaml"
        scene.write_text(scene_text(n))
        out = pathlib.Path(tmp) / f"out_{n}"
        yield (f"{n} mesh solid{'s' if n > 1 else ''}, {steps} steps",
               [sys.executable, "-m", "taichi_tube", "run", str(scene), "--steps", str(steps), "--out", str(out),
                "--no-progress"])
    yield "smoke test (pytest)", [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", SMOKE_TEST]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=pathlib.Path, help="checkout of the version to compare with (before)")
    ap.add_argument("--meshes", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--steps", type=int, default=3)
    args = ap.parse_args(argv)
    repos = ([("before", args.baseline.resolve())] if args.baseline else []) + [("after", REPO)]
    with tempfile.TemporaryDirectory() as tmp:
        print("seconds per subprocess, wall and CPU (user + system); cold: empty Taichi offline cache, warm: filled; "
              "compile = cold - warm")
        print(f"{'':<32}" + "".join(f"{name:^52}" for name, _ in repos))
        print(f"{'case':<32}" + f"{'cold wall':>13}{'warm wall':>13}{'cold CPU':>13}{'compile CPU':>13}" * len(repos))
        for label, cmd in cases(args.meshes, args.steps, tmp):
            row = f"{label:<32}"
            for _, repo in repos:
                (cold, cold_cpu), (warm, warm_cpu) = cold_and_warm(cmd, repo, tmp)
                row += f"{cold:13.1f}{warm:13.1f}{cold_cpu:13.1f}{cold_cpu - warm_cpu:13.1f}"
            print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
