"""summary.png: each completed run's error against its run time (the stepping loop's wall seconds), labelled with
its varied overrides, the Pareto front (no other run both faster and more accurate) joined; written only where
the sweep defines an error."""
import math
from pathlib import Path

import numpy as np

from taichi_tube.sweep.pareto import pareto_front

PLOT_NAME = "summary.png"


def plot_summary(directory: Path, sweep, rows: list[dict], varied: list[str]) -> Path | None:
    if sweep.error is None:
        return None
    done = [r for r in rows if r["status"] == "completed" and r.get("error") is not None
            and math.isfinite(r["error"]) and r.get("wall_s") is not None]
    if not done:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times = np.array([r["wall_s"] for r in done], dtype=float)
    errors = np.array([r["error"] for r in done], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 5), dpi=100)
    ax.scatter(times, errors, color="tab:blue", zorder=3)
    front = np.flatnonzero(pareto_front(times, errors))
    front = front[np.argsort(times[front])]
    ax.plot(times[front], errors[front], color="tab:orange", lw=1, zorder=2, label="Pareto front")
    for r, t, e in zip(done, times, errors):
        label = ", ".join(f"{k.split('.')[-1]}={r[k]}" for k in varied if k in r)
        ax.annotate(label, (t, e), fontsize=7, xytext=(4, 4), textcoords="offset points")
    if np.all(times > 0):
        ax.set_xscale("log")
    if np.all(errors > 0):
        ax.set_yscale("log")
    failed = sum(r["status"] not in ("completed", "not run") for r in rows)
    ax.set_xlabel("run time [s] (stepping loop)")
    ax.set_ylabel(sweep.error.name)
    ax.set_title(f"sweep {sweep.name}: {len(done)} runs" + (f", {failed} failed" if failed else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path = Path(directory) / PLOT_NAME
    fig.savefig(path)
    plt.close(fig)
    return path
