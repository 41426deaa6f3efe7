"""Prescribed rigid motion of a solid: static, constant translation, constant rotation, keyframes.

A pose maps the solid as configured (body frame) to the world: x_w = R x_b + c. The velocity of
the material point now at world position p is v(p) = c_dot + omega x (p - c).
"""
import numpy as np

from taichi_tube.geometry.transforms import rotation_matrix_axis_angle, rotation_matrix_xyz_deg

_FD_STEP = 1e-5          # seconds, central differences for keyframe velocities


class PrescribedMotion:
    """Pose and velocity at time t of one motion config (None or ``type: static``: at rest)."""

    def __init__(self, motion):
        self.motion = motion
        self.moving = motion is not None and motion.type != "static"

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, c) with x_world = R x_body + c."""
        m = self.motion
        if not self.moving:
            return np.eye(3), np.zeros(3)
        if m.type == "translate":
            return np.eye(3), np.asarray(m.velocity, dtype=np.float64) * t
        if m.type == "rotate":
            R = rotation_matrix_axis_angle(m.axis, m.angular_velocity * t)
            center = np.asarray(m.center, dtype=np.float64)
            return R, center - R @ center
        return self._keyframe_pose(t)

    def _keyframe_pose(self, t):
        """Linear interpolation of translation and Euler angles, held outside the key range."""
        keys = self.motion.keys
        times = np.array([k.time for k in keys])
        translations = np.array([k.translation for k in keys], dtype=np.float64)
        angles = np.array([k.rotation_deg for k in keys], dtype=np.float64)
        translation = np.array([np.interp(t, times, translations[:, a]) for a in range(3)])
        angle = np.array([np.interp(t, times, angles[:, a]) for a in range(3)])
        R = rotation_matrix_xyz_deg(angle)
        center = np.asarray(self.motion.center, dtype=np.float64)
        return R, center + translation - R @ center

    def velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(c_dot, omega): v(p) = c_dot + omega x (p - c) for world points p."""
        m = self.motion
        if not self.moving:
            return np.zeros(3), np.zeros(3)
        if m.type == "translate":
            return np.asarray(m.velocity, dtype=np.float64), np.zeros(3)
        if m.type == "rotate":
            axis = np.asarray(m.axis, dtype=np.float64)
            omega = axis / np.linalg.norm(axis) * m.angular_velocity
            R, c = self.pose(t)
            center = np.asarray(m.center, dtype=np.float64)
            return -np.cross(omega, R @ center), omega     # d/dt (center - R center)
        (R0, c0), (R1, c1) = self.pose(t - _FD_STEP), self.pose(t + _FD_STEP)
        skew = (R1 - R0) / (2 * _FD_STEP) @ self.pose(t)[0].T  # R_dot R^T = [omega]_x
        omega = np.array([skew[2, 1] - skew[1, 2], skew[0, 2] - skew[2, 0], skew[1, 0] - skew[0, 1]]) / 2
        return (c1 - c0) / (2 * _FD_STEP), omega


class PrescribedMotions:
    """The motion driver for solids with prescribed motion: sets their poses at time t."""

    def __init__(self, solid_configs):
        self.motions = [PrescribedMotion(c.motion) for c in solid_configs]
        self.moving = [m.moving for m in self.motions]

    @property
    def any_moving(self) -> bool:
        return any(self.moving)

    def hold(self, solids, t: float) -> None:
        """The moving solids posed at time t and at rest (zero velocities): Simulation.relax's settling."""
        for o, motion in enumerate(self.motions):
            if motion.moving:
                R, c = motion.pose(t)
                solids.set_pose(o, R, c, np.zeros(3), np.zeros(3))

    def advance(self, solids, t: float, every: bool = False) -> None:
        """Poses and velocities of the moving solids (all of them with ``every``) at time t."""
        for o, motion in enumerate(self.motions):
            if motion.moving or every:
                R, c = motion.pose(t)
                v, w = motion.velocity(t)
                solids.set_pose(o, R, c, v, w)
