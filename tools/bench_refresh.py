"""Per-step refresh of a deforming mesh solid: narrow band vs full build, on two grid sizes with the same band.

    python tools/bench_refresh.py [--mesh uv:112] [--period 40] [--repeats 5] [--threads 2]

A sphere of radius R = 0.3 m (default: a UV sphere of 49 280 triangles; ``icosphere:5`` gives 20 480)
pulsates, radius R (1 + 0.05 sin(2 pi t)) with t advancing 1/--period per step, at a
simulation's resolution: particle radius r = 5 mm, h = 4 r, grid spacing 0.5 h = 10 mm, band
reach + margin + spacing = 2.2 h (solids/mesh_set.py), a shell about 9 spacings thick.  One MeshSet holds
it twice, on the default grid (the mesh box at its largest + band + 2 spacings per side) and on a grid
about --pad-factor times wider per axis (its spec's initial vertices are spread so; the same band), both
with grid-cached Tube Map values.  Each step: set_vertices (upload, timed apart) then
MeshSet.refresh(check=False, timings=...) with its parts (sdf, curvature, values), either narrow (the
default once built) or full (MeshSDF.invalidate_band before it).  Best step of --repeats after --warmup
(its band nodes: that step's); f32 by default; no assertion (tests/test_mesh_refresh.py checks that both
give the same grids).
"""
import argparse
import os
import pathlib
import platform
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402

R, AMPLITUDE, PARTICLE_RADIUS = 0.3, 0.05, 0.005


def sphere(spec):
    from taichi_tube.io.meshes import procedural_mesh
    kind, count = spec.split(":")
    if kind == "uv":
        return procedural_mesh("uv_sphere", radius=R, count=int(count))
    if kind == "icosphere":
        return procedural_mesh("icosphere", radius=R, subdivisions=int(count))
    raise SystemExit(f"--mesh: expected uv:COUNT or icosphere:SUBDIVISIONS, got {spec!r}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="uv:112")
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--precision", default="f32", choices=["f32", "f64"])
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    ap.add_argument("--period", type=int, default=40, help="steps per pulsation")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--pad-factor", type=float, default=3.0, help="width of the wide grid / the default one")
    args = ap.parse_args(argv)

    runtime.init(arch=args.arch, precision=args.precision, cpu_threads=args.threads)
    import taichi as ti

    from taichi_tube.boundary import tube
    from taichi_tube.solids.mesh_set import MeshSet, MeshSpec

    vertices, faces = sphere(args.mesh)
    h = 4.0 * PARTICLE_RADIUS
    largest = (1.0 + AMPLITUDE) * vertices                   # the grids hold every frame
    pad = 2.2 * h + 2.0 * 0.5 * h                            # MeshSet's default: band + 2 spacings
    spread = (args.pad_factor * (R * (1.0 + AMPLITUDE) + pad) - pad) / (R * (1.0 + AMPLITUDE))
    specs = [MeshSpec(name, scale * largest, faces, boundary_values="grid", cache=False)
             for name, scale in (("default grid", 1.0), (f"{args.pad_factor:g}x wider", spread))]
    threads = args.threads or os.cpu_count()
    print(f"{platform.node()}: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"taichi {'.'.join(map(str, ti.__version__))} arch={args.arch} {args.precision} threads={threads}")
    print(f"mesh {args.mesh}: {len(faces)} triangles, R = {R} m pulsating by {AMPLITUDE:.0%} over {args.period} "
          f"steps; r = {PARTICLE_RADIUS * 1e3:g} mm, h = {h * 1e3:g} mm")
    t0 = time.perf_counter()
    meshes = MeshSet(specs, h, evaluate=tube.tube_func(2, 5.0, 1.0, 0.8))
    def pose(step):
        return vertices * (1.0 + AMPLITUDE * np.sin(2.0 * np.pi * step / args.period))

    for m in range(meshes.num_meshes):
        meshes.set_vertices(m, pose(0))
        meshes.refresh(m)                                    # compiles on the first
    print(f"construct + compile + first builds {time.perf_counter() - t0:.1f} s; spacing "
          f"{meshes.spacings[0] * 1e3:g} mm, band {meshes.bands[0] * 1e3:g} mm "
          f"(narrow while every vertex moves < {(meshes.bands[0] - meshes.spacings[0]) * 1e3:g} mm per step)")

    parts = ("upload", "sdf", "curvature", "values")
    print(f"\n{'grid':<14}{'grid nodes':>12}{'band nodes':>12}  {'refresh':<8}"
          + "".join(f"{p:>11}" for p in parts) + f"{'total':>11}   ms, best of {args.repeats}")
    for m in range(meshes.num_meshes):
        for mode in ("full", "narrow"):
            samples = []
            for i in range(args.warmup + args.repeats):        # every series: the same phases
                step = i + 1
                timings = {}
                ti.sync()
                start = time.perf_counter()
                meshes.set_vertices(m, pose(step))
                ti.sync()
                timings["upload"] = time.perf_counter() - start
                if mode == "full":
                    meshes.sdf.invalidate_band(m)
                narrows = meshes.narrow_refreshes[m]
                meshes.refresh(m, check=False, timings=timings)
                if (meshes.narrow_refreshes[m] > narrows) != (mode == "narrow"):
                    raise RuntimeError(f"step {step}: a {mode} refresh was asked, the other was done")
                if i >= args.warmup:
                    band = int(meshes.sdf.band_count[m, meshes.sdf.band_side(m)])
                    samples.append((timings, band))
            best, band = min(samples, key=lambda sample: sum(sample[0].values()))
            print(f"{meshes.names[m]:<14}{meshes.sdf.grids[m].num_nodes:>12}{band:>12}  {mode:<8}"
                  + "".join(f"{best[p] * 1e3:11.2f}" for p in parts) + f"{sum(best.values()) * 1e3:11.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
