"""The sweep's summary.csv: one row per run in the sweep's order, its varied overrides as columns, its outcome
(status, error, the manifest summary's numbers, where it ran, the failure message)."""
import csv
import io
import json
from pathlib import Path

from taichi_tube.io.vtk import _atomic_write_text
from taichi_tube.sweep.task import SUMMARY_COLUMNS

SUMMARY_NAME = "summary.csv"
OUTCOME_COLUMNS = ("status", "error") + SUMMARY_COLUMNS + ("worker", "taichi_threads", "directory", "message")


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.9g}"
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def varied_keys(specs: list[dict]) -> list[str]:
    """The override keys the runs vary (their own, not the sweep's common ones), in order of appearance."""
    return list(dict.fromkeys(key for spec in specs for key in spec["varied"]))


def write_summary(directory: Path, specs: list[dict], rows: dict, folders: dict) -> list[dict]:
    """Write ``directory/summary.csv`` (atomically) from the rows gathered so far (runs without one are
    "not run"); returns the full rows."""
    columns = ["run", "scene"] + varied_keys(specs) + list(OUTCOME_COLUMNS)
    table = []
    for spec in specs:
        row = dict(rows.get(spec["name"]) or {"status": "not run"})
        row.update(run=spec["name"], scene=Path(spec["scene"]).name,
                   directory=str(folders[spec["name"]].relative_to(directory)), **spec["varied"])
        table.append(row)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([[_cell(row.get(c)) for c in columns] for row in table])
    _atomic_write_text(directory / SUMMARY_NAME, text.getvalue())
    return table
