"""Boundary density on sphere meshes against the analytic sphere: the paper's Fig. 10 and Fig. 14.

    python tools/mesh_accuracy.py [--h-over-r 0.1] [--spacing 0.5] [--out outputs/mesh_accuracy] [--quick]

A unit sphere (R = 1) is meshed ever finer (icosphere subdivisions, UV spheres: Fig. 10) and
irregularly (an icosphere with vertices jittered along the surface, anisotropic UV spheres: Fig. 14).
Particles sit at d/h in [0, 1] from the TRUE sphere along 8 random directions; the reference is the
exact analytic-sphere value of Eq. 8 (taichi_tube.reference.ground_truth.rho_b_sphere). Every method
reads the same mesh grid (one MeshSet for all meshes: narrow-band SDF at --spacing x h, quadric-fit curvature):
  planar           order 0 from the mesh distance (the flat faces)
  tube (a) flat    order 2 per particle, distance to the flat faces
  tube (a) smooth  order 2 per particle, distance corrected toward the smooth surface (default)
  tube (b) grid    order 2 values cached at the grid nodes, cubic Hermite interpolated
  quadrature n=50  Koschier & Bender 2017 on the grid's (trilinear) SDF of the mesh
Prints max and mean abs error (rho0 = 1) and the mean curvature error of each mesh; writes CSV + PNG.
"""
import argparse
import csv
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402

METHODS = ("planar", "tube (a) flat", "tube (a) smooth", "tube (b) grid", "quadrature n=50")


def meshes(quick):
    from taichi_tube.io.meshes import procedural_mesh
    fig10 = [(f"icosphere {s}", "fig10", procedural_mesh("icosphere", radius=1.0, subdivisions=s))
             for s in ((3, 5) if quick else (2, 3, 4, 5, 6))]
    fig10 += [(f"uv sphere {c}", "fig10", procedural_mesh("uv_sphere", radius=1.0, count=c))
              for c in ((32,) if quick else (16, 32, 64, 128))]
    rng = np.random.default_rng(7)
    v, f = procedural_mesh("icosphere", radius=1.0, subdivisions=5)
    edge = np.mean(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1))
    jitter = v + 0.15 * edge * rng.uniform(-1, 1, size=v.shape)         # irregular, then back on the sphere
    jitter /= np.linalg.norm(jitter, axis=1, keepdims=True)
    fig14 = [("icosphere 5 jittered", "fig14", (jitter, f))]
    fig14 += [(f"uv sphere {a}x{b}", "fig14", procedural_mesh("uv_sphere", radius=1.0, count=(a, b)))
              for a, b in (((16, 128),) if quick else ((16, 128), (128, 16)))]
    return fig10 + fig14


def evaluate_meshes(meshes, h, spacing, points):
    """Each method's rho_B at `points` on every mesh [(vertices, faces)], all in one MeshSet (one compile):
    a list of ({method: values}, H, K) per mesh."""
    import taichi as ti

    from taichi_tube.boundary import tube
    from taichi_tube.boundary.density_map import DensityMapQuadrature
    from taichi_tube.solids.mesh_set import MeshSet, MeshSpec

    real = runtime.real()
    order2, planar = tube.tube_func(2, 5.0, 1.0), tube.tube_func(0, 5.0, None)
    mesh_set = MeshSet([MeshSpec(f"mesh {m}", v, f, spacing=spacing * h, boundary_values="grid")
                        for m, (v, f) in enumerate(meshes)], h, evaluate=order2)
    for m in range(mesh_set.num_meshes):
        mesh_set.refresh(m)
    quad = DensityMapQuadrature(50)
    n = len(points)
    x = ti.Vector.field(3, real, n)
    out = ti.Vector.field(len(METHODS) + 2, real, n)
    which = ti.field(ti.i32, ())                   # the mesh the quadrature's distance function reads
    x.from_numpy(points)

    @ti.func
    def mesh_phi(p):
        phi, _, _ = mesh_set.sdf.sample(which[None], p)
        return phi

    @ti.kernel
    def closed_forms(m: ti.i32, smooth: ti.i32):
        for i in x:
            phi, normal, closest, H, K, sharp, tri, bary = mesh_set.query(m, x[i])
            if smooth:
                out[i][2], _ = order2(phi, H, K, h)
                _, out[i][3], _ = mesh_set.cached_value(m, x[i])
                out[i][5] = H
                out[i][6] = K
            else:
                out[i][0], _ = planar(phi, H, K, h)
                out[i][1], _ = order2(phi, H, K, h)

    @ti.kernel
    def quadrature():
        for i in x:
            out[i][4] = quad.evaluate(x[i], h, mesh_phi)

    results = []
    for m in range(mesh_set.num_meshes):
        mesh_set.smooth[m] = 0
        closed_forms(m, 0)
        mesh_set.smooth[m] = 1
        closed_forms(m, 1)
        which[None] = m
        quadrature()
        o = out.to_numpy()
        results.append(({name: o[:, k] for k, name in enumerate(METHODS)}, o[:, 5], o[:, 6]))
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h-over-r", type=float, default=0.1)
    ap.add_argument("--spacing", type=float, default=0.5, help="grid spacing in units of h")
    ap.add_argument("--out", default="outputs/mesh_accuracy")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    runtime.init(precision="f64")
    from taichi_tube.reference.ground_truth import rho_b_sphere

    h = args.h_over_r                      # R = 1
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(8, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    d = np.linspace(0.0, 1.0, 21) * h
    points = (dirs[None, :, :] * (1.0 + d)[:, None, None]).reshape(-1, 3)
    exact = np.repeat(rho_b_sphere(d, 1.0, h), len(dirs))
    rows = []
    print(f"h/R = {h}, grid spacing {args.spacing} h, max abs error of rho_B over d/h in [0, 1] "
          f"(rho0 = 1) against the analytic sphere")
    print(f"{'mesh':<22}{'faces':>8}" + "".join(f"{m:>17}" for m in METHODS) + f"{'mean|dH|R':>11}{'mean|dK|R2':>11}")
    cases = meshes(args.quick)
    results = evaluate_meshes([mesh for _, _, mesh in cases], h, args.spacing, points)
    for (name, figure, (vertices, faces)), (values, H, K) in zip(cases, results):
        row = dict(mesh=name, figure=figure, faces=len(faces), h_over_R=h, spacing_over_h=args.spacing,
                   mean_abs_dH_R=float(np.mean(np.abs(H - 1.0))), mean_abs_dK_R2=float(np.mean(np.abs(K - 1.0))))
        for m in METHODS:
            err = np.abs(values[m] - exact)
            row[f"{m} max"] = float(err.max())
            row[f"{m} mean"] = float(err.mean())
        rows.append(row)
        print(f"{name:<22}{len(faces):>8}" + "".join(f"{row[f'{m} max']:17.2e}" for m in METHODS)
              + f"{row['mean_abs_dH_R']:11.2e}{row['mean_abs_dK_R2']:11.2e}")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "mesh_accuracy.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(out, rows)
    print(f"wrote {out}/mesh_accuracy.csv and mesh_accuracy.png")
    return 0


def plot(out, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, family in zip(axes, ("icosphere", "uv sphere")):
        chosen = sorted((r for r in rows if r["figure"] == "fig10" and r["mesh"].startswith(family)),
                        key=lambda r: r["faces"])
        for m in METHODS:
            ax.loglog([r["faces"] for r in chosen], [r[f"{m} max"] for r in chosen], marker="o", label=m)
        for r in rows:
            if r["figure"] == "fig14":
                ax.scatter([r["faces"]], [r["tube (a) smooth max"]], marker="x", color="k")
        ax.set_title(f"{family} meshes of the unit sphere (x: irregular, Fig. 14)")
        ax.set_xlabel("faces")
        ax.set_ylabel("max |rho_B error|")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "mesh_accuracy.png", dpi=120)


if __name__ == "__main__":
    sys.exit(main())
