"""Mesh solids behind the boundary interface: distance to the smooth surface, curvature at the closest
point, grid-cached Tube Map values, containers, rigid motion in the body frame, the disk cache, and a
mesh scene end to end."""
import json

import meshio
import numpy as np
import pytest
import taichi as ti

from taichi_tube import config
from taichi_tube.__main__ import main
from taichi_tube.boundary import tube
from taichi_tube.io.meshes import procedural_mesh
from taichi_tube.reference import ground_truth as gt
from taichi_tube.solids.mesh_solid import MeshSolid

H = 0.1                                     # h / R = 0.1 on the unit sphere
D = np.linspace(0.0, 1.0, 11) * H


def directions(n=6, seed=3):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def evaluate(mesh, points, order=2):
    """(rho_B closed form from the mesh query, rho_B grid-cached, phi, H, K) at points."""
    fn = tube.tube_func(order, 5.0, 1.0)
    n = len(points)
    x = ti.Vector.field(3, ti.f64, n)
    out = ti.Vector.field(5, ti.f64, n)
    x.from_numpy(points)

    @ti.kernel
    def run():
        for i in x:
            phi, normal, closest, Hc, Kc, sharp = mesh.query(x[i])
            value, _ = fn(phi, Hc, Kc, H)
            cached = 0.0
            if ti.static(mesh.grid_values):
                cached, _ = mesh.cached_value(x[i])
            out[i] = ti.Vector([value, cached, phi, Hc, Kc])

    run()
    return out.to_numpy().T


@pytest.fixture(scope="module")
def sphere_mesh():
    vertices, faces = procedural_mesh("icosphere", radius=1.0, subdivisions=4)
    mesh = MeshSolid(vertices, faces, H, boundary_values="grid", evaluate=tube.tube_func(2, 5.0, 1.0))
    mesh.refresh()
    return mesh


def test_smooth_distance_matches_the_true_sphere(sphere_mesh):
    points = np.concatenate([directions() * (1.0 + d) for d in D])
    d_true = np.repeat(D, len(directions()))
    exact = gt.rho_b_sphere(d_true, 1.0, H)
    rho, _, phi, Hc, Kc = evaluate(sphere_mesh, points)
    sphere_mesh.smooth[None] = 0
    rho_flat, _, phi_flat, _, _ = evaluate(sphere_mesh, points)
    sphere_mesh.smooth[None] = 1
    # The facets of subdivision 4 sit up to 1.1e-3 R inside the sphere; the correction removes most of it.
    assert np.max(np.abs(phi_flat - d_true)) > 5e-4
    assert np.max(np.abs(phi - d_true)) < 1e-4
    assert np.max(np.abs(Hc - 1.0)) < 0.01 and np.max(np.abs(Kc - 1.0)) < 0.02
    assert np.max(np.abs(rho - exact)) < 2e-3
    assert np.max(np.abs(rho_flat - exact)) > 5 * np.max(np.abs(rho - exact))


def test_grid_cached_values_equal_the_closed_form_at_nodes(sphere_mesh):
    sdf = sphere_mesh.sdf
    phi_nodes = sdf.phi.to_numpy()
    idx = np.argwhere((phi_nodes > 0.05 * H) & (phi_nodes < 0.9 * H))[:40]
    nodes = sdf.lower + sdf.spacing * idx
    rho, cached, _, _, _ = evaluate(sphere_mesh, nodes + 1e-12)
    assert np.max(np.abs(cached - rho)) < 1e-9
    # between nodes: cubic Hermite of a steep profile on cells of h / 2 (tools/mesh_accuracy.py reports it)
    points = np.concatenate([directions() * (1.0 + d) for d in D])
    rho, cached, _, _, _ = evaluate(sphere_mesh, points)
    assert np.max(np.abs(cached - rho)) < 0.03


def test_grid_cached_gradient_is_the_derivative_of_the_cached_value(sphere_mesh):
    x0 = directions(4) * (1.0 + 0.37 * H)
    step = 1e-6
    n = len(x0)
    x = ti.Vector.field(3, ti.f64, 7 * n)
    out = ti.Vector.field(4, ti.f64, 7 * n)
    shifts = np.concatenate([np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)])
    x.from_numpy((x0[None, :, :] + shifts[:, None, :]).reshape(-1, 3))

    @ti.kernel
    def run():
        for i in x:
            rho, grad = sphere_mesh.cached_value(x[i])
            out[i] = ti.Vector([rho, grad[0], grad[1], grad[2]])

    run()
    o = out.to_numpy().reshape(7, n, 4)
    fd = (o[1:4, :, 0] - o[4:7, :, 0]).T / (2 * step)
    assert np.max(np.abs(fd - o[0, :, 1:])) < 1e-5 * np.max(np.abs(o[0, :, 1:]))


def test_container_mesh_sees_the_sphere_from_inside():
    vertices, faces = procedural_mesh("icosphere", radius=1.0, subdivisions=4)
    mesh = MeshSolid(vertices, faces, H, container=True)
    mesh.refresh()
    points = np.concatenate([directions() * (1.0 - d) for d in D])
    d_true = np.repeat(D, len(directions()))
    rho, _, phi, Hc, Kc = evaluate(mesh, points)
    assert np.max(np.abs(phi - d_true)) < 1e-4
    assert np.allclose(Hc, -1.0, atol=0.01) and np.allclose(Kc, 1.0, atol=0.02)
    assert np.max(np.abs(rho - gt.rho_b_sphere(d_true, 1.0, H, container=True))) < 2e-3


def mesh_scene(tmp_path, motion=None, extra=""):
    text = f"""
simulation: {{particle_radius: 0.025, end_time: 0.1, precision: f64}}
fluid:
  blocks: [{{min: [-0.4, 0.3, -0.2], max: [0.4, 0.6, 0.2]}}]
solids:
  - name: tank
    shape: box
    center: [0.0, 0.3, 0.0]
    half_extents: [0.5, 0.4, 0.3]
    container: true
  - name: ball
    shape: mesh
    procedural: {{kind: icosphere, radius: 0.15, subdivisions: 3}}
    translation: [0.0, 0.0, 0.0]
{motion or ""}
{extra}
output: {{fps: 200}}
"""
    path = tmp_path / "mesh_scene.yaml"
    path.write_text(text)
    return path


def test_mesh_scene_runs_end_to_end_and_exports_the_solid(tmp_path):
    out = tmp_path / "out"
    assert main(["run", str(mesh_scene(tmp_path)), "--out", str(out), "--steps", "5", "--no-progress"]) == 0
    ball = meshio.read(sorted(out.glob("solid_ball_*.vtu"))[0])
    assert len(ball.points) > 100 and len(ball.cells_dict["triangle"]) > 100
    assert len(meshio.read(sorted(out.glob("fluid_*.vtu"))[-1]).points) > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert any("mesh 'ball'" in line and "never rebuilt" in line for line in manifest["skipped"])


def test_moving_mesh_is_queried_in_its_body_frame_and_cached_on_disk(tmp_path):
    from taichi_tube.solids.animated import PrescribedMotions
    from taichi_tube.solids.solid_set import SolidSet
    motion = "    motion: {type: translate, velocity: [0.5, 0.0, 0.0]}"
    scene = config.load_scene(mesh_scene(tmp_path, motion))
    cache = tmp_path / "cache"
    solids = SolidSet(scene.solids, 4 * 0.025, mesh_cache_dir=cache)
    assert "built" in solids.mesh_log[0] and len(list(cache.glob("*.npz"))) == 1
    again = SolidSet(scene.solids, 4 * 0.025, mesh_cache_dir=cache)
    assert "loaded from the disk cache" in again.mesh_log[0]
    assert np.array_equal(again.meshes[0].sdf.phi.to_numpy(), solids.meshes[0].sdf.phi.to_numpy())
    t = 0.4
    PrescribedMotions(scene.solids).advance(again, t)
    x = np.array([[0.2 + 0.17, 0.0, 0.0], [0.2, 0.18, 0.0]])      # the ball's centre moved to x = 0.2
    field = ti.Vector.field(3, ti.f64, 2)
    out = ti.Vector.field(5, ti.f64, 2)
    field.from_numpy(x)

    @ti.kernel
    def run():
        for i in field:
            s = again.query(1, field[i])                       # solid 1: the ball
            out[i] = ti.Vector([s.phi, s.normal[0], s.normal[1], s.H, s.velocity[0]])

    run()
    o = out.to_numpy()
    assert o[:, 0] == pytest.approx([0.02, 0.03], abs=2e-4)           # distance to the radius-0.15 sphere
    assert o[0, 1] == pytest.approx(1.0, abs=1e-2) and o[1, 2] == pytest.approx(1.0, abs=1e-2)
    assert o[:, 3] == pytest.approx(1 / 0.15, rel=0.05)
    assert o[:, 4] == pytest.approx(0.5)
