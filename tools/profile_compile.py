"""Where a scene's start-up goes: each Taichi kernel's first call (its compile), per kernel and per phase.

    python tools/profile_compile.py [configs/dam_break.yaml ...] [--steps 2] [--cache cold|warm|off] [--top 25]
        [--set key=value ...]

Each scene runs in a subprocess of its own (a fresh Taichi session, as a command's first run). Taichi compiles
a kernel at its first call for each template instance (every ``@ti.data_oriented`` object is one), so the time
of a call that adds a compiled instance is that kernel's compile (plus one run of it, small at these sizes).
Printed per scene: the start-up phases (import, build = scene.build(), settle = Simulation's settling and
initial fields, step 1, step 2 ...) and the kernels whose first calls cost most, in wall and CPU seconds (CPU:
the process's user + system time, all threads; Taichi compiles a kernel's tasks on several threads). ``--cache
cold``: an empty offline cache (the default; every kernel compiles); ``warm``: the cache a cold run just
filled; ``off``: the offline cache disabled. The scenes run at f64 (the tests' precision) unless --set says
otherwise; by default the box tank (configs/dam_break.yaml), the analytic bowl (hydrostatic_sphere.yaml) and
the mesh scene (dam_break_mesh.yaml), coarsened to a few thousand particles.
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from collections import defaultdict

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENES = ["configs/dam_break.yaml", "configs/hydrostatic_sphere.yaml", "configs/dam_break_mesh.yaml"]
COARSE = ["simulation.particle_radius=0.04", "simulation.relax_steps=0", "simulation.precision=f64"]


def _profile(scene_path, overrides, steps):
    """Run in the child: phases and per-kernel first calls of one scene, as a dict."""
    t0, c0 = time.perf_counter(), time.process_time()
    import taichi as ti
    from taichi.lang import kernel_impl

    import taichi_tube as tt
    from taichi_tube import runtime, scene as scene_builder
    from taichi_tube.sim import Simulation
    phases = [("import", time.perf_counter() - t0, time.process_time() - c0)]
    kernels = defaultdict(lambda: [0, 0.0, 0.0])          # name -> [compiles, wall, CPU]
    call = kernel_impl.Kernel.__call__

    def timed_call(self, *args, **kwargs):
        before = len(self.compiled_kernels)
        w, c = time.perf_counter(), time.process_time()
        result = call(self, *args, **kwargs)
        if len(self.compiled_kernels) > before:
            entry = kernels[f"{self.func.__module__.replace('taichi_tube.', '')}.{self.func.__qualname__}"]
            entry[0] += 1
            entry[1] += time.perf_counter() - w
            entry[2] += time.process_time() - c
        return result

    kernel_impl.Kernel.__call__ = timed_call
    scene = tt.load_scene(scene_path, overrides)
    cache = os.environ.get("PROFILE_CACHE", "cold")
    runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision, offline_cache=cache != "off")

    def phase(name, fn):
        w, c = time.perf_counter(), time.process_time()
        result = fn()
        phases.append((name, time.perf_counter() - w, time.process_time() - c))
        return result

    built = {}
    build = scene_builder.build

    def build_once(s):
        built["parts"] = phase("build", lambda: build(s))
        return built["parts"]

    scene_builder.build = build_once
    w, c = time.perf_counter(), time.process_time()
    sim = Simulation(scene)
    build_w, build_c = phases[-1][1:]
    phases.append(("settle", time.perf_counter() - w - build_w, time.process_time() - c - build_c))
    for k in range(steps):
        phase(f"step {k + 1}", sim.step)
    phases.append(("total", time.perf_counter() - t0, time.process_time() - c0))
    return {"particles": sim.particles.num_active, "phases": phases,
            "kernels": sorted(([name, *v] for name, v in kernels.items()), key=lambda e: -e[3])}


def run_child(scene, overrides, steps, cache, cache_dir):
    """One scene's profile in a subprocess with the Taichi offline cache at cache_dir and a fresh HOME (so the
    mesh grids' disk cache, ~/.cache/taichi_tube, is empty: every mesh grid is built)."""
    home = tempfile.mkdtemp(dir=cache_dir, prefix="home")
    env = dict(os.environ, PROFILE_CACHE=cache, TAICHI_TUBE_CACHE_DIR=str(cache_dir), HOME=home)
    cmd = [sys.executable, __file__, "--child", scene, "--steps", str(steps), "--set", *overrides]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{scene} failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=SCENES)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--cache", choices=["cold", "warm", "off"], default="cold")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--set", nargs="*", default=[], dest="overrides")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    overrides = COARSE + args.overrides
    if args.child:
        print(json.dumps(_profile(args.scenes[0], args.overrides, args.steps)))
        return 0
    for scene in args.scenes:
        with tempfile.TemporaryDirectory() as cache_dir:
            if args.cache == "warm":
                run_child(scene, overrides, args.steps, "cold", cache_dir)
            result = run_child(scene, overrides, args.steps, args.cache, cache_dir)
        print(f"\n== {scene} ({result['particles']} particles, cache {args.cache}); seconds wall / CPU")
        print("   " + "   ".join(f"{name} {w:.1f}/{c:.1f}" for name, w, c in result["phases"]))
        total_w = sum(k[2] for k in result["kernels"])
        total_c = sum(k[3] for k in result["kernels"])
        print(f"   first calls of {len(result['kernels'])} kernels: {total_w:.1f} wall, {total_c:.1f} CPU")
        print(f"   {'kernel':<60}{'compiles':>9}{'wall':>8}{'CPU':>8}")
        for name, n, w, c in result["kernels"][:args.top]:
            print(f"   {name:<60}{n:>9}{w:>8.2f}{c:>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
