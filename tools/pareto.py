"""Run time against error of every boundary method and knob, with the Pareto front (issue 10, item 4).

    python tools/pareto.py [--out outputs/pareto] [--quick] [--methods planar tube_maps density_maps ...]
                           [--h-over-r 0.2 0.4] [--nodes 4 8 16 50] [--spacings 0.5 0.25] [--particles 100000]
                           [--dask [ADDRESS]]

--dask runs each shape group as its own `tools/pareto.py --groups G` process on a Dask cluster (a local one, one
worker per core, or the scheduler at ADDRESS: taichi_tube/sweep/engine.py's dask_client, as `taichi-tube sweep`
uses), into OUT/<group>/, then summarises and plots their pareto_raw.csv files here as --replot does. Workers on a
machine share its cores, so for timings worth quoting start one single-threaded worker per machine
(`dask worker ADDRESS --nworkers 1`) or keep --dask off.

Every method runs through the simulator's own code: a SolidSet of the test shapes, FluidParticles at
chosen points and the method from boundary/factory.py's make_boundary with a BoundaryConfig, then
update() and particles.rho_b / grad_rho_b, as in a step. The methods and knobs are the table KNOBS
(method -> knob settings -> boundary config): a method that factory.METHODS does not have yet is
skipped with a printed line.

Shapes (ground truth: taichi_tube.reference.ground_truth, accurate integration of Eq. 8 for the real
surface; every method runs at wall_offset 0, so all compare at the same wall): a plane (the middle of a
box obstacle's top face, far enough from its edges that Phi inside the kernel ball is the half-space's),
and at each h/R a sphere, a cylinder (the straight part of a capsule) and a torus (major = 2 minor
radius; its outer and inner equator) as obstacles, a sphere and a cylinder (capsule) as containers;
and an icosphere mesh (h/R = 0.2) against the exact sphere's integral. Points: random places on each
surface at d/h uniform in [0, 1]. The obstacles share one SolidSet (far apart); each container has
its own (a container's outside is solid). Error per (method, knob, shape): mean and max |rho_B - exact|
and max |grad rho_B - exact| h over the points.

Time: update() over --particles particles (random places at d/h in [0, 1]) of each single-solid set
(the two containers, the mesh), best of --repeats after a warm-up (compiled), ns per particle, in
the same precision as the errors (f32 default) on the cpu arch. The analytic shapes' time of a knob is
the slower of the two containers. The one-off work a method does per solid (``solid_refreshed``: a
density map's quadrature over its band; nothing for Tube Maps) is timed too, compiled, and the
column "with rebuild" adds it once per step, spread over --scene-particles particles (a deforming
solid is rebuilt every step; 50k particles: the issue's Table 1 scenes).

Writes pareto_raw.csv (after each group; the times of the groups that were timed), pareto.csv (one row
per method/knob/shape, every row with its knob's time), pareto_summary.csv (per method/knob and h/R group,
with the front flags) and pareto.png (error against time, log-log, the fronts marked; analytic shapes
aggregated per h/R, and the mesh; eval only and with rebuild) to --out.
"""
import argparse
import csv
import dataclasses
import math
import pathlib
import platform
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402
from taichi_tube.sweep.pareto import pareto_front  # noqa: E402  (shared with taichi-tube sweep's plot)

H = 0.1                      # support radius [m] (r = h / 4); errors are dimensionless, the scale is immaterial
LENGTH_KEYS = ("map_spacing",)   # boundary-config lengths given in the table in units of h
ICOSPHERE_SUBDIVISIONS = 5
MESH_H_OVER_R = 0.2
TORUS_MAJOR_OVER_MINOR = 2.0
GAP = 3.0                    # x h between neighbouring obstacles' surfaces
GROUPS = ["obstacles", "sphere_container", "cylinder_container", "mesh"]


# ------------------------------------------------------------------------------------------ the table
@dataclasses.dataclass(frozen=True)
class Knob:
    """One setting of one method: ``boundary`` is its boundary config (lengths in units of h for
    LENGTH_KEYS), ``mesh`` overrides on mesh solids (boundary_values: grid), ``meshes_only`` when the
    setting means nothing for analytic solids (queried exactly)."""
    method: str
    label: str
    boundary: dict
    mesh: dict = dataclasses.field(default_factory=dict)
    meshes_only: bool = False

    def boundary_config(self, h):
        from taichi_tube.config.schema import BoundaryConfig
        keys = {k: (v * h if k in LENGTH_KEYS else v) for k, v in self.boundary.items()}
        return BoundaryConfig.model_validate({"method": self.method, "wall_offset": 0.0, **keys})


def knob_table(nodes, spacings, akinci_spacings, orders=(0, 1, 2), map_knobs=None):
    """method -> its knob settings. volume_maps and akinci are other helpers' methods: their rows run once
    factory.METHODS has them (key names as their configs spell them). Map methods: every (n, spacing) of
    nodes x spacings, or the pairs ``map_knobs``."""
    grid = map_knobs or [(n, s) for s in spacings for n in nodes]
    return {
        "planar": [Knob("planar", "order 0", {})],
        "tube_maps": [Knob("tube_maps", f"order {o}", {"order": o}) for o in orders]
                     + [Knob("tube_maps", f"order {o} grid", {"order": o}, {"boundary_values": "grid"}, True)
                        for o in orders],
        "density_maps": [Knob("density_maps", f"n={n} dx={s}h", {"quadrature_nodes": n, "map_spacing": s})
                         for n, s in grid],
        "volume_maps": [Knob("volume_maps", f"n={n} dx={s}h", {"quadrature_nodes": n, "map_spacing": s})
                        for n, s in grid],
        # akinci.sample_spacing is in particle radii, r = h / 4 here (FluidParticles(..., h / 4))
        "akinci": [Knob("akinci", f"spacing={s}h", {"sample_spacing": 4 * s}) for s in akinci_spacings],
    }


# ------------------------------------------------------------------------------------------ shapes
@dataclasses.dataclass
class Case:
    """Points on one surface with the exact rho_B there: ``place(rng, d)`` -> (x, unit normal into the
    fluid), both (N, 3) in the body's frame; ``exact(d)`` -> rho_B (ground truth of Eq. 8)."""
    shape: str
    h_over_r: float
    place: object
    exact: object


@dataclasses.dataclass
class Body:
    """A solid's config (without name and placement) and the cases on its surface; ``extent``: the
    radius of a ball around its centre that holds it."""
    config: dict
    extent: float
    cases: list


def _directions(rng, count):
    u = rng.normal(size=(count, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def plane_body(h):
    """The middle of a box's top face: Phi in the kernel ball is the half-space's (the other faces are
    >= 2h away from every point of it)."""
    half = np.array([4.0, 2.0, 4.0]) * h

    def place(rng, d):
        x = np.column_stack([rng.uniform(-h, h, len(d)), half[1] + d, rng.uniform(-h, h, len(d))])
        return x, np.tile([0.0, 1.0, 0.0], (len(d), 1))

    from taichi_tube.reference import ground_truth as gt
    return Body({"shape": "box", "half_extents": half.tolist()}, float(np.linalg.norm(half)),
                [Case("plane", 0.0, place, lambda d: gt.rho_b_plane(d, h))])


def sphere_body(h, ratio, container=False):
    from taichi_tube.reference import ground_truth as gt
    R, sign = h / ratio, (-1.0 if container else 1.0)

    def place(rng, d):
        u = _directions(rng, len(d))
        return (R + sign * d)[:, None] * u, sign * u

    side = "container" if container else "obstacle"
    return Body({"shape": "sphere", "radius": R, "container": container}, R + 2 * h,
                [Case(f"sphere {side}", ratio, place, lambda d: gt.rho_b_sphere(d, R, h, container=container))])


def cylinder_body(h, ratio, container=False):
    """The straight part of a capsule along z (half-length 2h): points at |z| <= 0.75 h, so the kernel
    ball's Phi is the infinite cylinder's."""
    from taichi_tube.reference import ground_truth as gt
    R, sign, half = h / ratio, (-1.0 if container else 1.0), 2.0 * h

    def place(rng, d):
        a = rng.uniform(0.0, 2 * np.pi, len(d))
        radial = np.column_stack([np.cos(a), np.sin(a), np.zeros(len(d))])
        x = (R + sign * d)[:, None] * radial
        x[:, 2] = rng.uniform(-0.75 * h, 0.75 * h, len(d))
        return x, sign * radial

    side = "container" if container else "obstacle"
    config = {"shape": "capsule", "a": [0.0, 0.0, -half], "b": [0.0, 0.0, half], "radius": R, "container": container}
    return Body(config, R + half + 2 * h,
                [Case(f"cylinder {side}", ratio, place, lambda d: gt.rho_b_cylinder(d, R, h, container=container))])


def torus_body(h, ratio):
    """A torus around z, minor radius R, major TORUS_MAJOR_OVER_MINOR R: its outer and inner equator
    (the ground truth's two lines), at random azimuths."""
    from taichi_tube.reference import ground_truth as gt
    r = h / ratio
    major = TORUS_MAJOR_OVER_MINOR * r

    def placer(sign):
        def place(rng, d):
            a = rng.uniform(0.0, 2 * np.pi, len(d))
            radial = np.column_stack([np.cos(a), np.sin(a), np.zeros(len(d))])
            return (major + sign * (r + d))[:, None] * radial, sign * radial
        return place

    cases = [Case(f"torus {side}", ratio, placer(sign),
                  lambda d, side=side: gt.rho_b_torus(d, major, r, h, side=side)[0])
             for side, sign in (("outer", 1.0), ("inner", -1.0))]
    return Body({"shape": "torus", "axis": [0.0, 0.0, 1.0], "major_radius": major, "minor_radius": r},
                major + r + 2 * h, cases)


def icosphere_body(h, subdivisions=ICOSPHERE_SUBDIVISIONS):
    from taichi_tube.reference import ground_truth as gt
    R = h / MESH_H_OVER_R

    def place(rng, d):
        u = _directions(rng, len(d))
        return (R + d)[:, None] * u, u

    config = {"shape": "mesh", "procedural": {"kind": "icosphere", "radius": R, "subdivisions": subdivisions}}
    return Body(config, R + 2 * h, [Case(f"icosphere s={subdivisions}", MESH_H_OVER_R, place,
                                         lambda d: gt.rho_b_sphere(d, R, h))])


@dataclasses.dataclass
class SolidGroup:
    """Bodies that share one SolidSet, placed apart along x; ``timed``: a single solid, whose update is
    timed (every particle near it)."""
    name: str
    bodies: list
    mesh: bool = False

    @property
    def timed(self):
        return len(self.bodies) == 1

    def placed(self, h, overrides=None):
        """(solid configs, centre per body): the bodies along x, GAP h between neighbours; ``overrides``
        are set on mesh solids."""
        configs, centers, x = [], [], 0.0
        for k, body in enumerate(self.bodies):
            x += body.extent if k else 0.0
            c = np.array([x, 0.0, 0.0])
            configs.append(dict(_moved(body.config, c), name=f"{self.name}_{k}",
                                **(overrides or {} if body.config["shape"] == "mesh" else {})))
            centers.append(c)
            x += body.extent + GAP * h
        return configs, centers


def _moved(config, c):
    """A body's solid config (built around the origin) moved by c."""
    moved = dict(config)
    if config["shape"] == "capsule":
        moved.update(a=(c + config["a"]).tolist(), b=(c + config["b"]).tolist())
    elif config["shape"] == "mesh":
        moved["translation"] = c.tolist()
    else:
        moved["center"] = c.tolist()
    return moved


def solid_groups(h, ratios, with_mesh=True):
    obstacles = [plane_body(h)] + [b for ratio in ratios
                                   for b in (sphere_body(h, ratio), cylinder_body(h, ratio), torus_body(h, ratio))]
    ratio = 0.2 if 0.2 in ratios else ratios[0]
    groups = [SolidGroup("obstacles", obstacles),
              SolidGroup("sphere_container", [sphere_body(h, ratio, container=True)]),
              SolidGroup("cylinder_container", [cylinder_body(h, ratio, container=True)])]
    if with_mesh:
        groups.append(SolidGroup("mesh", [icosphere_body(h)], mesh=True))
    return groups


def mesh_floor(h, subdivisions=ICOSPHERE_SUBDIVISIONS):
    """How far the icosphere's flat faces sit inside the sphere (max over faces of R - |centroid|, the
    deepest point of a face), and the rho_B error that distance alone makes at d = 0 (a method reading
    the flat faces cannot do better): (depth [m], rho_B error)."""
    import trimesh
    from taichi_tube.reference import ground_truth as gt
    R = h / MESH_H_OVER_R
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=R)
    depth = float(R - np.linalg.norm(mesh.triangles_center, axis=1).min())
    d = np.linspace(0.0, h, 41)
    return depth, float(np.abs(gt.rho_b_sphere(d + depth, R, h) - gt.rho_b_sphere(d, R, h)).max())


# ------------------------------------------------------------------------------------------ measuring
def _slope(f, d, eps):
    return (f(d + eps) - f(d - eps)) / (2.0 * eps)


@dataclasses.dataclass
class Points:
    """The error points of a group: positions, normals, exact rho_B and its d-derivative, case of each."""
    x: np.ndarray
    normal: np.ndarray
    exact: np.ndarray
    slope: np.ndarray
    case: np.ndarray
    cases: list


def error_points(group, centers, h, per_case, rng):
    xs, ns, ex, sl, which, cases = [], [], [], [], [], []
    for body, c in zip(group.bodies, centers):
        for case in body.cases:
            d = rng.uniform(0.0, 1.0, per_case) * h
            x, n = case.place(rng, d)
            xs.append(x + c)
            ns.append(n)
            ex.append(case.exact(d))
            sl.append(_slope(case.exact, d, 1e-5 * h))
            which.append(np.full(per_case, len(cases)))
            cases.append(case)
    return Points(np.concatenate(xs), np.concatenate(ns), np.concatenate(ex), np.concatenate(sl),
                  np.concatenate(which), cases)


def timing_positions(group, centers, h, count, rng):
    """``count`` places at d/h uniform in [0, 1] on the group's (single) body's cases."""
    body, c = group.bodies[0], centers[0]
    parts = np.array_split(np.arange(count), len(body.cases))
    return np.concatenate([case.place(rng, rng.uniform(0.0, 1.0, len(p)) * h)[0] + c
                           for case, p in zip(body.cases, parts)])


def best_seconds(fn, repeats):
    import taichi as ti
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        ti.sync()
        best = min(best, time.perf_counter() - start)
    return best


def measure(boundary, particles, points, timing_x, repeats, num_solids):
    """Errors at the points, then (timing_x given) ns per particle of update() and seconds of one
    solid_refreshed per solid, both compiled (the first update and the constructor's builds did that)."""
    particles.from_numpy(points.x)
    boundary.update()
    out = particles.to_numpy(["rho_b", "grad_rho_b"])
    err = np.abs(out["rho_b"].astype(np.float64) - points.exact)
    grad_err = np.linalg.norm(out["grad_rho_b"] - points.slope[:, None] * points.normal, axis=1) * boundary.h
    per_case = [dict(shape=case.shape, h_over_R=case.h_over_r, mean_abs_error=float(err[points.case == k].mean()),
                     max_abs_error=float(err[points.case == k].max()),
                     max_grad_error_h=float(grad_err[points.case == k].max()))
                for k, case in enumerate(points.cases)]
    if timing_x is None:
        return per_case, None, None
    particles.from_numpy(timing_x)
    boundary.update()                                   # warm-up
    seconds = best_seconds(boundary.update, repeats)
    builds = [best_seconds(lambda o=o: boundary.solid_refreshed(o), 1) for o in range(num_solids)]
    return per_case, 1e9 * seconds / len(timing_x), builds


# ------------------------------------------------------------------------------------------ the front
def summarise(rows):
    """Per (method, knob, group): analytic shapes aggregated per h/R (the plane counts in every group;
    error: max over shapes of the max, mean over shapes of the mean), the mesh alone; front per group."""
    analytic = [r for r in rows if not r["mesh"]]
    ratios = sorted({r["h_over_R"] for r in analytic if r["h_over_R"] > 0})
    groups = [(f"h/R={q}", [r for r in analytic if r["h_over_R"] in (0.0, q)]) for q in ratios]
    groups.append(("mesh", [r for r in rows if r["mesh"]]))
    summary = []
    for group, members in groups:
        keys = list(dict.fromkeys((r["method"], r["knob"]) for r in members))
        entries = []
        for method, knob in keys:
            mine = [r for r in members if (r["method"], r["knob"]) == (method, knob)]
            if group != "mesh" and len({r["shape"] for r in mine}) < len({r["shape"] for r in members}):
                continue                        # a knob that did not run on every shape of the group
            entries.append(dict(group=group, method=method, knob=knob,
                                max_abs_error=max(r["max_abs_error"] for r in mine),
                                mean_abs_error=float(np.mean([r["mean_abs_error"] for r in mine])),
                                max_grad_error_h=max(r["max_grad_error_h"] for r in mine),
                                ns_per_particle=mine[0]["ns_per_particle"],
                                ns_with_rebuild=mine[0]["ns_with_rebuild"]))
        for key in ("ns_per_particle", "ns_with_rebuild"):
            front = pareto_front([e[key] for e in entries], [e["max_abs_error"] for e in entries])
            for e, on in zip(entries, front):
                e[f"front_{key}"] = bool(on)
        summary += entries
    return summary


def order2_verdict(summary, time_key):
    """Lines: per group, whether tube_maps order 2 (per particle) is on the front, and every knob both
    faster and more accurate than it."""
    lines = []
    for group in dict.fromkeys(e["group"] for e in summary):
        entries = [e for e in summary if e["group"] == group]
        ref = [e for e in entries if e["method"] == "tube_maps" and e["knob"] == "order 2"]
        if not ref:
            continue
        ref = ref[0]
        better = [e for e in entries if e is not ref and e[time_key] < ref[time_key]
                  and e["max_abs_error"] < ref["max_abs_error"]]
        lines.append(f"  {group}: tube_maps order 2 ({ref[time_key]:.0f} ns, max err {ref['max_abs_error']:.2e}) "
                     f"{'is' if ref[f'front_{time_key}'] else 'is NOT'} on the front"
                     + ("" if not better else "; faster and more accurate: " + ", ".join(
                         f"{e['method']} {e['knob']} ({e[time_key]:.0f} ns, {e['max_abs_error']:.2e})" for e in better)))
    return lines


# ------------------------------------------------------------------------------------------ output
def write_csv(path, rows):
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def print_table(rows):
    print(f"\n{'method':<13}{'knob':<18}{'shape':<22}{'h/R':>5}{'mean err':>10}{'max err':>10}{'grad err h':>11}"
          f"{'ns/part':>9}{'rebuild ns':>11}{'build s':>9}")
    for r in rows:
        build = "" if r["build_s"] is None else f"{r['build_s']:9.3g}"
        rebuild = "" if r["ns_with_rebuild"] is None else f"{r['ns_with_rebuild']:11.0f}"
        ns = "" if r["ns_per_particle"] is None else f"{r['ns_per_particle']:9.0f}"
        print(f"{r['method']:<13}{r['knob']:<18}{r['shape']:<22}{r['h_over_R']:5.2g}{r['mean_abs_error']:10.2e}"
              f"{r['max_abs_error']:10.2e}{r['max_grad_error_h']:11.2e}{ns}{rebuild}{build}")


def print_summary(summary):
    print(f"\n{'group':<9}{'method':<13}{'knob':<18}{'max err':>10}{'mean err':>10}{'ns/part':>9}{'front':>6}"
          f"{'rebuild ns':>11}{'front':>6}")
    for e in summary:
        print(f"{e['group']:<9}{e['method']:<13}{e['knob']:<18}{e['max_abs_error']:10.2e}{e['mean_abs_error']:10.2e}"
              f"{e['ns_per_particle']:9.0f}{'*' if e['front_ns_per_particle'] else '':>6}"
              f"{e['ns_with_rebuild']:11.0f}{'*' if e['front_ns_with_rebuild'] else '':>6}")


def plot(path, summary, scene_particles):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    markers = dict(planar="v", tube_maps="o", density_maps="s", volume_maps="D", akinci="^")
    groups = list(dict.fromkeys(e["group"] for e in summary))
    analytic = [g for g in groups if g != "mesh"]
    colors = {g: f"C{k}" for k, g in enumerate(groups)}
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), squeeze=False)
    for row, key in enumerate(("ns_per_particle", "ns_with_rebuild")):
        for col, panel in enumerate((analytic, ["mesh"])):
            ax = axes[row, col]
            for g in panel:
                entries = [e for e in summary if e["group"] == g]
                for e in entries:
                    hollow = e["method"] == "tube_maps" and "grid" in e["knob"]
                    ax.loglog(e[key], e["max_abs_error"], linestyle="none", marker=markers.get(e["method"], "x"),
                              color=colors[g], markerfacecolor="none" if hollow else colors[g], alpha=0.8)
                    if e["method"] == "tube_maps" or e[f"front_{key}"]:
                        ax.annotate(f"{e['method'].split('_')[0]} {e['knob']}", (e[key], e["max_abs_error"]),
                                    fontsize=5)
                front = sorted((e[key], e["max_abs_error"]) for e in entries if e[f"front_{key}"])
                if front:                       # ringed, and joined as a staircase
                    ax.loglog(*zip(*front), linestyle="none", marker="o", markersize=13, markerfacecolor="none",
                              color=colors[g], label=f"front {g}")
                    ax.step(*zip(*front), where="post", color=colors[g], linewidth=1.0)
            ax.set_xlabel("ns per particle, f32, cpu" + (f" (+ one rebuild per step / {scene_particles} particles)"
                                                          if key == "ns_with_rebuild" else ""), fontsize=8)
            ax.set_ylabel("max |rho_B error|")
            ax.set_title(("analytic shapes, max over shapes per h/R" if col == 0 else "icosphere mesh")
                         + (": evaluation only" if row == 0 else ": with a map rebuild per step"), fontsize=9)
            handles = [plt.Line2D([], [], linestyle="none", marker=m, color="k", label=name)
                       for name, m in markers.items()
                       if any(e["method"] == name and e["group"] in panel for e in summary)]
            ax.legend(handles=handles + ax.get_legend_handles_labels()[0], fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


# ------------------------------------------------------------------------------------------ main
def runnable_knobs(table, methods, with_mesh):
    """The table's knobs of ``methods`` that factory.METHODS has; a line printed for each that it lacks."""
    from taichi_tube.boundary.factory import METHODS
    knobs = []
    for method in methods:
        if method not in table:
            raise SystemExit(f"--methods: {method!r} is not in the table ({', '.join(table)})")
        if method not in METHODS:
            print(f"skipping {method}: boundary/factory.py's METHODS has no {method!r} yet "
                  f"({len(table[method])} knob settings in the table)")
            continue
        knobs += [k for k in table[method] if with_mesh or not k.meshes_only]
    return knobs


def run(args, out):
    import taichi as ti  # noqa: F401  (initialised below)
    from pydantic import TypeAdapter

    from taichi_tube.boundary import tube
    from taichi_tube.boundary.factory import make_boundary
    from taichi_tube.config.schema import SolidConfig
    from taichi_tube.solids.solid_set import SolidSet
    from taichi_tube.sph.particles import FluidParticles

    h = H
    rng = np.random.default_rng(args.seed)
    table = knob_table(args.nodes, args.spacings, args.akinci_spacings, map_knobs=args.map_knobs)
    knobs = runnable_knobs(table, args.methods, not args.no_mesh)
    groups = [g for g in solid_groups(h, args.h_over_r, with_mesh=not args.no_mesh)
              if args.groups is None or g.name in args.groups]
    adapter = TypeAdapter(SolidConfig)
    rows = []
    for group in groups:
        configs, centers = group.placed(h)
        points = error_points(group, centers, h, args.points, rng)
        timing_x = timing_positions(group, centers, h, args.particles, rng) if group.timed else None
        particles = FluidParticles(max(len(points.x), args.particles), h / 4)
        solid_sets = {}
        for knob in knobs:
            if knob.meshes_only and not group.mesh:
                continue
            skip = knob_cost_skip(knob, group, h, args.max_map_evaluations)
            if skip:
                print(f"skipping {knob.method} {knob.label} on {group.name}: {skip}")
                continue
            b = knob.boundary_config(h)
            overrides = tuple(sorted(knob.mesh.items())) if group.mesh else ()
            key = (overrides, b.order if overrides else None)     # grid values are the order's Tube Map values
            if key not in solid_sets:
                placed, _ = group.placed(h, dict(overrides))
                evaluate = tube.tube_func(b.order, float(b.factor), float(b.curvature_threshold), 0.0)
                solid_sets[key] = SolidSet([adapter.validate_python(c) for c in placed], h, evaluate=evaluate)
            solids = solid_sets[key]
            clock = time.perf_counter()
            boundary = make_boundary(b, particles, solids, h)
            per_case, ns, builds = measure(boundary, particles, points, timing_x, args.repeats, solids.num_solids)
            print(f"{group.name}: {knob.method} {knob.label}: {time.perf_counter() - clock:.0f} s, max err "
                  + ", ".join(f"{r['shape']} {r['max_abs_error']:.1e}" for r in per_case)
                  + ("" if ns is None else f", {ns:.0f} ns/particle, build {sum(builds):.3g} s"), flush=True)
            for r in per_case:
                rows.append(dict(method=knob.method, knob=knob.label, group=group.name, mesh=group.mesh, **r,
                                 ns_per_particle=ns, build_s=None if builds is None else sum(builds)))
            del boundary
        write_csv(out / "pareto_raw.csv", rows)          # so far (a run cut short keeps its groups)
    return rows


def _typed(row):
    """A pareto_raw.csv row read back: numbers as floats, empty cells as None, mesh as a bool."""
    typed = {}
    for k, v in row.items():
        if k in ("method", "knob", "group", "shape"):
            typed[k] = v
        elif k == "mesh":
            typed[k] = v == "True"
        else:
            typed[k] = None if v == "" else float(v)
    return typed


def fill_times(rows, scene_particles):
    """Every row gets its knob's time: a timed group's own; the obstacles' (not timed: many solids) the
    slowest analytic timed group's. ns_with_rebuild = ns + build / scene_particles."""
    timed = {}
    for r in rows:
        if r["ns_per_particle"] is not None and r["group"] != "obstacles":
            key = (r["method"], r["knob"], r["mesh"])
            rebuild = r["ns_per_particle"] + 1e9 * r["build_s"] / scene_particles
            old = timed.get(key, (0.0, 0.0, 0.0))
            timed[key] = (max(old[0], r["ns_per_particle"]), max(old[1], rebuild), max(old[2], r["build_s"]))
    for r in rows:
        ns, rebuild, build = timed.get((r["method"], r["knob"], r["mesh"]), (math.nan,) * 3)
        r.update(ns_per_particle=ns, ns_with_rebuild=rebuild, build_s=build)
    return rows


def band_area(body, h):
    """Surface area of a body [m^2] (the band a map integrates is about area x thickness)."""
    c = body.config
    if c["shape"] == "box":
        a, b, e = (2 * v for v in c["half_extents"])
        return 2 * (a * b + b * e + a * e)
    if c["shape"] in ("sphere", "mesh"):
        R = c.get("radius") or c["procedural"]["radius"]
        return 4 * np.pi * R * R
    if c["shape"] == "capsule":
        R = c["radius"]
        return 4 * np.pi * R * R + 2 * np.pi * R * abs(c["b"][2] - c["a"][2])
    return 4 * np.pi ** 2 * c["major_radius"] * c["minor_radius"]


def knob_cost_skip(knob, group, h, budget):
    """A reason to skip a map method's knob on a group whose estimated quadrature work (band nodes x n^3,
    band about area x (1.2 h + 2 dx)) exceeds ``budget`` evaluations, else ''."""
    n, dx = knob.boundary.get("quadrature_nodes"), knob.boundary.get("map_spacing")
    if n is None or dx is None:
        return ""
    nodes = sum(band_area(b, h) for b in group.bodies) * (1.2 + 2 * dx) * h / (dx * h) ** 3
    work = nodes * n ** 3
    return "" if work <= budget else (f"about {nodes:.3g} band nodes x {n}^3 = {work:.2g} evaluations > "
                                      f"--max-map-evaluations {budget:.2g}")


def _map_knob(text):
    n, s = text.split(":")
    return int(n), float(s)


def _group_process(argv):
    """Run ``tools/pareto.py argv`` in a child process (on a Dask worker); returns (exit code, its output's tail)."""
    import subprocess
    done = subprocess.run([sys.executable, str(pathlib.Path(__file__).resolve()), *argv], capture_output=True,
                          text=True)
    return done.returncode, (done.stdout + done.stderr)[-2000:]


def on_dask(args, argv, out) -> list[str]:
    """Each shape group of ``args`` as ``tools/pareto.py argv --groups G --out OUT/G`` on Dask (``args.dask``:
    'local' or a scheduler address); returns the pareto_raw.csv files written. argparse keeps an option's last
    value, so the appended --groups and --out win over the user's."""
    from taichi_tube.sweep.engine import dask_client
    passed = [a for i, a in enumerate(argv) if not a.startswith("--dask")
              and not (i > 0 and argv[i - 1] == "--dask" and not a.startswith("--"))]
    groups = [g for g in args.groups or GROUPS if not (args.no_mesh and g == "mesh")]
    with dask_client(None if args.dask == "local" else args.dask) as client:
        futures = [client.submit(_group_process, passed + ["--groups", g, "--out", str((out / g).resolve())],
                                 pure=False) for g in groups]
        results = client.gather(futures)
    for g, (code, tail) in zip(groups, results):
        print(f"--- {g}: exit {code}\n{tail}")
    return [str(out / g / "pareto_raw.csv") for g, (code, _) in zip(groups, results)
            if code == 0 and (out / g / "pareto_raw.csv").exists()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="outputs/pareto")
    ap.add_argument("--methods", nargs="+", default=["planar", "tube_maps", "density_maps", "volume_maps", "akinci"])
    ap.add_argument("--h-over-r", type=float, nargs="+", default=[0.2, 0.4])
    ap.add_argument("--nodes", type=int, nargs="+", default=[2, 4, 8, 16, 32, 50],
                    help="quadrature nodes per axis (density and volume maps)")
    ap.add_argument("--spacings", type=float, nargs="+", default=[0.5, 0.25, 0.125], help="map spacing / h")
    ap.add_argument("--map-knobs", type=_map_knob, nargs="+", metavar="N:S",
                    help="map knobs as (nodes, spacing / h) pairs, e.g. 16:0.25, instead of --nodes x --spacings")
    ap.add_argument("--akinci-spacings", type=float, nargs="+", default=[0.5, 0.25, 0.125],
                    help="boundary particle spacing / h (0.5 h = 2 r)")
    ap.add_argument("--points", type=int, default=48, help="error points per shape")
    ap.add_argument("--particles", type=int, default=100_000, help="particles of a timing run")
    ap.add_argument("--repeats", type=int, default=5, help="timing runs, best taken")
    ap.add_argument("--scene-particles", type=int, default=50_000,
                    help="particles a per-step rebuild is spread over (ns_with_rebuild)")
    ap.add_argument("--max-map-evaluations", type=float, default=2e10,
                    help="skip a map knob on a shape group needing more quadrature evaluations than this")
    ap.add_argument("--precision", choices=["f32", "f64"], default="f32")
    ap.add_argument("--no-mesh", action="store_true", help="analytic shapes only (the mesh compiles slowly)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--groups", nargs="+", choices=GROUPS,
                    help="run only these shape groups (default: all)")
    ap.add_argument("--replot", nargs="+", metavar="CSV",
                    help="no run: summarise and plot the pareto_raw.csv files of earlier runs (e.g. one per group)")
    ap.add_argument("--dask", nargs="?", const="local", metavar="ADDRESS",
                    help="one process per shape group on Dask: a local cluster, or the scheduler at ADDRESS")
    ap.add_argument("--quick", action="store_true",
                    help="a short run: h/R 0.4, n 4 and 16 at 0.5 h, 16 points, 20k particles, 2 repeats")
    args = ap.parse_args(argv)
    if args.quick:
        args.h_over_r, args.map_knobs, args.akinci_spacings = [0.4], [(4, 0.5), (16, 0.5)], [0.5]
        args.points, args.particles, args.repeats = 16, 20_000, 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    if args.replot:
        rows = [_typed(r) for path in args.replot for r in csv.DictReader(open(path))]
    elif args.dask:
        args.replot = on_dask(args, sys.argv[1:] if argv is None else list(argv), out)
        rows = [_typed(r) for path in args.replot for r in csv.DictReader(open(path))]
    else:
        runtime.init(arch="cpu", precision=args.precision)
        rows = run(args, out)
    rows = fill_times(rows, args.scene_particles)
    if not rows:
        raise SystemExit("nothing ran: no method of --methods is in boundary/factory.py's METHODS")
    summary = summarise(rows)
    print(f"\nmachine: {platform.processor() or platform.machine()}, 2 cores shared with other jobs (timings noisy: "
          f"best of {args.repeats}), {args.precision}, cpu; h = {H} m, wall_offset 0 for every method, "
          f"{args.points} points per shape at d/h in [0, 1]; "
          + (f"read from {', '.join(args.replot)}" if args.replot else f"run took {time.perf_counter() - start:.0f} s"))
    if not args.no_mesh:
        depth, floor = mesh_floor(H)
        print(f"icosphere: subdivisions {ICOSPHERE_SUBDIVISIONS} ({20 * 4 ** ICOSPHERE_SUBDIVISIONS} faces), "
              f"R = {H / MESH_H_OVER_R} m (h/R = {MESH_H_OVER_R}); its faces sit up to {depth:.3g} m "
              f"({depth / H:.2g} h) inside the sphere: a distance to the flat faces alone errs by up to {floor:.2g} in "
              f"rho_B (the mesh SDF's smooth_distance correction, on by default, removes most of that)")
    print_table(rows)
    print_summary(summary)
    for key, title in (("ns_per_particle", "evaluation only"), ("ns_with_rebuild", "with a rebuild per step")):
        print(f"\nPareto front, {title}:")
        print("\n".join(order2_verdict(summary, key)))
    write_csv(out / "pareto.csv", rows)
    write_csv(out / "pareto_summary.csv", summary)
    plot(out / "pareto.png", summary, args.scene_particles)
    print(f"\nwrote {out}/pareto.csv, pareto_summary.csv, pareto.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
