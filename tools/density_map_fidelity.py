"""Our density map (boundary.method density_maps) against SPlisHSPlasH 2.19.0's (boundary method 1,
Koschier & Bender 2017) on the same mesh, grid spacing and particle positions.

    python tools/density_map_fidelity.py --mesh icosphere:5 --h-over-r 0.2 --cell 0.5
    python tools/density_map_fidelity.py --mesh icosphere:5 --variants experiments cubic_lagrange \
        --cache outputs/fidelity_icosphere5.npz
    python tools/density_map_fidelity.py --mesh icosphere:5 --variants matched --cache outputs/fidelity_icosphere5.npz
    python tools/density_map_fidelity.py --mesh torus --variants default cubic_lagrange matched

The mesh (icosphere:N, the wheel's sphere / torus, or a file) is merged into one closed surface
(taichi_tube.io.meshes repair: the wheel's OBJs repeat their seam vertices) and written once; both
simulators read that file. SPlisHSPlasH's rho_B / rho0 comes from tools/splishsplash_maps.py
(`boundary_density_at`: fluid particles on the points, its map over the mesh box + 8 h per side in
`resolution` cells of <= cell * h). Ours is a DensityMapsBoundary on a SolidSet holding the same
mesh, wall_offset 0 (SPlisHSPlasH's wall), n = 50, map spacing cell * h, read at the very same
points (particles placed there, method.update(), particles.rho_b).

Points: along random directions at d = d/h * h from the true unit sphere (sphere meshes), else at
d along the normals of random surface points; binned by their distance to the (flat) mesh, which
is what both maps are built from (libigl's exact signed distance). Each bin reports max and mean
|ours - SPlisHSPlasH| and, for a sphere mesh, each side's |value - exact| against the exact
unit-sphere integral at the true distance (taichi_tube.reference.ground_truth.rho_b_sphere).

--variants experiments adds variants of ours that each change one cause of difference (VARIANTS):
SPlisHSPlasH's reading rule, its quadrature rule (order 50: 26 points per axis), the distance field,
the interpolation spacing; --variants cubic_lagrange: boundary.map_interpolation cubic_lagrange on
SPlisHSPlasH's own map box and cells (its node layout), then with its quadrature and reading rules;
--variants matched: both with the distance from a grid of h/8 (ours is trilinear: at 0.5 h it biases
the distance by about dx^2 / 12 Laplacian(Phi) = dx^2 / (6 R) outward, SPlisHSPlasH's cubic SDF far less).
"""
import argparse
import pathlib
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import splishsplash_maps as spm  # noqa: E402

from taichi_tube import runtime  # noqa: E402

D_OVER_H = 0.02 + 0.05 * np.arange(24)          # 0.02 .. 1.17: off the reading rule's edges 0.025 and 1
BIN_EDGES = np.array([-np.inf, 0.025, 0.1, 0.25, 0.5, 0.75, 1.0, np.inf])   # in h; 0.025 h = 0.1 r
# SPlisHSPlasH's "GaussQuadrature::integrate(integrand, domain, 50)": 50 is the rule's polynomial
# order, 26 Gauss-Legendre points per axis (its table gaussian_n_1[50])
SPLISHSPLASH_GAUSS_POINTS = 26

# name: (what it changes, keyword overrides of _ours)
VARIANTS = {
    "ours": ("n = 50, map spacing cell h, mesh SDF grid 0.5 h (trilinear)", {}),
    "ours, read as SPlisHSPlasH": ("0 where the mesh SDF is outside (0.1 r, h) or the value <= 1e-6",
                                   {"reading_rule": True}),
    "ours, n = 26": ("SPlisHSPlasH's rule: 26 Gauss points per axis (order 50)",
                     {"nodes": SPLISHSPLASH_GAUSS_POINTS}),
    "ours, SDF grid h/8": ("the mesh's distance sampled from a grid of h/8, not 0.5 h", {"sdf_spacing": 0.125}),
    "ours, map cell h/4": ("map spacing 0.25 h: interpolation error / 16", {"cell": 0.25}),
    "ours, exact sphere": ("the analytic unit sphere instead of the mesh (sphere meshes only)",
                           {"exact_sphere": True}),
    "cubic_lagrange, its layout": ("map_interpolation cubic_lagrange on SPlisHSPlasH's map box and cells",
                                   {"interpolation": "cubic_lagrange", "its_layout": True}),
    "cubic_lagrange, its layout, n = 26": ("and its quadrature rule", {"interpolation": "cubic_lagrange",
                                           "its_layout": True, "nodes": SPLISHSPLASH_GAUSS_POINTS}),
    "cubic_lagrange, its layout, n = 26, read as": ("and its reading rule", {
        "interpolation": "cubic_lagrange", "its_layout": True, "nodes": SPLISHSPLASH_GAUSS_POINTS,
        "reading_rule": True}),
    "ours, SDF grid h/8, read as": ("the distance from a grid of h/8 and its reading rule",
                                    {"sdf_spacing": 0.125, "reading_rule": True}),
    "cubic_lagrange, its layout, SDF h/8, n = 26": ("all but its SDF's interpolation matched", {
        "interpolation": "cubic_lagrange", "its_layout": True, "nodes": SPLISHSPLASH_GAUSS_POINTS,
        "sdf_spacing": 0.125}),
    "cubic_lagrange, its layout, SDF h/8, n = 26, read as": ("and its reading rule", {
        "interpolation": "cubic_lagrange", "its_layout": True, "nodes": SPLISHSPLASH_GAUSS_POINTS,
        "sdf_spacing": 0.125, "reading_rule": True}),
}
GROUPS = {"default": ("ours", "ours, read as SPlisHSPlasH"),
          "experiments": ("ours", "ours, read as SPlisHSPlasH", "ours, n = 26", "ours, SDF grid h/8",
                          "ours, map cell h/4", "ours, exact sphere"),
          "cubic_lagrange": ("cubic_lagrange, its layout", "cubic_lagrange, its layout, n = 26",
                             "cubic_lagrange, its layout, n = 26, read as"),
          "matched": ("ours, SDF grid h/8", "ours, SDF grid h/8, read as", "cubic_lagrange, its layout, SDF h/8, n = 26",
                      "cubic_lagrange, its layout, SDF h/8, n = 26, read as")}


def prepared_mesh(spec, folder):
    """(path of the merged mesh written as OBJ, vertices, faces, is a unit sphere)."""
    import trimesh

    from taichi_tube.io.meshes import load_mesh
    wheel = {"sphere": "sphere.obj", "torus": "torus.obj"}
    source = spm.sps.data_dir() / "models" / wheel[spec] if spec in wheel else spm.resolve_mesh(spec, folder)
    vertices, faces = load_mesh(source, repair=True)
    path = pathlib.Path(folder) / f"{pathlib.Path(source).stem}_merged.obj"
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    sphere = spec == "sphere" or spec.startswith("icosphere:")
    return path, vertices, faces, sphere


def mesh_distance(vertices, faces, points):
    """Signed distance of points to the flat mesh, > 0 outside (libigl, exact)."""
    try:
        import igl
    except ImportError as error:
        raise SystemExit("libigl is needed for the exact mesh distance: pip install -e '.[test]'") from error
    s, _, _, _ = igl.signed_distance(np.asarray(points, float), np.asarray(vertices, float),
                                     np.asarray(faces, np.int64))
    return s


def probe_points(vertices, faces, sphere, h, n_dirs, seed):
    """(points (n_dirs * len(D_OVER_H), 3), their distance to the true unit sphere or NaN)."""
    if sphere:
        points, _ = spm.sphere_points(D_OVER_H, n_dirs, h, 1.0, seed)
        return points, np.tile(D_OVER_H * h, n_dirs)
    import trimesh
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    base, face = trimesh.sample.sample_surface(mesh, n_dirs, seed=seed)
    normal = mesh.face_normals[face]
    points = base[:, None, :] + (D_OVER_H * h)[None, :, None] * normal[:, None, :]
    return points.reshape(-1, 3), np.full(points.shape[0] * points.shape[1], np.nan)


def _ours(mesh_path, points, h, *, cell, nodes=50, sdf_spacing=0.5, exact_sphere=False, interpolation="hermite",
          its_layout=False, its_map=None):
    """Our density_maps rho_B at points: a fresh SolidSet + DensityMapsBoundary (wall_offset 0);
    its_layout: the map over SPlisHSPlasH's domain ``its_map`` = (lo, hi, cell [m]) in its cells."""
    from taichi_tube import config
    from taichi_tube.boundary.density_maps import DensityMapsBoundary
    from taichi_tube.solids.solid_set import SolidSet
    from taichi_tube.sph.particles import FluidParticles

    r = h / 4
    solid = ({"name": "body", "shape": "sphere", "center": [0.0, 0.0, 0.0], "radius": 1.0} if exact_sphere else
             {"name": "body", "shape": "mesh", "file": str(mesh_path), "cache": False,
              "grid": {"spacing": sdf_spacing * h}})
    scene = config.Scene.model_validate({"name": "fidelity", "simulation": {"particle_radius": r, "end_time": 1.0},
                                         "fluid": {"particles": [{"position": [9.0, 9.0, 9.0]}]},   # unused
                                         "solids": [solid]})
    particles = FluidParticles(len(points), r)
    spacing, boxes = cell * h, None
    if its_layout:
        lo, hi, spacing = its_map
        boxes = [(lo, hi)]
    boundary = DensityMapsBoundary(particles, SolidSet(scene.solids, h), h, quadrature_nodes=nodes,
                                   wall_offset=0.0, spacing=spacing, interpolation=interpolation, boxes=boxes)
    particles.from_numpy(points)
    boundary.update()
    return particles.to_numpy(["rho_b"])["rho_b"][:len(points)].astype(np.float64)


def read_as_splishsplash(value, mesh_d, h):
    """Koschier 2017's reading rule (TimeStep.cpp): the map's value where the SDF is in (0.1 r, h) and
    the value > 1e-6, else 0 (r = h / 4; the exact mesh distance stands for its interpolated SDF)."""
    return np.where((mesh_d > 0.1 * h / 4) & (mesh_d < h) & (value > 1e-6), value, 0.0)


def _splishsplash(mesh_path, h, resolution, points, threads, cache):
    """SPlisHSPlasH's rho_B at points, read from / written to the npz ``cache`` (None: no cache) when
    its mesh, h, resolution and points are these."""
    key = {"mesh": np.frombuffer(pathlib.Path(mesh_path).read_bytes(), np.uint8), "h": np.float64(h),
           "resolution": np.asarray(resolution), "points": points}
    if cache is not None and pathlib.Path(cache).is_file():
        stored = np.load(cache)
        if all(stored[k].shape == v.shape and np.array_equal(stored[k], v) for k, v in key.items()):
            print(f"  SPlisHSPlasH's values from {cache}", flush=True)
            return stored["rho_b"]
    values = spm.boundary_density_at(mesh_path, h / 4, resolution, 1, 0, points, threads=threads)
    if cache is not None:
        np.savez(cache, rho_b=values, **key)
    return values


def fidelity(spec="icosphere:5", h_over_R=0.2, cell=0.5, n_dirs=8, seed=0, variants=("ours",), threads=2,
             cache=None):
    """All values at the probe points: {"h", "resolution", "d_true", "mesh_d", "splishsplash", "exact"
    (or None), "ours": {variant: values}}."""
    h = float(h_over_R)                           # R = 1: the unit sphere / the mesh's scale
    with tempfile.TemporaryDirectory(prefix="density_map_fidelity_") as tmp:
        mesh_path, vertices, faces, sphere = prepared_mesh(spec, tmp)
        points, d_true = probe_points(vertices, faces, sphere, h, n_dirs, seed)
        mesh_d = mesh_distance(vertices, faces, points)
        lo, hi = spm.map_domain(mesh_path, h)
        # cells <= cell h, up to 1e-4 of a cell (so round-off in the mesh's box keeps the cells cubic)
        resolution = [max(1, int(np.ceil(e / (cell * h) - 1e-4))) for e in hi - lo]
        theirs = _splishsplash(mesh_path, h, resolution, points, threads, cache)
        cells = (hi - lo) / np.asarray(resolution)
        if np.ptp(cells) > 1e-4 * cells.mean():
            raise ValueError(f"SPlisHSPlasH's cells {cells} are not cubes; its layout needs one spacing")
        ours, built = {}, {}
        for name in variants:
            overrides = dict(VARIANTS[name][1])
            if overrides.get("exact_sphere") and not sphere:
                continue
            rule = overrides.pop("reading_rule", False)
            overrides.setdefault("cell", cell)
            key = tuple(sorted(overrides.items()))           # a map built once serves both readings
            if key not in built:
                built[key] = _ours(mesh_path, points, h, its_map=(lo, hi, float(cells.mean())), **overrides)
            ours[name] = read_as_splishsplash(built[key], mesh_d, h) if rule else built[key]
            print(f"  {name}: done", flush=True)
    from taichi_tube.reference.ground_truth import rho_b_sphere
    return {"spec": spec, "h": h, "cell": cell, "resolution": list(resolution),
            "cell_m": ((hi - lo) / np.asarray(resolution)).tolist(), "n_faces": len(faces),
            "d_true": d_true, "mesh_d": mesh_d, "splishsplash": theirs,
            "exact": rho_b_sphere(d_true, 1.0, h) if sphere else None, "ours": ours}


def _bins(d_over_h):
    return np.digitize(d_over_h, BIN_EDGES[1:-1])


def _bin_labels():
    labels = []
    for a, b in zip(BIN_EDGES[:-1], BIN_EDGES[1:]):
        labels.append(f"<{b:g}" if not np.isfinite(a) else f">={a:g}" if not np.isfinite(b) else f"{a:g}-{b:g}")
    return labels


def _row(label, error, bins, width=14):
    cells = [f"{np.abs(error[bins == k]).max():.4f}/{np.abs(error[bins == k]).mean():.4f}"
             if np.any(bins == k) else "-" for k in range(len(BIN_EDGES) - 1)]
    total = f"{np.abs(error).max():.4f}/{np.abs(error).mean():.4f}"
    return f"{label:<30}" + "".join(f"{c:>{width}}" for c in cells) + f"{total:>{width}}"


def report(table):
    h = table["h"]
    bins = _bins(table["mesh_d"] / h)
    head = f"{'max/mean |difference|':<30}" + "".join(f"{b:>14}" for b in _bin_labels()) + f"{'all':>14}"
    counts = f"{'points per bin (mesh SDF / h)':<30}" + "".join(
        f"{int(np.sum(bins == k)):>14}" for k in range(len(BIN_EDGES) - 1)) + f"{len(bins):>14}"
    lines = [f"{table['spec']} ({table['n_faces']} faces), h = {h:g}, r = {h / 4:g}; SPlisHSPlasH map "
             f"{'x'.join(map(str, table['resolution']))} cells of {max(table['cell_m']) / h:.3f} h; ours: map "
             f"spacing {table['cell']:g} h unless named",
             "vs SPlisHSPlasH (method 1):", head, counts]
    theirs = table["splishsplash"]
    for name, values in table["ours"].items():
        lines.append(_row(name, values - theirs, bins))
    if table["exact"] is not None:
        lines += ["vs the exact unit-sphere integral at the true distance:", head,
                  _row("SPlisHSPlasH", theirs - table["exact"], bins)]
        for name, values in table["ours"].items():
            lines.append(_row(name, values - table["exact"], bins))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default="icosphere:5", help="icosphere:N, sphere, torus (the wheel's), or a file")
    ap.add_argument("--h-over-r", type=float, default=0.2, help="support radius h in mesh units (R = 1)")
    ap.add_argument("--cell", type=float, default=0.5, help="map cell size in h (both maps)")
    ap.add_argument("--directions", type=int, default=8, help="directions (surface points) x 24 d/h values")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", nargs="+", default=["default"], choices=sorted(GROUPS),
                    help="default: ours as is and read as SPlisHSPlasH reads; experiments: the variants that "
                         "isolate each cause; cubic_lagrange: map_interpolation cubic_lagrange on its layout")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cache", type=pathlib.Path, default=None,
                    help="npz keeping SPlisHSPlasH's values between runs on the same mesh, h, grid and points")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="also write every value here (npz)")
    args = ap.parse_args(argv)
    if not spm.sps.available():
        sys.exit("pysplishsplash is not installed: pip install pysplishsplash==2.19.0")
    runtime.init(arch="cpu", precision="f64")
    variants = tuple(dict.fromkeys(v for group in args.variants for v in GROUPS[group]))
    table = fidelity(args.mesh, args.h_over_r, args.cell, args.directions, args.seed, variants, args.threads,
                     args.cache)
    print(report(table))
    if args.out is not None:
        np.savez(args.out, **{k: v for k, v in table.items() if k not in ("ours", "exact") and v is not None},
                 **({"exact": table["exact"]} if table["exact"] is not None else {}),
                 **{f"ours: {name}": v for name, v in table["ours"].items()})


if __name__ == "__main__":
    main()
