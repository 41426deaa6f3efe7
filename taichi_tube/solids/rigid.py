"""Rigid-body dynamics of the solids with ``dynamic:``: the motion driver that sets their poses from
gravity, the fluid's force and torque (two-way, weak coupling) and contacts.

State per body, in numpy (a few floats per body): centre of mass x, linear velocity v, world
angular momentum L, and the unit quaternion q of the body's principal frame (x_w = R(q) P^T
(x_b - x_b,com) + x for body-frame points x_b, P the principal axes in the body frame). The
solid set's pose follows: R = R(q) P^T, c = x - R x_b,com, so R = I, c = 0 as configured.

One step of size dt (symplectic Euler, the fluid particles' scheme too):
  kick   v += dt G / m,  L += dt T               G = m g + F, T = tau: F, tau the fluid's force and
                                                 torque about x over the last step (Coupler), as
                                                 SPlisHSPlasH hands boundary forces to its bodies
  drift  x += dt v,  q <- the torque-free flow of the body over dt
  contact                                        solids/contact.py: impulses, position correction

Added-mass stabilisation. With the fluid's load one step old, a body accelerating by a feels the
fluid it sets moving one step late, about -M a for added mass M, and the step-to-step error grows
by M / m: a submerged sphere (M = rho0 V / 2) of density ratio 0.1 shot out of the water at 15 m/s
(tools/rigid_stability.py). The body is therefore integrated as if m_a heavier, with m_a times its
last acceleration added back (an artificial added mass): (m + m_a) a_n+1 = G_n + m_a a_n, i.e. G
and T are relaxed, G_eff <- w G + (1 - w) G_eff with w = m / (m + m_a) (the same w for the torque:
an added inertia in the same proportion). The error then grows by (m_a - M) / (m + m_a), below 1
for m_a > (M - m) / 2; steady loads, steady accelerations (free fall) and equilibria are unchanged.
But the relaxation delays every force by about dt m_a / m, a hydrostatic spring's too, which makes
a light floating body oscillate (a floating box of ratio 0.01 with m_a = rho0 V / 2: 11 m/s): m_a
must follow the fluid actually moved. So m_a = C times the fluid mass the body displaces, read from
Archimedes: the fluid's force against gravity over g, between 0 and rho0 V (in air 0, submerged
C rho0 V, a floating body C m), held at its largest over the last DISPLACED_HOLD s or so (it decays
by exp(-dt / DISPLACED_HOLD) per step): read from one step's force, a body oscillating against
the fluid would lower its own m_a every half swing (a submerged sphere of ratio 0.02: 185 m/s). C = dynamic.added_mass_coefficient, 0 for the plain weak coupling.
The torque-free rotation is the splitting of Dullweber, Leimkuhler and McLachlan (1997): the
kinetic energy sum_i Pi_i^2 / (2 I_i) (Pi = R(q)^T L in the principal frame) is split per axis,
each part a rotation about one principal axis by dt Pi_i / I_i, composed symmetrically
(1, 2, 3, 2, 1 with half steps but the middle one). Each piece is exact, so L is kept and the
energy error stays bounded (symplectic, second order) where a naive q_dot = w q / 2 drifts.
"""
import numpy as np

from taichi_tube.geometry.transforms import (quaternion_axis_angle, quaternion_from_matrix, quaternion_multiply,
                                             quaternion_to_matrix)
from taichi_tube.solids.contact import RigidContacts

DISPLACED_HOLD = 0.1      # s, the decay time of the displaced fluid mass held for m_a
_SPLIT = ((0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5))      # (principal axis, fraction of dt)
CSV_COLUMNS = ("time", "body", "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
               "fx", "fy", "fz", "tx", "ty", "tz")


def principal_frame(inertia):
    """(principal moments (3,), P (3, 3) with the principal axes as columns, det P = +1)."""
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return moments, axes


class RigidBodies:
    """The dynamic solids of a SolidSet. ``contact_spacing``: distance between the surface points
    tested for contact, ``contact_slop``: the depth a resting contact keeps (solids/contact.py);
    ``fluid_density``: rho0 of the added-mass stabilisation."""

    def __init__(self, solids, gravity, contact_spacing: float, contact_slop: float, fluid_density: float = 1000.0):
        self.solids = solids
        configs = solids.configs
        self.index = [o for o, c in enumerate(configs) if c.dynamic is not None]
        self.names = [configs[o].name for o in self.index]
        self.gravity = np.asarray(gravity, dtype=np.float64)
        n = len(self.index)
        self.mass = np.zeros(n)
        self.com_body = np.zeros((n, 3))          # centre of mass in the body (configured) frame
        self.moments = np.zeros((n, 3))           # principal moments of inertia [kg m^2]
        self.axes = np.zeros((n, 3, 3))           # P: principal axes in the body frame (columns)
        self.x, self.v, self.L = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        self.q = np.zeros((n, 4))                 # principal frame -> world
        self.force, self.torque = np.zeros((n, 3)), np.zeros((n, 3))   # the fluid's, torque about x
        self.added_mass_coefficient = np.zeros(n)      # C
        self.displaceable = np.zeros(n)                # rho0 V: the most fluid a body can displace [kg]
        self.displaced = np.zeros(n)                   # held estimate of the fluid displaced [kg]
        self.restitution = np.zeros(n)
        self.friction = np.zeros(n)
        for k, o in enumerate(self.index):
            config = configs[o]
            props = config.mass_properties()
            density = config.body_density()
            self.mass[k] = density * props.volume
            self.com_body[k] = props.center
            self.moments[k], self.axes[k] = principal_frame(density * props.inertia)
            self.x[k] = props.center
            self.q[k] = quaternion_from_matrix(self.axes[k])     # R = R(q) P^T = I as configured
            self.v[k] = config.dynamic.velocity
            self.L[k] = self.inertia_world(k) @ np.asarray(config.dynamic.angular_velocity, dtype=np.float64)
            self.restitution[k] = config.dynamic.restitution
            self.friction[k] = config.dynamic.friction
            self.added_mass_coefficient[k] = config.dynamic.added_mass_coefficient
            self.displaceable[k] = fluid_density * props.volume
        self.load = self.mass[:, None] * self.gravity         # G_eff, T_eff: the relaxed load
        self.load_torque = np.zeros((n, 3))
        self.contacts = RigidContacts(solids, self.index, contact_spacing, contact_slop)
        self.last_contacts = 0
        self.set_poses()

    def __len__(self):
        return len(self.index)

    # ------------------------------------------------------------------ kinematics
    def rotation(self, k) -> np.ndarray:
        """R of body k: world from body (configured) frame."""
        return quaternion_to_matrix(self.q[k]) @ self.axes[k].T

    def orientation(self, k) -> np.ndarray:
        """The unit quaternion of :meth:`rotation` (identity as configured)."""
        return quaternion_from_matrix(self.rotation(k))

    def inertia_world(self, k) -> np.ndarray:
        Rp = quaternion_to_matrix(self.q[k])
        return Rp @ np.diag(self.moments[k]) @ Rp.T

    def inverse_inertia_world(self, k) -> np.ndarray:
        Rp = quaternion_to_matrix(self.q[k])
        return Rp @ np.diag(1.0 / self.moments[k]) @ Rp.T

    def angular_velocity(self, k) -> np.ndarray:
        return self.inverse_inertia_world(k) @ self.L[k]

    def kinetic_energy(self) -> np.ndarray:
        return np.array([0.5 * self.mass[k] * self.v[k] @ self.v[k] + 0.5 * self.L[k] @ self.angular_velocity(k)
                         for k in range(len(self))])

    def set_poses(self) -> None:
        """Write every body's pose and velocity to the solid set."""
        for k, o in enumerate(self.index):
            R = self.rotation(k)
            c = self.x[k] - R @ self.com_body[k]
            w = self.angular_velocity(k)
            self.solids.set_pose(o, R, c, self.v[k] + np.cross(w, c - self.x[k]), w)

    def max_surface_speed(self) -> float:
        """An upper bound of the speed of any surface point (for the CFL step size)."""
        reach = self.contacts.reach
        speeds = [np.linalg.norm(self.v[k]) + np.linalg.norm(self.angular_velocity(k)) * reach[k]
                  for k in range(len(self))]
        return max(speeds, default=0.0)

    # ------------------------------------------------------------------ coupling and stepping
    def receive_fluid_load(self, force, torque_about_c) -> None:
        """The fluid's force and torque on each solid over the last step (Coupler: torque about the
        solid's c); kept per body with the torque about its centre of mass."""
        for k, o in enumerate(self.index):
            R, c = self.solids.pose(o)
            self.force[k] = force[o]
            self.torque[k] = torque_about_c[o] + np.cross(c - self.x[k], force[o])

    def advance(self, dt: float) -> None:
        """One step: kick with gravity and the fluid's last load (relaxed), drift, contacts, poses."""
        w = self.relaxation(dt)[:, None]
        self.load = w * (self.mass[:, None] * self.gravity + self.force) + (1.0 - w) * self.load
        self.load_torque = w * self.torque + (1.0 - w) * self.load_torque
        self.v += dt * self.load / self.mass[:, None]
        self.L += dt * self.load_torque
        self.x += dt * self.v
        for k in range(len(self)):
            self.q[k] = self._free_rotation(k, dt)
        self.set_poses()
        contacts = self.contacts.detect()
        self.last_contacts = len(contacts)
        if contacts:
            self.contacts.resolve(self, contacts, dt)
            self.set_poses()

    def relaxation(self, dt) -> np.ndarray:
        """w = m / (m + m_a) per body, m_a = C times the fluid mass displaced (Archimedes, held)."""
        g = np.linalg.norm(self.gravity)
        if g == 0.0:
            now = self.displaceable
        else:
            now = np.clip(self.force @ (-self.gravity / g) / g, 0.0, self.displaceable)
        self.displaced = np.maximum(now, np.exp(-dt / DISPLACED_HOLD) * self.displaced)
        return self.mass / (self.mass + self.added_mass_coefficient * self.displaced)

    def _free_rotation(self, k, dt) -> np.ndarray:
        q, L, moments = self.q[k], self.L[k], self.moments[k]
        for axis, fraction in _SPLIT:
            pi = quaternion_to_matrix(q).T @ L                  # angular momentum, principal frame
            h = fraction * dt
            q = quaternion_multiply(q, quaternion_axis_angle(np.eye(3)[axis], h * pi[axis] / moments[axis]))
        return q / np.linalg.norm(q)

    # ------------------------------------------------------------------ output
    def csv_rows(self, time: float) -> list[list]:
        """One row per body (CSV_COLUMNS): centre of mass, orientation, velocities, the fluid's
        last force and torque (about the centre of mass)."""
        return [[time, name, *self.x[k], *self.orientation(k), *self.v[k], *self.angular_velocity(k),
                 *self.force[k], *self.torque[k]] for k, name in enumerate(self.names)]
