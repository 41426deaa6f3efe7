"""taichi_tube: batch SPH fluid simulation with Tube Maps boundary handling.

Public API: :func:`load_scene` (YAML -> validated scene), :class:`Simulation` (the step loop),
:func:`run` (a whole batch run with export). Taichi-dependent modules load on first use.
"""
__version__ = "0.1.0"

__all__ = ["load_scene", "Simulation", "run"]


def __getattr__(name):
    if name == "load_scene":
        from taichi_tube.config import load_scene
        return load_scene
    if name == "Simulation":
        from taichi_tube.sim import Simulation
        return Simulation
    if name == "run":
        from taichi_tube.runner import run
        return run
    raise AttributeError(name)
