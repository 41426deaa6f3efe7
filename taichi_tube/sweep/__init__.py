"""Sweeps: one or several scenes over a grid or list of overrides, each run in its own folder, spread over a Dask
cluster (a local one by default), gathered into summary.csv and summary.png (``taichi-tube sweep sweep.yaml``).

spec.py (the sweep file and its runs), task.py (one run, on a worker), engine.py (the client: resume, Dask,
gathering), table.py (summary.csv), plot.py (summary.png), metrics.py (built-in errors), cli.py (the command).
"""
from taichi_tube.sweep.spec import RunSpec, SweepConfig, load_sweep

__all__ = ["RunSpec", "SweepConfig", "load_sweep", "run_sweep"]


def __getattr__(name):
    if name == "run_sweep":
        from taichi_tube.sweep.engine import run_sweep
        return run_sweep
    raise AttributeError(name)
