"""A sweep on Dask: its runs spread over a local cluster (default) or any scheduler, gathered into one summary.

    <directory>/sweep.json          the sweep as run: every run's scene, overrides, stop and folder
    <directory>/runs/<run>/         each run's frames, manifest.json, run.log and sweep_run.json (sweep/task.py)
    <directory>/summary.csv         one row per run, in the sweep's order (rewritten as each run finishes)
    <directory>/summary.png         run time against error, where the sweep defines an error (sweep/plot.py)

A run whose folder holds a ``sweep_run.json`` of the same run (same key: scene text, overrides, stop) that
completed is not run again, so an interrupted sweep resumes by running the same command; failed runs are run
again. With a scheduler address the workers must see the same files at the same paths (the scenes, their meshes
and the sweep's directory: a shared file system, as on a Slurm cluster).
"""
import json
import logging
import os
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path

from taichi_tube.sweep.plot import plot_summary
from taichi_tube.sweep.table import varied_keys, write_summary
from taichi_tube.sweep.task import RESULT_NAME, run_one


@dataclass
class SweepOutcome:
    directory: Path
    rows: list[dict]                 # one per run, in the sweep's order
    ran: list[str] = field(default_factory=list)        # the runs executed this time
    skipped: list[str] = field(default_factory=list)    # finished before: read back from their folders
    status: str = "completed"        # or "interrupted"

    @property
    def failed(self) -> list[dict]:
        return [row for row in self.rows if row["status"] not in ("completed", "not run")]


def cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def local_cluster(workers: int | None = None):
    """A Dask cluster of ``workers`` processes on this machine (default: one per core), each with its share
    of the cores as threads, which is what Taichi runs with there (sweep/task.py)."""
    from dask.distributed import LocalCluster
    n = workers or cores()
    return LocalCluster(n_workers=n, threads_per_worker=max(1, cores() // n), processes=True,
                        dashboard_address=":0", silence_logs=logging.ERROR)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client of the scheduler at ``scheduler`` (an address), or of a new :func:`local_cluster`;
    closed (and the local cluster shut down) on leaving."""
    from dask.distributed import Client
    cluster = None if scheduler else local_cluster(workers)
    client = Client(scheduler or cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def finished_row(folder: Path, spec: dict) -> dict | None:
    """The row of a completed earlier run of ``spec`` in ``folder``, or None."""
    try:
        record = json.loads((folder / RESULT_NAME).read_text())
    except (OSError, ValueError):
        return None
    if record.get("spec", {}).get("key") != spec["key"] or record.get("row", {}).get("status") != "completed":
        return None
    return record["row"]


def run_sweep(sweep, extra_overrides=(), scheduler: str | None = None, workers: int | None = None, client=None,
              fresh: bool = False, log=print) -> SweepOutcome:
    """Run every run of ``sweep`` (spec.SweepConfig) not finished before (all with ``fresh``) on ``client``, or a
    client of ``scheduler`` (an address, e.g. tcp://10.0.0.5:8786), or of a new local cluster of ``workers``."""
    directory = Path(sweep.output_directory).resolve()
    specs = [s.as_dict() for s in sweep.run_specs(extra_overrides)]
    folders = {s["name"]: directory / "runs" / s["name"] for s in specs}
    directory.mkdir(parents=True, exist_ok=True)
    error = None if sweep.error is None else sweep.error.model_dump()
    (directory / "sweep.json").write_text(json.dumps({"name": sweep.name, "error": error, "runs": specs},
                                                     indent=2, default=str) + "\n")
    if fresh:                          # an interrupted fresh sweep resumes from its own runs, not the older ones
        for folder in folders.values():
            (folder / RESULT_NAME).unlink(missing_ok=True)
    rows = {s["name"]: row for s in specs if (row := finished_row(folders[s["name"]], s)) is not None}
    outcome = SweepOutcome(directory, [], skipped=list(rows))
    pending = [s for s in specs if s["name"] not in rows]
    log(f"sweep {sweep.name}: {len(specs)} runs, {len(rows)} finished before, {len(pending)} to run -> {directory}")

    def record():
        outcome.rows = write_summary(directory, specs, rows, folders)

    if pending:
        try:
            _execute(pending, folders, error, rows, outcome, record, client, scheduler, workers, log)
        except KeyboardInterrupt:
            outcome.status = "interrupted"
            log(f"interrupted: {len(rows)} of {len(specs)} runs finished; run the same command again to resume")
    record()
    plot_summary(directory, sweep, outcome.rows, varied_keys(specs))
    failed = outcome.failed
    log(f"{outcome.status}: {len(outcome.ran)} runs now, {len(outcome.skipped)} skipped (finished before), "
        f"{len(failed)} failed -> {directory / 'summary.csv'}")
    return outcome


def _execute(pending, folders, error, rows, outcome, record, client, scheduler, workers, log):
    from dask.distributed import as_completed
    with nullcontext(client) if client is not None else dask_client(scheduler, workers) as client:
        log(f"dask: {len(client.nthreads())} workers, threads {sorted(set(client.nthreads().values()))}")
        futures = {client.submit(run_one, s, str(folders[s["name"]]), error, pure=False): s for s in pending}
        try:
            for future in as_completed(futures):
                spec = futures[future]
                try:
                    row = future.result()
                except Exception as err:        # the worker died or the task could not run: recorded as failed
                    row = {"run": spec["name"], "status": "failed", "message": f"{type(err).__name__}: {err}"}
                rows[spec["name"]] = row
                outcome.ran.append(spec["name"])
                log(f"{row['status']}: {spec['name']}" + (f" ({row['message']})" if row.get("message") else ""))
                record()
        finally:
            client.cancel(list(futures))
