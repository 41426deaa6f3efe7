"""Junction correction against Monte Carlo of Eq. 8: rho_B of two half-spaces meeting at several angles and
of a three-wall corner, as the plain sum of the solids' values (before), the old box-only model (edges
at 90 degrees only, no corner term) and the junction correction (after), each minus Eq. 8 of the union
with its exact SDF (boundary/junction_correction.py; h = 1, rho0 = 1).

    python tools/junctions.py [--samples 2000000] [--angles 30 60 90 120 150]
    python tools/junctions.py --write            # recompute the shipped tables (about 3 minutes)

Monte Carlo uses the planes' own integrands as control variates (their P_i are exact), so its standard
error (column s.e.) is that of the union-minus-planes integrand alone.
"""
import argparse
import math
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube.boundary import junction_correction as jc  # noqa: E402
from taichi_tube.reference import ground_truth as gt  # noqa: E402
from taichi_tube.sph.kernel import cubic_w_np  # noqa: E402

PAIR_POINTS = [(0.41, 0.41), (0.25, 0.25), (0.41, 0.7), (0.15, 0.5), (-0.1, 0.3)]
CORNER_POINTS = [(0.41, 0.41, 0.41), (0.25, 0.25, 0.25), (0.41, 0.41, 0.8), (0.2, 0.3, 0.5), (0.1, 0.15, 0.2)]


def union_minus_planes(phi_union, planes, p, samples, rng, factor, chunk=500_000):
    """Monte Carlo of int [gamma(Phi_union) - sum gamma(u_i)] W over the unit ball at p: (mean, stderr)."""
    total = total_sq = 0.0
    for start in range(0, samples, chunk):
        m = min(chunk, samples - start)
        direction = rng.standard_normal((m, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        radius = rng.random(m) ** (1.0 / 3.0)
        x = p + direction * radius[:, None]
        g = lambda s: gt.gamma(s, 1.0, factor)
        f = (g(phi_union(x)) - sum(g(u(x)) for u in planes)) * cubic_w_np(radius, 1.0)
        total, total_sq = total + f.sum(), total_sq + (f * f).sum()
    mean = total / samples
    var = max(total_sq / samples - mean * mean, 0.0)
    volume = 4.0 / 3.0 * math.pi
    return volume * mean, volume * math.sqrt(var / samples)


def plane(a, factor):
    return float(gt.rho_b_plane(np.atleast_1d(float(a)), 1.0, factor)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2_000_000)
    ap.add_argument("--angles", type=float, nargs="+", default=[30.0, 60.0, 90.0, 120.0, 150.0])
    ap.add_argument("--factor", type=float, default=5.0)
    ap.add_argument("--write", action="store_true", help="recompute and store the tables, then exit")
    args = ap.parse_args(argv)
    if args.write:
        start = time.time()
        jc.write_tables(args.factor, progress=lambda j, n: print(f"  pair table: angle {j}/{n}", flush=True))
        print(f"wrote {jc.TABLE_FILE} in {time.time() - start:.0f} s")
        return 0
    k, rng = args.factor, np.random.default_rng(0)
    print(f"rho_B - Eq. 8 (h = 1, factor {k:g}, {args.samples} Monte Carlo samples per point)")
    print(f"{'junction':>14}{'distances':>20}{'Eq. 8':>9}{'s.e.':>8}{'plain sum':>11}{'box-only':>10}{'corrected':>11}")
    worst = {"plain sum": 0.0, "box-only": 0.0, "corrected": 0.0}
    for deg in args.angles:
        alpha = math.radians(deg)
        n1, _, n2, _ = jc.wedge_frame(alpha)
        planes = [lambda x, n=n: x[:, :2] @ n for n in (n1, n2)]
        for a, b in PAIR_POINTS:
            p = np.array([*jc.wedge_point(a, b, alpha), 0.0])
            mean, err = union_minus_planes(lambda x: jc.wedge_phi(x, alpha), planes, p, args.samples, rng, k)
            summed = plane(a, k) + plane(b, k)
            truth = summed + mean
            corrected = summed - float(jc.pair_correction_np(a, b, alpha, 1.0, k)[0])
            box_only = corrected if abs(deg - 90.0) < 1e-9 else summed       # the old table: 90 degrees only
            row = {"plain sum": summed - truth, "box-only": box_only - truth, "corrected": corrected - truth}
            worst = {key: max(worst[key], abs(v)) for key, v in row.items()}
            print(f"{deg:>9.0f} deg{f'({a:g}, {b:g})':>20}{truth:9.4f}{err:8.5f}"
                  + "".join(f"{row[key]:+{w}.4f}" for key, w in zip(row, (11, 10, 11))))
    planes = [lambda x, i=i: x[:, i] for i in range(3)]
    for p in CORNER_POINTS:
        mean, err = union_minus_planes(lambda x: jc._union_phi(x[:, 0], x[:, 1], x[:, 2]), planes, np.array(p),
                                       args.samples, rng, k)
        summed = sum(plane(a, k) for a in p)
        truth = summed + mean
        edges = sum(float(jc.pair_correction_np(x, y, math.pi / 2, 1.0, k)[0])
                    for x, y in ((p[0], p[1]), (p[0], p[2]), (p[1], p[2])))
        d = float(jc.corner_correction_np(*p, 1.0, k)[0])
        row = {"plain sum": summed - truth, "box-only": summed - edges - truth, "corrected": summed - edges + d - truth}
        worst = {key: max(worst[key], abs(v)) for key, v in row.items()}
        print(f"{'3-wall corner':>14}{f'({p[0]:g}, {p[1]:g}, {p[2]:g})':>20}{truth:9.4f}{err:8.5f}"
              + "".join(f"{row[key]:+{w}.4f}" for key, w in zip(row, (11, 10, 11))))
    print("max |rho_B - Eq. 8|: " + ", ".join(f"{key} {v:.4f}" for key, v in worst.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
