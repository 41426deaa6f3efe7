"""A per-frame CSV table in a run's directory (the dynamic bodies' trajectories): a header and
rows appended frame by frame. The whole file is rewritten atomically at each frame (io/vtk.py's
temp-file-and-replace), so a crashed or interrupted run leaves a complete file of the frames
written so far; the tables are small (rows = frames x bodies)."""
import csv
import io
from pathlib import Path

from taichi_tube.io.vtk import _atomic_write_text


class CsvTable:
    def __init__(self, path, columns):
        self.path = Path(path)
        self.columns = list(columns)
        self.rows: list[list] = []

    def append(self, rows) -> None:
        """Add rows (each one value per column) and rewrite the file."""
        for row in rows:
            if len(row) != len(self.columns):
                raise ValueError(f"{self.path.name}: a row has {len(row)} values for {len(self.columns)} columns")
            self.rows.append(list(row))
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows([[f"{v:.9g}" if isinstance(v, float) else v for v in row] for row in self.rows])
        _atomic_write_text(self.path, text.getvalue())
