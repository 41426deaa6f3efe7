"""Built-in errors a sweep can plot against run time (``error: {metric: NAME}``), each a function of the finished
run (runner.RunResult, its Simulation in hand) returning a float. The density is the one last computed (the last
step's), so each reads one host copy of the particles."""
import numpy as np


def _compression(result) -> np.ndarray:
    """max(rho / rho0 - 1, 0) per particle: the compression DFSPH's density solve drives below solver.max_error
    (sph/dfsph.py: it counts no tension, as a free surface has)."""
    sim = result.simulation
    return np.maximum(sim.fields("density")["density"] / sim.scene.fluid.density0 - 1.0, 0.0)


def density_error(result) -> float:
    """Mean compression over the particles (the density solve's own measure, as a fraction)."""
    return float(_compression(result).mean())


def max_density_error(result) -> float:
    """The largest compression of any particle (a fraction)."""
    return float(_compression(result).max())


METRICS = {"density_error": density_error, "max_density_error": max_density_error}
