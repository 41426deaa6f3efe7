"""The paper's Table 1 for our simulator: per step of each deforming scene, the time every boundary
method spends on density values and on all its boundary work, the share of the step, and the speed-ups
of Tube Maps over the others, all methods in the same run on the same machine.

    python tools/bench_boundary.py [--scenes pulsating stretching soft_float soft_drop_pad soft_obstacle_wave]
                                   [--particles 50000] [--triangles N]
                                   [--methods tube_maps tube_maps_grid density_maps:50 density_maps:8
                                              volume_maps:16 volume_maps:8 akinci]
                                   [--steps 3] [--warmup 1] [--repeats 1] [--csv PATH]

Scenes (configs/): pulsating_sphere_tank, stretching_shapes_dam_break (prescribed deformation, the
"geometry" phase) and soft_float, soft_drop_pad, soft_obstacle_wave (XPBD soft bodies, whose surfaces
are refreshed in the "soft_surface" phase), each at the particle radius that fills its fluid blocks with
about --particles lattice particles (tools/bench_deforming.py radius_for), f32, cpu, relax_steps 0, mesh
disk cache off. --triangles refines every deforming procedural mesh to about that many faces in all
(bench_deforming.refine; soft surfaces keep theirs). After --warmup steps (kernels compiled), --steps
steps are timed, best of --repeats.

Methods: ``tube_maps`` (order 2, per particle), ``tube_maps_grid`` (order 2, values cached at the mesh
grid's band nodes: ``boundary_values: grid``, the paper's set-up for its Table 1; prescribed-deformation
meshes only, soft surfaces stay per particle), ``density_maps:N`` (Koschier & Bender 2017, N^3
Gauss-Legendre nodes), ``volume_maps:N`` (Bender et al. 2019), ``akinci`` (boundary particles). A
method the simulator does not have is skipped with a line saying so.

Columns, ms per step (the paper's Table 1 counts the boundary map (BM) alone: its node values and its
construction with SDF and curvature; the per-particle reading is part of every method's step):
  node values   the paper's "density values": values computed at map nodes after each refresh, a
                density / volume map's band nodes integrated again (the refresh's "boundary_map" part),
                Tube Maps' grid values (its "values" part); 0 for per-particle methods;
  BM total      the paper's "total BM": the "geometry" and "soft_surface" phases (deformer and upload,
                SDF, curvature (fitted for Tube Maps only), node values);
  sdf + curv.   of which the mesh grids' SDF and curvature;
  per particle  the "boundary" phase: rho_B, grad rho_B and contacts of every fluid particle (closed
                form, map interpolation or boundary-particle sums);
  boundary      BM total + per particle: all boundary work of the step;
  step, share   the whole step and boundary / step.
Speed-ups, per scene, of each Tube Maps row over each other method: "density" compares what turns
geometry into rho_B (node values, and for per-particle Tube Maps, which has no map, its per-particle
closed form against the other's node values + per-particle reading), "BM" the BM totals, "boundary" the
boundary columns. Maps of rigid solids (a tank) are built once at start-up and not counted per step;
the one-off build of each solid's map is printed beside (timed again after the steps, compiled).
"""
import argparse
import csv
import pathlib
import sys
import tempfile
import time

import taichi as ti
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_deforming import radius_for, refine  # noqa: E402
from taichi_tube import load_scene, runtime  # noqa: E402

SCENES = {"pulsating": "pulsating_sphere_tank.yaml", "stretching": "stretching_shapes_dam_break.yaml",
          "soft_float": "soft_float.yaml", "soft_drop_pad": "soft_drop_pad.yaml",
          "soft_obstacle_wave": "soft_obstacle_wave.yaml"}
DEFAULT_METHODS = ["tube_maps", "tube_maps_grid", "density_maps:50", "density_maps:8", "volume_maps:16",
                   "volume_maps:8", "akinci"]
REFRESH_PHASES = ("geometry", "soft_surface")
TUBE = ("tube_maps", "tube_maps_grid")


def method_case(spec):
    """(label, boundary config dict, grid-cached values?) of a --methods entry."""
    name, _, n = spec.partition(":")
    if name == "tube_maps":
        return "tube_maps (order 2)", {"method": "tube_maps", "order": 2}, False
    if name == "tube_maps_grid":
        return "tube_maps (order 2, grid)", {"method": "tube_maps", "order": 2}, True
    if name in ("density_maps", "volume_maps"):
        boundary = {"method": name}
        if n:
            boundary["quadrature_nodes"] = int(n)
        return f"{name} n = {n or 'default'}", boundary, False
    if name == "akinci":
        return "akinci", {"method": "akinci"}, False
    raise SystemExit(f"--methods: unknown entry {spec!r} (tube_maps, tube_maps_grid, density_maps:N, "
                     f"volume_maps:N, akinci)")


def scene_for(name, particles, triangles, boundary, grid_values):
    scene = yaml.safe_load((ROOT / "configs" / SCENES[name]).read_text())
    scene["simulation"].update(particle_radius=radius_for(scene, particles), relax_steps=0, precision="f32")
    meshes = [s for s in scene["solids"] if s.get("shape") == "mesh"]
    deforming = [s for s in meshes if "deformation" in s and "procedural" in s]
    for s in meshes:
        s["cache"] = False
        if grid_values:
            s["boundary_values"] = "grid"
    if triangles:
        for s in deforming:
            s["procedural"] = refine(s["procedural"], triangles // len(deforming))
    scene["boundary"] = boundary
    return scene


def refresh_parts(sim) -> dict:
    """Seconds so far of the refresh parts, summed over deforming meshes and soft surfaces."""
    out = {}
    sources = []
    if sim.parts.deforming is not None:
        sources += sim.parts.deforming.refresh_parts
    if sim.parts.soft is not None:
        sources.append(sim.parts.soft.refresh_parts)
    for parts in sources:
        for key, seconds in parts.items():
            out[key] = out.get(key, 0.0) + seconds
    return out


def run_case(scene_dict, steps, warmup, repeats, folder):
    from taichi_tube.sim import Simulation
    path = pathlib.Path(folder) / "bench.yaml"
    path.write_text(yaml.safe_dump(scene_dict))
    start = time.perf_counter()
    sim = Simulation(load_scene(path))
    setup = time.perf_counter() - start
    for _ in range(warmup):
        sim.step()
    best = None
    for _ in range(repeats):
        sim.timings.clear()
        before = refresh_parts(sim)
        clock = time.perf_counter()
        for _ in range(steps):
            sim.step()
        ti.sync()
        wall = time.perf_counter() - clock
        parts = {k: v - before.get(k, 0.0) for k, v in refresh_parts(sim).items()}
        refresh = sum(sim.timings.get(p, 0.0) for p in REFRESH_PHASES)
        per_particle = sim.timings["boundary"]
        node_values = parts.get("values", 0.0) + parts.get("boundary_map", 0.0)
        row = {"node_values": node_values, "bm_total": refresh,
               "sdf_curvature": parts.get("sdf", 0.0) + parts.get("curvature", 0.0),
               "per_particle": per_particle, "boundary": refresh + per_particle, "step": wall}
        row = {k: 1e3 * v / steps for k, v in row.items()}
        row["share"] = row["boundary"] / row["step"]
        if best is None or row["step"] < best["step"]:
            best = row
    boundary = sim.parts.boundary
    best["build_s"] = None
    if hasattr(boundary, "band_nodes"):
        best["build_s"] = []
        for o in range(sim.parts.solids.num_solids):      # once more, compiled: a rigid solid's one-off cost
            clock = time.perf_counter()
            boundary.solid_refreshed(o)
            ti.sync()
            best["build_s"].append(time.perf_counter() - clock)
    best["setup_s"] = setup
    best["particles"] = sim.particles.num_active
    best["solids"] = sim.parts.solids.names
    best["faces"] = (sum(sim.parts.solids.meshes.layout.face_count(m)
                         for m in range(sim.parts.solids.meshes.num_meshes))
                     if sim.parts.solids.meshes is not None else 0)
    best["radius"] = sim.scene.simulation.particle_radius
    return best


def print_scene(name, rows, steps, warmup, repeats):
    first = rows[0][2]
    print(f"\n### {name}: {first['particles']} particles, r = {first['radius']:.4g} m, {first['faces']} mesh faces, "
          f"solids {', '.join(first['solids'])}; {steps} steps after {warmup}, best of {repeats}\n")
    print("| method | node values | BM total | sdf + curv. | per particle | boundary | step | share | "
          "one map build s (per solid) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for _, label, row in rows:
        build = "-" if row["build_s"] is None else ", ".join(f"{s:.3g}" for s in row["build_s"])
        print(f"| {label} | {row['node_values']:.2f} | {row['bm_total']:.2f} | {row['sdf_curvature']:.2f} | "
              f"{row['per_particle']:.2f} | {row['boundary']:.2f} | {row['step']:.1f} | {row['share']:.1%} | {build} |")
    tubes = [(spec, label, row) for spec, label, row in rows if spec in TUBE]
    others = [(spec, label, row) for spec, label, row in rows if spec not in TUBE]
    if tubes and others:
        print("\n| speed-up of | over | density | BM | boundary |")
        print("|---|---|---|---|---|")
        for spec, tube_label, tube in tubes:
            grid = spec == "tube_maps_grid"
            for _, label, row in others:
                density = (row["node_values"] / tube["node_values"] if grid else
                           (row["node_values"] + row["per_particle"]) / tube["per_particle"])
                print(f"| {tube_label} | {label} | {density:.0f}x | {row['bm_total'] / tube['bm_total']:.0f}x | "
                      f"{row['boundary'] / tube['boundary']:.0f}x |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--particles", type=int, default=50000)
    ap.add_argument("--triangles", type=int, default=None)
    ap.add_argument("--methods", nargs="+", default=DEFAULT_METHODS)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--csv", default=None, help="also write every row to this CSV file")
    args = ap.parse_args(argv)
    runtime.init(arch="cpu", precision="f32")
    from taichi_tube.boundary.factory import METHODS
    cases = []
    for spec in args.methods:
        label, boundary, grid = method_case(spec)
        if boundary["method"] not in METHODS:
            print(f"skipped {spec}: boundary.method {boundary['method']!r} is not in this build "
                  f"({', '.join(sorted(METHODS))})", flush=True)
            continue
        cases.append((spec.partition(":")[0], label, boundary, grid))
    table = []
    with tempfile.TemporaryDirectory() as folder:
        for scene in args.scenes:
            rows = []
            for spec, label, boundary, grid in cases:
                row = run_case(scene_for(scene, args.particles, args.triangles, boundary, grid),
                               args.steps, args.warmup, args.repeats, folder)
                rows.append((spec, label, row))
                table.append({"scene": scene, "method": label, **{k: v for k, v in row.items()
                                                                   if k not in ("solids", "build_s")}})
                print(f"{scene} / {label}: {({k: v for k, v in row.items() if k != 'solids'})}", flush=True)
            print_scene(scene, rows, args.steps, args.warmup, args.repeats)
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(table[0]))
            writer.writeheader()
            writer.writerows(table)


if __name__ == "__main__":
    main()
