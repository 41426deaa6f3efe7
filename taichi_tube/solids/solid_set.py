"""What the solids of a scene are, and where they are now: shape, pose, velocity, and the force
the fluid exerts on them, as Taichi fields indexed by solid.

Solid o is an analytic shape (``kind[o]``, ``params[o]``: geometry/shapes.py) or mesh
``mesh_index[o]`` of one :class:`~taichi_tube.solids.mesh_set.MeshSet` (SDF + curvature grids of all
meshes in shared fields, one compiled query whatever their number), both in the solid's body frame; its pose maps the body frame to the world, x_w = R x_b + c. Queries transform the point
into the body frame, so a rigidly moving solid is never rebuilt. How a solid moves is not its
business: motion drivers (solids/animated.py now; rigid dynamics later) call :meth:`set_pose`.
How a boundary method represents a solid (Tube Maps: a box tank as six planes) is the method's
business: it may query any analytic shape posed by a solid through :meth:`query_shape`.
Forces and torques are written by solids/coupling.py, the one place where fluid forces reach solids.
"""
from dataclasses import dataclass

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.config.soft import MESH_SHAPES
from taichi_tube.geometry import shapes
from taichi_tube.solids.animated import PrescribedMotion
from taichi_tube.solids.mesh_set import MeshSet, MeshSpec
from taichi_tube.solids.surface import surface_point_type

KIND_MESH = -1          # a solid answered by the MeshSet, not by shapes.shape_query


@dataclass
class SolidSurface:
    """A solid's surface now, for export: world-frame ``vertices`` (V, 3), ``faces`` (F, 3) and
    ``point_data``: ``velocity`` (world-frame surface velocity at each vertex), and for a mesh
    ``fluid_force`` (world frame, per vertex), for a soft solid ``displacement`` (from rest)."""
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    point_data: dict


@ti.data_oriented
class SolidSet:
    """Solids as fields. ``evaluate`` is the Tube Maps function (boundary/tube.py: tube_func);
    mesh solids with ``boundary_values: grid`` use it to cache values at their grid nodes.
    ``end_time``: how long deforming meshes (config ``deformation``) must fit their grids; they stand
    as at t = 0 (velocities zero) until their driver (solids/deforming_meshes.py) refreshes them.
    ``domain``: (lo, hi) the box a soft solid's surface grid covers (its motion is not known in advance;
    solids/soft_solids.py writes and refreshes it)."""

    def __init__(self, solid_configs, support_radius, evaluate=None, mesh_cache_dir=None, factor=5.0,
                 end_time=None, domain=None):
        self.configs = list(solid_configs)
        self.domain = domain                      # (lo, hi) or None: where unbounded solids matter
        self.names = [c.name for c in self.configs]
        self.num_solids = len(self.configs)
        shape_of, mesh_index, specs = [], [], []
        for config in self.configs:
            if config.shape in MESH_SHAPES:
                mesh_index.append(len(specs))
                specs.append(self._mesh_spec(config, end_time, domain))
                shape_of.append(None)
            else:
                mesh_index.append(-1)
                shape_of.append(config.build_shape(support_radius))
        self.shapes = shape_of                    # analytic shapes (None for meshes), body frame
        # the analytic kinds present: queries compile only their code (shapes.shape_query)
        self.kinds = tuple(sorted({s.kind for s in shape_of if s is not None}))
        self.mesh_of = mesh_index                 # mesh of solid o in self.meshes, -1: analytic
        # Whether solid o's shape changes in its body frame (a deforming mesh: solids/deforming_meshes.py
        # moves its vertices; export writes such a solid every frame). Prescribed motion and dynamics
        # move it rigidly.
        self.deforming = [c.deforms for c in self.configs]
        self.soft = [c.shape == "soft" for c in self.configs]      # moved by solids/soft_solids.py
        self.meshes = MeshSet(specs, support_radius, factor, evaluate) if specs else None
        self.has_meshes = self.meshes is not None
        self.mesh_log = []
        if self.has_meshes:
            # A mesh that does not deform is rigid in its body frame: its grid is built once.
            for o, config in enumerate(self.configs):
                if config.deforms:
                    self.meshes.set_vertices(mesh_index[o], config.deformation_model().at(0.0)[0])
            self.meshes.prepare(mesh_cache_dir)
            deforming = [self.deforming[o] or self.soft[o] for o in range(self.num_solids) if mesh_index[o] >= 0]
            self.mesh_log = [f"{line} at t = 0 (deforming: refreshed every step, no disk cache)" if moves else
                             f"{line} once (rigid in its body frame: never rebuilt)"
                             for line, moves in zip(self.meshes.log, deforming)]
        real = runtime.real()
        count = max(self.num_solids, 1)
        self.kind = ti.field(ti.i32, count)
        self.mesh_index = ti.field(ti.i32, count)                # mesh of solid o in self.meshes, -1: none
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
            self.mesh_index.from_numpy(np.array(mesh_index, dtype=np.int32))
            self.params.from_numpy(np.stack([np.zeros(shapes.PARAM_SIZE) if s is None else s.pack()
                                             for s in shape_of]).astype(runtime.np_real()))
        self._moves = [PrescribedMotion(c.motion).moving or c.dynamic is not None for c in self.configs]
        self._export_meshes = {}                  # o -> body-frame export mesh of an analytic solid
        self._poses = [(np.eye(3), np.zeros(3))] * self.num_solids
        self._velocities = [(np.zeros(3), np.zeros(3))] * self.num_solids
        for o in range(self.num_solids):
            self.set_pose(o, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))

    @staticmethod
    def _mesh_spec(config, end_time, domain):
        """A mesh solid's spec: its placed (rest) mesh, on which sharp features are found once; a
        deforming mesh's grid covers the box it occupies until end_time, a soft solid's the domain;
        neither is cached."""
        vertices, faces = config.load()
        box = None
        if config.shape == "soft":
            if domain is None:
                raise ValueError(f"domain: solid {config.name!r} is soft; its grid covers the scene's domain, so "
                                 f"give SolidSet the domain")
            box = (np.asarray(domain[0], dtype=np.float64), np.asarray(domain[1], dtype=np.float64))
        elif config.deforms:
            if end_time is None:
                raise ValueError(f"end_time: solid {config.name!r} deforms; its grid is sized for the run's "
                                 f"duration, so give SolidSet the end time")
            box = config.deformation_box(end_time)
        return MeshSpec(config.name, vertices, faces, spacing=config.grid.spacing, margin=config.grid.margin,
                        container=config.container, smooth_distance=config.smooth_distance,
                        boundary_values=config.boundary_values, cache=config.cache and not config.deforms, box=box)

    @property
    def has_grid_values(self) -> bool:
        return self.has_meshes and self.meshes.has_grid_values

    # ------------------------------------------------------------------ poses (set by motion drivers)
    def set_pose(self, o: int, R, c, v, w) -> None:
        """Solid o now at x_w = R x_b + c, moving with v(p) = v + w x (p - c) (a few floats)."""
        R, c = np.asarray(R, dtype=np.float64), np.asarray(c, dtype=np.float64)
        self.rotation[o] = R.tolist()
        self.translation[o] = c.tolist()
        self.linear_velocity[o] = np.asarray(v, dtype=np.float64).tolist()
        self.angular_velocity[o] = np.asarray(w, dtype=np.float64).tolist()
        self._poses[o] = (R, c)
        self._velocities[o] = (np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64))

    def pose(self, o: int):
        """(R, c) of solid o as last set."""
        return self._poses[o]

    def velocity(self, o: int):
        """(v, w) of solid o as last set: v(p) = v + w x (p - c)."""
        return self._velocities[o]

    def changes(self, o: int) -> bool:
        """Whether solid o's pose or shape can change during the run (prescribed motion, dynamics,
        deformation); a solid that does not is exported once."""
        return self._moves[o] or self.deforming[o] or self.soft[o]

    # ------------------------------------------------------------------ queries (ti.func, world frame)
    @ti.func
    def _world(self, o, phi, n_b, closest_b, H, K, sharp, tri, bary, deformation_b):
        """A body-frame answer of solid o as a world-frame SurfacePoint; the surface velocity is the
        rigid motion's plus the deformation's (body frame) at the closest point."""
        R = self.rotation[o]
        c = self.translation[o]
        closest = R @ closest_b + c
        velocity = self.linear_velocity[o] + self.angular_velocity[o].cross(closest - c) + R @ deformation_b
        return self.Surface(phi=phi, normal=R @ n_b, closest=closest, H=H, K=K, sharp=sharp, tri=tri, bary=bary,
                            velocity=velocity)

    def _kinds_or(self, kinds):
        """The analytic kinds a query compiles in: ``kinds``, or (None) every kind of the scene."""
        return self.kinds if kinds is None else kinds

    @ti.func
    def _body(self, o, x):
        return self.rotation[o].transpose() @ (x - self.translation[o])

    @ti.func
    def query_shape(self, o, kind, params, x, kinds: ti.template()):
        """An analytic shape (kind, packed params) given in solid o's body frame, posed and moving
        with o, at world point x: a SurfacePoint (boundary methods represent solids with these).
        ``kinds``: the kinds ``kind`` can be (shapes.shape_query: only theirs are compiled in)."""
        phi, n_b, closest_b, H, K, sharp = shapes.shape_query(kind, params, self._body(o, x), kinds)
        return self._world(o, phi, n_b, closest_b, H, K, sharp, -1, 0.0 * x, 0.0 * x)

    @ti.func
    def query(self, o, x, meshes: ti.template() = True, kinds: ti.template() = None):
        """Solid o's own surface at world point x: a SurfacePoint. A caller that never queries a mesh solid
        (``meshes=False``) or queries only analytic solids of some ``kinds`` (default: all of the scene's,
        :attr:`kinds`) leaves the other code out of its kernel; a solid left out answers phi = 0, no normal."""
        x_b = self._body(o, x)
        phi, n_b, closest_b, H, K, sharp = shapes.shape_query(self.kind[o], self.params[o], x_b,
                                                              ti.static(self._kinds_or(kinds)))
        tri = -1
        bary = 0.0 * x
        deformation = 0.0 * x
        if ti.static(self.has_meshes and meshes):
            m = self.mesh_index[o]
            if m >= 0:
                phi, n_b, closest_b, H, K, sharp, tri, bary = self.meshes.query(m, x_b)
                deformation = self.meshes.surface_velocity(tri, bary)
        return self._world(o, phi, n_b, closest_b, H, K, sharp, tri, bary, deformation)

    @ti.func
    def cached_value(self, o, x):
        """(found, SurfacePoint, rho_B, grad rho_B) of a mesh solid with boundary_values: grid at a
        world point x inside its value grid, without a closest-triangle search: rho_B and its gradient
        from the node values, phi and the normal from the grid's trilinear sample (closest = x - phi n),
        the feature of the nearest node; found = 0 for every other solid or point."""
        found = 0
        rho = 0.0 * x[0]
        grad = 0.0 * x
        surface = self.Surface(phi=0.0 * x[0], normal=0.0 * x, closest=x, H=0.0 * x[0], K=0.0 * x[0], sharp=0,
                               tri=-1, bary=0.0 * x, velocity=0.0 * x)
        if ti.static(self.has_grid_values):
            m = self.mesh_index[o]
            if m >= 0:
                x_b = self._body(o, x)
                found, rho, grad_b = self.meshes.cached_value(m, x_b)
                if found:
                    surface = self._sampled_mesh(o, m, x_b)
                    grad = self.rotation[o] @ grad_b
        return found, surface, rho, grad

    @ti.func
    def _sampled_mesh(self, o, m, x_b):
        """Mesh solid o (mesh m) at body-frame x_b from its grid alone: phi and normal by trilinear
        sampling (closest = x - phi n), the feature of the nearest node, no closest-triangle search."""
        phi, n_b = self.meshes.sample(m, x_b)
        tri, bary = self.meshes.nearest_node_feature(m, x_b)
        return self._world(o, phi, n_b, x_b - phi * n_b, 0.0 * phi, 0.0 * phi, 0, tri, bary,
                           self.meshes.surface_velocity(tri, bary))

    @ti.func
    def sampled(self, o, x):
        """Solid o at world point x as cheaply as its representation allows: a mesh from its grid alone
        (phi, normal trilinear; H = K = 0; the nearest node's feature), an analytic shape exactly (query)."""
        surface = self.query_shape(o, self.kind[o], self.params[o], x, self.kinds)
        if ti.static(self.has_meshes):
            m = self.mesh_index[o]
            if m >= 0:
                surface = self._sampled_mesh(o, m, self._body(o, x))
        return surface

    @ti.func
    def body_phi(self, o, x_b):
        """Signed distance of solid o at body-frame x_b: exact for analytic shapes, a mesh's trilinear grid
        sample (its far value beyond the band)."""
        phi = shapes.shape_phi(self.kind[o], self.params[o], x_b, self.kinds)
        if ti.static(self.has_meshes):
            m = self.mesh_index[o]
            if m >= 0:
                phi, _ = self.meshes.sample(m, x_b)
        return phi

    @ti.func
    def nearest_feature(self, o, x):
        """(tri, bary) stored at the grid node of mesh solid o nearest world point x: the closest point of
        that node, no search (tri = -1 beyond the grid's band or off the grid)."""
        return self.meshes.nearest_node_feature(self.mesh_index[o], self._body(o, x))

    # ------------------------------------------------------------------ export
    def surface(self, o: int, extent: float) -> SolidSurface:
        """Solid o's surface in its current pose and shape. A mesh's vertices as last set (deformed
        ones too), moving with v + w x (p - c) + R u (u its body-frame vertex velocities), with the
        fluid's force per vertex as Coupler.spread_to_vertices last left it (a soft solid: also its
        ``displacement`` from rest); an analytic shape's export mesh (``extent``: the size of unbounded
        ones) with the rigid velocity."""
        R, c = self.pose(o)
        v, w = self.velocity(o)
        m = self.mesh_of[o]
        if m >= 0:
            vertices, faces = self.meshes.vertices(m), self.meshes.faces(m)
        else:
            if o not in self._export_meshes:
                self._export_meshes[o] = self.shapes[o].surface_mesh(extent)
            vertices, faces = self._export_meshes[o]
        world = vertices @ R.T + c
        point_data = {"velocity": v + np.cross(w, world - c)}
        if m >= 0:
            point_data["velocity"] += self.meshes.vertex_velocities(m) @ R.T
            point_data["fluid_force"] = self.meshes.vertex_forces(m)
            if self.soft[o]:
                point_data["displacement"] = world - self.meshes.specs[m].vertices
        return SolidSurface(self.names[o], world, faces, point_data)
