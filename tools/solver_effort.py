"""Pressure-solver effort against the density error it actually reaches, per step, with the warm start
on and off: to compare solver versions on the same scene (the code imported is whichever taichi_tube
comes first on the path, so another version runs with PYTHONPATH=<its checkout>).

    python tools/solver_effort.py SCENE.yaml [--set key=value ...] [--steps 60] [--skip 20]
                                  [--warm-start true false] [--precision f32]

For each warm-start setting: the scene is built (its relax_steps, and whatever settling the code adds),
then --steps steps are taken; after each, the density is recomputed at the new positions with the
code's own neighbour, boundary and density passes, and the reached error is max(rho / rho0 - 1, 0)
over the fluid particles. Printed per case, averaged over the steps after --skip: density-solver and
divergence-solver iterations per step, the mean and the max of that error (the per-step max averaged,
and the worst), the mean v_y and the fastest particle.

Measured (session 18, CPU, f32, dt 4 ms): a box tank at rest, 3150 particles 0.3 m deep (r = 1 cm,
relax_steps 200): 16.0 / 26.0 iterations a step with / without warm start where the warm start is
half of every particle's last stiffness, 11.6 / 26.5 where only particles predicted compressed keep
theirs (sph/dfsph.py); reached mean error 0.049 % in all four, max 0.18-0.21 % and 0.25 %.
"""
import argparse
import json

import numpy as np

from taichi_tube import load_scene, runtime


def reached_error(sim):
    """max(rho / rho0 - 1, 0) per particle at the current positions (the code's own passes)."""
    p = sim.particles
    sim.parts.grid.build(p.x, p.n)
    sim.parts.boundary.update()
    sim.parts.solver.compute_density_and_factor()
    return np.maximum(p.to_numpy(["rho"])["rho"] / p.rho0 - 1.0, 0.0)


def run_case(scene, steps, skip):
    from taichi_tube.sim import Simulation
    sim = Simulation(scene)
    solver, rows = sim.parts.solver, []
    for _ in range(steps):
        sim.step()
        error = reached_error(sim)
        v = sim.particles.to_numpy(["v"])["v"]
        rows.append((solver.last_iterations, solver.last_iterations_v, error.mean(), error.max(), v[:, 1].mean(),
                     np.linalg.norm(v, axis=1).max()))
    r = np.array(rows[skip:])
    return {"particles": int(sim.particles.num_active), "steps": f"{skip + 1}..{steps}",
            "pressure_iterations": round(float(r[:, 0].mean()), 2),
            "divergence_iterations": round(float(r[:, 1].mean()), 2),
            "error_mean_pct": round(100 * float(r[:, 2].mean()), 4),
            "error_max_pct": round(100 * float(r[:, 3].mean()), 3),
            "error_max_worst_pct": round(100 * float(r[:, 3].max()), 3),
            "mean_vy": round(float(r[:, 4].mean()), 5), "max_speed": round(float(r[:, 5].max()), 4),
            "initial_state": [line for line in sim.skipped if line.startswith("initial state")]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--skip", type=int, default=20, help="steps left out of the averages")
    ap.add_argument("--warm-start", nargs="+", default=["true", "false"], choices=["true", "false"])
    ap.add_argument("--precision", default="f32", choices=["f32", "f64"])
    args = ap.parse_args(argv)
    if not 0 <= args.skip < args.steps:
        ap.error("--skip must be at least 0 and below --steps")
    for warm in args.warm_start:
        scene = load_scene(args.scene, args.set + [f"simulation.solver.warm_start={warm}",
                                                   f"simulation.precision={args.precision}"])
        runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision)
        print(json.dumps({"warm_start": warm, **run_case(scene, args.steps, args.skip)}), flush=True)


if __name__ == "__main__":
    main()
