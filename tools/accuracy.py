"""Boundary-density accuracy and cost on analytic shapes: the paper's Fig. 3 / Fig. 9 experiment.

    python tools/accuracy.py [--out outputs/accuracy] [--quick]

For every shape (plane; sphere, cylinder as obstacle and container; torus outer and inner side
and container) and h/R in {0.05, 0.1, 0.2, 0.4}, particles are placed at d/h in [-0.5, 1] along the
normal. Each method is evaluated in Taichi from the exact analytic solid (query -> d, n, H, K for the
closed forms; the analytic SDF at every node for the quadrature) and compared with ground truth
(accurate integration of Eq. 8, taichi_tube.reference.ground_truth), rho0 = 1, in f64.
Then the time per evaluation of every method is measured on this machine in the same run, in f64
and, after re-initialising Taichi, in f32 (the simulation default).
Writes accuracy.csv, timing.csv, error_vs_h.png and error_vs_time.png to --out.
"""
import argparse
import csv
import pathlib
import platform
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import runtime  # noqa: E402

METHODS_CLOSED = [("planar", 0), ("paper", "paper"), ("tube order 1", 1), ("tube order 2", 2)]
TORUS_MAJOR_OVER_MINOR = 3.0


def make_cases(h, ratios):
    """(label, shape, foot point, normal, exact function of d, h/R) for every configuration."""
    from taichi_tube.geometry import shapes
    from taichi_tube.reference import ground_truth as gt

    cases = [("plane", shapes.Plane([0, 0, 0], [0, 1, 0]), np.zeros(3), np.array([0, 1.0, 0]),
              lambda d: gt.rho_b_plane(d, h), 0.0)]
    for ratio in ratios:
        R = h / ratio
        for container in (False, True):
            side = "container" if container else "obstacle"
            sign = -1.0 if container else 1.0
            x_axis = np.array([1.0, 0, 0])
            cases.append((f"sphere {side}", shapes.Sphere([0, 0, 0], R, container=container), R * x_axis,
                          sign * x_axis, lambda d, R=R, c=container: gt.rho_b_sphere(d, R, h, container=c), ratio))
            cases.append((f"cylinder {side}", shapes.Cylinder([0, 0, 0], [0, 0, 1], R, container=container),
                          R * x_axis, sign * x_axis,
                          lambda d, R=R, c=container: gt.rho_b_cylinder(d, R, h, container=c), ratio))
        major = TORUS_MAJOR_OVER_MINOR * R
        torus_cases = [("torus outer", "outer", False, major + R, 1.0),
                       ("torus inner", "inner", False, major - R, -1.0),
                       ("torus container", "outer", True, major + R, -1.0)]
        for label, side, container, foot_x, normal_x in torus_cases:
            cases.append((label, shapes.Torus([0, 0, 0], [0, 0, 1], major, R, container=container),
                          np.array([foot_x, 0, 0]), np.array([normal_x, 0, 0]),
                          lambda d, R=R, s=side, c=container, M=major:
                              gt.rho_b_torus(d, M, R, h, side=s, container=c)[0], ratio))
    return cases


def build_evaluators(node_counts, capacity, factor=5.0):
    """Taichi kernels: closed form of every order, and quadrature of every n, at the first n points.

    Returns (evaluators, set_shape, set_points): kernels run(n, h) write out[i] for points[i], i < n."""
    import taichi as ti

    from taichi_tube.boundary import tube
    from taichi_tube.boundary.density_map import DensityMapQuadrature
    from taichi_tube.geometry import shapes

    real = runtime.real()
    params = ti.Vector.field(shapes.PARAM_SIZE, real, ())
    kind = ti.field(ti.i32, ())
    points = ti.Vector.field(3, real, capacity)
    out = ti.field(real, capacity)

    @ti.func
    def phi_fn(x):
        return shapes.shape_phi(kind[None], params[None], x)

    def closed_form_kernel(order):
        fn = tube.tube_func(order, factor, None)

        @ti.kernel
        def run(n: ti.i32, h: real):
            for i in range(n):
                phi, normal, closest, H, K, sharp = shapes.shape_query(kind[None], params[None], points[i])
                out[i], _ = fn(phi, H, K, h)
        return run

    def quadrature_kernel(n):
        quad = DensityMapQuadrature(n, factor)

        @ti.kernel
        def run(n: ti.i32, h: real):
            for i in range(n):
                out[i] = quad.evaluate(points[i], h, phi_fn)
        return run

    # The closed form alone, from (d, H, K) already in fields: what a grid-cached Tube Map costs.
    geometry = [ti.field(real, capacity) for _ in range(3)]
    order2 = tube.tube_func(2, factor, None)

    @ti.kernel
    def closed_form_only(n: ti.i32, h: real):
        for i in range(n):
            out[i], _ = order2(geometry[0][i], geometry[1][i], geometry[2][i], h)

    @ti.kernel
    def fill_geometry(n: ti.i32):
        for i in range(n):
            geometry[0][i], _, _, geometry[1][i], geometry[2][i], _ = shapes.shape_query(kind[None], params[None],
                                                                                      points[i])

    evaluators = {name: closed_form_kernel(order) for name, order in METHODS_CLOSED}
    evaluators.update({f"quadrature n={n}": quadrature_kernel(n) for n in node_counts})
    evaluators["tube order 2, given d,H,K"] = (closed_form_only, fill_geometry)

    def set_shape(shape):
        params[None] = shape.pack().astype(runtime.np_real())
        kind[None] = shape.kind

    def evaluate(kernel, points_np, h):
        """Run a method at points_np; a (kernel, prepare) pair runs prepare(n) first, untimed."""
        padded = np.zeros((capacity, 3))
        padded[:len(points_np)] = points_np
        points.from_numpy(padded.astype(runtime.np_real()))
        if isinstance(kernel, tuple):
            kernel[1](len(points_np))
            kernel = kernel[0]
        kernel(len(points_np), h)
        return out.to_numpy()[:len(points_np)].astype(np.float64)

    return evaluators, set_shape, evaluate


def time_per_evaluation(kernel, count, h, repeats=3):
    import taichi as ti
    if isinstance(kernel, tuple):      # (kernel, prepare): prepare was run by evaluate()
        kernel = kernel[0]
    kernel(count, h)                # compile / warm up
    ti.sync()
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        kernel(count, h)
        ti.sync()
        best = min(best, time.perf_counter() - start)
    return best / count


def timing_points(shape_case, h, count):
    label, shape, foot, normal, _, _ = shape_case
    d = np.linspace(-0.5, 1.0, count) * h
    return foot[None, :] + d[:, None] * normal[None, :]


def accuracy_pass(args, h):
    cases = make_cases(h, args.h_over_r)
    evaluators, set_shape, evaluate = build_evaluators(args.nodes, args.points)
    d = np.linspace(-0.5, 1.0, args.points) * h
    rows = []
    for case in cases:
        label, shape, foot, normal, exact_fn, ratio = case
        exact = exact_fn(d)
        points = foot[None, :] + d[:, None] * normal[None, :]
        set_shape(shape)
        for name, kernel in evaluators.items():
            if isinstance(kernel, tuple):
                continue                     # same values as "tube order 2"; timed only
            values = evaluate(kernel, points, h)
            err = np.abs(values - exact)
            rows.append(dict(shape=label, h_over_R=ratio, method=name, max_abs_error=float(err.max()),
                             mean_abs_error=float(err.mean())))
    return rows, cases


def timing_pass(args, h, precision, cases):
    runtime.init(precision=precision)
    evaluators, set_shape, evaluate = build_evaluators(args.nodes, args.closed_form_points)
    case = next(c for c in cases if c[0] == "torus outer" and c[5] == 0.1)
    set_shape(case[1])
    rows = []
    for name, kernel in evaluators.items():
        n_nodes = int(name.split("=")[1]) if name.startswith("quadrature") else 0
        count = args.closed_form_points if n_nodes == 0 else \
            min(args.closed_form_points, max(16, int(args.quadrature_budget / n_nodes ** 3)))
        evaluate(kernel, timing_points(case, h, count), h)
        seconds = time_per_evaluation(kernel, count, h)
        rows.append(dict(precision=precision, method=name, evaluations=count, ns_per_evaluation=seconds * 1e9,
                         million_per_second=1e-6 / seconds))
    return rows


def print_accuracy(rows, ratios):
    methods = list(dict.fromkeys(r["method"] for r in rows))
    shapes_ = list(dict.fromkeys(r["shape"] for r in rows))
    print("\nMax abs error of rho_B over d/h in [-0.5, 1] (rho0 = 1), against accurate integration of Eq. 8")
    for ratio in ratios:
        print(f"\nh/R = {ratio}" + ("   (plane: h/R = 0)" if ratio == ratios[0] else ""))
        print(f"{'method':<18}" + "".join(f"{s:>20}" for s in shapes_))
        for m in methods:
            cells = []
            for s in shapes_:
                match = [r for r in rows if r["method"] == m and r["shape"] == s
                         and (r["h_over_R"] == ratio or s == "plane")]
                cells.append(f"{match[0]['max_abs_error']:20.2e}" if match else " " * 20)
            print(f"{m:<18}" + "".join(cells))


def print_timing(rows):
    print("\nTime per evaluation (torus outer side, h/R = 0.1), this machine:")
    print(f"{'precision':<10}{'method':<20}{'ns/eval':>14}{'M evals/s':>12}")
    for r in rows:
        print(f"{r['precision']:<10}{r['method']:<20}{r['ns_per_evaluation']:14.1f}{r['million_per_second']:12.3f}")
    for precision in dict.fromkeys(r["precision"] for r in rows):
        by = {r["method"]: r["ns_per_evaluation"] for r in rows if r["precision"] == precision}
        quad = [k for k in by if k.startswith("quadrature")]
        if quad:
            top = max(quad, key=lambda k: int(k.split("=")[1]))
            print(f"{precision}: tube order 2 is {by[top] / by['tube order 2']:.0f}x faster per evaluation than {top}")


def write_csv(path, rows):
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot(out, rows, timing, ratios):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curved = [s for s in dict.fromkeys(r["shape"] for r in rows) if s != "plane"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig, axes = plt.subplots(2, (len(curved) + 1) // 2, figsize=(4 * ((len(curved) + 1) // 2), 7), squeeze=False)
    for ax, shape in zip(axes.flat, curved):
        for m in methods:
            pts = sorted((r["h_over_R"], r["max_abs_error"]) for r in rows if r["shape"] == shape and r["method"] == m)
            ax.loglog(*zip(*pts), marker="o", label=m)
        ax.set_title(shape)
        ax.set_xlabel("h / R")
        ax.set_ylabel("max |rho_B error|")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "error_vs_h.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ns = {r["method"]: r["ns_per_evaluation"] for r in timing if r["precision"] == "f64"}
    for ratio in ratios:
        pts = [(ns[m], max(r["max_abs_error"] for r in rows if r["method"] == m and r["h_over_R"] == ratio))
               for m in methods]
        ax.loglog(*zip(*pts), linestyle="none", marker="o", label=f"h/R = {ratio}")
        if ratio == 0.1:
            for m, (x, y) in zip(methods, pts):
                ax.annotate(m, (x, y), fontsize=6)
    ax.set_xlabel("time per evaluation (ns, f64, this machine)")
    ax.set_ylabel("max |rho_B error| over curved shapes")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "error_vs_time.png", dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="outputs/accuracy")
    ap.add_argument("--h-over-r", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.4])
    ap.add_argument("--nodes", type=int, nargs="+", default=[4, 8, 16, 32, 50])
    ap.add_argument("--points", type=int, default=31, help="d/h samples in [-0.5, 1]")
    ap.add_argument("--support", type=float, default=0.1, help="kernel support radius h (m)")
    ap.add_argument("--closed-form-points", type=int, default=2_000_000)
    ap.add_argument("--quadrature-budget", type=float, default=2e8, help="node evaluations per timing run")
    ap.add_argument("--quick", action="store_true", help="fewer points, no n=50, small timing runs")
    args = ap.parse_args(argv)
    if args.quick:
        args.points, args.nodes, args.closed_form_points, args.quadrature_budget = 7, [4, 8], 100_000, 1e6
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    runtime.init(precision="f64")
    rows, cases = accuracy_pass(args, args.support)
    timing = timing_pass(args, args.support, "f64", cases) + timing_pass(args, args.support, "f32", cases)
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}")
    print_accuracy(rows, args.h_over_r)
    print_timing(timing)
    write_csv(out / "accuracy.csv", rows)
    write_csv(out / "timing.csv", timing)
    plot(out, rows, timing, args.h_over_r)
    print(f"\nwrote {out}/accuracy.csv, timing.csv, error_vs_h.png, error_vs_time.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
