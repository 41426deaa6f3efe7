"""After the solver, on one tiny run (built once for the module; a block of water falling freely, no solid, the
cheapest scene to compile): the per-step history and report.png, the
fluid surface meshes (during the run with output.surface, and after it with ``taichi-tube surface``), and
``taichi-tube preview``. Checked for what the files hold: image sizes and content, the series' frames and times
in their .pvd and scene.pvd, the meshes' closure, enclosed volume and distance to the particles (expected
values from the particles and the lattice, not from the code under test). The surface tests skip without
pysplashsurf (the [surface] extra, part of [test])."""
import importlib.util
import json
import shutil
import sys
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial import cKDTree

from taichi_tube import load_scene
from taichi_tube.__main__ import main as cli
from taichi_tube.config import ConfigError
from taichi_tube.history import COLUMNS, StepHistory
from taichi_tube.io.vtk import MeshSeriesWriter, update_manifest
from taichi_tube.post.preview import _slice_segments, _view_axes, preview
from taichi_tube.post.surface import SurfaceError, reconstruct_output
from taichi_tube.runner import run

HAVE_SPLASHSURF = importlib.util.find_spec("pysplashsurf") is not None
needs_splashsurf = pytest.mark.skipif(not HAVE_SPLASHSURF, reason="pysplashsurf (the [surface] extra) not installed")

R, DT, STEPS = 0.01, 0.002, 6
SIDE = 9                      # particles per axis: round(0.2 / 2r) - 1 (config: block_particle_counts)
SCENE = f"""
simulation:
  particle_radius: {R}
  end_time: 1.0
  time_step: {{initial: {DT}, max: {DT}, adaptive: false}}
  precision: f64
  relax_steps: 0
fluid:
  blocks:
    - {{min: [0.0, 0.0, 0.0], max: [0.2, 0.2, 0.2]}}
output: {{fps: {0.5 / DT}{", surface: {every: 2}" if HAVE_SPLASHSURF else ""}}}
"""


def pvd(path):
    return [(float(d.get("timestep")), d.get("file"), d.get("name")) for d in ET.parse(path).getroot().iter("DataSet")]


def inked(image) -> float:
    """The share of an image's pixels that are not white background."""
    return float(np.mean(np.asarray(image.convert("L")) < 250))


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("post")
    (folder / "scene.yaml").write_text(SCENE)
    lines = []
    res = run(load_scene(folder / "scene.yaml"), out_dir=folder / "out", steps=STEPS, progress=False,
              log=lines.append)
    res.log = lines
    return res


@pytest.fixture(scope="module")
def manifest(result):
    return json.loads((result.directory / "manifest.json").read_text())


def test_step_history_grows_past_its_capacity():
    h = StepHistory(capacity=2)
    rows = np.arange(5 * len(COLUMNS), dtype=float).reshape(5, -1)
    for row in rows:
        h.append(*row)
    assert len(h) == 5
    cols = h.columns()
    np.testing.assert_array_equal(np.stack([cols[c] for c in COLUMNS], axis=1), rows)


def test_the_run_keeps_one_history_row_per_step(result):
    sim = result.simulation
    h = sim.history.columns()
    assert len(sim.history) == STEPS
    np.testing.assert_allclose(h["dt"], DT, rtol=1e-12)
    np.testing.assert_allclose(h["time"], DT * np.arange(1, STEPS + 1), rtol=1e-9)
    assert np.all(h["pressure_iterations"] >= 2) and np.all(h["divergence_iterations"] >= 1)   # dfsph minimums
    v = sim.particles.v.to_numpy()[:sim.particles.num_active]
    assert h["max_speed"][-1] == pytest.approx(np.linalg.norm(v, axis=1).max(), rel=1e-9)
    assert h["max_speed"][-1] > 0.5 * 9.81 * DT * STEPS          # the block falls under gravity
    # converged solves end below the tolerance (percent); the error is a mean compression, never negative
    converged = h["pressure_iterations"] < sim.scene.simulation.solver.max_iterations
    assert np.all(h["density_error"] >= 0)
    assert np.all(h["density_error"][converged] <= sim.scene.simulation.solver.max_error)
    assert np.all(h["wall_ms"] > 0)


def test_report_png_beside_the_manifest(result, manifest):
    assert manifest["outputs"]["report"] == "report.png"
    with Image.open(result.directory / "report.png") as im:
        assert im.size == (1200, 1000)
        assert inked(im) > 0.05                                        # drawn, not blank


def check_surface(mesh, particles, radius):
    """A closed surface around the particles: every edge in two triangles, outward, enclosing about the fluid's
    volume (N (2r)^3 at rest), every vertex about a radius from the nearest particle."""
    tris = mesh.cells_dict["triangle"]
    assert len(tris) > 100
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert np.all(count == 2)
    a, b, c = (mesh.points[tris[:, k]].astype(float) for k in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0              # divergence theorem
    assert volume == pytest.approx(len(particles) * (2 * radius) ** 3, rel=0.2)
    gap, _ = cKDTree(particles).query(mesh.points)
    assert gap.min() > 0.3 * radius and gap.max() < 2.0 * radius
    lo, hi = particles.min(axis=0), particles.max(axis=0)
    np.testing.assert_allclose(mesh.points.min(axis=0), lo - radius, atol=0.7 * radius)
    np.testing.assert_allclose(mesh.points.max(axis=0), hi + radius, atol=0.7 * radius)


@needs_splashsurf
def test_surfaces_during_the_run_every_second_frame(result, manifest):
    out = result.directory
    fluid = pvd(out / "fluid.pvd")
    surface = pvd(out / "fluid_surface.pvd")
    assert len(fluid) == 4 and [t for t, _, _ in surface] == [t for t, _, _ in fluid[::2]]
    assert manifest["outputs"]["series"]["fluid_surface"] == {"pvd": "fluid_surface.pvd", "frames": 2}
    listed = [(t, f) for t, f, name in pvd(out / "scene.pvd") if name == "fluid_surface"]
    assert [t for t, _ in listed] == [t for t, _, _ in fluid]        # at every time: the latest surface
    assert [f for _, f in listed] == [surface[0][1], surface[0][1], surface[1][1], surface[1][1]]
    assert SIDE ** 3 == result.summary["particles"]
    for (_, particles_file, _), (_, surface_file, _) in zip(fluid[::2], surface):
        mesh = meshio.read(out / surface_file)
        check_surface(mesh, meshio.read(out / particles_file).points, R)
        assert mesh.point_data["normals"].shape == mesh.points.shape
        assert mesh.point_data["velocity"].shape == mesh.points.shape
    s = manifest["config"]["summary"]["surface"]
    assert s["frames"] == s["reconstructed"] == 2 and s["ms_per_frame"] > 0 and s["cube_size"] == pytest.approx(0.5 * R)
    assert any(line.startswith("surface: 2 frames") for line in result.log)


@needs_splashsurf
def test_surface_command_after_the_run_replaces_the_series(result, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(result.directory, out)
    assert cli(["surface", str(out), "--every", "1", "--smoothing-iterations", "0"]) == 0
    fluid = pvd(out / "fluid.pvd")
    surface = pvd(out / "fluid_surface.pvd")
    assert [t for t, _, _ in surface] == [t for t, _, _ in fluid]
    assert sorted(p.name for p in out.glob("fluid_surface_*.vtu")) == [f for _, f, _ in surface]
    scene = {(t, f) for t, f, name in pvd(out / "scene.pvd") if name == "fluid_surface"}
    assert scene == {(t, f) for t, f, _ in surface}
    doc = json.loads((out / "manifest.json").read_text())
    assert doc["outputs"]["series"]["fluid_surface"]["frames"] == 4
    assert doc["config"]["summary"]["surface"]["smoothing_iterations"] == 0
    check_surface(meshio.read(out / surface[-1][1]), meshio.read(out / fluid[-1][1]).points, R)
    with pytest.raises(SurfaceError, match="--cube-size"):
        reconstruct_output(out, {"cube_size": -1.0})
    # a tank whose walls stand 0.25 r off the outermost particles of all frames: the surface, about r outside the
    # particles, crosses them by about 0.75 r until clamp_to_tank (default) flattens it onto them, closed, so
    # that it encloses the whole box (the walls cut it off everywhere, rounded edges and corners included)
    frames = [(meshio.read(out / f).points, meshio.read(out / s).points) for (_, f, _), (_, s, _) in zip(fluid, surface)]
    lo = np.min([x.min(axis=0) for x, _ in frames], axis=0) - 0.25 * R
    hi = np.max([x.max(axis=0) for x, _ in frames], axis=0) + 0.25 * R

    def outside(points):            # the farthest a point lies outside the box [lo, hi], in m
        return float(np.max(np.maximum(lo - points, points - hi)))

    assert max(outside(mesh) for _, mesh in frames) > 0.5 * R
    update_manifest(out, lambda d: d["config"]["solids"].append(
        {"name": "tank", "shape": "box", "center": ((lo + hi) / 2).tolist(), "half_extents": ((hi - lo) / 2).tolist(),
         "container": True}))
    assert cli(["surface", str(out), "--every", "2", "--smoothing-iterations", "0"]) == 0
    for _, f, _ in pvd(out / "fluid_surface.pvd"):
        mesh = meshio.read(out / f)
        assert outside(mesh.points) <= 1e-12
        tris = mesh.cells_dict["triangle"]
        edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
        assert np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2)          # still closed
        a, b, c = (mesh.points[tris[:, k]].astype(float) for k in range(3))
        assert np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0 == pytest.approx(np.prod(hi - lo), rel=1e-3)
    box = json.loads((out / "manifest.json").read_text())["config"]["summary"]["surface"]["clamp_box"]
    np.testing.assert_allclose(np.array(box), [lo, hi], rtol=1e-12)


def test_surface_without_pysplashsurf_names_the_key_and_the_install(result, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pysplashsurf", None)            # import fails as if not installed
    scene = tmp_path / "scene.yaml"
    scene.write_text(SCENE.split("output:")[0] + "output: {surface: {every: 1}}\n")
    with pytest.raises(ConfigError, match=r"output\.surface: .*pip install"):
        run(load_scene(scene), out_dir=tmp_path / "out", steps=1, progress=False, log=lambda *_: None)
    assert not (tmp_path / "out").exists()                            # refused before anything is written
    copy = tmp_path / "copy"
    shutil.copytree(result.directory, copy)
    before = sorted(p.name for p in copy.iterdir())
    assert cli(["surface", str(copy)]) == 2
    assert "pip install" in capsys.readouterr().err
    assert sorted(p.name for p in copy.iterdir()) == before           # nothing removed


def add_static_box(out):
    """A solid series in the run's folder, as a run with a static box tank writes it (one frame)."""
    corners = np.array([[x, y, z] for x in (-0.1, 0.3) for y in (-0.1, 0.3) for z in (-0.1, 0.3)])
    box = trimesh.convex.convex_hull(corners)
    MeshSeriesWriter(out, "solid_box").write_frame(0.0, box.vertices, box.faces)
    update_manifest(out, lambda doc: doc["outputs"]["series"].update(solid_box={"pvd": "solid_box.pvd", "frames": 1}))


def test_preview_writes_frames_and_a_gif(result, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(result.directory, out)
    add_static_box(out)
    written = preview(out, color="speed", axis="z", log=lambda *_: None)
    frames = sorted((out / "preview").glob("frame_*.png"))
    assert len(frames) == 4 and out / "preview" / "preview.gif" in written
    for path in frames:
        with Image.open(path) as im:
            assert im.size == (960, 720)
            assert inked(im) > 0.02
    with Image.open(out / "preview" / "preview.gif") as gif:
        assert gif.n_frames == 4 and gif.size == (960, 720)
    written = preview(out, color="density", axis="x", slice_at=0.1, every=2, movie="none", log=lambda *_: None)
    assert [p.name for p in written] == ["frame_00000.png", "frame_00001.png"]
    assert sorted(p.name for p in (out / "preview").glob("frame_*.png")) == ["frame_00000.png", "frame_00001.png"]


def test_slice_of_a_cube_is_its_square():
    """The unit cube's 12 triangles cut at z = 0.3: 8 segments on the square's perimeter, total length 4."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    cube = trimesh.convex.convex_hull(corners)
    seg = _slice_segments(np.asarray(cube.vertices), np.asarray(cube.faces), 2, 0.3, (0, 1))
    assert seg.shape == (8, 2, 2)
    assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum() == pytest.approx(4.0)
    on_edge = np.isclose(seg, 0) | np.isclose(seg, 1)
    assert np.all(on_edge.any(axis=2))                  # every end point on the square's boundary


def test_view_axes_put_gravity_upright():
    assert _view_axes(2, (0, -9.81, 0)) == (0, 1)        # side view: x across, y up
    assert _view_axes(0, (0, -9.81, 0)) == (2, 1)
    assert _view_axes(1, (0, -9.81, 0)) == (0, 2)        # looking down: a top view
    assert _view_axes(0, (0, 0, -9.81)) == (1, 2)
