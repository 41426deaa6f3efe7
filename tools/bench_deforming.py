"""Milliseconds per step of deforming-mesh scenes, phase by phase, the mesh's refresh split, against
the same scene with the mesh held static and against SPlisHSPlasH's one-off map build of that mesh.

    python tools/bench_deforming.py [--scenes pulsating stretching] [--particles 50000] [--triangles 50000]
                                    [--steps 20] [--warmup 5] [--repeats 2] [--no-splishsplash]

Scenes (configs/, resized here; f32, cpu, Taichi threads 2):
  pulsating   configs/pulsating_sphere_tank.yaml with its sphere a uv_sphere of about --triangles faces;
  stretching  configs/stretching_shapes_dam_break.yaml with its three shapes refined to about
              --triangles faces in all.
Each at the particle radius that fills its fluid blocks with about --particles particles (a lattice
of spacing 2r; the solids in the blocks take a few percent). Each is run twice: "deforming" as configured, "static" with every deformation
removed (the meshes' grids built once). Every case first settles SETTLE_STEPS steps (relax_steps, the
meshes held still, not timed), so that every version of the code times the same state: the pulsating
sphere's lattice starts 26-31 % compressed next to the sphere, a start the simulator settles by itself
since issue 11; unsettled, it is thrown off the sphere at 4-7 m/s and falls as a loose lattice that the
pressure solver barely holds (3.3 iterations a step, reached mean compression 0.07-0.09 % against the
0.05 % tolerance, where the same tank at rest takes 9-23 at 4k-11k particles). After --warmup steps
(kernels compiled), --steps steps are timed, best of --repeats; the geometry phase is split into
"vertices" (deformer, velocities, upload) and MeshSet.refresh's parts "sdf", "curvature" and "values"
(DeformingMeshes keeps them).

SPlisHSPlasH 2.19 (--no-splishsplash to skip): the deforming mesh at rest written to OBJ and given to
its Tube Maps boundary (method 3, order 2) at the same particle radius with a map cell of 0.5 h, our
grid's spacing (tools/splishsplash_maps.py map_construction_times): the one-off "SDF Construction" and
"Tube Map Construction" times it would pay per step for a mesh that deforms.
"""
import argparse
import copy
import pathlib
import sys
import tempfile
import time

import numpy as np
import taichi as ti
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from taichi_tube import load_scene, runtime  # noqa: E402

SCENES = {"pulsating": ROOT / "configs" / "pulsating_sphere_tank.yaml",
          "stretching": ROOT / "configs" / "stretching_shapes_dam_break.yaml"}
PHASES = ("solids", "geometry", "neighbors", "boundary", "density", "divergence", "forces", "pressure", "advect",
          "check")
SPLIT = ("vertices", "sdf", "curvature", "values")
SETTLE_STEPS = 100           # relax_steps of every case, whichever version of the code runs it


def refine(procedural: dict, triangles: int) -> dict:
    """A procedural mesh of the same shape with about ``triangles`` faces."""
    p = dict(procedural)
    if p["kind"] in ("uv_sphere", "icosphere"):
        lat = max(8, int(round(np.sqrt(triangles / 8.0))))
        return {"kind": "uv_sphere", "radius": p["radius"], "count": [lat, 2 * lat]}       # ~ 8 lat^2 faces
    if p["kind"] == "capsule":
        lat = max(8, int(round(np.sqrt(triangles / 8.0))))
        return dict(p, count=[lat, 2 * lat])
    if p["kind"] == "torus":
        tube = max(8, int(round(np.sqrt(triangles / 4.0))))
        return dict(p, sections=[2 * tube, tube])                                        # 2 * around * tube faces
    raise ValueError(f"refine: no rule for procedural kind {p['kind']!r}")


def radius_for(base, particles) -> float:
    """The particle radius r at which the scene's fluid blocks hold about ``particles`` lattice points,
    sampled as the scene samples them (round(extent / 2r) - 1 per axis, Scene.block_particle_counts)."""
    def lattice(r):
        return sum(np.prod([max(round((hi - lo) / (2 * r)) - 1, 0) for lo, hi in zip(b["min"], b["max"])])
                   for b in base["fluid"]["blocks"])
    volume = sum(np.prod(np.subtract(b["max"], b["min"])) for b in base["fluid"]["blocks"])
    r = 0.5 * float(volume / particles) ** (1.0 / 3.0)
    for _ in range(3):                       # the lattice keeps 2r from the blocks' faces: a little larger r
        r *= float(lattice(r) / particles) ** (1.0 / 3.0)
    return r


def scene_variants(name, particles, triangles):
    """{"deforming": dict, "static": dict} of the scene resized."""
    base = yaml.safe_load(SCENES[name].read_text())
    base["simulation"]["particle_radius"] = radius_for(base, particles)
    base["simulation"]["relax_steps"] = SETTLE_STEPS
    base["simulation"]["precision"] = "f32"
    meshes = [s for s in base["solids"] if s.get("shape") == "mesh" and "deformation" in s]
    for s in meshes:
        s["procedural"] = refine(s["procedural"], triangles // len(meshes))
        s["cache"] = False
    static = copy.deepcopy(base)
    for s in static["solids"]:
        s.pop("deformation", None)
    return {"deforming": base, "static": static}


def geometry_split(deforming) -> dict:
    """Seconds so far of the geometry phase's parts, summed over the deforming meshes."""
    out = {key: 0.0 for key in SPLIT}
    if deforming is not None:
        out["vertices"] = sum(deforming.deform_seconds)
        for parts in deforming.refresh_parts:
            for key in SPLIT[1:]:
                out[key] += parts.get(key, 0.0)
    return out


def run_case(scene_dict, steps, warmup, repeats, tmp):
    from taichi_tube.sim import Simulation
    path = pathlib.Path(tmp) / "bench.yaml"
    path.write_text(yaml.safe_dump(scene_dict))
    sim = Simulation(load_scene(path))
    deforming = sim.parts.deforming
    for _ in range(warmup):
        sim.step()
    best = None
    for _ in range(repeats):
        sim.timings.clear()
        sim.counters.clear()
        before = geometry_split(deforming)
        start = time.perf_counter()
        for _ in range(steps):
            sim.step()
        ti.sync()
        wall = time.perf_counter() - start
        split = {k: v - before[k] for k, v in geometry_split(deforming).items()}
        row = {"wall": 1e3 * wall / steps, **{p: 1e3 * sim.timings.get(p, 0.0) / steps for p in PHASES},
               **{k: 1e3 * v / steps for k, v in split.items()},
               "iterations": sim.counters["pressure_iterations"] / steps}
        if best is None or row["wall"] < best["wall"]:
            best = row
    meshes = sim.parts.solids.meshes
    faces = sum(meshes.layout.face_count(m) for m in range(meshes.num_meshes)) if meshes is not None else 0
    band = [len(meshes.sdf.band_list(m)) for m in range(meshes.num_meshes)] if meshes is not None else []
    grid = [g.num_nodes for g in meshes.sdf.grids] if meshes is not None else []
    best.update(radius=sim.scene.simulation.particle_radius, particles=sim.particles.num_active, faces=faces,
                band_nodes=sum(band), grid_nodes=sum(grid))
    return best, sim


def splishsplash_build(sim, radius, tmp):
    """SPlisHSPlasH's SDF + tube map build of the first deforming mesh at rest (ms)."""
    import trimesh
    from splishsplash_maps import map_construction_times
    meshes = sim.parts.solids.meshes
    m = sim.parts.deforming.mesh[0]
    vertices, faces = meshes.vertices(m), meshes.faces(m)
    obj = pathlib.Path(tmp) / "deforming_mesh.obj"
    trimesh.Trimesh(vertices, faces, process=False).export(obj)
    h = 4.0 * radius
    extent = vertices.max(axis=0) - vertices.min(axis=0) + 16.0 * h       # its map domain: mesh box + 8 h a side
    resolution = [int(np.ceil(e / (0.5 * h))) for e in extent]
    out = map_construction_times(obj, radius, resolution, methods=(3,), tube_map_order=2)
    timed = out["methods"][3]
    return len(faces), timed["SDF Construction"], timed["Tube Map Construction"], out["n_nodes"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", choices=sorted(SCENES), default=["pulsating", "stretching"])
    ap.add_argument("--particles", type=int, default=50000)
    ap.add_argument("--triangles", type=int, default=50000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--no-splishsplash", action="store_true")
    args = ap.parse_args(argv)
    runtime.init(arch="cpu", precision="f32", cpu_threads=2)
    import platform
    print(f"machine: {platform.node()} {platform.machine()}, cpu, 2 threads, f32; about {args.particles} particles; "
          f"best of {args.repeats} x {args.steps} steps after {args.warmup}")
    header = (f"{'scene':11s} {'case':9s} {'r (mm)':>6s} {'particles':>9s} {'faces':>6s} {'band':>7s} {'grid':>8s} {'ms/step':>8s} "
              + " ".join(f"{p[:6]:>6s}" for p in PHASES) + " | " + " ".join(f"{k[:6]:>6s}" for k in SPLIT)
              + f" {'geom %':>6s} {'iters':>5s}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes:
            for case, scene in scene_variants(name, args.particles, args.triangles).items():
                row, sim = run_case(scene, args.steps, args.warmup, args.repeats, tmp)
                rows.append((name, case, row))
                print(f"  ran {name} {case}: {row['wall']:.1f} ms/step", flush=True)
                if case == "deforming" and not args.no_splishsplash and name == args.scenes[0]:
                    sps = splishsplash_build(sim, scene["simulation"]["particle_radius"], tmp)
                del sim
        print(header)
        for name, case, r in rows:
            geometry = sum(r[k] for k in SPLIT)
            print(f"{name:11s} {case:9s} {1e3 * r['radius']:6.2f} {r['particles']:9d} {r['faces']:6d} {r['band_nodes']:7d} "
                  f"{r['grid_nodes']:8d} "
                  f"{r['wall']:8.1f} " + " ".join(f"{r[p]:6.1f}" for p in PHASES) + " | "
                  + " ".join(f"{r[k]:6.1f}" for k in SPLIT) + f" {100 * geometry / r['wall']:6.1f} {r['iterations']:5.1f}")
        if not args.no_splishsplash:
            faces, sdf_ms, map_ms, nodes = sps
            print(f"SPlisHSPlasH 2.19, {args.scenes[0]}'s mesh at rest ({faces} faces), cell 0.5 h, {nodes} map nodes: "
                  f"SDF {sdf_ms:.0f} ms + tube map {map_ms:.0f} ms = {sdf_ms + map_ms:.0f} ms per build")


if __name__ == "__main__":
    main()
