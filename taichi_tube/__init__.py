"""taichi_tube: batch SPH fluid simulation with Tube Maps boundary handling.

Public API (taichi_tube/api.py, the README's "Python API"): :func:`load_scene` (YAML + overrides -> validated
scene), :class:`Simulation` (the step loop: ``step``, ``run``, ``fields``), :class:`Output` (frames and manifest
of a simulation stepped by hand), :func:`run` (a whole batch run with export), :func:`validate`, and the errors
:class:`ConfigError`, :class:`SimulationError`. Taichi-dependent modules load on first use.
"""
__version__ = "0.1.0"

__all__ = ["load_scene", "Simulation", "Output", "run", "validate", "ConfigError", "SimulationError"]

_WHERE = {"load_scene": "taichi_tube.api", "Output": "taichi_tube.api", "Simulation": "taichi_tube.sim",
          "SimulationError": "taichi_tube.sim", "run": "taichi_tube.runner", "validate": "taichi_tube.api",
          "ConfigError": "taichi_tube.config"}


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(name)
    import importlib
    return getattr(importlib.import_module(_WHERE[name]), name)
