"""Fluid at rest in a container: density error, particles lost through the wall, residual motion,
and the density of particles at rest next to one, two or three walls (faces, edges, corners).

    python tools/hydrostatic.py configs/hydrostatic_sphere.yaml [--set key=value ...] [--every 0.25]

Every --every seconds it prints the maximum and mean density error (rho/rho0 - 1 over all particles),
the deepest particle inside any solid (negative: inside), the speeds, particles pushed out, and how far the
fluid's centre of mass has sunk along gravity since t = 0 (sink, micrometres: a column still sinking
after its settling steps turns that potential energy into the residual motion; the stress columns
configs/stress/column_*.yaml sink 50-100 um in the 2 s after 300 settling steps). At the
end: particles classified by how many solid entries (a box tank's faces count separately) lie within
0.6 h, with the mean and max density error of each class over the last half of the run. The solver
holds its *computed* density near rho0 everywhere, so the boundary model's own error is measured
too: for up to --sample particles of each class at the end, the model's rho_B against Monte Carlo
integration of Eq. 8 with the exact SDF of the scene's solids (their union), --mc-samples each.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import load_scene, runtime  # noqa: E402

NEAR = 0.6               # x h: a wall this close puts a particle in its neighbourhood class


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    ap.add_argument("--every", type=float, default=0.25, help="report interval in simulated seconds")
    ap.add_argument("--sample", type=int, default=30, help="particles per class checked against Eq. 8")
    ap.add_argument("--mc-samples", type=int, default=200_000)
    args = ap.parse_args(argv)
    scene = load_scene(args.scene, args.set)
    runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision)
    from taichi_tube.sim import Simulation
    from taichi_tube.reference.wall_density import CLASSES, walls_near, wall_entries

    h, rho0 = scene.support_radius, scene.fluid.density0
    entries = wall_entries([s.build_shape(h) for s in scene.solids if s.shape != "mesh"])
    sim = Simulation(scene)
    n0 = sim.particles.num_active
    print(f"{scene.name}: {n0} particles, h = {h:g} m, {len(entries)} solid entries, "
          f"{scene.simulation.relax_steps} settling steps before t = 0")
    print(f"{'t (s)':>7}{'max err %':>11}{'mean err %':>12}{'min phi/h':>11}{'max |v|':>9}{'mean |v|':>10}{'pushed':>8}"
          f"{'sink um':>9}")
    down = np.asarray(scene.simulation.gravity, dtype=float) / np.linalg.norm(scene.simulation.gravity)
    depth0 = float((sim.particles.to_numpy(["x"])["x"] @ down).mean())
    next_report, worst, deepest = 0.0, 0.0, np.inf
    by_class = {k: [] for k in CLASSES}
    while sim.time < scene.simulation.end_time - 1e-12:
        sim.step()
        d = sim.particles.to_numpy(["x", "v", "rho"])
        phi = np.stack([e.phi(d["x"]) for e in entries]) if entries else np.full((1, len(d["x"])), np.inf)
        err = d["rho"] / rho0 - 1.0
        worst, deepest = max(worst, err.max()), min(deepest, phi.min())
        if sim.time >= 0.5 * scene.simulation.end_time:
            walls = walls_near(d["x"], entries, NEAR * h)
            for k in CLASSES:
                by_class[k].append(err[walls == k])
        if sim.time >= next_report - 1e-12:
            speed = np.linalg.norm(d["v"], axis=1)
            print(f"{sim.time:7.2f}{100 * err.max():11.3f}{100 * err.mean():12.3f}{phi.min() / h:11.3f}"
                  f"{speed.max():9.3f}{speed.mean():10.4f}{sim.counters['pushed_out']:8d}"
                  f"{1e6 * ((d['x'] @ down).mean() - depth0):9.1f}")
            next_report += args.every
    print(f"\nover {sim.time:.2f} s: max density error {100 * worst:.3f} %, deepest particle phi = {deepest / h:+.3f} h, "
          f"{sim.counters['pushed_out']} pushed out, particles {sim.particles.num_active} of {n0}")
    print("density error by neighbourhood, last half of the run:")
    for k, name in CLASSES.items():
        values = np.concatenate(by_class[k]) if by_class[k] else np.array([])
        if values.size:
            print(f"  {name:<18} samples {values.size:8d}  mean {100 * values.mean():+7.3f} %  max {100 * values.max():+7.3f} %")
    boundary_model_error(scene, sim, entries, args)
    return 0


def boundary_model_error(scene, sim, entries, args):
    """rho_B of the model at the final positions against Monte Carlo of Eq. 8 (rho0 = 1)."""
    from taichi_tube.reference.wall_density import CLASSES, eq8_phi, model_minus_eq8, walls_near
    if not scene.solids:
        return
    h = scene.support_radius
    phi = eq8_phi([s.build_shape(h) for s in scene.solids], getattr(sim.parts.boundary, "delta", 0.0))
    d = sim.particles.to_numpy(["x", "rho_b"])
    walls = walls_near(d["x"], entries, NEAR * h)
    rng = np.random.default_rng(0)
    print(f"boundary model rho_B - Eq. 8 (Monte Carlo, {args.mc_samples} samples, rho0 = 1), final positions:")
    for k, name in CLASSES.items():
        idx = np.flatnonzero(walls == k)[: args.sample]
        if k == 0 or idx.size == 0:
            continue
        errors, stderr = model_minus_eq8(d["x"][idx], d["rho_b"][idx], phi, h, args.mc_samples, rng,
                                         factor=scene.boundary.factor)
        print(f"  {name:<18} particles {idx.size:4d}  mean {errors.mean():+.4f}  max |err| {np.abs(errors).max():.4f}"
              f"  (Monte Carlo s.e. ~{np.mean(stderr):.4f})")


if __name__ == "__main__":
    sys.exit(main())
