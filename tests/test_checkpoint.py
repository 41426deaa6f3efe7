"""Checkpoints and ``taichi-tube resume`` (taichi_tube/checkpoint.py).

The kill test runs a small scene (a box tank, water, a dynamic ball dropped into it; f64, adaptive step,
settling steps) in subprocesses on one CPU thread, where a run is deterministic: once uninterrupted, and
once killed with SIGKILL half-way through writing its second checkpoint, resumed, killed again after a
frame, resumed again to the end. Every frame, the .pvd series, the ball's trajectory and the manifest's
counts of the killed-and-resumed run must equal the uninterrupted run's exactly. The soft-body test
saves a soft ball's scene in memory, steps on, loads the saved state into the same objects and steps
again (into objects that have moved on, so any state left out shows): the two continuations must agree
within 1e-9 m and 1e-7 m/s (several threads: the coupling's atomic sums may reorder; measured: bitwise equal),
where zeroed soft-body velocities differ by 1.5e-3 m and a lost warm start by 7e-3 m after six steps.
"""
import json
import os
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

from taichi_tube import checkpoint, load_scene
from taichi_tube.io.vtk import OutputDirectory
from taichi_tube.sim import Simulation

KILLED_RUN = Path(__file__).with_name("killed_run.py")
EVERY, KEEP = 4, 2
RIGID_SCENE = f"""
simulation:
  particle_radius: 0.01
  end_time: 0.064
  time_step: {{initial: 0.002, max: 0.004, cfl: 0.4}}
  precision: f64
  relax_steps: 3
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.2, 0.1, 0.2]}}
solids:
  - {{name: tank, shape: box, center: [0.1, 0.15, 0.1], half_extents: [0.1, 0.15, 0.1], container: true}}
  - {{name: ball, shape: sphere, center: [0.1, 0.14, 0.1], radius: 0.03, dynamic: {{density: 500}}}}
output: {{fps: 250, checkpoint_every: {EVERY}, checkpoint_keep: {KEEP}}}
"""


def _cli(tmp, how, frame, *args):
    env = dict(os.environ, TI_CPU_MAX_NUM_THREADS="1")
    return subprocess.run([sys.executable, str(KILLED_RUN), how, str(frame), *args, "--no-progress"], cwd=tmp,
                          env=env, capture_output=True, text=True, timeout=600)


def _pvd(path):
    return [(d.attrib["timestep"], d.attrib["file"]) for d in ET.parse(path).getroot().find("Collection")]


def _names(directory):
    return [p.name for p in checkpoint.listing(directory)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kill")
    (tmp / "drop.yaml").write_text(RIGID_SCENE)
    reference = _cli(tmp, "never", 0, "run", "drop.yaml", "--out", "reference")
    assert reference.returncode == 0, reference.stderr
    first = _cli(tmp, "in-checkpoint", 2 * EVERY, "run", "drop.yaml", "--out", "killed")
    after_first = {"names": _names(tmp / "killed"), "temps": sorted(p.name for p in (tmp / "killed").glob(".*.tmp")),
                   "frames": sorted(p.name for p in (tmp / "killed").glob("fluid_*.vtu"))}
    second = _cli(tmp, "after-frame", 3 * EVERY + 1, "resume", "killed")
    after_second = {"names": _names(tmp / "killed"), "temps": sorted(p.name for p in (tmp / "killed").glob(".*.tmp"))}
    third = _cli(tmp, "never", 0, "resume", "killed")
    return dict(tmp=tmp, first=first, after_first=after_first, second=second, after_second=after_second, third=third)


def test_sigkill_mid_checkpoint_leaves_the_previous_checkpoint_and_a_temp_file_resume_ignores(runs):
    assert runs["first"].returncode == -signal.SIGKILL
    assert runs["after_first"]["names"] == [f"checkpoint_{EVERY:05d}.npz"]
    assert len(runs["after_first"]["temps"]) == 1 and runs["after_first"]["temps"][0].startswith(
        f".checkpoint_{2 * EVERY:05d}.npz.")
    # frames 0..2 EVERY were written before the kill: those after the checkpoint are written again
    assert runs["after_first"]["frames"] == [f"fluid_{k:05d}.vtu" for k in range(2 * EVERY + 1)]
    assert f"resuming from checkpoint_{EVERY:05d}.npz" in runs["second"].stdout
    assert runs["second"].returncode == -signal.SIGKILL
    # the resumed run wrote checkpoints 2 EVERY and 3 EVERY, kept the newest KEEP, removed the partial temp file
    assert runs["after_second"] == {"names": [f"checkpoint_{k * EVERY:05d}.npz" for k in (2, 3)], "temps": []}
    assert runs["third"].returncode == 0, runs["third"].stderr
    assert f"resuming from checkpoint_{3 * EVERY:05d}.npz" in runs["third"].stdout


def test_killed_and_resumed_run_equals_the_uninterrupted_one_bitwise(runs):
    ref, res = runs["tmp"] / "reference", runs["tmp"] / "killed"
    for series in ("fluid", "solid_ball", "solid_tank"):
        frames = _pvd(ref / f"{series}.pvd")
        assert _pvd(res / f"{series}.pvd") == frames           # every frame once, same times, same files
        assert sorted(p.name for p in res.glob(f"{series}_*.vtu")) == sorted(f for _, f in frames)
        for _, name in frames:
            a, b = meshio.read(ref / name), meshio.read(res / name)
            assert np.array_equal(a.points, b.points), name
            assert a.point_data.keys() == b.point_data.keys()
            for key in a.point_data:
                assert np.array_equal(a.point_data[key], b.point_data[key]), (name, key)
    assert len(_pvd(ref / "fluid.pvd")) > 3 * EVERY + 2            # the run went on well past the last kill
    assert (res / "scene.pvd").read_text() == (ref / "scene.pvd").read_text()
    assert (res / "rigid_bodies.csv").read_text() == (ref / "rigid_bodies.csv").read_text()
    summary_ref = json.loads((ref / "manifest.json").read_text())["config"]["summary"]
    summary_res = json.loads((res / "manifest.json").read_text())["config"]["summary"]
    for key in ("steps", "simulated_time_s", "frames", "pushed_out_particles", "pushed_out_moves",
                "mean_pressure_iterations", "mean_divergence_iterations", "particles_inside_solids_at_end"):
        assert summary_res[key] == summary_ref[key], key
    assert summary_res["resumed_from"]["checkpoint"] == f"checkpoint_{3 * EVERY:05d}.npz"
    assert summary_res["status"] == "completed"


def test_a_checkpoint_holds_the_dynamic_body_and_the_clock(runs):
    ckpt = checkpoint.Checkpoint(runs["tmp"] / "killed" / f"checkpoint_{3 * EVERY:05d}.npz")
    meta, arrays = ckpt.meta, ckpt.arrays
    assert meta["frame"] == 3 * EVERY and meta["time"] >= 3 * EVERY / 250.0 - 1e-9
    assert meta["plain"]["simulation"]["steps"] == meta["steps"] > 0
    rows = [r for r in meta["output"]["csv_rows"] if r[1] == "ball"]
    assert len(rows) == 3 * EVERY + 1
    # the CSV row of the checkpoint's frame is the saved body state (centre of mass, velocity)
    assert rows[-1][0] == meta["time"]
    x, v = arrays["plain/rigid/x"][0], arrays["plain/rigid/v"][0]
    assert np.array_equal(rows[-1][2:5], x) and np.array_equal(rows[-1][9:12], v) and np.any(v != 0.0)
    n = int(arrays["particles/n"])
    assert np.any(arrays["particles/stiffness"][:n] != 0.0)      # DFSPH's warm start
    assert json.loads(json.dumps(meta["scene"]))["output"]["checkpoint_every"] == EVERY


def test_resume_refuses_clearly_without_a_checkpoint_or_past_the_end(runs, tmp_path, capsys):
    from taichi_tube.__main__ import main
    assert main(["resume", str(tmp_path), "--no-progress"]) == 2
    assert "no checkpoint_NNNNN.npz here" in capsys.readouterr().err
    killed = str(runs["tmp"] / "killed")
    assert main(["resume", killed, "--end-time", "0.01", "--no-progress"]) == 2
    assert "already at the end time 0.01 s; give --end-time beyond it" in capsys.readouterr().err
    assert main(["resume", killed, "--end-time", "nan", "--no-progress"]) == 2
    assert "--end-time: must be a finite number > 0" in capsys.readouterr().err


# ----------------------------------------------------------------------------- atomicity (no simulation)

def _fake(directory, frame):
    meta = {"format": checkpoint.FORMAT, "time": 0.1 * frame, "frame": frame}
    checkpoint._write_durably(checkpoint.path_for(directory, frame), {"meta": np.array(json.dumps(meta)),
                                                                      "x": np.arange(1000.0)})


def test_a_failed_write_leaves_no_file_and_the_older_checkpoint_intact(tmp_path, monkeypatch):
    _fake(tmp_path, 4)
    before = (tmp_path / "checkpoint_00004.npz").read_bytes()

    def half_then_fail(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")
    monkeypatch.setattr(np, "savez", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        _fake(tmp_path, 8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint_00004.npz"]
    assert (tmp_path / "checkpoint_00004.npz").read_bytes() == before


def test_resume_ignores_partial_temp_files_and_skips_an_unreadable_checkpoint(tmp_path):
    _fake(tmp_path, 4)
    (tmp_path / ".checkpoint_00008.npz.k3j9.tmp").write_bytes(b"PK\x03\x04 a killed write")
    assert _names(tmp_path) == ["checkpoint_00004.npz"]
    (tmp_path / "checkpoint_00012.npz").write_bytes((tmp_path / "checkpoint_00004.npz").read_bytes()[:100])
    logged = []
    found = checkpoint.latest(tmp_path, log=logged.append)
    assert found.path.name == "checkpoint_00004.npz" and found.time == pytest.approx(0.4)
    assert len(logged) == 1 and "checkpoint_00012.npz cannot be read" in logged[0]
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.latest(tmp_path / "elsewhere")


def test_a_new_run_removes_old_checkpoints_and_their_temp_files(tmp_path):
    _fake(tmp_path, 4)
    (tmp_path / ".checkpoint_00008.npz.k3j9.tmp").write_bytes(b"partial")
    (tmp_path / "notes_checkpoint.npz").write_bytes(b"the user's")
    OutputDirectory(tmp_path).start()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes_checkpoint.npz"]


@pytest.mark.parametrize("override", ["output.checkpoint_every=0", "output.checkpoint_every=-3",
                                      "output.checkpoint_keep=0"])
def test_checkpoint_settings_are_validated(tmp_path, override):
    from taichi_tube.config import ConfigError
    path = tmp_path / "drop.yaml"
    path.write_text(RIGID_SCENE)
    key, value = override.split("=")
    with pytest.raises(ConfigError, match=f"{key}: must be >= 1 \\(got {value}\\)"):
        load_scene(path, [override])


# ----------------------------------------------------------------------------- soft bodies (in memory)

SOFT_SCENE = """
simulation:
  particle_radius: 0.01
  end_time: 1.0
  time_step: {initial: 0.002, max: 0.002, adaptive: false}
  precision: f64
  relax_steps: 10         # the block overlaps the ball: settle a little (not the automatic rounds to rest)
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.2, 0.08, 0.2]}
solids:
  - {name: tank, shape: box, center: [0.1, 0.1, 0.1], half_extents: [0.1, 0.1, 0.1], container: true}
  - name: ball
    shape: soft
    material: {density: 600, youngs_modulus: 2.0e+5, poisson_ratio: 0.3, damping: 5}
    tets: {from_surface: {procedural: {kind: icosphere, radius: 0.04, subdivisions: 2}, cell_size: 0.04}}
    translation: [0.1, 0.1, 0.1]
    substeps: 5
"""


def _soft_state(sim):
    bodies, meshes = sim.parts.soft.bodies, sim.parts.solids.meshes
    return {"x": sim.particles.x.to_numpy(), "v": sim.particles.v.to_numpy(), "tets": bodies.positions(0),
            "tet_v": bodies.velocities(0), "surface": meshes.vertices(sim.parts.solids.mesh_of[1]),
            "time": sim.time, "steps": sim.steps}


def test_soft_body_state_restored(tmp_path):
    path = tmp_path / "soft.yaml"
    path.write_text(SOFT_SCENE)
    sim = Simulation(load_scene(path))
    for _ in range(6):
        sim.step()
    meta, arrays = checkpoint.gather(sim)
    meta = json.loads(json.dumps(meta, default=checkpoint._json_default))
    arrays = {key: value.copy() for key, value in arrays.items()}
    saved = _soft_state(sim)
    for _ in range(6):
        sim.step()
    first = _soft_state(sim)
    checkpoint.scatter(sim, meta, arrays)
    restored = _soft_state(sim)
    for _ in range(6):
        sim.step()
    second = _soft_state(sim)
    moved = np.max(np.abs(first["tets"] - saved["tets"]))
    assert moved > 1e-5                                          # the six steps did move the ball
    for key in ("x", "v", "tets", "tet_v", "surface"):
        assert np.array_equal(restored[key], saved[key]), key   # the render surface rebuilt from the tets too
        bound = 1e-9 if key in ("x", "tets", "surface") else 1e-7
        assert np.max(np.abs(second[key] - first[key])) < bound, key
    assert (second["time"], second["steps"]) == (first["time"], first["steps"])
