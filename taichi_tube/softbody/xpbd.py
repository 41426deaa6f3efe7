"""XPBD soft bodies on tetrahedra: all soft bodies of a scene in shared fields (vertices, tets, edges
and render vertices concatenated, per-body offsets), one compiled solver for any number of bodies.

One step of size dt is ``substeps`` substeps of h = dt / substeps ("small steps", Macklin et al. 2019),
each:
  predict   x_prev = x;  v += h (g + f_ext / m);  x += h v           (pinned vertices: 1/m = 0, fixed)
  solve     ``iterations`` Gauss–Seidel sweeps over the constraints, multipliers lambda reset to 0 at
            the first sweep of each substep and kept across sweeps; then contact with the solids
  velocity  v = (x - x_prev) / h, then restitution at contacts, then damping (below)
``external_force`` (per tet vertex [N], filled by the coupler) is held over the substeps of a step and
not cleared by it; gravity is separate.

Constraints (stiffness k = 1 / alpha, softbody/material.py):
- per tet, the neo-Hookean pair of Macklin & Müller 2021, C_D = |F|_F and C_H = det F - gamma
  (k_D = 0 leaves the volume constraint of the distance model). The two are solved together, as one
  2 x 2 block of XPBD's update (Macklin et al. 2016, Eq. 18):
      (I + K~ A) dlambda = -K~ C - lambda,   A_ab = sum_j w_j grad_j C_a . grad_j C_b,   K~ = diag(k h^2),
  Eq. 18 multiplied by K~ = alpha~^-1 (so k = 0 is allowed); dx_j = w_j sum_a dlambda_a grad_j C_a.
  Solved one after the other instead, the two do not cancel at rest (at F = I their gradients are
  parallel and C_H < 0 < C_D), and an unloaded body creeps; the block solve keeps the rest state exact.
- per edge, distance C = |x_i - x_j| - l0: the scalar form of the same update.
Damping (``damping`` c [1/s]): after the velocity update each vertex's velocity relative to its body's
rigid motion decays by exp(-c h) (Müller et al. 2007, "Position based dynamics", Sec. 3.5); a pinned
body's reference is rest. It leaves rigid motion and any state at rest alone, so the steady state is
that of the constraints. (XPBD's own damping, their Eq. 26, was tried first: with one sweep per substep
its term grad C . (x - x_prev) sees the predicted drift h^2 g and biased the cantilever's sag by +23 %
at 20 substeps; and damping along the constraint gradients misses shear, since at F = I both
gradients are the volumetric direction.)
Gauss–Seidel in parallel by graph colouring (softbody/coloring.py): constraints are stored sorted by
colour and a colour's constraints share no vertex. On the CPU a small scene (fewer than SERIAL_BELOW
constraints) runs each step as one serial kernel instead: a parallel loop costs ~15-50 us to launch
(measured on 2 cores), more than a colour of a small mesh takes. Both visit the constraints in the same
order, so they give the same numbers; both are deterministic run to run.

Contact (per vertex, after each sweep) with every solid of a SolidSet (SolidSet.query, any analytic or
mesh solid) but the body's own one (``own_solid``: the solid that shows its surface to the fluid): a
vertex with phi < 0 moves out along the normal by -phi; Coulomb friction on the tangential motion
relative to the solid over the substep (Macklin et al. 2014, "Unified particle physics", Eq. 24: kept
if shorter than mu * depth, else shortened by mu * depth); restitution in the velocity pass (Müller et
al. 2020, "Detailed rigid body simulation with extended PBD", Eq. 34: the normal velocity becomes
-e v_n of before the solve, e = 0 below 2 |g| h). Limit: no self-collision and no body-body contact
(soft bodies do not see each other).

Interface (b: body index):
    bodies = SoftBodies([soft_body(...), ...], gravity=(0, 0, -9.81), substeps=20, solids=solid_set)
    bodies.external_force                     # field (V,), vec3 [N], global vertex index offset[b] + i
    bodies.step(dt)
    bodies.write_surface(b, positions, velocities, start)   # embedded render vertices into fields
    bodies.spread_surface_forces(b, forces, start)          # per render vertex [N] -> external_force (adds)
    bodies.spread_surface_force_density(b, density, start)  # per render vertex [N/m^3] -> external_force (adds)
    bodies.volume(b), bodies.inverted_count(b), bodies.positions(b), bodies.surface(b), bodies.tets(b)
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime
from taichi_tube.softbody import coloring, tet_mesh

SERIAL_BELOW = 20000      # CPU: constraints below which a step is one serial kernel
_TINY = 1e-30


def _ranges(offsets) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:])]


@ti.data_oriented
class SoftBodies:
    """The soft bodies of a scene. ``solids``: a SolidSet to collide with (None: no contact);
    ``own_solid[b]``: the solid index body b ignores (-1: none); ``parallel``: force the per-colour
    parallel loops (True) or the serial kernel (False); None chooses (serial on the CPU below SERIAL_BELOW)."""

    def __init__(self, bodies, gravity, substeps: int = 20, iterations: int = 1, solids=None, own_solid=None,
                 parallel=None):
        self.bodies = list(bodies)
        if not self.bodies:
            raise ValueError("SoftBodies: no bodies; build none when the scene has no soft solid")
        if substeps < 1 or iterations < 1:
            raise ValueError(f"substeps and iterations must be >= 1 (got {substeps}, {iterations})")
        self.substeps, self.iterations = int(substeps), int(iterations)
        self.solids = solids
        self.has_contact = solids is not None and solids.num_solids > 0
        self.has_damping = any(b.damping > 0 for b in self.bodies)
        own = [-1] * len(self.bodies) if own_solid is None else list(own_solid)
        # contact queries a mesh solid only if some body has one other than its own (its surface mesh):
        # else the mesh query is not compiled into the contact kernels
        self.contact_meshes = self.has_contact and any(
            o != own[b] for o in range(solids.num_solids) if solids.mesh_of[o] >= 0 for b in range(len(self.bodies)))
        count = lambda key: np.array([0] + [len(getattr(b, key)) for b in self.bodies])
        self.vertex_offset = np.cumsum(count("vertices"))
        self.tet_offset = np.cumsum(count("tets"))
        self.edge_offset = np.cumsum(count("edges"))
        self.surface_offset = np.cumsum(count("surface_vertices"))
        self.num_vertices, self.num_tets = int(self.vertex_offset[-1]), int(self.tet_offset[-1])
        self.num_edges, self.num_surface = int(self.edge_offset[-1]), int(self.surface_offset[-1])
        nb = len(self.bodies)
        shift = lambda key, offsets: np.concatenate([getattr(b, key) + offsets[k] for k, b in enumerate(self.bodies)])
        rest = np.concatenate([b.vertices for b in self.bodies])
        mass = np.concatenate([b.mass for b in self.bodies])
        free = ~np.concatenate([b.pinned for b in self.bodies]) & (mass > 0)
        tets = shift("tets", self.vertex_offset).reshape(-1, 4)
        edges = shift("edges", self.vertex_offset).reshape(-1, 2)
        tet_body = np.repeat(np.arange(nb), np.diff(self.tet_offset))
        self._tet_order, tet_colours = coloring.colour_order(coloring.colour(tets, self.num_vertices))
        self._edge_order, edge_colours = coloring.colour_order(coloring.colour(edges, self.num_vertices))
        self.tet_colours, self.edge_colours = _ranges(tet_colours), _ranges(edge_colours)
        tets, tet_body = tets[self._tet_order], tet_body[self._tet_order]
        edges = edges[self._edge_order]
        self.serial = (ti.lang.impl.current_cfg().arch == ti.cpu and self.num_tets + self.num_edges < SERIAL_BELOW
                       if parallel is None else not parallel)

        real, np_real = runtime.real(), runtime.np_real()
        size = lambda n: max(int(n), 1)
        field = lambda dtype, n, values=None: self._field(ti.field(dtype, size(n)), values, n)
        vector = lambda k, dtype, n, values=None: self._field(ti.Vector.field(k, dtype, size(n)), values, n)
        nv, nt, ne, ns = self.num_vertices, self.num_tets, self.num_edges, self.num_surface
        self.x = vector(3, real, nv, rest.astype(np_real))
        self.v = vector(3, real, nv)
        self.x_prev = vector(3, real, nv)
        self.v_pre = vector(3, real, nv)                    # velocity before the solve (restitution)
        self.external_force = vector(3, real, nv)           # [N], held over the substeps of a step
        self.inv_mass = field(real, nv, np.where(free, 1.0 / np.where(free, mass, 1.0), 0.0).astype(np_real))
        rest_volume = np.zeros(nv)                          # lumped: a quarter of each tet's (= mass / density)
        np.add.at(rest_volume, tets.ravel(), np.repeat(tet_mesh.tet_volumes(rest, tets) / 4.0, 4))
        self.vertex_volume = field(real, nv, rest_volume.astype(np_real))
        self.vertex_body = field(ti.i32, nv, np.repeat(np.arange(nb), np.diff(self.vertex_offset)).astype(np.int32))
        self.contact_normal = vector(3, real, nv)           # zero: no contact in this substep
        self.contact_velocity = vector(3, real, nv)         # the solid's surface velocity there
        self.tet = vector(4, ti.i32, nt, tets.astype(np.int32))
        self.tet_body = field(ti.i32, nt, tet_body.astype(np.int32))
        self.rest_inverse = ti.Matrix.field(3, 3, real, size(nt))
        if nt:
            x = rest[tets]
            self.rest_inverse.from_numpy(np.linalg.inv(np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0],
                                                                 x[:, 3] - x[:, 0]], axis=2)).astype(np_real))
        stiffness = np.concatenate([b.tet_stiffness.reshape(-1, 3) for b in self.bodies])[self._tet_order]
        self.tet_stiffness = vector(3, real, nt, stiffness.astype(np_real))      # k_D, k_H, gamma
        self.tet_lambda = vector(2, real, nt)
        self.edge = vector(2, ti.i32, ne, edges.astype(np.int32))
        self.edge_length = field(real, ne, np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
                                 .astype(np_real))
        k_edge = np.concatenate([b.edge_stiffness for b in self.bodies])[self._edge_order]
        self.edge_stiffness = field(real, ne, k_edge.astype(np_real))
        self.edge_lambda = field(real, ne)
        self.gravity = ti.Vector.field(3, real, ())
        self.gravity[None] = [float(g) for g in gravity]
        self.friction = field(real, nb, np.array([b.friction for b in self.bodies], dtype=np_real))
        self.restitution = field(real, nb, np.array([b.restitution for b in self.bodies], dtype=np_real))
        self.own_solid = field(ti.i32, nb, np.array(own, dtype=np.int32))
        surface_ids = np.concatenate([b.embedding.vertex_ids(b.tets) + self.vertex_offset[k]
                                      for k, b in enumerate(self.bodies)])
        weights = np.concatenate([b.embedding.weights for b in self.bodies])
        self.surface_vertex = vector(4, ti.i32, ns, surface_ids.astype(np.int32))
        self.surface_weight = vector(4, real, ns, weights.astype(np_real))
        order = np.argsort(surface_ids.ravel(), kind="stable")     # the transpose (CSR): tet vertex <- surface
        start = np.concatenate([[0], np.cumsum(np.bincount(surface_ids.ravel(), minlength=nv))])
        self.gather_start = field(ti.i32, nv + 1, start.astype(np.int32))
        self.gather_surface = field(ti.i32, 4 * ns, np.repeat(np.arange(ns), 4)[order].astype(np.int32))
        self.gather_weight = field(real, 4 * ns, weights.ravel()[order].astype(np_real))
        self.num_bodies = nb
        self.damping_rate = field(real, nb, np.array([b.damping for b in self.bodies], dtype=np_real))
        self.body_pinned = field(ti.i32, nb, np.array([b.pinned.any() for b in self.bodies], dtype=np.int32))
        self.body_sums = ti.Matrix.field(5, 3, real, nb)          # mass, m x, m v, m x cross v (rows)
        self.body_inertia = ti.Matrix.field(3, 3, real, nb)       # sum m (|x|^2 I - x x^T)
        self.body_center = ti.Vector.field(3, real, nb)
        self.body_velocity = ti.Vector.field(3, real, nb)
        self.body_spin = ti.Vector.field(3, real, nb)
        self.body_volume = field(real, nb)
        self.body_inverted = field(ti.i32, nb)

    @staticmethod
    def _field(f, values, n):
        if values is not None and n:
            f.from_numpy(np.ascontiguousarray(values))
        return f

    # ------------------------------------------------------------------ per element (ti.func)
    @ti.func
    def _predict_vertex(self, i, h):
        self.x_prev[i] = self.x[i]
        self.contact_normal[i] = ti.Vector([0.0, 0.0, 0.0])
        w = self.inv_mass[i]
        if w > 0.0:
            self.v[i] += h * (self.gravity[None] + w * self.external_force[i])
            self.x[i] += h * self.v[i]
        self.v_pre[i] = self.v[i]

    @ti.func
    def _tet_pair(self, k):
        """Tet k's vertex ids, (C_D, C_H) and their gradients w.r.t. vertices 1..3 (the columns of
        (dC/dF) Dm^-T; vertex 0 takes minus their sum, see _column)."""
        ids = self.tet[k]
        x0 = self.x[ids[0]]
        rest_inverse = self.rest_inverse[k]
        F = ti.Matrix.cols([self.x[ids[1]] - x0, self.x[ids[2]] - x0, self.x[ids[3]] - x0]) @ rest_inverse
        f0 = ti.Vector([F[0, 0], F[1, 0], F[2, 0]])
        f1 = ti.Vector([F[0, 1], F[1, 1], F[2, 1]])
        f2 = ti.Vector([F[0, 2], F[1, 2], F[2, 2]])
        norm = F.norm()
        c = ti.Vector([norm, F.determinant() - self.tet_stiffness[k][2]])
        g_dev = (F / ti.max(norm, _TINY)) @ rest_inverse.transpose()
        g_hyd = ti.Matrix.cols([f1.cross(f2), f2.cross(f0), f0.cross(f1)]) @ rest_inverse.transpose()
        return ids, c, g_dev, g_hyd

    @ti.func
    def _tet_update(self, ids, g_dev, g_hyd, s, r):
        """Solve (I + diag(s) A) d = r, A_ab = sum_j w_j grad_j C_a . grad_j C_b, and move
        target[ids[j]] by w_j (d_D grad_j C_D + d_H grad_j C_H); returns d."""
        a_dd, a_dh, a_hh = 0.0, 0.0, 0.0
        for j in ti.static(range(4)):
            gd, gh = self._column(g_dev, j), self._column(g_hyd, j)
            w = self.inv_mass[ids[j]]
            a_dd += w * gd.dot(gd)
            a_dh += w * gd.dot(gh)
            a_hh += w * gh.dot(gh)
        m00, m01 = s[0] * a_dd + 1.0, s[0] * a_dh
        m10, m11 = s[1] * a_dh, s[1] * a_hh + 1.0
        det = m00 * m11 - m01 * m10
        d = ti.Vector([(r[0] * m11 - m01 * r[1]) / det, (m00 * r[1] - m10 * r[0]) / det])
        for j in ti.static(range(4)):
            self.x[ids[j]] += self.inv_mass[ids[j]] * (d[0] * self._column(g_dev, j) + d[1] * self._column(g_hyd, j))
        return d

    @ti.func
    def _tet(self, k, h, first):
        """XPBD's Eq. 18 for tet k's neo-Hookean pair, as one 2 x 2 block (module docstring)."""
        ids, c, g_dev, g_hyd = self._tet_pair(k)
        lam = self.tet_lambda[k]
        if first:
            lam = ti.Vector([0.0, 0.0])
        s = ti.Vector([self.tet_stiffness[k][0], self.tet_stiffness[k][1]]) * h * h
        self.tet_lambda[k] = lam + self._tet_update(ids, g_dev, g_hyd, s, -s * c - lam)

    @ti.func
    def _column(self, g, j: ti.template()):
        """Gradient of vertex j from the 3 x 3 matrix of those of vertices 1..3."""
        column = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(j == 0):
            column = -ti.Vector([g[0, 0] + g[0, 1] + g[0, 2], g[1, 0] + g[1, 1] + g[1, 2], g[2, 0] + g[2, 1] + g[2, 2]])
        else:
            column = ti.Vector([g[0, j - 1], g[1, j - 1], g[2, j - 1]])
        return column

    @ti.func
    def _edge_update(self, k, s, r):
        """Solve (1 + s (w_i + w_j)) d = r for edge k and move x_i, x_j by +-w d n; returns d."""
        i, j = self.edge[k][0], self.edge[k][1]
        d = self.x[i] - self.x[j]
        n = d / ti.max(d.norm(), _TINY)
        wi, wj = self.inv_mass[i], self.inv_mass[j]
        step = r / (s * (wi + wj) + 1.0)
        self.x[i] += wi * step * n
        self.x[j] -= wj * step * n
        return step

    @ti.func
    def _edge(self, k, h, first):
        """XPBD's Eq. 18 for distance constraint k."""
        i, j = self.edge[k][0], self.edge[k][1]
        lam = self.edge_lambda[k]
        if first:
            lam = 0.0
        s = self.edge_stiffness[k] * h * h
        c = (self.x[i] - self.x[j]).norm() - self.edge_length[k]
        self.edge_lambda[k] = lam + self._edge_update(k, s, -s * c - lam)

    @ti.func
    def _contact_vertex(self, i, h):
        b = self.vertex_body[i]
        if self.inv_mass[i] > 0.0:
            for o in range(self.solids.num_solids):
                if o != self.own_solid[b]:
                    q = self.solids.query(o, self.x[i], self.contact_meshes)
                    if q.phi < 0.0 and q.normal.norm_sqr() > 0.0:     # (a mesh gives no normal beyond its band)
                        depth = -q.phi
                        x = self.x[i] + depth * q.normal
                        slip = (x - self.x_prev[i]) - h * q.velocity
                        tangential = slip - slip.dot(q.normal) * q.normal
                        length = tangential.norm()
                        limit = self.friction[b] * depth
                        if length <= limit:
                            x -= tangential
                        else:
                            x -= tangential * (limit / length)
                        self.x[i] = x
                        self.contact_normal[i] = q.normal
                        self.contact_velocity[i] = q.velocity

    @ti.func
    def _rigid_motion(self):
        """Per body, the rigid motion of its free vertices (centre of mass c, velocity u, angular velocity
        w = I^-1 L), or zero for a pinned body; one serial pass, so the sums are the same every run."""
        for b in range(self.num_bodies):
            self.body_sums[b] = ti.Matrix.zero(float, 5, 3)
        ti.loop_config(serialize=True)
        for i in range(self.num_vertices):
            w = self.inv_mass[i]
            if w > 0.0:
                m, x, v = 1.0 / w, self.x[i], self.v[i]
                inertia = x.dot(x) * ti.Matrix.identity(float, 3) - x.outer_product(x)
                self.body_sums[self.vertex_body[i]] += ti.Matrix.rows([ti.Vector([m, 0.0, 0.0]), m * x, m * v,
                                                                       m * x.cross(v), ti.Vector([0.0, 0.0, 0.0])])
                self.body_inertia[self.vertex_body[i]] += m * inertia
        for b in range(self.num_bodies):
            sums = self.body_sums[b]
            mass = sums[0, 0]
            c = ti.Vector([sums[1, 0], sums[1, 1], sums[1, 2]]) / mass
            u = ti.Vector([sums[2, 0], sums[2, 1], sums[2, 2]]) / mass
            L = ti.Vector([sums[3, 0], sums[3, 1], sums[3, 2]]) - mass * c.cross(u)
            inertia = self.body_inertia[b] - mass * (c.dot(c) * ti.Matrix.identity(float, 3) - c.outer_product(c))
            self.body_inertia[b] = ti.Matrix.zero(float, 3, 3)
            self.body_center[b] = c
            self.body_velocity[b] = ti.Vector([0.0, 0.0, 0.0])
            self.body_spin[b] = ti.Vector([0.0, 0.0, 0.0])
            if not self.body_pinned[b]:
                self.body_velocity[b] = u
                self.body_spin[b] = inertia.inverse() @ L

    @ti.func
    def _damp_vertex(self, i, h):
        """v <- v + (1 - exp(-c h)) (v_rigid - v): deformation velocities decay at rate c (Müller et al.
        2007, Sec. 3.5; toward zero for a pinned body)."""
        if self.inv_mass[i] > 0.0:
            b = self.vertex_body[i]
            rigid = self.body_velocity[b] + self.body_spin[b].cross(self.x[i] - self.body_center[b])
            self.v[i] += (1.0 - ti.exp(-self.damping_rate[b] * h)) * (rigid - self.v[i])

    @ti.func
    def _finish_vertex(self, i, h):
        v = (self.x[i] - self.x_prev[i]) / h
        n = self.contact_normal[i]
        if n.norm_sqr() > 0.0:
            solid = self.contact_velocity[i]
            before = (self.v_pre[i] - solid).dot(n)
            e = self.restitution[self.vertex_body[i]]
            if before > -2.0 * self.gravity[None].norm() * h:
                e = 0.0
            v += n * (-(v - solid).dot(n) + ti.max(-e * before, 0.0))
        self.v[i] = v

    # ------------------------------------------------------------------ kernels
    @ti.kernel
    def _steps_serial(self, substeps: ti.i32, h: float):
        ti.loop_config(serialize=True)
        for _ in range(substeps):
            for i in range(self.num_vertices):
                self._predict_vertex(i, h)
            for sweep in range(self.iterations):
                for k in range(self.num_tets):
                    self._tet(k, h, sweep == 0)
                for k in range(self.num_edges):
                    self._edge(k, h, sweep == 0)
                if ti.static(self.has_contact):
                    for i in range(self.num_vertices):
                        self._contact_vertex(i, h)
            for i in range(self.num_vertices):
                self._finish_vertex(i, h)
            if ti.static(self.has_damping):
                self._rigid_motion()
                for i in range(self.num_vertices):
                    self._damp_vertex(i, h)

    @ti.kernel
    def _predict(self, h: float):
        for i in range(self.num_vertices):
            self._predict_vertex(i, h)

    @ti.kernel
    def _solve_tets(self, begin: ti.i32, end: ti.i32, h: float, first: ti.i32):
        for k in range(begin, end):
            self._tet(k, h, first)

    @ti.kernel
    def _solve_edges(self, begin: ti.i32, end: ti.i32, h: float, first: ti.i32):
        for k in range(begin, end):
            self._edge(k, h, first)

    @ti.kernel
    def _damp(self, h: float):
        self._rigid_motion()
        for i in range(self.num_vertices):
            self._damp_vertex(i, h)

    @ti.kernel
    def _contact(self, h: float):
        for i in range(self.num_vertices):
            self._contact_vertex(i, h)

    @ti.kernel
    def _finish(self, h: float):
        for i in range(self.num_vertices):
            self._finish_vertex(i, h)

    def step(self, dt: float) -> None:
        """Advance all bodies by dt (``substeps`` substeps)."""
        h = dt / self.substeps
        if self.serial:
            self._steps_serial(self.substeps, h)
            return
        for _ in range(self.substeps):
            self._predict(h)
            for sweep in range(self.iterations):
                for begin, end in self.tet_colours:
                    self._solve_tets(begin, end, h, sweep == 0)
                for begin, end in self.edge_colours:
                    self._solve_edges(begin, end, h, sweep == 0)
                if self.has_contact:
                    self._contact(h)
            self._finish(h)
            if self.has_damping:
                self._damp(h)

    # ------------------------------------------------------------------ the embedded surface
    @ti.kernel
    def _write_surface(self, begin: ti.i32, end: ti.i32, positions: ti.template(), velocities: ti.template(),
                       start: ti.i32):
        for s in range(begin, end):
            ids, w = self.surface_vertex[s], self.surface_weight[s]
            x = ti.Vector([0.0, 0.0, 0.0])
            v = ti.Vector([0.0, 0.0, 0.0])
            for j in ti.static(range(4)):
                x += w[j] * self.x[ids[j]]
                v += w[j] * self.v[ids[j]]
            positions[start + s - begin] = x
            velocities[start + s - begin] = v

    def write_surface(self, b: int, positions, velocities, start: int = 0) -> None:
        """Body b's render vertices now, x_s = sum_j w_sj x_j (v likewise), into the vec3 fields
        ``positions`` / ``velocities`` from index ``start`` (world frame)."""
        self._write_surface(int(self.surface_offset[b]), int(self.surface_offset[b + 1]), positions, velocities,
                            start)

    @ti.kernel
    def _spread(self, begin: ti.i32, end: ti.i32, surface_begin: ti.i32, forces: ti.template(), start: ti.i32):
        for i in range(begin, end):
            f = ti.Vector([0.0, 0.0, 0.0])
            for k in range(self.gather_start[i], self.gather_start[i + 1]):
                f += self.gather_weight[k] * forces[start + self.gather_surface[k] - surface_begin]
            self.external_force[i] += f

    def spread_surface_forces(self, b: int, forces, start: int = 0) -> None:
        """Add the forces [N] on body b's render vertices (vec3 field ``forces`` from index ``start``)
        to its tet vertices' ``external_force`` with the embedding's weights (a gather in a fixed order;
        the total is kept to round-off). Clear ``external_force`` (``fill(0)``) before a new step's forces."""
        self._spread(int(self.vertex_offset[b]), int(self.vertex_offset[b + 1]), int(self.surface_offset[b]),
                     forces, start)

    @ti.kernel
    def _spread_density(self, begin: ti.i32, end: ti.i32, surface_begin: ti.i32, density: ti.template(),
                        start: ti.i32):
        for i in range(begin, end):
            f = ti.Vector([0.0, 0.0, 0.0])
            weight = 0.0
            for k in range(self.gather_start[i], self.gather_start[i + 1]):
                f += self.gather_weight[k] * density[start + self.gather_surface[k] - surface_begin]
                weight += self.gather_weight[k]
            if weight > 0.0:
                self.external_force[i] += self.vertex_volume[i] * f / weight

    def spread_surface_force_density(self, b: int, density, start: int = 0) -> None:
        """Supplement D's last step for tets: the force density [N/m^3] on body b's render vertices (vec3
        field ``density`` from index ``start``) interpolated to its tet vertices with the embedding's
        weights (the weighted mean over the render vertices each carries; none: no force), times the
        vertex volume (vertex mass / density), added to ``external_force``. Nothing keeps the total."""
        self._spread_density(int(self.vertex_offset[b]), int(self.vertex_offset[b + 1]),
                             int(self.surface_offset[b]), density, start)

    # ------------------------------------------------------------------ diagnostics and export
    @ti.kernel
    def _measure(self):
        for b in self.body_volume:
            self.body_volume[b] = 0.0
            self.body_inverted[b] = 0
        for k in range(self.num_tets):
            ids = self.tet[k]
            x0 = self.x[ids[0]]
            volume = ti.Matrix.cols([self.x[ids[1]] - x0, self.x[ids[2]] - x0, self.x[ids[3]] - x0]).determinant() / 6.0
            self.body_volume[self.tet_body[k]] += volume
            if volume <= 0.0:
                self.body_inverted[self.tet_body[k]] += 1

    def volume(self, b: int) -> float:
        """Body b's volume now, the sum of its tets' signed volumes [m^3]."""
        self._measure()
        return float(self.body_volume[b])

    def inverted_count(self, b: int) -> int:
        """How many of body b's tets are inverted or flat now."""
        self._measure()
        return int(self.body_inverted[b])

    def _slice(self, f, b):
        return f.to_numpy()[self.vertex_offset[b]:self.vertex_offset[b + 1]].astype(np.float64)

    def positions(self, b: int) -> np.ndarray:
        return self._slice(self.x, b)

    def velocities(self, b: int) -> np.ndarray:
        return self._slice(self.v, b)

    def set_state(self, b: int, positions, velocities=None) -> None:
        """Put body b's tet vertices at ``positions`` (V_b, 3) moving with ``velocities`` (default 0)."""
        lo, hi = self.vertex_offset[b], self.vertex_offset[b + 1]
        for f, values in ((self.x, positions), (self.v, np.zeros((hi - lo, 3)) if velocities is None else velocities)):
            data = f.to_numpy()
            data[lo:hi] = values
            f.from_numpy(data)

    def tets(self, b: int) -> np.ndarray:
        """Body b's tets on its own vertex indices (T_b, 4), as given."""
        return self.bodies[b].tets

    def surface(self, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body b's render surface now: (vertices (S, 3), faces (F, 3), velocities (S, 3)), world frame."""
        body = self.bodies[b]
        ids, w = body.embedding.vertex_ids(body.tets), body.embedding.weights[..., None]
        return ((w * self.positions(b)[ids]).sum(axis=1), body.surface_faces,
                (w * self.velocities(b)[ids]).sum(axis=1))
