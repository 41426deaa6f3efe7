"""A run's per-step numbers (the report's curves, post/report.py): a few scalars per step in one
growable float64 table, appended once per step (amortised O(1): the table doubles when full; 7 columns,
56 bytes a step, 56 MB for a million steps)."""
import numpy as np

COLUMNS = (
    "time",                    # s, at the end of the step
    "dt",                      # s, the step's size
    "pressure_iterations",     # the density solve's iterations
    "divergence_iterations",   # the divergence solve's (0 without it)
    "max_speed",               # m/s, the fastest particle (or solid surface) after the step
    "density_error",           # %, the density solve's last mean predicted compression (sph/dfsph.py)
    "wall_ms",                 # ms of wall clock the step took
)


class StepHistory:
    def __init__(self, capacity: int = 1024):
        self._rows = np.empty((capacity, len(COLUMNS)))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, *values: float) -> None:
        if self._n == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[self._n] = values
        self._n += 1

    def columns(self) -> dict[str, np.ndarray]:
        """Each column's values so far (copies), by name."""
        return {name: self._rows[:self._n, k].copy() for k, name in enumerate(COLUMNS)}
