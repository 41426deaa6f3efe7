"""What the solids of a scene are, and where they are now: shape, pose, velocity, and the force
the fluid exerts on them, as Taichi fields indexed by solid.

Solid o is an analytic shape (``kind[o]``, ``params[o]``: geometry/shapes.py) or a mesh (a
:class:`~taichi_tube.solids.mesh_solid.MeshSolid`: SDF + curvature grid), both in the solid's body
frame; its pose maps the body frame to the world, x_w = R x_b + c. Queries transform the point
into the body frame, so a rigidly moving solid is never rebuilt. How a solid moves is not its
business: motion drivers (solids/animated.py now; rigid dynamics later) call :meth:`set_pose`.
How a boundary method represents a solid (Tube Maps: a box tank as six planes) is the method's
business: it may query any analytic shape posed by a solid through :meth:`query_shape`.
Forces and torques are written by solids/coupling.py, the one place where fluid forces reach solids.
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.geometry import shapes
from taichi_tube.solids.mesh_solid import MeshSolid
from taichi_tube.solids.surface import surface_point_type

KIND_MESH = -1          # a solid answered by a MeshSolid, not by shapes.shape_query


@ti.data_oriented
class SolidSet:
    """Solids as fields. ``evaluate`` is the Tube Maps function (boundary/tube.py: tube_func);
    mesh solids with ``boundary_values: grid`` use it to cache values at their grid nodes."""

    def __init__(self, solid_configs, support_radius, evaluate=None, mesh_cache_dir=None):
        self.configs = list(solid_configs)
        self.names = [c.name for c in self.configs]
        self.num_solids = len(self.configs)
        self.meshes, self.mesh_solid, self.mesh_log = [], [], []
        shape_of = []
        for o, config in enumerate(self.configs):
            if config.shape == "mesh":
                self.mesh_solid.append(o)
                self.meshes.append(self._build_mesh(config, support_radius, evaluate, mesh_cache_dir))
                shape_of.append(None)
            else:
                shape_of.append(config.build_shape(support_radius))
        self.shapes = shape_of                    # analytic shapes (None for meshes), body frame
        real = runtime.real()
        count = max(self.num_solids, 1)
        self.kind = ti.field(ti.i32, count)
        self.params = ti.Vector.field(shapes.PARAM_SIZE, real, count)
        self.rotation = ti.Matrix.field(3, 3, real, count)       # x_w = R x_b + c
        self.translation = ti.Vector.field(3, real, count)
        self.linear_velocity = ti.Vector.field(3, real, count)   # c_dot
        self.angular_velocity = ti.Vector.field(3, real, count)
        self.force = ti.Vector.field(3, real, count)             # exerted by the fluid [N]
        self.torque = ti.Vector.field(3, real, count)            # about the solid's c [N m]
        self.Surface = surface_point_type()
        if self.num_solids:
            self.kind.from_numpy(np.array([KIND_MESH if s is None else s.kind for s in shape_of], dtype=np.int32))
            self.params.from_numpy(np.stack([np.zeros(shapes.PARAM_SIZE) if s is None else s.pack()
                                             for s in shape_of]).astype(runtime.np_real()))
        self._poses = [(np.eye(3), np.zeros(3))] * self.num_solids
        for o in range(self.num_solids):
            self.set_pose(o, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))

    def _build_mesh(self, config, support_radius, evaluate, cache_dir):
        vertices, faces = config.load()
        mesh = MeshSolid(vertices, faces, support_radius, spacing=config.grid.spacing, margin=config.grid.margin,
                         container=config.container, smooth_distance=config.smooth_distance,
                         boundary_values=config.boundary_values, evaluate=evaluate)
        # No deformers yet: every mesh is rigid in its body frame, so its grid is built once.
        cached = mesh.load_or_refresh(cache_dir) if config.cache else (mesh.refresh() or False)
        self.mesh_log.append(f"mesh '{config.name}': {len(faces)} triangles, grid {mesh.sdf.shape} at spacing "
                             f"{mesh.spacing:.4g} m, {'loaded from the disk cache' if cached else 'built'} once "
                             f"(rigid in its body frame: never rebuilt)")
        return mesh

    @property
    def has_grid_values(self) -> bool:
        return any(m.grid_values for m in self.meshes)

    # ------------------------------------------------------------------ poses (set by motion drivers)
    def set_pose(self, o: int, R, c, v, w) -> None:
        """Solid o now at x_w = R x_b + c, moving with v(p) = v + w x (p - c) (a few floats)."""
        R, c = np.asarray(R, dtype=np.float64), np.asarray(c, dtype=np.float64)
        self.rotation[o] = R.tolist()
        self.translation[o] = c.tolist()
        self.linear_velocity[o] = np.asarray(v, dtype=np.float64).tolist()
        self.angular_velocity[o] = np.asarray(w, dtype=np.float64).tolist()
        self._poses[o] = (R, c)

    def pose(self, o: int):
        """(R, c) of solid o as last set."""
        return self._poses[o]

    # ------------------------------------------------------------------ queries (ti.func, world frame)
    @ti.func
    def _world(self, o, phi, n_b, closest_b, H, K, sharp, tri, bary):
        """A body-frame answer of solid o as a world-frame SurfacePoint with the surface velocity."""
        R = self.rotation[o]
        c = self.translation[o]
        closest = R @ closest_b + c
        velocity = self.linear_velocity[o] + self.angular_velocity[o].cross(closest - c)
        return self.Surface(phi=phi, normal=R @ n_b, closest=closest, H=H, K=K, sharp=sharp, tri=tri, bary=bary,
                            velocity=velocity)

    @ti.func
    def _body(self, o, x):
        return self.rotation[o].transpose() @ (x - self.translation[o])

    @ti.func
    def query_shape(self, o, kind, params, x):
        """An analytic shape (kind, packed params) given in solid o's body frame, posed and moving
        with o, at world point x: a SurfacePoint (boundary methods represent solids with these)."""
        phi, n_b, closest_b, H, K, sharp = shapes.shape_query(kind, params, self._body(o, x))
        return self._world(o, phi, n_b, closest_b, H, K, sharp, -1, 0.0 * x)

    @ti.func
    def query(self, o, x):
        """Solid o's own surface at world point x: a SurfacePoint."""
        x_b = self._body(o, x)
        phi, n_b, closest_b, H, K, sharp = shapes.shape_query(self.kind[o], self.params[o], x_b)
        tri = -1
        bary = 0.0 * x
        if self.kind[o] == KIND_MESH:
            phi, n_b, closest_b, H, K, sharp, tri, bary = self._mesh_query(o, x_b)
        return self._world(o, phi, n_b, closest_b, H, K, sharp, tri, bary)

    @ti.func
    def _mesh_query(self, o, x_b):
        phi = 0.0 * x_b[0]
        n_b, closest_b, bary = 0.0 * x_b, x_b, 0.0 * x_b
        H, K, sharp, tri = 0.0 * phi, 0.0 * phi, 0, -1
        for m in ti.static(range(len(self.meshes))):
            if o == self.mesh_solid[m]:
                phi, n_b, closest_b, H, K, sharp = self.meshes[m].query(x_b)
        return phi, n_b, closest_b, H, K, sharp, tri, bary

    @ti.func
    def cached_value(self, o, x):
        """(found, rho_B, grad rho_B) for a mesh solid with boundary_values: grid, else found = 0."""
        found = 0
        rho = 0.0 * x[0]
        grad = 0.0 * x
        x_b = self._body(o, x)
        for m in ti.static(range(len(self.meshes))):
            if ti.static(self.meshes[m].grid_values):
                if o == self.mesh_solid[m]:
                    found = 1
                    rho, grad_b = self.meshes[m].cached_value(x_b)
                    grad = self.rotation[o] @ grad_b
        return found, rho, grad

    # ------------------------------------------------------------------ export
    def surface_meshes(self, extent: float):
        """(name, vertices, faces) of every solid in its current pose, for export."""
        meshes = []
        for o, config in enumerate(self.configs):
            vertices, faces = config.load() if config.shape == "mesh" else self.shapes[o].surface_mesh(extent)
            R, c = self.pose(o)
            meshes.append((config.name, vertices @ R.T + c, faces))
        return meshes
