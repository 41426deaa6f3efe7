"""Boundary particles (Akinci et al. 2012) as a boundary method: every solid's surface sampled with
particles that carry a pseudo-volume, summed like fluid neighbours.

- Samples: Poisson-disk points no closer than ``sample_spacing`` x particle radius (default 1: the
  minimum distance of SPlisHSPlasH's PoissonDiskSampling, its default for Akinci boundaries) on each
  solid's surface (geometry/surface_sampling.py; delta below it, see "the wall" below), in the solid's body
  frame: an analytic shape's points exactly on it (an unbounded plane or cylinder only where it crosses the scene's domain, SolidSet.domain);
  a mesh's as (triangle, barycentrics), so a deforming mesh or a soft surface carries them with its
  vertices. After a mesh's refresh (:meth:`solid_refreshed`) its samples are drawn again (host side) when
  some triangle's area has grown by more than ``stretch_ratio`` since they were drawn.
- Positions and velocities: x_b = R x_b,body + c, v_b = c_dot + w x (x_b - c) + R u (u: the mesh's
  interpolated vertex velocity), and the pseudo-volumes V_b = 1 / (W(0) + sum_{k != b} W_bk) over all
  boundary particles of all solids (a second NeighborGrid over them), recomputed when some pose,
  velocity or mesh shape changed since the last update: every step in a scene that moves, once in a
  static one.
- Per fluid particle i: rho_B = sum_b V_b W_ib (dimensionless: our solver's rho_b), grad rho_B =
  sum_b V_b grad W_ib, vb_dot_grad = sum_b V_b v_b . grad W_ib.

How sph/dfsph.py consumes them against SPlisHSPlasH's Akinci terms (its DFSPH with boundary particles, Psi_b =
rho0 V_b): the density V (W(0) + sum_j W_ij) + rho_B is SPlisHSPlasH's sum_b V_b W_ib exactly; the rate
v_i . grad rho_B - vb_dot_grad = sum_b V_b (v_i - v_b) . grad W_ib, its divergence term; the factor's
|d rho_hat / d x_i|^2 holds grad rho_B = sum_b V_b grad W_ib, as SPlisHSPlasH puts Psi_b grad W_ib
there (and no per-particle |grad|^2 of its own); the pressure acceleration -kappa_i grad rho_B is its
-sum_b Psi_b (p_i / rho_i^2) grad W_ib, one term, no kappa_b. Where we differ: the samples (trimesh
candidates thinned greedily, not SPlisHSPlasH's own Poisson sampler; analytic shapes sampled exactly,
not as meshes); SPlisHSPlasH recomputes V_b of dynamic bodies only, we whenever anything moves; the
solid's reaction is collected through contacts (below) rather than per boundary particle; and the
wall: SPlisHSPlasH samples the surface itself (our boundary.wall_offset 0), we sample it shifted into the
solid by delta = wall_offset h / factor, as Tube Maps and density maps shift their wall (boundary/tube.py),
so the methods compare at the same wall (an analytic shape's samples are drawn on the shape shrunk by
delta, geometry/surface_sampling.py offset_shape; a mesh's sit delta below their triangle, along its
normal). With the surface itself sampled, rho_B at one particle radius from a flat wall is 0.75
(A0(r) / A0(0)), and a lattice started there, as our scenes start one, is 50 % compressed.

Contacts: one per solid within reach, its rho and gradient summed over that solid's boundary particles,
its point x_i + s g/|g| (g the contact's gradient, s the distance to the solid's nearest boundary
particle): on the line of action through x_i, so each action/reaction pair's torque cancels, and near
the surface; tri/bary of that nearest particle (-1 on analytic shapes), for the per-vertex spread.
Push-out and leak counts: boundary/base.py (the solids' SDFs).
"""
import math

import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.boundary.base import MAX_CONTACTS, BoundaryMethod
from taichi_tube.geometry.surface_sampling import sample_mesh, sample_shape
from taichi_tube.sph.kernel import cubic_grad_w, cubic_w
from taichi_tube.sph.neighbors import NeighborGrid

DEFAULT_SPACING = 1.0          # x particle radius: the samples' minimum distance (SPlisHSPlasH: r)
DEFAULT_STRETCH = 2.0          # area ratio of a triangle since sampling that triggers re-sampling
FACES_AT_A_CORNER = 3          # neighbour capacity: three faces' samples within h of a corner's


@ti.data_oriented
class AkinciBoundary(BoundaryMethod):
    """rho_B = sum_b V_b W_ib over boundary particles on every solid; one contact per solid within reach."""

    name = "akinci"

    def __init__(self, particles, solids, support_radius, sample_spacing=DEFAULT_SPACING,
                 stretch_ratio=DEFAULT_STRETCH, factor=5.0, wall_offset=0.0):
        super().__init__(particles, solids, support_radius)
        self.delta = self.h * float(wall_offset) / float(factor)   # the samples' depth below the surface
        if not sample_spacing > 0:
            raise ValueError(f"boundary.sample_spacing: must be > 0 (got {sample_spacing!r})")
        if not stretch_ratio > 1:
            raise ValueError(f"boundary.stretch_ratio: must be > 1 (got {stretch_ratio!r})")
        self.spacing = float(sample_spacing) * particles.particle_radius
        self.stretch_ratio = float(stretch_ratio)
        self.domain = solids.domain
        meshes = solids.meshes
        self.sampled_area_np = np.zeros(meshes.layout.num_faces if solids.has_meshes else 1)
        self.samples = [self._sample(o) for o in range(solids.num_solids)]
        self.resamples = [0] * solids.num_solids
        changing = [solids.deforming[o] or solids.soft[o] for o in range(solids.num_solids)]
        self._shape_changes = any(changing)
        # deforming surfaces may grow: room for stretch_ratio^2 times their first samples
        growth = [self.stretch_ratio ** 2 if c else 1.0 for c in changing]
        self.capacity = max(int(sum(math.ceil(g * len(s["body"])) for g, s in zip(growth, self.samples))), 1)
        real = runtime.real()
        cap = self.capacity
        self.count = ti.field(ti.i32, ())
        self.b_solid = ti.field(ti.i32, cap)
        self.b_body = ti.Vector.field(3, real, cap)        # body frame (analytic shapes)
        self.b_tri = ti.field(ti.i32, cap)                 # global triangle (meshes), else -1
        self.b_bary = ti.Vector.field(3, real, cap)
        self.b_x = ti.Vector.field(3, real, cap)           # world frame, now
        self.b_v = ti.Vector.field(3, real, cap)
        self.volume = ti.field(real, cap)                  # V_b [m^3]
        self.sampled_area = ti.field(real, self.sampled_area_np.shape[0])
        self.worst_stretch = ti.field(real, ())
        self.contact_near = ti.field(real, (particles.n_max, MAX_CONTACTS))
        lo, hi = self._grid_box()
        neighbors = int(FACES_AT_A_CORNER * math.pi * (self.h / self.spacing) ** 2) + 16
        self.grid = NeighborGrid(lo, hi, self.h, cap, max_neighbors=neighbors)
        self.refreshes = 0                                 # V_b recomputations (a static scene: 1)
        self._placed = None
        self._upload()

    @classmethod
    def from_config(cls, boundary_config, particles, solids, support_radius):
        b = boundary_config
        return cls(particles, solids, support_radius, sample_spacing=b.sample_spacing, stretch_ratio=b.stretch_ratio,
                   factor=b.factor, wall_offset=b.wall_offset)

    # ------------------------------------------------------------------ samples (host side, rare)
    def _sample(self, o):
        """Solid o's samples in its body frame: {"body", "tri" (global, -1: analytic), "bary"}."""
        solids = self.solids
        m = solids.mesh_of[o]
        if m >= 0:
            meshes = solids.meshes
            vertices, faces = meshes.vertices(m), meshes.faces(m)
            points, tri, bary = sample_mesh(vertices, faces, self.spacing, seed=o)
            first = int(meshes.layout.face_begin[m])
            corners = vertices[faces]
            self.sampled_area_np[first:first + len(faces)] = 0.5 * np.linalg.norm(
                np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
            return {"body": np.zeros_like(points), "tri": tri + first, "bary": bary}
        config = solids.configs[o]
        box = None
        if not config.bounded:
            if self.domain is None:
                raise ValueError(f"boundary.method: akinci samples an unbounded {config.shape} (solid {config.name!r}) "
                                 f"only inside the scene's domain, and none was given (SolidSet domain); use a bounded "
                                 f"shape (a box) or give the domain")
            box = self._body_box(o)
        points = sample_shape(solids.shapes[o], self.spacing, box, seed=o, offset=-self.delta)
        return {"body": points, "tri": np.full(len(points), -1), "bary": np.zeros_like(points)}

    def _body_box(self, o):
        """The domain's box seen in solid o's body frame (the box around its corners there)."""
        R, c = self.solids.pose(o)
        lo, hi = (np.asarray(v, dtype=np.float64) for v in self.domain)
        corners = np.array([[(lo, hi)[k >> a & 1][a] for a in range(3)] for k in range(8)])
        body = (corners - c) @ R
        return body.min(axis=0), body.max(axis=0)

    def _grid_box(self):
        if self.domain is not None:
            return self.domain
        points = [s["body"] for s in self.samples if s["tri"].size and s["tri"][0] < 0]
        meshes = [self.solids.meshes.vertices(m) for m in range(self.solids.meshes.layout.num_meshes)] \
            if self.solids.has_meshes else []
        points = np.concatenate(points + meshes) if points + meshes else np.zeros((1, 3))
        return points.min(axis=0) - self.h, points.max(axis=0) + self.h

    def _upload(self):
        """All solids' samples into the fields; positions and V_b refreshed at the next update."""
        count = sum(len(s["body"]) for s in self.samples)
        if count > self.capacity:
            raise ValueError(f"boundary.sample_spacing: the solids' surfaces now need {count} boundary particles, more "
                             f"than the {self.capacity} allocated (stretch_ratio^2 x a deforming surface's first "
                             f"samples): some surface grew more than that; raise boundary.sample_spacing")
        real = runtime.np_real()

        def padded(key, width, dtype):
            rows = np.concatenate([s[key] for s in self.samples]) if self.samples else np.zeros((0, width))
            out = np.zeros((self.capacity,) + ((width,) if width > 1 else ()), dtype=dtype)
            out[:count] = rows.reshape(out[:count].shape)
            return out

        solid = np.concatenate([np.full(len(s["body"]), o) for o, s in enumerate(self.samples)]) \
            if self.samples else np.zeros(0)
        self.b_solid.from_numpy(np.pad(solid, (0, self.capacity - count)).astype(np.int32))
        self.b_body.from_numpy(padded("body", 3, real))
        self.b_tri.from_numpy(padded("tri", 1, np.int32))
        self.b_bary.from_numpy(padded("bary", 3, real))
        self.sampled_area.from_numpy(self.sampled_area_np.astype(real))
        self.count[None] = count
        self._placed = None

    def counts(self) -> list[int]:
        """Boundary particles per solid now."""
        return [len(s["body"]) for s in self.samples]

    def solid_refreshed(self, o: int) -> None:
        """Mesh solid o changed shape: draw its samples again if some triangle's area grew by more than
        stretch_ratio since they were drawn (else they ride on their triangles)."""
        m = self.solids.mesh_of[o]
        if m < 0:
            return
        begin = self.solids.meshes.layout.face_begin
        self._stretch(int(begin[m]), int(begin[m + 1]))
        if self.worst_stretch[None] > self.stretch_ratio:
            self.replace_samples(o, self._sample(o))
            self.resamples[o] += 1

    def replace_samples(self, o: int, samples: dict) -> None:
        """Solid o's boundary particles from now on: {"body" (N, 3) body frame, "tri" (N,) global triangle
        or -1, "bary" (N, 3)} (a re-sampling; a test's own lattice)."""
        self.samples[o] = samples
        self._upload()

    @ti.kernel
    def _stretch(self, first: ti.i32, last: ti.i32):
        """Largest area ratio, now over at sampling, of the triangles first..last-1."""
        layout = self.solids.meshes.layout
        self.worst_stretch[None] = 0.0
        for t in range(first, last):
            f = layout.faces[t]
            a, b, c = layout.vertices[f[0]], layout.vertices[f[1]], layout.vertices[f[2]]
            area = 0.5 * (b - a).cross(c - a).norm()
            if self.sampled_area[t] > 0.0:
                ti.atomic_max(self.worst_stretch[None], area / self.sampled_area[t])

    # ------------------------------------------------------------------ positions and V_b
    def _motion_state(self):
        solids = self.solids
        return b"".join(np.concatenate([np.ravel(a) for a in solids.pose(o) + solids.velocity(o)]).tobytes()
                        for o in range(solids.num_solids))

    def update(self) -> None:
        state = self._motion_state()
        if self._shape_changes or state != self._placed:
            self._place()
            self.grid.build(self.b_x, self.count)
            self._volumes()
            self._placed = state
            self.refreshes += 1
        super().update()

    @ti.kernel
    def _place(self):
        solids = self.solids
        for b in range(self.count[None]):
            o = self.b_solid[b]
            x_b = self.b_body[b]
            deformation = 0.0 * x_b
            if ti.static(solids.has_meshes):
                tri = self.b_tri[b]
                if tri >= 0:
                    f = solids.meshes.layout.faces[tri]
                    w = self.b_bary[b]
                    corner = ti.Matrix.cols([solids.meshes.layout.vertices[f[k]] for k in ti.static(range(3))])
                    n = (corner[:, 1] - corner[:, 0]).cross(corner[:, 2] - corner[:, 0])   # into the fluid
                    if n.norm_sqr() > 0.0:                                               # (an obstacle's)
                        n = n.normalized() * solids.meshes.sign[solids.mesh_index[o]]
                    x_b = corner @ w - self.delta * n
                    deformation = solids.meshes.surface_velocity(tri, w)
            R, c = solids.rotation[o], solids.translation[o]
            x = R @ x_b + c
            self.b_x[b] = x
            self.b_v[b] = solids.linear_velocity[o] + solids.angular_velocity[o].cross(x - c) + R @ deformation

    @ti.func
    def _volume_task(self, b, k, total: ti.template()):
        total += cubic_w((self.b_x[b] - self.b_x[k]).norm(), self.h)

    @ti.kernel
    def _volumes(self):
        """V_b = 1 / (W(0) + sum_{k != b} W_bk) over all boundary particles (Akinci et al. 2012, Eq. 4)."""
        for b in range(self.count[None]):
            total = cubic_w(0.0, self.h)
            self.grid.for_all_neighbors(b, self._volume_task, total)
            self.volume[b] = 1.0 / total

    # ------------------------------------------------------------------ per particle
    @ti.func
    def _slot(self, i, o):
        """Particle i's contact with solid o (opened empty if new); -1 when no slot is left."""
        found = -1
        for k in range(self.contact_count[i]):
            if self.contact_solid[i, k] == o:
                found = k
        if found < 0:
            k = self.contact_count[i]
            if k < MAX_CONTACTS:
                self.contact_solid[i, k] = o
                self.contact_entry[i, k] = o
                self.contact_rho[i, k] = 0.0
                self.contact_grad[i, k] = ti.Vector([0.0, 0.0, 0.0])
                self.contact_near[i, k] = 2.0 * self.h
                self.contact_count[i] = k + 1
                found = k
            else:
                ti.atomic_add(self.overflow[None], 1)
        return found

    @ti.func
    def _boundary_task(self, i, b, d, sums: ti.template()):
        """Boundary particle b at x_i - d: V_b W, V_b grad W, V_b v_b . grad W into sums and its contact."""
        r = d.norm()
        value = self.volume[b] * cubic_w(r, self.h)
        g = self.volume[b] * cubic_grad_w(d, self.h)
        k = self._slot(i, self.b_solid[b])
        if k >= 0:
            self.contact_rho[i, k] += value
            self.contact_grad[i, k] += g
            if r < self.contact_near[i, k]:
                self.contact_near[i, k] = r
                self.contact_tri[i, k] = self.b_tri[b]
                self.contact_bary[i, k] = self.b_bary[b]
        sums += ti.Vector([value, g[0], g[1], g[2], self.b_v[b].dot(g)])

    @ti.kernel
    def _update(self):
        for i in range(self.p.n[None]):
            x = self.p.x[i]
            self._begin(i)
            sums = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
            self.grid.for_all_near(i, x, self._boundary_task, sums)
            for k in range(self.contact_count[i]):        # on the line of action through x_i
                g = self.contact_grad[i, k]
                direction = 0.0 * g
                if g.norm_sqr() > 0.0:
                    direction = g.normalized()
                self.contact_point[i, k] = x + self.contact_near[i, k] * direction
            self._finish(i, sums[0], ti.Vector([sums[1], sums[2], sums[3]]), sums[4])
