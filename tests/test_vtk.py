"""Frame export: .vtu round trip, the .pvd index, atomic writes, the output directory, the manifest."""
import json
import platform
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from taichi_tube.io import vtk
from taichi_tube.io.vtk import (MeshSeriesWriter, OutputDirectory, OutputDirectoryError, SeriesWriter,
                                package_versions, write_manifest)


def frame_fields(rng, n, dtype):
    return {"velocity": rng.normal(size=(n, 3)).astype(dtype), "density": rng.uniform(900, 1100, n).astype(dtype),
            "rho_b": rng.uniform(0, 1, n), "cell": rng.integers(0, 50, n).astype(np.int32)}


def pvd_frames(path):
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    return [(float(d.get("timestep")), d.get("file")) for d in root.find("Collection").findall("DataSet")]


def temp_files(directory):
    return [p.name for p in directory.iterdir() if p.name.endswith(vtk.TEMP_SUFFIX)]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_point_cloud_round_trip(tmp_path, rng, dtype):
    points = rng.uniform(-1, 1, size=(37, 3)).astype(dtype)
    data = frame_fields(rng, 37, dtype)
    path = SeriesWriter(tmp_path, "fluid").write_frame(0.0, points, data)
    assert path == tmp_path / "fluid_00000.vtu"
    back = meshio.read(path)
    np.testing.assert_array_equal(back.points, points)
    assert set(back.point_data) == set(data)
    for name, values in data.items():
        assert back.point_data[name].dtype == values.dtype
        np.testing.assert_array_equal(back.point_data[name], values)
    (block,) = back.cells
    assert block.type == "vertex"
    np.testing.assert_array_equal(block.data.ravel(), np.arange(37))


def test_surface_round_trip(tmp_path, rng):
    verts = rng.uniform(size=(5, 3))
    faces = np.array([[0, 1, 2], [0, 2, 3], [1, 3, 4]])
    writer = MeshSeriesWriter(tmp_path, "ball")
    path = writer.write_frame(0.5, verts, faces, {"speed": np.arange(5.0)})
    back = meshio.read(path)
    np.testing.assert_array_equal(back.points, verts)
    np.testing.assert_array_equal(back.cells_dict["triangle"], faces)
    np.testing.assert_array_equal(back.point_data["speed"], np.arange(5.0))
    assert pvd_frames(tmp_path / "ball.pvd") == [(0.5, "ball_00000.vtu")]
    with pytest.raises(ValueError, match="faces"):
        writer.write_frame(1.0, verts, np.array([[0, 1, 5]]))


def test_pvd_lists_frames_in_order_with_times(tmp_path, rng):
    writer = SeriesWriter(tmp_path, "fluid")
    times = [0.0, 0.04, 0.08, 1.0 / 3.0]
    for t in times:
        writer.write_frame(t, rng.uniform(size=(4, 3)), {"density": np.ones(4)})
        listed = pvd_frames(tmp_path / "fluid.pvd")          # valid after every frame
        assert [ft for ft, _ in listed] == times[:len(listed)]
    assert listed == [(t, f"fluid_{k:05d}.vtu") for k, t in enumerate(times)]
    assert all((tmp_path / name).is_file() for _, name in listed)
    assert temp_files(tmp_path) == []
    with pytest.raises(ValueError, match="increasing"):
        writer.write_frame(times[-1], rng.uniform(size=(4, 3)))


def test_files_get_the_usual_permissions(tmp_path, rng):
    (tmp_path / "plain.txt").write_text("")
    path = SeriesWriter(tmp_path, "fluid").write_frame(0.0, rng.uniform(size=(2, 3)))
    assert path.stat().st_mode == (tmp_path / "plain.txt").stat().st_mode
    assert (tmp_path / "fluid.pvd").stat().st_mode == (tmp_path / "plain.txt").stat().st_mode


def test_bad_arrays_are_refused_before_writing(tmp_path, rng):
    writer = SeriesWriter(tmp_path, "fluid")
    with pytest.raises(ValueError, match=r"point_data\['velocity'\]"):
        writer.write_frame(0.0, rng.uniform(size=(4, 3)), {"velocity": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="points"):
        writer.write_frame(0.0, rng.uniform(size=(4, 2)))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="series_name"):
        SeriesWriter(tmp_path, "../escape")


def test_interrupted_frame_leaves_previous_frames_and_pvd_valid(tmp_path, rng, monkeypatch):
    writer = SeriesWriter(tmp_path, "fluid")
    for t in (0.0, 0.1):
        writer.write_frame(t, rng.uniform(size=(6, 3)), {"density": rng.uniform(size=6)})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    real_write = meshio.write

    def dies_half_way(filename, mesh, **kwargs):
        with open(filename, "wb") as f:
            f.write(b"<?xml version=\"1.0\"?><VTKFile")           # a torn, partial file
        raise KeyboardInterrupt

    monkeypatch.setattr(meshio, "write", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        writer.write_frame(0.2, rng.uniform(size=(6, 3)), {"density": rng.uniform(size=6)})
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before      # nothing new, nothing changed
    assert pvd_frames(tmp_path / "fluid.pvd") == [(0.0, "fluid_00000.vtu"), (0.1, "fluid_00001.vtu")]
    for _, name in pvd_frames(tmp_path / "fluid.pvd"):
        assert len(meshio.read(tmp_path / name).points) == 6

    # the index failing after the frame was written: the frame is withdrawn with it
    monkeypatch.setattr(meshio, "write", real_write)
    def disk_full(frames):
        raise OSError("disk full")

    monkeypatch.setattr(vtk, "_pvd_text", disk_full)
    with pytest.raises(OSError):
        writer.write_frame(0.2, rng.uniform(size=(6, 3)))
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before

    # the next frame takes the number that failed
    monkeypatch.undo()
    assert writer.write_frame(0.2, rng.uniform(size=(6, 3))).name == "fluid_00002.vtu"
    assert [t for t, _ in pvd_frames(tmp_path / "fluid.pvd")] == [0.0, 0.1, 0.2]
    assert temp_files(tmp_path) == []


def test_output_directory_is_created_only_on_start(tmp_path):
    out = OutputDirectory(tmp_path / "outputs" / "scene")
    assert not (tmp_path / "outputs").exists()
    with pytest.raises(RuntimeError, match="start"):
        out.series("fluid")
    assert not (tmp_path / "outputs").exists()
    assert out.start() == tmp_path / "outputs" / "scene" and out.path.is_dir()
    out.series("fluid")
    with pytest.raises(ValueError, match="already used"):
        out.mesh_series("fluid")


def test_new_run_clears_the_previous_runs_files_only(tmp_path, rng):
    first = OutputDirectory(tmp_path)
    first.start(["fluid", "old_solid"])
    fluid = first.series("fluid")
    for t in (0.0, 0.1, 0.2):
        fluid.write_frame(t, rng.uniform(size=(3, 3)))
    first.mesh_series("old_solid").write_frame(0.0, rng.uniform(size=(3, 3)), np.array([[0, 1, 2]]))
    first.write_scene()
    (tmp_path / "checkpoint_00002.npz").write_text("a checkpoint the run lists")
    outputs = dict(first.listing(), checkpoints=["checkpoint_00002.npz"])
    write_manifest(tmp_path, {}, {}, [], versions={}, outputs=outputs)
    (tmp_path / ".fluid_00003.vtu.abc.tmp").write_text("left by a killed run")
    mine = {"notes.txt": "mine", "mine_00000.vtu": "my frame", "mine.pvd": "my series", "fluid_a.pvd": "mine too"}
    for name, text in mine.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "frames_keep").mkdir()

    second = OutputDirectory(tmp_path)
    second.start(["fluid"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["frames_keep", *mine])
    assert all((tmp_path / name).read_text() == text for name, text in mine.items())      # untouched
    second.series("fluid").write_frame(0.0, rng.uniform(size=(3, 3)))
    assert pvd_frames(tmp_path / "fluid.pvd") == [(0.0, "fluid_00000.vtu")]
    assert not (tmp_path / "fluid_00001.vtu").exists()


def test_files_named_like_a_runs_that_no_manifest_lists_are_refused(tmp_path, rng):
    """A user's fluid_00000.vtu (or a killed run's frames, which no manifest lists): refused, untouched;
    replaced only with overwrite."""
    (tmp_path / "fluid_00000.vtu").write_text("mine")
    (tmp_path / "scene.pvd").write_text("mine too")
    with pytest.raises(OutputDirectoryError, match="2 file.*fluid_00000.vtu.*--overwrite"):
        OutputDirectory(tmp_path).start(["fluid"])
    assert (tmp_path / "fluid_00000.vtu").read_text() == "mine" and (tmp_path / "scene.pvd").read_text() == "mine too"
    (tmp_path / "scene.pvd").unlink()
    out = OutputDirectory(tmp_path)
    out.start([])                                   # a run announcing no fluid series passes ...
    with pytest.raises(OutputDirectoryError, match="fluid_00000.vtu"):
        out.series("fluid")                         # ... until it claims one
    OutputDirectory(tmp_path, overwrite=True).start(["fluid"])
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_scene_pvd_lists_each_series_latest_frame_at_every_time(tmp_path, rng):
    """Fluid at 0, 0.1, 0.2; a moving solid from 0.1 on; a static solid once at 0: at each time every
    series that has begun lists the frame current then (ParaView reads only entries of timestep t)."""
    out = OutputDirectory(tmp_path)
    out.start()
    fluid, moving, static = out.series("fluid"), out.mesh_series("solid_a"), out.mesh_series("solid_b")
    tri = np.array([[0, 1, 2]])
    static.write_frame(0.0, rng.uniform(size=(3, 3)), tri)
    for t in (0.0, 0.1, 0.2):
        fluid.write_frame(t, rng.uniform(size=(4, 3)))
        if t > 0:
            moving.write_frame(t, rng.uniform(size=(3, 3)), tri)
        assert out.write_scene() == tmp_path / "scene.pvd"
    root = ET.parse(tmp_path / "scene.pvd").getroot()
    listed = [(float(d.get("timestep")), d.get("part"), d.get("name"), d.get("file"))
              for d in root.find("Collection").findall("DataSet")]
    assert listed == [(0.0, "0", "fluid", "fluid_00000.vtu"), (0.0, "2", "solid_b", "solid_b_00000.vtu"),
                      (0.1, "0", "fluid", "fluid_00001.vtu"), (0.1, "1", "solid_a", "solid_a_00000.vtu"),
                      (0.1, "2", "solid_b", "solid_b_00000.vtu"),
                      (0.2, "0", "fluid", "fluid_00002.vtu"), (0.2, "1", "solid_a", "solid_a_00001.vtu"),
                      (0.2, "2", "solid_b", "solid_b_00000.vtu")]
    assert out.listing() == {"scene": "scene.pvd", "series": {"fluid": {"pvd": "fluid.pvd", "frames": 3},
                                                              "solid_a": {"pvd": "solid_a.pvd", "frames": 2},
                                                              "solid_b": {"pvd": "solid_b.pvd", "frames": 1}}}
    assert temp_files(tmp_path) == []
    with pytest.raises(ValueError, match="reserved"):
        out.series("scene")
    assert "scene.pvd" in [p.name for p in OutputDirectory(tmp_path).conflicts([])]     # a run's file


def test_start_refuses_a_file_in_the_way(tmp_path):
    (tmp_path / "scene").write_text("")
    with pytest.raises(OutputDirectoryError, match="not a folder"):
        OutputDirectory(tmp_path / "scene").start()
    with pytest.raises(OutputDirectoryError, match="under .*scene, which is a file"):
        OutputDirectory(tmp_path / "scene" / "out").check()


def test_manifest(tmp_path):
    config = {"name": "dam", "simulation": {"particle_radius": 0.025}}
    timings = {"neighbors": np.float64(1.25), "boundary": 0.5, "steps": np.int64(40)}
    skipped = ["solid 'floor': static, grid built once"]
    path = write_manifest(tmp_path, config, timings, skipped)
    doc = json.loads(path.read_text())
    assert path == tmp_path / "manifest.json"
    assert doc["config"] == config and doc["skipped"] == skipped
    assert doc["timings"] == {"neighbors": 1.25, "boundary": 0.5, "steps": 40}
    assert doc["versions"] == package_versions() and "written_at" in doc and "outputs" not in doc
    outputs = {"scene": "scene.pvd", "rigid_bodies": "rigid_bodies.csv"}
    assert json.loads(write_manifest(tmp_path, config, timings, skipped, outputs=outputs).read_text())["outputs"] == outputs
    before = path.read_text()
    with pytest.raises(ValueError):
        write_manifest(tmp_path, config, {"neighbors": float("nan")}, skipped)
    assert path.read_text() == before and temp_files(tmp_path) == []


def test_package_versions():
    import taichi
    versions = package_versions()
    assert versions["python"] == platform.python_version()
    assert versions["numpy"] == np.__version__ and versions["meshio"] == meshio.__version__
    assert versions["taichi"] == ".".join(map(str, taichi.__version__))
    assert set(versions) == {"python", "taichi", "numpy", "meshio", "taichi_tube"}
