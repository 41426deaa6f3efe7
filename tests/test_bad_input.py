"""Bad input through the command line (issue 11, classes 5-10): a non-zero exit, one short message
naming the key, file or step and the fix, nothing written, the user's files untouched."""
import os

import numpy as np
import pytest

from taichi_tube.__main__ import main

SCENE = """
simulation:
  particle_radius: 0.05
  end_time: 0.02
  precision: f64            # the tests' Taichi session (conftest.py): a run keeps it
fluid:
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.4, 0.4]}
solids:
  - {name: tank, shape: box, center: [0.2, 0.3, 0.2], half_extents: [0.3, 0.4, 0.3], container: true}
"""

# nine levels of nine references: a repr of the value would print 9^9 items
ALIAS_BOMB = "\n".join(["b0: &b0 [x, x, x, x, x, x, x, x, x]"]
                       + [f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9)}]" for i in range(1, 9)])


def _cli(tmp_path, monkeypatch, capsys, argv, scene=SCENE, file_name="scene.yaml"):
    """Run the CLI in tmp_path on ``scene`` written to ``file_name``; returns (exit code, stdout + stderr)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / file_name).write_text(scene, encoding="utf-8")
    code = main([argv[0], file_name, *argv[1:]])
    out = capsys.readouterr()
    return code, out.out + out.err


# (id, extra CLI arguments after `validate|run scene.yaml`, scene text or None for SCENE, words the message must hold)
BAD = [
    ("bool_as_int", ["validate", "--set", "simulation.solver.max_iterations=true"], None,
     ["simulation.solver.max_iterations", "not a yes/no value"]),
    ("yes_as_end_time", ["validate"], SCENE.replace("end_time: 0.02", "end_time: yes"),
     ["simulation.end_time", "not a yes/no value"]),
    ("bool_in_vector", ["validate", "--set", "simulation.gravity=[0, on, 0]"], None,
     ["simulation.gravity", "not a yes/no value"]),
    ("bool_in_optional_vector", ["validate", "--set", "solids[0].rotation_deg=[0, yes, 0]"], None,
     ["solids[0].rotation_deg", "not a yes/no value"]),
    ("bool_as_literal_int", ["validate", "--set", "boundary.order=true"], None, ["boundary.order", "yes/no"]),
    ("xsph_above_one", ["validate", "--set", "simulation.viscosity.coefficient=1000"], None,
     ["simulation.viscosity.coefficient", "<= 1"]),
    ("coinciding_blocks", ["validate", "--set", "fluid.blocks=[{min: [0, 0, 0], max: [0.4, 0.4, 0.4]}, "
                                                "{min: [0, 0, 0], max: [0.4, 0.4, 0.4]}]"], None,
     ["fluid.blocks[1]", "overlaps fluid.blocks[0]", "touch"]),
    ("overlapping_blocks", ["validate", "--set", "fluid.blocks=[{min: [0, 0, 0], max: [0.3, 0.4, 0.4]}, "
                                                 "{min: [0.2, 0, 0], max: [0.4, 0.4, 0.4]}]"], None,
     ["fluid.blocks[1]", "overlaps fluid.blocks[0]"]),
    ("coinciding_particles", ["validate", "--set", "fluid.particles=[{position: [2, 2, 2]}, {position: [3, 2, 2]}, "
                                                   "{position: [2, 2, 2]}]"], None,
     ["fluid.particles[2]", "same position as fluid.particles[0]"]),
    ("end_time_nan", ["run", "--end-time", "nan"], None, ["--end-time", "finite"]),
    ("end_time_inf", ["run", "--end-time", "inf"], None, ["--end-time", "finite"]),
    ("density_huge", ["validate", "--set", "fluid.density0=1.0e30"], None, ["fluid.density0", "<="]),
    ("arch_gpu", ["validate", "--set", "simulation.arch=gpu"], None, ["simulation.arch", "did you mean 'cuda'"]),
    ("long_solid_name", ["validate", "--set", f"solids[0].name={'t' * 300}"], None,
     ["solids[0].name", "at most 100"]),
    # resources (estimates from the counts alone: each is beyond any machine or the i32 indices)
    ("domain_200_m", ["validate", "--set", "simulation.domain={min: [-100, -100, -100], max: [100, 100, 100]}"],
     None, ["simulation.domain", "1e+09 neighbour cells", "more than 134,217,728"]),
    ("eight_billion_particles", ["run", "--set", "simulation.particle_radius=1.0e-4"], None,
     ["simulation.particle_radius", "about 7.99e+09 particles", "raise the radius"]),
    ("mesh_grid_spacing_1e-5", ["validate", "--set", "solids=[{name: ball, shape: mesh, grid: {spacing: 1.0e-5}, "
                                                     "procedural: {kind: icosphere, radius: 0.5}, "
                                                     "translation: [3, 3, 3]}]"], None,
     ["solids[0].grid.spacing", "nodes", "give a larger spacing"]),
    ("alias_bomb_unknown_key", ["validate"], ALIAS_BOMB + "\n" + SCENE, ["b8", "unknown key"]),
    ("alias_bomb_as_value", ["validate"], ALIAS_BOMB + "\n" + SCENE.replace("end_time: 0.02", "end_time: *b8"),
     ["simulation.end_time", "expected a number"]),
]


@pytest.mark.parametrize("argv, scene, words", [row[1:] for row in BAD], ids=[row[0] for row in BAD])
def test_bad_input_is_one_line_naming_the_key(tmp_path, monkeypatch, capsys, argv, scene, words):
    code, text = _cli(tmp_path, monkeypatch, capsys, argv, scene or SCENE)
    assert code != 0
    assert "Traceback" not in text
    for word in words:
        assert word in text, (word, text)
    assert max(len(line) for line in text.splitlines()) < 400      # short: no value dumped whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.yaml"]   # nothing written


@pytest.mark.parametrize("file_name, name", [("my scene.yaml", "my_scene"), ("scène_eau.yaml", "scene_eau")])
def test_scene_file_name_gives_a_safe_scene_name(tmp_path, monkeypatch, capsys, file_name, name):
    code, text = _cli(tmp_path, monkeypatch, capsys, ["validate"], file_name=file_name)
    assert code == 0, text
    assert f"{file_name}: scene {name!r} is valid" in text


def _write_nan_box(path):
    """A unit cube as OBJ text with one NaN coordinate."""
    corners = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + [f"f {a + 1} {b + 1} {c + 1}\nf {a + 1} {c + 1} {d + 1}"
                                                        for a, b, c, d in quads]
    path.write_text("\n".join(lines).replace("v 0 0 0", "v nan 0 0", 1) + "\n")


MESH_FILES = {
    "garbage.stl": lambda p: p.write_bytes(b"\x00\xff not a mesh \x13" * 50),
    "nan.obj": _write_nan_box,
    "folder.obj": lambda p: p.mkdir(),
}
BAD_MESHES = [("garbage.stl", ["solids[0].file", "not a valid STL file"]),
              ("nan.obj", ["solids[0].file", "NaN or infinite"]),
              ("folder.obj", ["solids[0].file", "is a folder"])]


@pytest.mark.parametrize("file_name, words", BAD_MESHES, ids=[row[0] for row in BAD_MESHES])
def test_bad_mesh_file_says_what_is_wrong(tmp_path, monkeypatch, capsys, file_name, words):
    MESH_FILES[file_name](tmp_path / file_name)
    scene = SCENE.replace("solids:\n", f"solids:\n  - {{name: m, shape: mesh, file: {file_name}, "
                                       f"translation: [3, 3, 3]}}\n")
    code, text = _cli(tmp_path, monkeypatch, capsys, ["validate"], scene)
    assert code != 0
    assert "Traceback" not in text and "watertight" not in text and "not found" not in text
    for word in words:
        assert word in text, (word, text)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["scene.yaml", file_name])


def test_validate_reports_the_resource_estimate(tmp_path, monkeypatch, capsys):
    code, text = _cli(tmp_path, monkeypatch, capsys, ["validate"])
    assert code == 0, text
    # 0.4 m blocks at 2r = 0.1 m: 3 particles per axis; domain [-0.5, 0.9] x [-0.5, 1.1] x [-0.5, 0.9] / h = 0.2 m
    assert f"resources: ~27 particles, {7 * 8 * 7} neighbour cells" in text


def test_crushed_fluid_stops_naming_the_step_and_region(tmp_path, monkeypatch, capsys):
    """120 particles within 1 cm (h = 0.2 m): each has 119 neighbours, more than the lists' 96."""
    rng = np.random.default_rng(3)
    cluster = 2.0 + rng.uniform(-0.005, 0.005, size=(120, 3))
    singles = ", ".join(f"{{position: [{x:.6f}, {y:.6f}, {z:.6f}]}}" for x, y, z in cluster)
    scene = SCENE.split("solids:")[0] + f"  particles: [{singles}]\n"
    code, text = _cli(tmp_path, monkeypatch, capsys, ["run", "--steps", "2", "--no-progress", "--out", "out"], scene)
    assert code == 1
    assert "Traceback" not in text
    assert "step 1 (t = 0 s): the fluid is crushed: 120 particles in (1.99" in text, text
    assert "up to 119 neighbours within h" in text and "3.7 times the 33 of fluid at rest" in text, text


NO_SOLIDS = SCENE.split("solids:")[0]


@pytest.mark.parametrize("make, out, words", [
    (lambda d: (d / "afile").write_text("mine"), "afile/out", ["--out", "lies under", "which is a file"]),
    (lambda d: (d / "afile").write_text("mine"), "afile", ["--out", "exists and is not a folder"]),
    (lambda d: [(d / "out").mkdir(), (d / "out" / "fluid_00000.vtu").write_text("mine"),
                (d / "out" / "fluid.pvd").write_text("mine")], "out",
     ["--out", "2 file(s) named like this run's outputs", "--overwrite"]),
    (lambda d: None, "x" * 300 + "/out", ["--out", "has 300 bytes, more than the 255"]),
], ids=["under_a_file", "on_a_file", "foreign_frames", "name_too_long"])
def test_unusable_output_folder_is_refused_before_building(tmp_path, monkeypatch, capsys, make, out, words):
    make(tmp_path)
    before = {p: p.read_text() for p in tmp_path.rglob("*") if p.is_file()}
    code, text = _cli(tmp_path, monkeypatch, capsys, ["run", "--steps", "1", "--no-progress", "--out", out], NO_SOLIDS)
    assert code == 2 and "Traceback" not in text
    for word in words:
        assert word in text, (word, text)
    assert "skipped:" not in text                     # refused before the solver was built
    after = {p: p.read_text() for p in tmp_path.rglob("*") if p.is_file() and p.name != "scene.yaml"}
    assert after == before                            # the user's files untouched, nothing added


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_output_folder_is_refused(tmp_path, monkeypatch, capsys):
    (tmp_path / "locked").mkdir(mode=0o555)
    code, text = _cli(tmp_path, monkeypatch, capsys, ["run", "--steps", "1", "--no-progress", "--out", "locked/out"],
                      NO_SOLIDS)
    assert code == 2 and "Traceback" not in text and "permission denied" in text


def test_rerun_keeps_the_users_own_files(tmp_path, monkeypatch, capsys):
    """A second run into a folder replaces the first run's files (its manifest lists them) and keeps the
    user's .vtu / .pvd files that merely look like outputs."""
    argv = ["run", "--steps", "2", "--no-progress", "--out", "out", "--set", "output.fps=1000"]
    code, text = _cli(tmp_path, monkeypatch, capsys, argv, NO_SOLIDS)
    assert code == 0, text
    first = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert "fluid_00002.vtu" in first                 # frames at t = 0, dt, 2 dt
    mine = {"mine_00000.vtu": "my frame", "mine.pvd": "my series", "notes.txt": "notes"}
    for name, text_ in mine.items():
        (tmp_path / "out" / name).write_text(text_)
    code, text = _cli(tmp_path, monkeypatch, capsys, [*argv[:2], "1", *argv[3:]], NO_SOLIDS)
    assert code == 0, text
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert "fluid_00002.vtu" not in names and "fluid_00001.vtu" in names          # the first run's third frame went
    assert all((tmp_path / "out" / name).read_text() == text_ for name, text_ in mine.items())


def test_unwritable_home_and_missing_gpu_run_on_and_say_so(tmp_path):
    """HOME a file (Taichi's kernel cache cannot be made: it crashed at exit) and --arch cuda: the run
    completes, warns, and its manifest records the arch Taichi ran on. In a fresh process: Taichi is
    initialised once per process."""
    import json
    import subprocess
    import sys
    (tmp_path / "home").write_text("a file, not a folder")
    (tmp_path / "scene.yaml").write_text(NO_SOLIDS)
    env = {k: v for k, v in os.environ.items() if k != "TAICHI_TUBE_CACHE_DIR"} | {"HOME": str(tmp_path / "home")}
    proc = subprocess.run([sys.executable, "-m", "taichi_tube", "run", "scene.yaml", "--steps", "2", "--no-progress",
                           "--out", "out", "--arch", "cuda"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "Traceback" not in text
    assert "warning: the kernel cache folder ~/.cache/taichi cannot be written" in text
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    ran_on = "cuda" if "Starting on arch=cuda" in text else "cpu"       # Taichi's own start-up line
    assert manifest["config"]["simulation"]["arch"] == ran_on
    if ran_on == "cpu":
        assert "warning: simulation.arch: cuda is not available on this machine; Taichi runs on cpu" in text
