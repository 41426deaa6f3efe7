"""Time MeshSDF.build on icospheres and a torus: prints ms per build (no assertion).

Geometry of Tube Maps §5 at a simulation's resolution: R = 1, h = 0.1 R, grid spacing
0.5 h, band = h + spacing; all meshes in one MeshSDF (the kernels compile once, on the first mesh),
each built on its own.  Rows: build (check on: reads back the mesh's bounding box and volume), build with
check=False, its stages, a narrow-band refresh of the unmoved mesh (tools/bench_refresh.py times it on a
deforming one), the upload of new vertex positions, and closest_feature at points within h of the
surface.  Median and min over --repeats calls (the min is the better estimate on a shared machine).

    python tools/bench_mesh_sdf.py [--precision f32] [--threads 2] [--repeats 20]
"""
import argparse
import pathlib
import sys
import time

import numpy as np
import trimesh

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402
from timing import report_timed  # noqa: E402  (tools/timing.py)


def meshes():
    """(label, vertices, faces): icospheres of 5k, 20k, 80k faces and a 50k-face torus."""
    for s in (4, 5, 6):
        m = trimesh.creation.icosphere(subdivisions=s, radius=1.0)
        yield f"icosphere({s})", m.vertices, m.faces
    m = trimesh.creation.torus(1.0, 0.4, major_sections=250, minor_sections=100)
    yield "torus(1, 0.4)", m.vertices, m.faces


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--precision", default="f32", choices=["f32", "f64"])
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--queries", type=int, default=100_000, help="closest_feature points")
    ap.add_argument("--h", type=float, default=0.1, help="support radius h (R = 1)")
    args = ap.parse_args()

    runtime.init(arch=args.arch, precision=args.precision, cpu_threads=args.threads)
    import taichi as ti
    from taichi_tube.geometry.mesh_sdf import BAND, MeshSDF

    @ti.kernel
    def query(sdf: ti.template(), m: ti.i32, x: ti.template(), out: ti.template()):
        for i in x:
            phi, _, _, _, _, _ = sdf.closest_feature(m, x[i])
            out[i] = phi

    def timed(label, fn):
        report_timed(label, fn, args.repeats, width=28)

    spacing = 0.5 * args.h
    band = args.h + spacing
    print(f"R = 1, h = {args.h}, spacing = {spacing}, band = {band}; arch={args.arch}, "
          f"{args.precision}, threads={args.threads or 'all'}")
    rng = np.random.default_rng(0)
    cases = list(meshes())
    t0 = time.perf_counter()
    sdf = MeshSDF.around([(v, f) for _, v, f in cases], spacing, band)
    print(f"construct + first build of all {len(cases)} meshes (compiles once) {time.perf_counter() - t0:.2f} s")
    for m, (label, v, f) in enumerate(cases):
        grid = sdf.grids[m]
        in_band = int(np.sum(sdf.node_fields(m)["state"] == BAND))
        print(f"{label}: {len(f)} faces, grid {grid.shape} = {grid.num_nodes} nodes, {in_band} in band")
        timed("build()", lambda: sdf.build(m))
        timed("build(check=False)", lambda: sdf.build(m, check=False))
        side = sdf.band_side(m)              # the stages below refill this band list, as build does
        timed("  pseudo-normals", lambda: sdf._pseudo_normals(m))
        timed("  scatter", lambda: (sdf._clear_keys(m, 1 - side, False), sdf._scatter(m, side)))
        timed("  resolve band nodes", lambda: sdf._resolve(m, side))
        timed("  far-node signs", lambda: sdf._sweep_far_signs(m))
        timed("refresh() (narrow, unmoved)", lambda: sdf.refresh(m))
        timed("set_vertices (upload)", lambda: sdf.layout.set_vertices(m, v))

        pick = rng.integers(0, len(f), size=args.queries)
        w = rng.dirichlet(np.ones(3), size=args.queries)
        normals = np.cross(v[f[pick, 1]] - v[f[pick, 0]], v[f[pick, 2]] - v[f[pick, 0]])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        offset = rng.uniform(-args.h, args.h, (args.queries, 1)) * normals
        x_np = np.einsum("pk,pkd->pd", w, v[f[pick]]) + offset     # within h of the surface
        x_np = x_np[np.lexsort(np.floor(x_np / args.h).T[::-1])]   # cell order, as particles are kept
        x = ti.Vector.field(3, runtime.real(), args.queries)
        out = ti.field(runtime.real(), args.queries)
        x.from_numpy(x_np.astype(runtime.np_real()))
        timed(f"closest_feature x{args.queries}", lambda: query(sdf, m, x, out))


if __name__ == "__main__":
    main()
