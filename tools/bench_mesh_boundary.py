"""Milliseconds per Tube Maps boundary update with a mesh solid: boundary_values per_particle vs grid.

    python tools/bench_mesh_boundary.py [--scene configs/dam_break_mesh.yaml] [--set KEY=VALUE ...]
                                        [--repeats 20] [--threads 2]

The scene is built twice, every mesh solid with ``--set solids[i].boundary_values=per_particle`` and then
``=grid`` (the other --set overrides apply to both), and ``boundary.update()`` is timed (tools/timing.py:
one warm-up call compiles, then median and min of --repeats) on two particle states of the scene's size:
  initial  the scene's fluid blocks at t = 0 (in the dam break, few particles are near the mesh);
  shell    every particle within reach h (1 + 1/factor) of a mesh, on its fluid side (uniform in depth,
           area-weighted over the faces, sorted by cell as the solver keeps them): the mesh's worst case.
per_particle: the exact closest-triangle search and the closed form per particle within reach of the grid's
sample; grid: inside the value grid, rho_B and its gradient by Hermite interpolation of the node values and
phi / normal from the trilinear sample (no search, no closed form).  Arch and precision are the scene's.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from timing import report_timed  # noqa: E402  (tools/timing.py)

from taichi_tube import load_scene, runtime  # noqa: E402

MODES = ("per_particle", "grid")


def shell_points(scene, count, reach, rng):
    """count points within reach of the scene's mesh solids (world frame at t = 0), on the fluid side."""
    meshes = [s for s in scene.solids if s.shape == "mesh"]
    points = []
    for k, solid in enumerate(meshes):
        v, f = solid.load()
        tri = v[f]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = np.linalg.norm(cross, axis=1)
        n = count // len(meshes) + (k < count % len(meshes))
        pick = rng.choice(len(f), size=n, p=area / area.sum())
        w = rng.dirichlet(np.ones(3), size=n)
        side = -1.0 if solid.container else 1.0
        normal = side * cross[pick] / area[pick, None]
        points.append(np.einsum("pk,pkd->pd", w, tri[pick]) + rng.uniform(0.0, reach, (n, 1)) * normal)
    x = np.concatenate(points)
    return x[np.lexsort(np.floor(x / scene.support_radius).T[::-1])]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="configs/dam_break_mesh.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2, help="Taichi CPU threads")
    args = ap.parse_args(argv)
    from taichi_tube import scene as scene_parts

    base = load_scene(args.scene, args.set)
    mesh_ids = [i for i, s in enumerate(base.solids) if s.shape == "mesh"]
    if not mesh_ids:
        raise SystemExit(f"{args.scene}: the scene has no mesh solid (shape: mesh)")
    sim = base.simulation
    runtime.init(arch=sim.arch, precision=sim.precision, cpu_threads=args.threads)
    results = {}
    for mode in MODES:
        scene = load_scene(args.scene, args.set + [f"solids[{i}].boundary_values={mode}" for i in mesh_ids])
        parts = scene_parts.build(scene)
        reach = scene.support_radius * (1.0 + 1.0 / scene.boundary.factor)
        x0 = parts.particles.to_numpy(["x"])["x"]
        states = {"initial": x0, "shell": shell_points(scene, len(x0), reach, np.random.default_rng(0))}
        for line in parts.solids.mesh_log:
            print(f"[{mode}] {line}")
        for state, x in states.items():
            parts.particles.from_numpy(x)
            parts.boundary.update()
            near = parts.boundary.count_near()
            print(f"[{mode}] {state}: {len(x)} particles, {near} with a solid within reach")
            results[mode, state] = (report_timed(f"{mode} {state}", parts.boundary.update, args.repeats), len(x), near)
    print(f"\n{args.scene} {' '.join(args.set)}: ms per boundary update (min of {args.repeats}), "
          f"{sim.arch} {sim.precision}, {args.threads} threads")
    print(f"{'state':<10}{'particles':>10}{'near':>8}{'per_particle':>14}{'grid':>10}{'grid / per_particle':>21}")
    for state in ("initial", "shell"):
        direct, count, near = results["per_particle", state]
        grid = results["grid", state][0]
        print(f"{state:<10}{count:>10}{near:>8}{direct:14.2f}{grid:10.2f}{grid / direct:21.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
