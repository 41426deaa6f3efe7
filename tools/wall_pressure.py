"""The pressure next to walls in fluid at rest, against depth: the solver's own field and the exported,
wall-corrected one (taichi_tube/sph/wall_pressure.py) against rho0 |g| depth, in a table and a PNG.

    python tools/wall_pressure.py [configs/stress/column_box.yaml] [--set KEY.PATH=VALUE ...]
                                  [--settle 1.0] [--window 1.0] [--every 0] [--png PATH]

The scene runs its settling steps, then --settle seconds, then --window seconds in which every --every
seconds (0: every step; the solver's pressure alternates by about 5 % from one step to the next, so an
interval of an even number of steps is biased) the solver's pressure p_i (kappa_i rho_i^2 / rho0) and
the export's p~_i are taken with the positions they were evaluated at. Depth: below the free surface, the top particle's height plus r
(along -g). Wall particles: rho_B > 0 (the boundary reaches them), interior: rho_B = 0. Per depth bin of
one particle diameter: the count and the mean ratio to rho0 |g| depth of each (averaged over the samples),
the last frame in the PNG (points) with the binned means (lines). f64.
"""
import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taichi_tube import load_scene, runtime  # noqa: E402


def sample(scene, settle, window, every):
    """[(depth, solver p, exported p, rho_B)] per sample time, depth from the top particle + r."""
    from taichi_tube.sim import Simulation
    from taichi_tube.sph.wall_pressure import WallPressure
    sim = Simulation(scene)
    wall = WallPressure(sim.particles, sim.parts.grid, sim.parts.boundary, scene.simulation.gravity)
    g = np.asarray(scene.simulation.gravity, dtype=np.float64)
    up = -g / np.linalg.norm(g)
    samples, next_sample = [], settle
    while sim.time < settle + window - 1e-12:
        sim.step()
        if sim.time >= next_sample - 1e-12:
            sim.pressure_for_export()
            exported = wall.compute()
            n = sim.particles.num_active
            d = sim.particles.to_numpy(["pressure", "rho_b"])
            height = sim.parts.boundary.evaluated_at.to_numpy()[:n] @ up
            depth = height.max() + scene.simulation.particle_radius - height
            samples.append((depth, d["pressure"], exported, d["rho_b"]))
            next_sample += every
    return samples


def profile(samples, bin_width, hydro_per_depth):
    """Rows (depth mid, wall count, wall solver ratio, wall exported ratio, interior count, interior ratio)
    per depth bin: each a ratio of the bin's mean pressure to rho0 |g| times its mean depth, averaged
    over the samples (counts too)."""
    bins = {}
    for depth, solver, exported, rho_b in samples:
        k = np.floor(depth / bin_width).astype(int)
        for b in np.unique(k):
            wall, inner = (k == b) & (rho_b > 0), (k == b) & (rho_b == 0)
            row = bins.setdefault(int(b), ([], [], [], [], []))
            row[0].append(wall.sum())
            row[3].append(inner.sum())
            for pressure, where, column in ((solver, wall, 1), (exported, wall, 2), (solver, inner, 4)):
                if where.any():
                    row[column].append(pressure[where].mean() / (hydro_per_depth * depth[where].mean()))
    mean = lambda v: float(np.mean(v)) if v else float("nan")       # noqa: E731
    return [((b + 0.5) * bin_width, *(mean(v) for v in row)) for b, row in sorted(bins.items())]


def plot(samples, rows, hydro_per_depth, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    depth, solver, exported, rho_b = samples[-1]
    wall = rho_b > 0
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    dmax = depth.max()
    ax.plot([0, hydro_per_depth * dmax], [0, dmax], "k-", lw=1, label=r"$\rho_0 |g|$ depth")
    ax.scatter(solver[~wall], depth[~wall], s=3, c="0.6", label="interior (rho_B = 0), solver = export")
    ax.scatter(solver[wall], depth[wall], s=4, c="tab:red", label="at walls, solver's pressure")
    ax.scatter(exported[wall], depth[wall], s=4, c="tab:blue", label="at walls, exported (wall-corrected)")
    mids = np.array([r[0] for r in rows])
    for column, colour in ((2, "tab:red"), (3, "tab:blue")):
        ax.plot(np.array([r[column] for r in rows]) * hydro_per_depth * mids, mids, "-", c=colour, lw=2)
    ax.invert_yaxis()
    ax.set_xlabel("pressure [Pa]")
    ax.set_ylabel("depth below the free surface [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=str(ROOT / "configs" / "stress" / "column_box.yaml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    ap.add_argument("--settle", type=float, default=1.0, help="seconds after the settling steps before sampling")
    ap.add_argument("--window", type=float, default=1.0, help="seconds of sampling")
    ap.add_argument("--every", type=float, default=0.0, help="seconds between samples (0: every step)")
    ap.add_argument("--png", type=pathlib.Path, default=pathlib.Path("wall_pressure.png"))
    args = ap.parse_args(argv)
    runtime.init(arch="cpu", precision="f64")
    scene = load_scene(args.scene, args.set)
    r = scene.simulation.particle_radius
    hydro_per_depth = scene.fluid.density0 * float(np.linalg.norm(scene.simulation.gravity))
    samples = sample(scene, args.settle, args.window, args.every)
    rows = profile(samples, 2 * r, hydro_per_depth)
    print(f"{scene.name}: {len(samples[0][0])} particles, r = {r:g} m, {len(samples)} samples over "
          f"t = {args.settle:g}..{args.settle + args.window:g} s; ratios to rho0 |g| depth of the bin's mean pressure")
    print(f"{'depth m':>8}{'wall n':>8}{'solver':>9}{'exported':>10}{'inner n':>9}{'interior':>10}")
    for mid, n_wall, solver, exported, n_inner, inner in rows:
        near = "  within h of the surface: its particles miss neighbours above" if mid < scene.support_radius else ""
        print(f"{mid:8.3f}{n_wall:8.1f}{solver:9.3f}{exported:10.3f}{n_inner:9.1f}{inner:10.3f}{near}")
    plot(samples, rows, hydro_per_depth, args.png, f"{scene.name}: pressure against depth, t = "
         f"{args.settle + args.window:g} s (lines: bin means over {len(samples)} samples)")
    print(f"plot: {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
