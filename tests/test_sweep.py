"""Sweeps on Dask (taichi_tube/sweep/): 8 runs of a 686-particle scene on a local cluster of 2 worker processes
(one of them made to fail by an invalid override), the summary CSV and plot, and a resumed sweep that runs only
what did not finish. The runs vary the time step only: the same fields, so a worker's runs after its first load
the kernels from Taichi's offline cache (about 2.5 s each). No solids: their kernels would add 1.7 s to each."""
import csv
import json
import os
import struct
from pathlib import Path

import meshio
import numpy as np
import pytest

from taichi_tube.__main__ import main
from taichi_tube.config import ConfigError
from taichi_tube.sweep import load_sweep

pytest.importorskip("distributed", reason="dask[distributed] is the [sweep] extra")

# two 0.4 m cubes of water meeting head-on at 2 m/s each, no gravity, no solids: r = 0.025, round(L / 2r) - 1 = 7
# particles per axis, 2 x 343 = 686 particles; the larger the time step, the more the solve lets them compress
SCENE = """
simulation:
  particle_radius: 0.025
  end_time: 1.0
  time_step: {initial: 0.002, max: 0.01, adaptive: false}
  precision: f64
  gravity: [0, 0, 0]
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.4, 0.4], velocity: [2.0, 0, 0]}
    - {min: [0.4, 0.0, 0.0], max: [0.8, 0.4, 0.4], velocity: [-2.0, 0, 0]}
output: {fps: 100}
"""
STEPS = 10
TIME_STEPS = [0.001, 0.0015, 0.002, 0.003, 0.004, 0.005, 0.006]
BAD = -0.001                                     # time_step.initial must be > 0: this run fails as it loads
SWEEP = f"""
scenes: [collide.yaml]
steps: {STEPS}
runs:
{chr(10).join(f"  - {{simulation.time_step.initial: {dt}}}" for dt in TIME_STEPS + [BAD])}
error: {{metric: density_error}}
directory: out
"""


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def swept(tmp_path_factory, client):
    from taichi_tube.sweep.engine import run_sweep
    where = tmp_path_factory.mktemp("sweep")
    (where / "collide.yaml").write_text(SCENE)
    (where / "sweep.yaml").write_text(SWEEP)
    sweep = load_sweep(where / "sweep.yaml").model_copy(update={"directory": where / "out"})
    outcome = run_sweep(sweep, client=client, log=lambda line: None)
    return sweep, outcome


def _summary(outcome):
    with open(outcome.directory / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_every_run_is_a_row_and_the_bad_one_is_recorded(swept):
    _, outcome = swept
    rows = _summary(outcome)
    assert len(rows) == 8 and outcome.status == "completed"
    assert [float(r["simulation.time_step.initial"]) for r in rows] == TIME_STEPS + [BAD]
    assert [r["status"] for r in rows] == ["completed"] * 7 + ["failed"]
    assert "simulation.time_step.initial" in rows[-1]["message"] and "> 0" in rows[-1]["message"]
    for row, dt in zip(rows[:7], TIME_STEPS):
        assert int(row["particles"]) == 2 * 7 ** 3 and int(row["steps"]) == STEPS
        assert float(row["simulated_time_s"]) == pytest.approx(STEPS * dt, rel=1e-12)    # fixed steps of dt
        assert row["taichi_threads"] == "1"                      # a worker's one thread is Taichi's
        manifest = json.loads((outcome.directory / row["directory"] / "manifest.json").read_text())
        assert manifest["config"]["simulation"]["time_step"]["initial"] == dt


def test_the_error_is_the_last_frames_compression(swept):
    """density_error, measured on the worker, is the mean of max(rho / rho0 - 1, 0) over the run's last frame."""
    _, outcome = swept
    for row in _summary(outcome)[:7]:
        folder = outcome.directory / row["directory"]
        last = sorted(folder.glob("fluid_*.vtu"))[-1]
        rho = meshio.read(last).point_data["density"]
        assert float(row["error"]) == pytest.approx(np.maximum(rho / 1000.0 - 1.0, 0.0).mean(), rel=1e-6, abs=1e-12)


def test_summary_plot_is_written(swept):
    _, outcome = swept
    png = (outcome.directory / "summary.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert (width, height) == (700, 500)


def test_resume_runs_only_what_did_not_finish(swept, client):
    """A run killed before it recorded its end (no sweep_run.json, no manifest) and the failed run are run
    again; the six others are read back, their folders untouched."""
    from taichi_tube.sweep.engine import run_sweep
    sweep, first = swept
    rows = _summary(first)
    killed = rows[2]["run"]
    for name in ("sweep_run.json", "manifest.json"):
        (first.directory / rows[2]["directory"] / name).unlink()
    kept = {r["run"]: os.stat(first.directory / r["directory"] / "manifest.json").st_mtime_ns
            for r in rows[:7] if r["run"] != killed}
    again = run_sweep(sweep, client=client, log=lambda line: None)
    assert sorted(again.ran) == sorted([killed, rows[-1]["run"]])
    assert sorted(again.skipped) == sorted(kept)
    assert [r["status"] for r in _summary(again)] == ["completed"] * 7 + ["failed"]
    for name, mtime in kept.items():
        assert os.stat(first.directory / "runs" / name / "manifest.json").st_mtime_ns == mtime


def test_runs_are_scenes_times_runs_times_grid(tmp_path):
    (tmp_path / "a.yaml").write_text(SCENE)
    (tmp_path / "b.yaml").write_text(SCENE)
    (tmp_path / "s.yaml").write_text("scenes: [a.yaml, b.yaml]\nset: [simulation.end_time=0.1]\n"
                                     "runs: [{boundary.order: 1}, {boundary.order: 2}]\n"
                                     "grid: {simulation.particle_radius: [0.03, 0.025, 0.02]}\n")
    specs = load_sweep(tmp_path / "s.yaml").run_specs(["fluid.density0=900"])
    assert len(specs) == 2 * 2 * 3 and len({s.name for s in specs}) == 12
    first = specs[0]
    assert first.overrides == ("simulation.end_time=0.1", "fluid.density0=900", "boundary.order=1",
                               "simulation.particle_radius=0.03")
    assert first.name.startswith("a__boundary.order=1__simulation.particle_radius=0.03-")


def test_bad_sweep_files_name_the_key(tmp_path, capsys):
    (tmp_path / "a.yaml").write_text(SCENE)
    cases = {"scenes: [a.yaml]\nstepz: 3\n": "stepz: unknown key; did you mean 'steps'?",
             "scenes: [a.yaml]\nerror: {metric: density_error, summary: steps}\n": "error: give exactly one of",
             "scenes: [a.yaml]\nerror: {metric: speed}\n": "error.metric: unknown metric 'speed'",
             "scenes: [missing.yaml]\n": "scenes[0]: file not found",
             "scenes: [a.yaml]\ngrid: {boundary.order: []}\n": "grid.boundary.order: has no values"}
    for text, message in cases.items():
        (tmp_path / "s.yaml").write_text(text)
        with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("?", r"\?")):
            load_sweep(tmp_path / "s.yaml")
    (tmp_path / "s.yaml").write_text("scenes: [a.yaml]\nruns: [{boundary.order: 1}, {boundary.order: 1}]\n")
    assert main(["sweep", str(tmp_path / "s.yaml")]) == 2
    assert "run 2" in capsys.readouterr().err and not (tmp_path / "outputs").exists()


def test_the_example_sweep_loads_every_run():
    """configs/sweeps/hydrostatic_methods.yaml, the README's example: 5 boundaries x 2 radii, each run's scene valid."""
    from taichi_tube.api import load_scene
    root = Path(__file__).resolve().parents[1]
    specs = load_sweep(root / "configs" / "sweeps" / "hydrostatic_methods.yaml").run_specs()
    assert len(specs) == 10
    scenes = [load_scene(s.scene, s.overrides) for s in specs]
    assert [(c.boundary.method, c.simulation.particle_radius) for c in scenes[:2]] == [("planar", 0.02), ("planar", 0.015)]
    assert {c.simulation.end_time for c in scenes} == {0.5}
