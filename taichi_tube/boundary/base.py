"""The one interface every boundary method shares (Tube Maps now; planar, density maps, volume
maps and boundary particles later), so the fluid solver never knows which one it talks to.

After :meth:`BoundaryMethod.update`, for every fluid particle i:
  particles.rho_b[i]       dimensionless boundary density (enters rho as rho0 * rho_b)
  particles.grad_rho_b[i]  its gradient with respect to x_i [1/m]
  vb_dot_grad[i]           sum over contributions of v_solid . grad rho_B,c [1/s] (moving walls)
  evaluated_at[i]          x_i when they were evaluated: where the boundary's force on i acts over
                           the step (x_i itself moves on in the advection that ends the step)
  contacts of i            one per surface piece within reach (k < contact_count[i]):
                           contact_solid[i, k]  the solid it belongs to,
                           contact_grad[i, k]   its share of grad rho_B (the shares sum to grad_rho_b[i]),
                           contact_rho[i, k]    its share of rho_B (the shares sum to rho_b[i]),
                           contact_point[i, k]  where its force acts: x_i - phi n, on the line of action
                                                through x_i, so each action/reaction pair has no torque,
                           contact_tri/bary     the mesh feature it came from (-1 for analytic shapes).
The fluid solver adds m_i kappa_i to ``pressure_weight[i]`` each time it applies the boundary's
pressure acceleration -kappa_i grad rho_B,i (``update`` zeroes it): over a step particle i pushes
contribution c with the force pressure_weight[i] * contact_grad[i, c], and the boundary pushes the
particle back with minus their sum. solids/coupling.py turns contacts into forces and torques.
"""
import taichi as ti

from taichi_tube import runtime

PUSH_OUT_DEPTH = 0.1       # x particle radius: where a particle found inside a solid is put back
MAX_CONTACTS = 8           # surface pieces per particle (a tank corner: 3 faces; + obstacles)


class ContactOverflowError(RuntimeError):
    """More surface pieces within reach of one particle than MAX_CONTACTS."""


@ti.data_oriented
class BoundaryMethod:
    """Per-particle boundary state, contacts, push-out: what all methods share."""

    name = "abstract"
    #: Whether the method reads the meshes' H and K (SolidSet.query): only then does a mesh refresh
    #: fit the curvature (scene.py sets MeshSet.fit_curvature from it; the normals are refreshed always).
    uses_curvature = False

    def __init__(self, particles, solids, support_radius):
        self.p = particles
        self.solids = solids
        self.h = float(support_radius)
        real = runtime.real()
        n = particles.n_max
        self.vb_dot_grad = ti.field(real, n)
        self.evaluated_at = ti.Vector.field(3, real, n)
        self.pressure_weight = ti.field(real, n)        # sum of m kappa over the step [kg]
        self.contact_count = ti.field(ti.i32, n)
        self.contact_solid = ti.field(ti.i32, (n, MAX_CONTACTS))
        self.contact_entry = ti.field(ti.i32, (n, MAX_CONTACTS))   # the method's own piece id
        self.contact_grad = ti.Vector.field(3, real, (n, MAX_CONTACTS))
        self.contact_rho = ti.field(real, (n, MAX_CONTACTS))
        self.contact_point = ti.Vector.field(3, real, (n, MAX_CONTACTS))
        self.contact_tri = ti.field(ti.i32, (n, MAX_CONTACTS))
        self.contact_bary = ti.Vector.field(3, real, (n, MAX_CONTACTS))
        self.pushed_out = ti.field(ti.i32, ())            # moves made by the last push_out call
        self.moves_by_solid = ti.field(ti.i32, max(solids.num_solids, 1))   # since reset_leak_counts
        self.was_pushed = ti.field(ti.i8, n)             # 1: push-out moved this particle (since the reset)
        particles.register(self.was_pushed)              # reordered with the particles
        self.inside = ti.field(ti.i32, ())               # particles found inside a solid (count_inside)
        self.near_boundary = ti.field(ti.i32, ())        # particles with some contact (count_near)
        self.overflow = ti.field(ti.i32, ())             # contacts dropped for lack of slots (0 between updates)

    # ------------------------------------------------------------------ the method's job
    def update(self) -> None:
        """Fill rho_b, grad_rho_b, vb_dot_grad and the contacts for the current positions (one host read:
        the dropped contacts, zero unless it raises)."""
        self._update()
        dropped = int(self.overflow[None])
        if dropped:
            self.overflow[None] = 0
            raise ContactOverflowError(
                f"boundary: {dropped} contact(s) found no slot: some particle is within reach of more "
                f"than {MAX_CONTACTS} surface pieces (solids overlapping or packed closer than the support radius "
                f"{self.h:.4g} m); move the solids apart")

    def _update(self):
        raise NotImplementedError

    def solid_refreshed(self, o: int) -> None:
        """Solid o's shape changed in its body frame (a deforming mesh, after MeshSet.refresh): a method
        keeping per-solid data (density maps) brings it up to date here; Tube Maps keeps none."""

    def count_near(self) -> int:
        """Particles with some contact at the last update (a solid within reach)."""
        self.near_boundary[None] = 0
        self._count_near()
        return int(self.near_boundary[None])

    @ti.kernel
    def _count_near(self):
        for i in range(self.p.n[None]):
            if self.contact_count[i] > 0:
                ti.atomic_add(self.near_boundary[None], 1)

    # ------------------------------------------------------------------ helpers for methods (ti.func)
    @ti.func
    def _begin(self, i):
        """Start particle i's boundary state: no contacts, no pressure weight yet."""
        self.contact_count[i] = 0
        self.pressure_weight[i] = 0.0

    @ti.func
    def _add_contact(self, i, entry, solid, rho, grad, x, surface):
        """A contribution ``rho`` to rho_B, of gradient ``grad``, from the method's piece ``entry`` of
        ``solid``, surface point ``surface`` (a SurfacePoint) seen from x; its force acts at x - phi n."""
        k = self.contact_count[i]
        if k < MAX_CONTACTS:
            self.contact_solid[i, k] = solid
            self.contact_entry[i, k] = entry
            self.contact_grad[i, k] = grad
            self.contact_rho[i, k] = rho
            self.contact_point[i, k] = x - surface.phi * surface.normal
            self.contact_tri[i, k] = surface.tri
            self.contact_bary[i, k] = surface.bary
            self.contact_count[i] = k + 1
        else:
            ti.atomic_add(self.overflow[None], 1)

    @ti.func
    def _add_to_contact(self, i, k, rho, grad):
        """Add ``rho`` and ``grad`` to particle i's contact k (a junction correction's share of that contact)."""
        self.contact_rho[i, k] += rho
        self.contact_grad[i, k] += grad

    @ti.func
    def _finish(self, i, rho_b, grad, vb_dot_grad):
        self.p.rho_b[i] = rho_b
        self.p.grad_rho_b[i] = grad
        self.vb_dot_grad[i] = vb_dot_grad
        self.evaluated_at[i] = self.p.x[i]

    # ------------------------------------------------------------------ safety net
    def push_out(self) -> int:
        """Move particles found inside a solid (phi < 0, SolidSet.query) back to depth PUSH_OUT_DEPTH * r
        on the fluid side and remove their velocity into the wall (relative to the wall's), so the move
        adds no energy; returns how many moves this call made (a particle inside two solids is moved
        twice). The moves per solid and the particles ever moved are kept until
        :meth:`reset_leak_counts` (:meth:`leak_counts`). Every method's wall acts on the particle there
        too (Tube Maps, density and volume maps, Akinci samples shifted wall_offset h / factor into the
        solid), but a particle the pressure solve let past the surface is out of the fluid's volume
        whatever the model says (issue 11 counts it from the geometry), so the net acts at the surface."""
        if self.solids.num_solids == 0:
            return 0
        self.pushed_out[None] = 0
        self._push_out(PUSH_OUT_DEPTH * self.p.particle_radius, 0)
        return int(self.pushed_out[None])

    @ti.kernel
    def _push_out(self, depth: float, count_only: ti.i32):
        """The push-out, or (``count_only``) :meth:`count_inside`'s count: one kernel, so the solids' query
        (a mesh's closest-triangle search) is compiled once for both."""
        for i in range(self.p.n[None]):
            inside = 0
            for o in range(self.solids.num_solids):
                s = self.solids.query(o, self.p.x[i])
                if count_only:
                    if s.phi < 0.0:
                        inside = 1
                elif s.phi < 0.0 and s.normal.norm_sqr() > 0.0:   # a mesh: no normal beyond its band
                    self.p.x[i] += (depth - s.phi) * s.normal
                    into_wall = (self.p.v[i] - s.velocity).dot(s.normal)
                    if into_wall < 0.0:
                        self.p.v[i] -= into_wall * s.normal
                    ti.atomic_add(self.pushed_out[None], 1)
                    ti.atomic_add(self.moves_by_solid[o], 1)
                    self.was_pushed[i] = ti.i8(1)
            if inside:
                ti.atomic_add(self.inside[None], 1)

    def reset_leak_counts(self) -> None:
        self.moves_by_solid.fill(0)
        self.was_pushed.fill(0)

    def leak_counts(self) -> tuple[int, list[int]]:
        """(distinct particles the push-out moved, moves per solid) since :meth:`reset_leak_counts`."""
        self.inside[None] = 0
        self._count_pushed()
        moves = self.moves_by_solid.to_numpy()[:self.solids.num_solids]
        return int(self.inside[None]), [int(m) for m in moves]

    @ti.kernel
    def _count_pushed(self):
        for i in range(self.p.n[None]):
            ti.atomic_add(self.inside[None], ti.cast(self.was_pushed[i], ti.i32))

    def count_inside(self) -> int:
        """Particles now on the far side of some solid's surface, phi < 0 (after a step's push-out:
        those it could not move). Any solid counts, analytic or mesh, obstacle or container; a mesh
        gives the sign alone where push-out finds no normal (deep inside, beyond its band; off a
        container's grid), and such particles count too."""
        if self.solids.num_solids == 0:
            return 0
        self.inside[None] = 0
        self._push_out(0.0, 1)
        return int(self.inside[None])
