"""Per-frame refresh of a deforming mesh solid, phase by phase, next to SPlisHSPlasH's map build.

    python tools/bench_geometry.py [--meshes icosphere:4 uv:112 uv:224] [--spacing default 0.5] [--frames 10]

For each mesh (about 5k, 50k and 200k triangles: icosphere subdivision 4, UV spheres of about 4 x 112^2
and 4 x 224^2 faces; SPlisHSPlasH's Dragon_50k.obj is not closed and manifold, so our loader refuses
it) and each grid spacing (SPlisHSPlasH's default map,
20^3 cells over the mesh box + 8 h per side, and 0.5 h), the mesh "breathes" (vertices scaled by
1 + 0.01 sin t) and every frame is refreshed in full, in Taichi (f32, CPU, 2 threads): vertex upload,
narrow-band SDF, curvature, and the Tube Map values at the band's grid nodes. Best of --frames.
In the same run SPlisHSPlasH builds its maps for the same mesh and grid spacing once (it has no
per-frame rebuild): SDF + tube map (method 3), and for reference the density map (1) and the
volume map (2) where --theirs-methods asks for them. h/R = 0.1 with R half the mesh's longest side.
"""
import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402


def load(spec, folder):
    """(vertices, faces, obj path) of a mesh spec: icosphere:N, uv:C or a mesh file path."""
    import trimesh

    from taichi_tube.io.meshes import load_mesh, procedural_mesh
    if spec.startswith("icosphere:"):
        v, f = procedural_mesh("icosphere", radius=1.0, subdivisions=int(spec.split(":")[1]))
    elif spec.startswith("uv:"):
        v, f = procedural_mesh("uv_sphere", radius=1.0, count=int(spec.split(":")[1]))
    else:
        v, f = load_mesh(spec)
    path = pathlib.Path(folder) / (spec.replace(":", "_").replace("/", "_") + ".obj")
    trimesh.Trimesh(v, f, process=False).export(path)
    return np.asarray(v, float), np.asarray(f), path


def ours(vertices, faces, h, spacing, frames):
    import taichi as ti

    from taichi_tube.boundary import tube
    from taichi_tube.solids.mesh_set import MeshSet, MeshSpec
    mesh = MeshSet([MeshSpec("mesh", vertices, faces, spacing=spacing, boundary_values="grid")], h,
                   evaluate=tube.tube_func(2, 5.0, 1.0))
    center = vertices.mean(axis=0)
    phases = {"upload": [], "sdf": [], "curvature": [], "tube values": []}
    for frame in range(frames + 1):                     # frame 0 compiles
        x = center + (vertices - center) * (1.0 + 0.01 * np.sin(frame))
        t0 = time.perf_counter()
        mesh.set_vertices(0, x)
        ti.sync()
        t1 = time.perf_counter()
        mesh.sdf.build(0, check=False)
        ti.sync()
        t2 = time.perf_counter()
        mesh.curvature.compute(0)
        ti.sync()
        t3 = time.perf_counter()
        mesh._fill_node_values(0)
        ti.sync()
        t4 = time.perf_counter()
        if frame:
            for name, dt in zip(phases, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                phases[name].append(dt * 1e3)
    best = {k: min(v) for k, v in phases.items()}
    best["total"] = min(sum(f) for f in zip(*phases.values()))
    return best, mesh.sdf.grids[0].shape, mesh.spacings[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=["icosphere:4", "uv:112", "uv:224"])
    ap.add_argument("--spacing", nargs="+", default=["default", "0.5"],
                    help="'default' (SPlisHSPlasH's 20^3 map) or a spacing in units of h")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--theirs-methods", type=int, nargs="*", default=[3])
    args = ap.parse_args(argv)
    runtime.init(precision="f32", cpu_threads=2)
    import splishsplash_maps as spm

    print(f"{'mesh':<14}{'faces':>8}{'spacing/h':>10}{'nodes':>10}{'upload':>8}{'sdf':>8}{'curv':>8}{'tube':>8}"
          f"{'ours ms':>9}   SPlisHSPlasH ms (SDF + map)          ours / (SDF + tube map)")
    with tempfile.TemporaryDirectory() as tmp:
        for spec in args.meshes:
            vertices, faces, path = load(spec, tmp)
            extent = vertices.max(axis=0) - vertices.min(axis=0)
            R = 0.5 * extent.max()
            h = 0.1 * R
            for spacing_spec in args.spacing:
                if spacing_spec == "default":
                    cells = np.array(spm.DEFAULT_MAP_RESOLUTION)
                    spacing = float(np.max((extent + 16 * h) / cells))
                    resolution = None
                else:
                    spacing = float(spacing_spec) * h
                    resolution = spm.resolution_for_cell(path, h, float(spacing_spec))
                best, shape, _ = ours(vertices, faces, h, spacing, args.frames)
                theirs = spm.map_construction_times(path, h / 4.0, resolution, methods=tuple(args.theirs_methods))
                cols = []
                for method, t in theirs["methods"].items():
                    phase = spm.MAP_PHASES[method]
                    cols.append(f"m{method}: {t['SDF Construction']:.0f} + {t[phase]:.0f}")
                tube = theirs["methods"].get(3)
                ratio = best["total"] / (tube["SDF Construction"] + tube[spm.MAP_PHASES[3]]) if tube else float("nan")
                print(f"{spec:<14}{len(faces):>8}{spacing / h:>10.2f}{int(np.prod(shape)):>10}{best['upload']:8.1f}"
                      f"{best['sdf']:8.1f}{best['curvature']:8.1f}{best['tube values']:8.1f}{best['total']:9.1f}   "
                      f"{', '.join(cols):<36} {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
