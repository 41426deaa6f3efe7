"""The paper's Fig. 6: a single particle rolling down a cylinder, for each boundary order.

    python tools/rolling_particle.py [--scene configs/rolling_particle_cylinder.yaml]

Reports the particle's distance to the cylinder surface while it rolls (polar angle from the top
between 5 and 40 degrees; a frictionless point leaves a cylinder at arccos(2/3) = 48.2 degrees): mean, standard
deviation and max - min, and the largest step-to-step change (jitter). Tube Maps should hold the
distance smooth; the planar order misjudges the curved wall.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube import load_scene, runtime  # noqa: E402


def roll(scene_path, order, precision):
    runtime.init(precision=precision)
    from taichi_tube.sim import Simulation
    scene = load_scene(scene_path, [f"boundary.order={order}", f"simulation.precision={precision}"])
    cylinder = scene.solids[0]
    center, axis, radius = np.array(cylinder.center), np.array(cylinder.axis), cylinder.radius
    up = -np.array(scene.simulation.gravity) / np.linalg.norm(scene.simulation.gravity)
    sim = Simulation(scene)
    d, angle = [], []
    while sim.time < scene.simulation.end_time:
        sim.step()
        x = sim.particles.x.to_numpy()[0] - center       # one particle: a 3-float read per step
        radial = x - x.dot(axis) * axis
        d.append(np.linalg.norm(radial) - radius)
        angle.append(np.degrees(np.arccos(np.clip(radial.dot(up) / np.linalg.norm(radial), -1, 1))))
    return np.array(d), np.array(angle), scene.support_radius


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="configs/rolling_particle_cylinder.yaml")
    ap.add_argument("--orders", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--precision", default="f64")
    args = ap.parse_args(argv)
    print(f"{'order':>5} {'mean d/h':>9} {'std d/h':>9} {'(max-min)/h':>12} {'max |step change|/h':>20} "
          f"{'leaves at (deg)':>16}")
    for order in args.orders:
        d, angle, h = roll(args.scene, order, args.precision)
        rolling = (angle > 5) & (angle < 40)
        if not rolling.any():
            print(f"{order:>5}  never reached 5..40 degrees (max angle {angle.max():.1f})")
            continue
        dr = d[rolling] / h
        jitter = np.max(np.abs(np.diff(dr)))
        off = (angle > 5) & (d / h > dr.mean() + 0.01)       # first clear departure from the rolling distance
        leaves = angle[np.argmax(off)] if off.any() else float("nan")
        print(f"{order:>5} {dr.mean():9.4f} {dr.std():9.2e} {np.ptp(dr):12.2e} {jitter:20.2e} {leaves:16.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
