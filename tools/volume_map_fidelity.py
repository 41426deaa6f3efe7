"""Our volume map (boundary/volume_maps.py) against SPlisHSPlasH 2.19.0's (boundary method 2, Bender 2019)
on the same mesh, map cell and particle positions (issue 10, item 2).

    python tools/volume_map_fidelity.py --subdivisions 4 --h-over-r 0.2 --cell 1.0

A unit icosphere (R = 1, fluid outside), h = h_over_R, r = h / 4; SPlisHSPlasH's settings: 30^3 Gauss
points (its "30" is the rule's degree), scale 1 (2.19.0; its source says 0.8), mapThickness 0 (our wall_offset 0), its map of `cell` h cells over the mesh box + 8 h
(tools/splishsplash_maps.py resolution_for_cell), our map spacing = its cell size (each a cubic per cell;
our mesh SDF grid, trilinear, at --sdf-cell h; its SDF is a cubic-element field on the map's grid). Points at d in [d_min, 1] h from the true sphere along random
directions. Per point, both boundary particles: V_B (ours: contact_rho / W(|x - contact_point|), since
our contact sits at x_b) and x_b, and rho_B = V_B W(x - x_b); printed: max and mean differences, and
both against the exact V_B of the true sphere (tests/test_volume_maps.py's 1D shell integral), per d/h.
"""
import argparse
import math
import pathlib
import sys
import tempfile

import numpy as np

TOOLS = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(TOOLS))
sys.path.insert(0, str(TOOLS.parent))
import splishsplash_maps as spm  # noqa: E402

# SPlisHSPlasH's volume map: GaussQuadrature::integrate(f, box, 30), 30 being the degree p, which takes
# gaussian_n_1[30] = 16 Gauss-Legendre points per axis (Utilities/GaussQuadrature.cpp); V_B x 0.8 in its source,
# x 1 in the 2.19.0 wheel (this tool: --scale 0.8 misses its V_B by 20 %)
NODES, SCALE = 16, 1.0


def our_volume_map(mesh_path, h, spacing, sdf_spacing, points, scale=SCALE, nodes=NODES):
    """(V_B (N,), x_b (N, 3), build s) of boundary/volume_maps.py for the mesh solid at these points (f64):
    map spacing ``spacing``, the mesh's SDF grid ``sdf_spacing`` [m]."""
    from taichi_tube import config, runtime
    runtime.init(arch="cpu", precision="f64")
    from taichi_tube.boundary.volume_maps import VolumeMapsBoundary
    from taichi_tube.solids.solid_set import SolidSet
    from taichi_tube.sph.kernel import cubic_w_np
    from taichi_tube.sph.particles import FluidParticles
    r = h / 4.0
    scene = config.Scene.model_validate({
        "name": "fidelity", "simulation": {"particle_radius": r, "end_time": 1.0},
        "fluid": {"particles": [{"position": [9.0, 9.0, 9.0]}]},
        "solids": [{"name": "mesh", "shape": "mesh", "file": str(mesh_path), "grid": {"spacing": sdf_spacing}}]})
    particles = FluidParticles(len(points), r)
    solids = SolidSet(scene.solids, h)
    boundary = VolumeMapsBoundary(particles, solids, h, quadrature_nodes=nodes, scale=scale, wall_offset=0.0,
                                  spacing=spacing)
    particles.from_numpy(points)
    boundary.update()
    count = boundary.contact_count.to_numpy()[:len(points)]
    x_b = boundary.contact_point.to_numpy()[:len(points), 0]
    rho = boundary.contact_rho.to_numpy()[:len(points), 0]
    has = count > 0
    volume = np.zeros(len(points))
    volume[has] = rho[has] / cubic_w_np(np.linalg.norm(points[has] - x_b[has], axis=1), h)
    x_b[~has] = 0.0
    return volume, x_b, sum(boundary.build_seconds)


def exact_sphere_volume(d, h, radius=1.0, scale=SCALE):
    """V_B of the true sphere at distance d: scale * int g(rho - R) A(rho) d rho over shells about the centre."""
    from scipy import integrate
    from taichi_tube.sph.kernel import cubic_w_np

    def fill(phi):
        return 1.0 if phi <= 0.0 else float(cubic_w_np(min(phi, h), h) / cubic_w_np(0.0, h))

    def one(d):
        D = radius + d

        def area(rho):
            c = min(max((D * D + rho * rho - h * h) / (2.0 * D * rho), -1.0), 1.0)
            return 2.0 * math.pi * rho * rho * (1.0 - c)
        lo, hi = max(D - h, 0.0), D + h
        cuts = sorted({p for p in (radius, radius + h) if lo < p < hi})
        return scale * integrate.quad(lambda rho: fill(rho - radius) * area(rho), lo, hi, points=cuts or None,
                                      limit=200)[0]
    return np.array([one(v) for v in np.ravel(d)])


def compare(subdivisions, h_over_R, cell, sdf_cell, d_over_h, n_dirs, seed, threads, scale=SCALE, nodes=NODES):
    from taichi_tube.sph.kernel import cubic_w_np
    h = float(h_over_R)
    r = h / 4.0
    pts, _ = spm.sphere_points(d_over_h, n_dirs, h, 1.0, seed)
    with tempfile.TemporaryDirectory(prefix="volume_fidelity_") as tmp:
        mesh = spm.icosphere_obj(subdivisions, tmp)
        resolution = spm.resolution_for_cell(mesh, h, cell)
        theirs_v, theirs_x, their_ms, grid = spm.boundary_volume_at(mesh, r, resolution, pts, threads=threads)
        span = np.array(grid["domain_max"]) - grid["domain_min"]
        their_cell = span / np.array(grid["resolution"])
        mesh_d = spm.convex_mesh_distance(mesh, pts)        # exact where the closest point is inside a face
        ours_v, ours_x, our_s = our_volume_map(mesh, h, float(their_cell.max()), sdf_cell * h, pts, scale, nodes)
    def rho(v, x_b):
        out = np.zeros(len(v))
        on = v > 0
        out[on] = v[on] * cubic_w_np(np.linalg.norm(pts[on] - x_b[on], axis=1), h)
        return out
    return {"h": h, "r": r, "sdf_cell": sdf_cell, "scale": scale, "nodes": nodes, "resolution": grid["resolution"], "cell": their_cell, "d_over_h": d_over_h,
            "n_dirs": n_dirs, "points": pts, "theirs": (theirs_v, theirs_x, rho(theirs_v, theirs_x)),
            "ours": (ours_v, ours_x, rho(ours_v, ours_x)), "their_map_ms": their_ms, "our_build_s": our_s, "mesh_d": mesh_d,
            "exact": exact_sphere_volume(d_over_h * h, h, scale=scale)}


def report(t):
    from taichi_tube.sph.kernel import cubic_w_np
    h, d = t["h"], t["d_over_h"]
    v0 = 4.0 / 3.0 * math.pi * h ** 3                   # the kernel ball's volume
    (tv, tx, trho), (ov, ox, orho) = t["theirs"], t["ours"]
    both = (tv > 0) & (ov > 0)
    dv = np.abs(ov - tv)[both] / v0
    dx = np.linalg.norm(ox - tx, axis=1)[both] / t["r"]
    drho = np.abs(orho - trho)
    # what rho_B's difference comes from: V_B alone (at their x_b) or x_b alone (with their V_B)
    w = lambda x_b: cubic_w_np(np.linalg.norm(t["points"] - x_b, axis=1), h)
    from_volume = np.abs((ov - tv) * w(tx))[both]
    from_point = np.abs(tv * (w(ox) - w(tx)))[both]
    # each one's Phi (|x - x_b| - r/2 where that exceeds 2r) against the mesh's exact distance
    mesh_d = t["mesh_d"]
    def phi_error(x_b):
        d_b = np.linalg.norm(t["points"] - x_b, axis=1)
        on = both & (d_b > 2.0 * t["r"] * (1.0 + 1e-4))      # off the 2r floor (SPlisHSPlasH: float32)
        return np.abs(d_b[on] - 0.5 * t["r"] - mesh_d[on]) / t["r"]
    lines = [f"unit icosphere, h = {h:g} (h/R), r = {t['r']:g}; SPlisHSPlasH map {'x'.join(map(str, t['resolution']))} "
             f"cells of {t['cell'].max() / h:.3f} h (built in {t['their_map_ms']:.0f} ms); ours: spacing = that "
             f"cell, {t['nodes']}^3 points, volume_scale {t['scale']:g}, mesh SDF grid {t['sdf_cell']:g} h (trilinear), built in {t['our_build_s']:.1f} s; {t['n_dirs']} directions x {len(d)} d/h in [{d.min():g}, {d.max():g}]",
             f"boundary particle present: SPlisHSPlasH {int((tv > 0).sum())}, ours {int((ov > 0).sum())}, both "
             f"{int(both.sum())} of {len(tv)}",
             f"|V_B ours - theirs| / V0 (both present; V0 = 4/3 pi h^3 = {v0:.4g} m^3): max {dv.max():.4g}, mean {dv.mean():.4g}",
             f"|x_b ours - theirs| / r (both present): max {dx.max() if len(dx) else 0:.4g}, mean {dx.mean() if len(dx) else 0:.4g}",
             f"|rho_B ours - theirs| (rho_B = V_B W(x - x_b), dimensionless): max {drho.max():.4g}, mean {drho.mean():.4g}",
             f"  of which from V_B alone (their x_b): max {from_volume.max():.4g}, mean {from_volume.mean():.4g}; "
             f"from x_b alone (their V_B): max {from_point.max():.4g}, mean {from_point.mean():.4g}",
             f"|Phi - the mesh's exact distance| / r where x_b = x - (Phi + r/2) n: SPlisHSPlasH max "
             f"{phi_error(tx).max():.4g}, mean {phi_error(tx).mean():.4g}; ours max {phi_error(ox).max():.4g}, "
             f"mean {phi_error(ox).mean():.4g}",
             "per d/h, mean over directions: V_B / V0 (exact true sphere, SPlisHSPlasH, ours), rho_B (theirs, ours), "
             "max |d rho_B|",
             f"{'d/h':>6}{'exact':>9}{'theirs':>9}{'ours':>9}{'rhoB th':>10}{'rhoB us':>10}{'max drho':>10}"]
    n = len(d)
    for j in range(n):
        k = slice(j, None, n)
        lines.append(f"{d[j]:>6.3f}{t['exact'][j] / v0:>9.4f}{tv[k].mean() / v0:>9.4f}{ov[k].mean() / v0:>9.4f}"
                     f"{trho[k].mean():>10.4f}{orho[k].mean():>10.4f}{drho[k].max():>10.4f}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--subdivisions", type=int, default=4)
    ap.add_argument("--h-over-r", type=float, default=0.2, help="h / R (R = 1)")
    ap.add_argument("--cell", type=float, default=1.0, help="SPlisHSPlasH's map cell in support radii h")
    ap.add_argument("--scale", type=float, default=SCALE, help="our volume_scale")
    ap.add_argument("--nodes", type=int, default=NODES, help="our quadrature_nodes (points per axis)")
    ap.add_argument("--sdf-cell", type=float, default=0.25, help="our mesh SDF grid's spacing in h")
    ap.add_argument("--d-min", type=float, default=0.05, help="smallest d/h (> 0: SPlisHSPlasH's 0 < Phi < h)")
    ap.add_argument("--n-d", type=int, default=20)
    ap.add_argument("--directions", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    if not spm.sps.available():
        sys.exit("pysplishsplash is not installed: pip install pysplishsplash==2.19.0")
    table = compare(args.subdivisions, args.h_over_r, args.cell, args.sdf_cell, np.linspace(args.d_min, 1.0, args.n_d),
                    args.directions, args.seed, args.threads, args.scale, args.nodes)
    print(report(table))


if __name__ == "__main__":
    main()
