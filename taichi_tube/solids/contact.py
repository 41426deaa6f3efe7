"""Contacts of dynamic bodies with the other solids (static, prescribed or dynamic), from signed
distances: simple and stable rather than exact.

Detection (a Taichi kernel): every bounded, non-container solid carries points on its surface
(its surface mesh's vertices, subdivided to ``spacing``, in its body frame). A point of solid a
that lies inside solid b (phi_b < 0, SolidSet.query) is a penetration of depth -phi_b along b's
normal. Per pair of solids, the penetrations (both ways) give one contact normal (their
depth-weighted mean) and a small manifold: the deepest point and the extreme points of the patch
along MANIFOLD_DIRECTIONS directions in the contact plane (a box flat on the floor: its corners),
so the impulses can stop rotation as well as translation.

Response (numpy, a few points). An impact first: where the patch's depth-weighted centre
approaches faster than the resting speed, one impulse there reverses its normal velocity to
-e v_n (restitution e), with Coulomb friction |j_t| <= mu j_n (one point, so a sphere bounces
straight and a box landing flat does not start to spin). Then sequential impulses (Catto 2005,
accumulated clamping) over the manifold stop what still approaches (v_n >= 0 at every point,
friction at each); then each body is moved out along the normal by its pair's largest depth
beyond ``slop`` (shared by inverse mass, no velocity change), so a resting body stays ``slop``
deep, its contact found every step and its weight stopped by impulses each step: it neither
sinks nor jitters.
"""
from dataclasses import dataclass

import numpy as np
import taichi as ti
import trimesh

from taichi_tube import runtime

MAX_ITERATIONS = 50        # sweeps over the manifold points, until no impulse changes by more than
CONVERGED = 1e-9           # this fraction of the largest one
RESTING_STEPS = 2.0        # approach speeds below this many steps of gravity do not bounce
MANIFOLD_DIRECTIONS = 8    # extreme points of a contact patch taken along this many directions


@dataclass
class Contact:
    a: int                 # solid pushed along +normal
    b: int                 # solid pushed along -normal
    normal: np.ndarray     # unit, from b into a
    center: np.ndarray     # the patch's depth-weighted centre, world
    points: np.ndarray     # (k, 3) the manifold, world
    depth: float           # the largest penetration


def surface_samples(solids, o, spacing) -> np.ndarray:
    """Points on solid o's surface in its body frame, no farther apart than about ``spacing``."""
    config = solids.configs[o]
    vertices, faces = config.load() if solids.mesh_of[o] >= 0 else solids.shapes[o].surface_mesh()
    vertices, _ = trimesh.remesh.subdivide_to_size(np.asarray(vertices, dtype=np.float64), np.asarray(faces),
                                                   max_edge=spacing, max_iter=20)
    return np.unique(vertices, axis=0)


def manifold(points, depths, normal) -> np.ndarray:
    """The deepest point and the patch's extreme points along directions in the contact plane."""
    t1 = np.cross(normal, np.eye(3)[int(np.argmin(np.abs(normal)))])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    angles = np.pi * np.arange(MANIFOLD_DIRECTIONS) * 2.0 / MANIFOLD_DIRECTIONS
    directions = np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2
    chosen = np.unique(np.concatenate([[np.argmax(depths)], np.argmax(points @ directions.T, axis=0)]))
    return points[chosen]


@ti.data_oriented
class RigidContacts:
    """Contact detection between the solids of a SolidSet and the response on its dynamic bodies
    (``dynamic``: their solid indices)."""

    def __init__(self, solids, dynamic, spacing: float, slop: float):
        self.solids = solids
        self.slop = float(slop)
        n = solids.num_solids
        self.is_dynamic = np.zeros(n, dtype=bool)
        self.is_dynamic[list(dynamic)] = True
        sampled = [o for o, c in enumerate(solids.configs) if c.bounded and not c.container]
        samples = {o: surface_samples(solids, o, spacing) for o in sampled}
        self.reach = []           # per dynamic body: farthest sample from its centre of mass
        for o in dynamic:
            center = solids.configs[o].mass_properties().center
            self.reach.append(float(np.linalg.norm(samples[o] - center, axis=1).max()))
        points = np.concatenate([samples[o] for o in sampled]) if sampled else np.zeros((1, 3))
        owner = np.concatenate([np.full(len(samples[o]), o) for o in sampled]) if sampled else np.zeros(1)
        self.num_samples = len(points) if sampled else 0
        active = np.zeros((n, n), dtype=np.int32)
        for a in sampled:
            for b in range(n):
                active[a, b] = a != b and (self.is_dynamic[a] or self.is_dynamic[b])
        # the mesh query is compiled into detection only if some active pair tests points against a mesh
        self.query_meshes = bool(active[:, [o for o in range(n) if solids.mesh_of[o] >= 0]].any())
        real = runtime.real()
        size = max(self.num_samples, 1)
        self.sample_body = ti.Vector.field(3, real, size)
        self.sample_owner = ti.field(ti.i32, size)
        self.sample_body.from_numpy(points.astype(runtime.np_real()))
        self.sample_owner.from_numpy(owner.astype(np.int32))
        m = max(n, 1)
        self.pair_active = ti.field(ti.i32, (m, m))
        self.pair_active.from_numpy(active if n else np.zeros((1, 1), dtype=np.int32))
        # penetrations found: the pair (lower, higher solid index), point, normal from the higher
        # solid into the lower one, depth; a point may be inside two other solids
        self.capacity = size * max(min(n - 1, 3), 1)
        self.hits = ti.field(ti.i32, ())
        self.hit_pair = ti.Vector.field(2, ti.i32, self.capacity)
        self.hit_point = ti.Vector.field(3, real, self.capacity)
        self.hit_normal = ti.Vector.field(3, real, self.capacity)
        self.hit_depth = ti.field(real, self.capacity)

    # ------------------------------------------------------------------ detection
    @ti.kernel
    def _detect(self):
        self.hits[None] = 0
        for s in range(self.num_samples):
            a = self.sample_owner[s]
            p = self.solids.rotation[a] @ self.sample_body[s] + self.solids.translation[a]
            for b in range(self.solids.num_solids):
                if self.pair_active[a, b]:
                    q = self.solids.query(b, p, self.query_meshes)
                    if q.phi < 0.0 and q.normal.norm_sqr() > 0.0:   # (a mesh gives no normal beyond its band)
                        k = ti.atomic_add(self.hits[None], 1)
                        if k < self.capacity:
                            self.hit_pair[k] = ti.Vector([ti.min(a, b), ti.max(a, b)])
                            self.hit_point[k] = p
                            self.hit_normal[k] = q.normal if a < b else -q.normal
                            self.hit_depth[k] = -q.phi

    def detect(self) -> list[Contact]:
        """One contact (normal, manifold, depth) per pair of penetrating solids at their current poses."""
        if self.num_samples == 0:
            return []
        self._detect()
        count = min(int(self.hits[None]), self.capacity)
        if count == 0:
            return []
        pairs = self.hit_pair.to_numpy()[:count]
        points, normals = self.hit_point.to_numpy()[:count], self.hit_normal.to_numpy()[:count]
        depths = self.hit_depth.to_numpy()[:count]
        contacts = []
        for a, b in np.unique(pairs, axis=0):
            mine = np.all(pairs == (a, b), axis=1)
            direction = depths[mine] @ normals[mine]
            length = np.linalg.norm(direction)
            if length == 0.0:
                continue
            normal = direction / length
            center = depths[mine] @ points[mine] / depths[mine].sum()
            contacts.append(Contact(int(a), int(b), normal, center, manifold(points[mine], depths[mine], normal),
                                    float(depths[mine].max())))
        return contacts

    # ------------------------------------------------------------------ response
    def resolve(self, bodies, contacts: list[Contact], dt: float) -> None:
        """Impulses on ``bodies`` (RigidBodies) for ``contacts``, then the position correction."""
        body_of = {o: k for k, o in enumerate(bodies.index)}
        resting = RESTING_STEPS * np.linalg.norm(bodies.gravity) * dt
        solid_v, solid_w = self.solids.linear_velocity.to_numpy(), self.solids.angular_velocity.to_numpy()
        solid_c = self.solids.translation.to_numpy()
        inv_inertia = {k: bodies.inverse_inertia_world(k) for k in body_of.values()}

        def point_velocity(o, p):
            k = body_of.get(o)
            if k is None:                               # static or prescribed: its surface velocity
                return solid_v[o] + np.cross(solid_w[o], p - solid_c[o])
            return bodies.v[k] + np.cross(inv_inertia[k] @ bodies.L[k], p - bodies.x[k])

        def apply(o, p, impulse):
            k = body_of.get(o)
            if k is not None:
                bodies.v[k] += impulse / bodies.mass[k]
                bodies.L[k] += np.cross(p - bodies.x[k], impulse)

        def inverse_mass(o, p, direction):
            """The inverse of the effective mass of solid o at p along ``direction``."""
            k = body_of.get(o)
            if k is None:
                return 0.0
            arm = np.cross(p - bodies.x[k], direction)
            return 1.0 / bodies.mass[k] + arm @ inv_inertia[k] @ arm

        def impulse(i, c, p, mu, target, normal_impulse, tangent_impulse):
            """Sequential-impulse update of point i: normal velocity ``target`` (accumulated
            normal impulse >= 0), then friction within the cone; returns the largest change."""
            n = c.normal
            v_rel = point_velocity(c.a, p) - point_velocity(c.b, p)
            k_n = inverse_mass(c.a, p, n) + inverse_mass(c.b, p, n)
            total = max(normal_impulse[i] + (target - v_rel @ n) / k_n, 0.0)
            step, normal_impulse[i] = total - normal_impulse[i], total
            apply(c.a, p, step * n)
            apply(c.b, p, -step * n)
            v_rel = point_velocity(c.a, p) - point_velocity(c.b, p)
            v_t = v_rel - (v_rel @ n) * n
            speed = np.linalg.norm(v_t)
            if speed == 0.0:
                return abs(step)
            t = v_t / speed
            total = tangent_impulse[i] - v_t / (inverse_mass(c.a, p, t) + inverse_mass(c.b, p, t))
            limit = mu * normal_impulse[i]
            size = np.linalg.norm(total)
            if size > limit:
                total *= limit / size
            friction_step, tangent_impulse[i] = total - tangent_impulse[i], total
            apply(c.a, p, friction_step)
            apply(c.b, p, -friction_step)
            return max(abs(step), np.linalg.norm(friction_step))

        params = [self._parameters(bodies, body_of, c) for c in contacts]
        for c, (e, mu) in zip(contacts, params):                                  # impacts
            vn = (point_velocity(c.a, c.center) - point_velocity(c.b, c.center)) @ c.normal
            if vn < -resting:
                impulse(0, c, c.center, mu, -e * vn, np.zeros(1), np.zeros((1, 3)))
        points = [(c, p, mu) for c, (_, mu) in zip(contacts, params) for p in c.points]
        normal_impulse = np.zeros(len(points))
        tangent_impulse = np.zeros((len(points), 3))
        for _ in range(MAX_ITERATIONS):                                           # non-penetration
            largest = max(impulse(i, c, p, mu, 0.0, normal_impulse, tangent_impulse)
                          for i, (c, p, mu) in enumerate(points))
            if largest <= CONVERGED * max(normal_impulse.max(), 1e-300):
                break
        for c in contacts:
            excess = c.depth - self.slop
            ka, kb = body_of.get(c.a), body_of.get(c.b)
            wa = 0.0 if ka is None else 1.0 / bodies.mass[ka]
            wb = 0.0 if kb is None else 1.0 / bodies.mass[kb]
            if excess > 0.0:
                if ka is not None:
                    bodies.x[ka] += excess * wa / (wa + wb) * c.normal
                if kb is not None:
                    bodies.x[kb] -= excess * wb / (wa + wb) * c.normal

    @staticmethod
    def _parameters(bodies, body_of, contact):
        """(restitution, friction) of a contact: the dynamic body's, or for two bodies the
        smaller restitution and the geometric mean of the frictions."""
        ks = [body_of[o] for o in (contact.a, contact.b) if o in body_of]
        e = min(bodies.restitution[k] for k in ks)
        mu = float(np.prod([bodies.friction[k] for k in ks])) ** (1.0 / len(ks))
        return e, mu
