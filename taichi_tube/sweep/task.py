"""One run of a sweep, as a Dask worker executes it: load the scene with the run's overrides, run it into its own
folder (the batch run's frames and manifest, ``run.log``), measure its error, and record the outcome in
``sweep_run.json`` beside the manifest. Whatever goes wrong is recorded as a failed run, never raised.

One Taichi per process: a worker with several threads runs its sweep tasks one after the other (a lock), each
with Taichi's CPU threads set to the worker's thread count, in a fresh Taichi session (runtime.restart: the
scene's kernels then load from the offline cache instead of compiling again).
"""
import importlib
import json
import os
import socket
import threading
import traceback
from pathlib import Path

RESULT_NAME = "sweep_run.json"
LOG_NAME = "run.log"
# the summary columns a run reports from its manifest summary (runner.run)
SUMMARY_COLUMNS = ("steps", "simulated_time_s", "particles", "wall_s", "build_s", "ms_per_step",
                   "mean_pressure_iterations", "pushed_out_particles", "particles_inside_solids_at_end")
_ONE_AT_A_TIME = threading.Lock()


def worker_threads() -> int | None:
    """The Dask worker's thread count (its share of the cores), or None outside a worker (Taichi's default)."""
    try:
        from distributed import get_worker
        return get_worker().state.nthreads
    except (ImportError, ValueError):
        return None


def measure(error: dict | None, result) -> float | None:
    """The run's error as the sweep's ``error:`` defines it (spec.ErrorConfig, as a dict)."""
    if not error:
        return None
    if error.get("metric"):
        from taichi_tube.sweep.metrics import METRICS
        return METRICS[error["metric"]](result)
    if error.get("summary"):
        value = result.summary.get(error["summary"])
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            numeric = sorted(k for k, v in result.summary.items() if isinstance(v, (int, float)))
            raise ValueError(f"error.summary: the run's summary has no number {error['summary']!r}; numeric keys: "
                             f"{', '.join(numeric)}")
        return float(value)
    module, _, name = error["function"].partition(":")
    return float(getattr(importlib.import_module(module), name)(result))


def run_one(spec: dict, directory: str, error: dict | None = None) -> dict:
    """Run ``spec`` (spec.RunSpec.as_dict()) into ``directory``; returns its summary row, also written to
    ``directory/sweep_run.json``."""
    with _ONE_AT_A_TIME:
        return _run(spec, Path(directory), error)


def _run(spec, folder, error):
    from taichi_tube import runtime
    from taichi_tube.api import load_scene
    from taichi_tube.runner import run

    folder.mkdir(parents=True, exist_ok=True)
    (folder / RESULT_NAME).unlink(missing_ok=True)        # a run done again has no record until it ends
    threads = worker_threads()
    row = {"run": spec["name"], "status": "failed", "error": None, "message": "",
           "worker": f"{socket.gethostname()}:{os.getpid()}", "taichi_threads": threads}
    with open(folder / LOG_NAME, "w", encoding="utf-8") as log_file:
        def log(line):
            print(line, file=log_file, flush=True)
        try:
            scene = load_scene(spec["scene"], spec["overrides"])
            if threads:
                os.environ["TI_CPU_MAX_NUM_THREADS"] = str(threads)
            runtime.restart()
            result = run(scene, out_dir=folder, progress=False, log=log, overwrite=True, **spec["stop"])
            row.update({k: result.summary.get(k) for k in SUMMARY_COLUMNS}, status=result.status)
            row["error"] = measure(error, result)
        except Exception as err:            # recorded, never raised: one failed run does not stop the sweep
            row["message"] = f"{type(err).__name__}: {err}"
            log(traceback.format_exc())
    (folder / RESULT_NAME).write_text(json.dumps({"spec": spec, "row": row}, indent=2) + "\n")
    return row
