"""All solids of a scene as Taichi fields: shape, pose, velocity, and the force the fluid exerts.

Each configured solid becomes one or more *entries* (analytic shapes in the solid's body frame);
a box container becomes its six faces as planes (see :func:`entries_of`); a mesh solid is one entry
backed by mesh ``mesh_index[entry]`` of one :class:`~taichi_tube.solids.mesh_set.MeshSet` (SDF + curvature
grids of all meshes in shared fields, one compiled query). Queries
transform the point into the body frame, so a rigidly moving solid is never rebuilt, only its pose
is updated. Forces and torques are accumulated per configured solid (its *owner* index).
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.geometry import shapes
from taichi_tube.solids.animated import PrescribedMotion
from taichi_tube.solids.mesh_set import MeshSet, MeshSpec

KIND_MESH = -1          # an entry answered by the MeshSet, not by shapes.shape_query


def entries_of(solid_config, support_radius):
    """The analytic shapes that represent one configured solid.

    A box *container* (the dam-break tank) is represented by its six faces as planes (in the
    order -x, +x, -y, +y, -z, +z): each face's half-space is exact, so near a concave edge both
    walls contribute, where the box SDF would only see the nearest one (the closed form assumes
    a smooth surface, paper §6). The sum over-counts what lies behind an edge; the boundary
    method subtracts that per edge (:func:`concave_edges_of`, boundary/edge_correction.py).
    A box obstacle keeps its SDF; points whose closest point is on an edge or corner are
    flagged sharp and use the planar order.
    """
    if solid_config.shape == "mesh":
        return []                                         # meshes are entries of their own, see SolidSet
    shape = solid_config.build_shape(support_radius)
    if isinstance(shape, shapes.Box) and shape.container:
        faces = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                outward = sign * shape.rotation[:, axis]
                point = shape.center + shape.half_extents[axis] * outward
                faces.append(shapes.Plane(point, -outward))
        return faces
    return [shape]


def concave_edges_of(solid_config):
    """Pairs (i, j) of entries_of(solid_config) that meet at a concave edge: for a box container
    every two faces of different axes (12 edges); none otherwise."""
    if solid_config.shape == "box" and solid_config.container:
        return [(i, j) for i in range(6) for j in range(i + 1, 6) if i // 2 != j // 2]
    return []


@ti.data_oriented
class SolidSet:
    """Solids as fields; ``advance(t)`` moves the prescribed ones.

    ``evaluate`` is the Tube Maps function (boundary/tube.py: tube_func) with gamma's ``factor``; mesh
    solids with ``boundary_values: grid`` use it to cache values at their grid nodes."""

    def __init__(self, solid_configs, support_radius, evaluate=None, mesh_cache_dir=None, factor=5.0):
        self.configs = list(solid_configs)
        self.names = [c.name for c in self.configs]
        self.motions = [PrescribedMotion(c.motion) for c in self.configs]
        entries, owners, edges, mesh_index, mesh_specs = [], [], [], [], []
        for owner, config in enumerate(self.configs):
            first = len(entries)
            if config.shape == "mesh":
                mesh_index.append(len(mesh_specs))
                mesh_specs.append(self._mesh_spec(config))
                entries.append(None)
                owners.append(owner)
            for entry in entries_of(config, support_radius):
                entries.append(entry)
                owners.append(owner)
                mesh_index.append(-1)
            edges += [(first + i, first + j) for i, j in concave_edges_of(config)]
        self.entries = entries
        self.meshes = MeshSet(mesh_specs, support_radius, factor, evaluate) if mesh_specs else None
        self.has_meshes = self.meshes is not None
        self.mesh_entry = [s for s, m in enumerate(mesh_index) if m >= 0]
        self.mesh_log = self._prepare_meshes(mesh_cache_dir)
        self.entry_owner = owners
        self.num_entries = len(entries)
        self.num_solids = len(self.configs)
        self.num_edges = len(edges)
        self.edge_pairs = ti.Vector.field(2, ti.i32, max(self.num_edges, 1))   # entry pairs at concave edges
        real = runtime.real()
        count, solids = max(self.num_entries, 1), max(self.num_solids, 1)
        self.kind = ti.field(ti.i32, count)
        self.params = ti.Vector.field(shapes.PARAM_SIZE, real, count)
        self.owner = ti.field(ti.i32, count)
        self.mesh_index = ti.field(ti.i32, count)                 # mesh of an entry in self.meshes, -1: none
        self.rotation = ti.Matrix.field(3, 3, real, solids)       # per owner: x_w = R x_b + c
        self.translation = ti.Vector.field(3, real, solids)
        self.linear_velocity = ti.Vector.field(3, real, solids)   # c_dot
        self.angular_velocity = ti.Vector.field(3, real, solids)
        self.force = ti.Vector.field(3, real, solids)             # exerted by the fluid [N]
        self.torque = ti.Vector.field(3, real, solids)            # about the solid's c [N m]
        dtype = runtime.np_real()
        if self.num_entries:
            self.kind.from_numpy(np.array([KIND_MESH if e is None else e.kind for e in entries], dtype=np.int32))
            self.params.from_numpy(np.stack([np.zeros(shapes.PARAM_SIZE) if e is None else e.pack()
                                             for e in entries]).astype(dtype))
            self.owner.from_numpy(np.array(owners, dtype=np.int32))
            self.mesh_index.from_numpy(np.array(mesh_index, dtype=np.int32))
        if self.num_edges:
            self.edge_pairs.from_numpy(np.array(edges, dtype=np.int32))
        self.moving = [m.moving for m in self.motions]
        self.advance(0.0, force=True)

    @staticmethod
    def _mesh_spec(config):
        vertices, faces = config.load()
        return MeshSpec(config.name, vertices, faces, spacing=config.grid.spacing, margin=config.grid.margin,
                        container=config.container, smooth_distance=config.smooth_distance,
                        boundary_values=config.boundary_values, cache=config.cache)

    def _prepare_meshes(self, cache_dir):
        if self.meshes is None:
            return []
        # No deformers yet: every mesh is rigid in its body frame, so its grid is built once.
        self.meshes.prepare(cache_dir)
        return [f"{line} once (rigid in its body frame: never rebuilt)" for line in self.meshes.log]

    @property
    def any_moving(self) -> bool:
        return any(self.moving)

    @property
    def has_grid_values(self) -> bool:
        return self.has_meshes and self.meshes.has_grid_values

    def advance(self, t: float, force: bool = False) -> None:
        """Set the poses and velocities of the moving solids at time t (a few floats each)."""
        for k, motion in enumerate(self.motions):
            if motion.moving or force:
                R, c = motion.pose(t)
                v, w = motion.velocity(t)
                self.rotation[k] = R.tolist()
                self.translation[k] = c.tolist()
                self.linear_velocity[k] = v.tolist()
                self.angular_velocity[k] = w.tolist()

    def pose(self, k: int, t: float):
        return self.motions[k].pose(t)

    @ti.func
    def query(self, s, x):
        """Entry s at world point x: (phi, normal, closest, H, K, sharp, velocity at closest)."""
        o = self.owner[s]
        R = self.rotation[o]
        c = self.translation[o]
        x_b = R.transpose() @ (x - c)
        phi, n_b, closest_b, H, K, sharp = shapes.shape_query(self.kind[s], self.params[s], x_b)
        surface_velocity = 0.0 * x_b
        if ti.static(self.has_meshes):
            m = self.mesh_index[s]
            if m >= 0:
                phi, n_b, closest_b, H, K, sharp, tri, bary = self.meshes.query(m, x_b)
                surface_velocity = self.meshes.surface_velocity(tri, bary)
        closest = R @ closest_b + c
        velocity = self.linear_velocity[o] + self.angular_velocity[o].cross(closest - c) + R @ surface_velocity
        return phi, R @ n_b, closest, H, K, sharp, velocity

    @ti.func
    def cached_value(self, s, x):
        """(found, phi, closest, rho_B, grad rho_B, velocity at closest) of a mesh entry with
        boundary_values: grid at a world point x inside its value grid, without a closest-triangle
        search: rho_B and its gradient from the node values, phi and the normal from the grid's trilinear
        sample (closest = x - phi n); found = 0 (and zeros) for every other entry or point."""
        found = 0
        phi = 0.0 * x[0]
        closest = x
        rho = 0.0 * x[0]
        grad = 0.0 * x
        velocity = 0.0 * x
        if ti.static(self.has_grid_values):
            m = self.mesh_index[s]
            if m >= 0:
                o = self.owner[s]
                R = self.rotation[o]
                c = self.translation[o]
                x_b = R.transpose() @ (x - c)
                found, rho, grad_b = self.meshes.cached_value(m, x_b)
                if found:
                    phi, n_b = self.meshes.sample(m, x_b)
                    closest = R @ (x_b - phi * n_b) + c
                    grad = R @ grad_b
                    tri, bary = self.meshes.nearest_node_feature(m, x_b)
                    velocity = (self.linear_velocity[o] + self.angular_velocity[o].cross(closest - c)
                                + R @ self.meshes.surface_velocity(tri, bary))
        return found, phi, closest, rho, grad, velocity

    def surface_meshes(self, t: float, extent: float):
        """(name, vertices, faces) of every solid in its pose at time t, for export."""
        meshes = []
        for k, config in enumerate(self.configs):
            vertices, faces = config.load() if config.shape == "mesh" else config.build_shape().surface_mesh(extent)
            R, c = self.pose(k, t)
            meshes.append((config.name, vertices @ R.T + c, faces))
        return meshes

    def clear_forces(self):
        self.force.fill(0)
        self.torque.fill(0)
