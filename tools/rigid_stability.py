"""Added-mass stability of the weak fluid-body coupling: light bodies in configs/floating_box.yaml.

    python tools/rigid_stability.py [--radius 0.01] [--coefficients 0 0.5] [--box 0.2 0.05 0.01]
                                    [--sphere 0.5 0.1 0.02] [--end-time 1.0] [--set key=value ...]

Two situations per density ratio rho_s / rho0 and dynamic.added_mass_coefficient C:
  box     the 0.4 x 0.4 x 0.2 m box floating (started at 80 % of its Archimedes draft), --end-time s:
          its largest speed and its height's spread over the second half, the std of its velocity
          change per step (the explicit coupling's saw-tooth);
  sphere  a sphere of R = 0.1 fully submerged, 0.125 m above the floor, released: it rises. Its
          speed after 0.05 s against potential flow, (1 - rho_s/rho0) / (rho_s/rho0 + 1/2) g t
          (added mass rho0 V / 2, no drag yet); the weak coupling's instability shows as a speed
          many times that, then the body leaving the water.
'unstable' marks a run stopped by a non-finite value.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import floating  # noqa: E402
from taichi_tube import load_scene, runtime  # noqa: E402

SPHERE_START = 0.125          # centre height of the submerged sphere (water 0.24 m deep)
PROBE_TIME = 0.05


def _simulation(overrides):
    scene = load_scene(floating.SCENE, overrides)
    runtime.init(arch=scene.simulation.arch, precision=scene.simulation.precision)
    from taichi_tube.sim import Simulation
    return Simulation(scene)


def box_case(ratio, coefficient, args):
    sim = _simulation(floating.case_overrides("box", ratio, args.radius, 0.0) + list(args.set)
                      + [f"solids[1].dynamic.added_mass_coefficient={coefficient}"])
    from taichi_tube.sim import SimulationError
    b, v, y, status = sim.parts.rigid, [], [], "ok"
    try:
        while sim.time < args.end_time - 1e-12:
            sim.step()
            v.append(b.v[0, 1])
            y.append(b.x[0, 1])
    except SimulationError:
        status = "unstable"
    v, y = np.array(v), np.array(y)
    late = slice(len(v) // 2, None)
    return (f"box     {ratio:6.3f}{coefficient:6.2f}  max |v| {np.abs(v).max():7.3f} m/s  late: max |v| "
            f"{np.abs(v[late]).max():6.3f} m/s, y spread {1e3 * np.ptp(y[late]):6.2f} mm, dv/step std "
            f"{np.std(np.diff(v[late])):.2e} m/s  pushed {sim.counters['pushed_out']}  {status}")


def sphere_case(ratio, coefficient, args):
    solid = (f"solids[1]={{name: ball, shape: sphere, center: [0.0, {SPHERE_START}, 0.0], radius: 0.1, "
             f"dynamic: {{density: {1000 * ratio}, restitution: 0.0, added_mass_coefficient: {coefficient}}}}}")
    sim = _simulation([f"simulation.particle_radius={args.radius}", solid] + list(args.set))
    from taichi_tube.sim import SimulationError
    b, status, probe, peak = sim.parts.rigid, "ok", np.nan, 0.0
    try:
        while sim.time < PROBE_TIME - 1e-12:
            sim.step()
            peak = max(peak, np.linalg.norm(b.v[0]))
        probe = b.v[0, 1]
    except SimulationError:
        status = "unstable"
    expected = (1 - ratio) / (ratio + 0.5) * 9.81 * PROBE_TIME
    return (f"sphere  {ratio:6.3f}{coefficient:6.2f}  v({PROBE_TIME:g} s) {probe:7.3f} m/s, potential flow "
            f"{expected:6.3f} m/s, ratio {probe / expected:6.2f}, peak |v| {peak:6.3f}  pushed "
            f"{sim.counters['pushed_out']}  {status}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=0.01)
    ap.add_argument("--coefficients", type=float, nargs="+", default=[0.0, 0.5])
    ap.add_argument("--box", type=float, nargs="*", default=[0.2, 0.05, 0.01])
    ap.add_argument("--sphere", type=float, nargs="*", default=[0.5, 0.1, 0.02])
    ap.add_argument("--end-time", type=float, default=1.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    args = ap.parse_args(argv)
    print(f"r = {1e3 * args.radius:g} mm; columns: case, rho_s/rho0, added_mass_coefficient")
    for coefficient in args.coefficients:
        for ratio in args.box:
            print(box_case(ratio, coefficient, args), flush=True)
        for ratio in args.sphere:
            print(sphere_case(ratio, coefficient, args), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
