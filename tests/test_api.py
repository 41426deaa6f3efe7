"""The Python API (taichi_tube/api.py): the README's example runs as printed, and what it writes and returns is
the simulation's state. One Simulation for the module (175 particles)."""
import json
import re
import shutil
from pathlib import Path

import meshio
import numpy as np
import pytest

import taichi_tube as tt

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The README's "Python API" block, executed in a folder holding configs/dam_break.yaml."""
    where = tmp_path_factory.mktemp("api")
    (where / "configs").mkdir()
    shutil.copy(ROOT / "configs" / "dam_break.yaml", where / "configs")
    code = re.search(r"## Python API.*?```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    namespace: dict = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(where)
        exec(compile(code, "README.md", "exec"), namespace)
    return where / "outputs" / "api_example", namespace


def test_example_reads_the_particles_of_the_overridden_scene(example):
    _, ns = example
    sim, state = ns["sim"], ns["state"]
    # dam_break.yaml's block 0.6 x 0.8 x 0.6 m at r = 0.05: round(L / 2r) - 1 = 5, 7, 5 particles per axis
    assert len(state["position"]) == 5 * 7 * 5
    assert set(state) == {"position", "velocity", "density"}
    assert all(a.shape == (175, 3) for a in (state["position"], state["velocity"])) and state["density"].shape == (175,)
    assert sim.steps == 30 and sim.scene.boundary.order == 1
    assert np.array_equal(state["velocity"], sim.particles.to_numpy(["v"])["v"])


def test_example_output_is_the_state_it_stepped(example):
    out, ns = example
    frames = re.findall(r'file="(fluid_\d+\.vtu)"', (out / "fluid.pvd").read_text())
    assert len(frames) == 4                                  # one before and one after each of the 3 sim.run calls
    last = meshio.read(out / frames[-1])
    np.testing.assert_allclose(last.points, ns["state"]["position"], rtol=0, atol=1e-12)
    manifest = json.loads((out / "manifest.json").read_text())
    summary = manifest["config"]["summary"]
    assert summary["steps"] == 30 and summary["frames"] == 4 and summary["particles"] == 175
    assert manifest["config"]["simulation"]["particle_radius"] == 0.05
    assert manifest["config"]["simulation"]["precision"] == "f64"     # what ran: the test session's Taichi
    assert (out / "scene.pvd").exists() and (out / "solid_tank.pvd").exists()


def test_run_stops_at_the_end_time(example):
    sim = example[1]["sim"]
    start = sim.time
    taken = sim.run(end_time=start + 0.01)
    assert taken >= 1 and sim.time >= start + 0.01 - 1e-12 and sim.time - sim.last_dt < start + 0.01
    with pytest.raises(ValueError, match="steps or end_time"):
        sim.run(steps=1, end_time=1.0)
    with pytest.raises(ValueError, match="unknown name.*'speed'"):
        sim.fields("speed")


def test_mapping_overrides_are_the_cli_strings():
    path = ROOT / "configs" / "dam_break.yaml"
    as_mapping = tt.load_scene(path, {"boundary.order": 0, "solids[0].name": "bath", "simulation.gravity": [0, 0, -9.81]})
    as_strings = tt.load_scene(path, ["boundary.order=0", "solids[0].name=bath", "simulation.gravity=[0,0,-9.81]"])
    assert as_mapping == as_strings
    assert as_mapping.boundary.order == 0 and as_mapping.solids[0].name == "bath"
    assert as_mapping.simulation.gravity == (0, 0, -9.81)
    with pytest.raises(tt.ConfigError, match="simulation.particle_radius"):
        tt.load_scene(path, {"simulation.particle_radius": -1})
    assert "~175 fluid particles" in tt.validate(path, {"simulation.particle_radius": 0.05})
