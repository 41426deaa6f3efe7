"""``report.png``: a run at a glance, written beside its manifest (runner.py; ``output.report``).

Six panels over simulated time, from the run's per-step history (taichi_tube/history.py): the step size,
the solver iterations, the fastest particle, the density solve's error against its tolerance
(``simulation.solver.max_error``), the wall-clock ms per step, and the phase timings (ms per step, all steps,
from the manifest's ``timings``). Drawn with matplotlib's Agg canvas directly, so it needs no display and
leaves pyplot's global state alone."""
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from taichi_tube.io.vtk import REPORT_PNG, _atomic_write

SIZE_INCHES, DPI = (12.0, 10.0), 100       # 1200 x 1000 pixels


def _curve(ax, t, y, label, ylabel, **style):
    ax.plot(t, y, label=label, lw=0.8, **style)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def write_report(directory, history: dict[str, np.ndarray], timings: dict[str, float], summary: dict,
                 tolerance_percent: float, title: str) -> Path:
    """Write ``directory/report.png`` (atomically) from a run's ``history`` (StepHistory.columns), phase
    ``timings`` (seconds over the run), ``summary`` (Simulation.summary plus the runner's keys) and the density
    solve's tolerance in percent."""
    fig = Figure(figsize=SIZE_INCHES, dpi=DPI)
    FigureCanvasAgg(fig)
    # fixed margins (room for the phase names left of the bars): a constrained layout would double the drawing time
    axes = fig.subplots(3, 2, gridspec_kw=dict(left=0.07, right=0.98, bottom=0.06, top=0.94, hspace=0.35, wspace=0.3))
    t = history["time"]
    steps = len(t)
    _curve(axes[0, 0], t, 1e3 * history["dt"], None, "step size [ms]")
    _curve(axes[0, 1], t, history["pressure_iterations"], "density (pressure)", "iterations per step")
    _curve(axes[0, 1], t, history["divergence_iterations"], "divergence", "iterations per step")
    axes[0, 1].legend(loc="upper right", fontsize="small")
    _curve(axes[1, 0], t, history["max_speed"], None, "max speed [m/s]")
    _curve(axes[1, 1], t, history["density_error"], "mean density error", "density error [%]")
    axes[1, 1].axhline(tolerance_percent, color="k", ls="--", lw=0.8, label=f"tolerance {tolerance_percent:g} %")
    axes[1, 1].legend(loc="upper right", fontsize="small")
    _curve(axes[2, 0], t, history["wall_ms"], None, "wall clock per step [ms]")
    axes[2, 0].set_yscale("log")          # the first steps include the kernels' compiles
    for ax in axes[:, 0].tolist() + [axes[0, 1], axes[1, 1]]:
        ax.set_xlabel("simulated time [s]")
    names = sorted(timings, key=timings.get)
    per_step = [1e3 * timings[n] / max(steps, 1) for n in names]
    bars = axes[2, 1]
    bars.barh(names, per_step, color="tab:blue")
    bars.set_xlabel(f"ms per step (mean over {steps} steps)")
    bars.grid(alpha=0.3, axis="x")
    bars.set_title("phase timings", fontsize="medium")
    if steps == 0:
        for ax in axes.flat[:5]:
            ax.text(0.5, 0.5, "no steps taken", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"{title}: {summary.get('status', '')}, {summary.get('particles', 0)} particles, {steps} steps to "
                 f"t = {summary.get('simulated_time_s', 0.0):.4g} s, {summary.get('ms_per_step', 0.0):.1f} ms/step")
    path = Path(directory) / REPORT_PNG
    _atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    return path
