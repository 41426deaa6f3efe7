"""Rigid placements in numpy: rotation matrices and the placement of a mesh's vertices.

Everything maps body (or file) coordinates to the world, ``x_world = R @ x_body (+ c)``; the
scene's Euler angles are degrees about the fixed axes, x first, then y, then z.
"""
import numpy as np


def rotation_matrix_xyz_deg(angles_deg) -> np.ndarray:
    """Rotation matrix from Euler angles about the fixed (extrinsic) axes x, then y, then z.

    Parameters
    ----------
    angles_deg : array_like, shape (3,)
        Angles in degrees about the world x, y and z axes, applied in that order.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        R = Rz Ry Rx, so that x_world = R @ x_body.
    """
    ax, ay, az = np.radians(np.asarray(angles_deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_matrix_axis_angle(axis, angle) -> np.ndarray:
    """Rodrigues' rotation matrix, R = I + sin(angle) [k]x + (1 - cos(angle)) [k]x^2.

    Parameters
    ----------
    axis : array_like, shape (3,)
        Rotation axis, any non-zero length (normalised here to the unit vector k).
    angle : float
        Angle in radians, right-handed about ``axis``.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        The rotation matrix R, x_world = R @ x_body.
    """
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def transform_vertices(vertices, scale=1.0, rotation_deg=None, translation=None) -> np.ndarray:
    """Place vertices: x -> R (scale * x) + translation.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
        Vertex positions in the file's (body) frame.
    scale : float or array_like, shape (3,), optional
        One factor or one per axis, all finite and > 0, so a mesh's winding stays outward
        (mirror with ``rotation_deg`` instead of a negative factor).  Default 1.
    rotation_deg : array_like, shape (3,), optional
        Euler angles in degrees, see :func:`rotation_matrix_xyz_deg`; None: no rotation.
    translation : array_like, shape (3,), optional
        Added after the rotation; None: none.

    Returns
    -------
    numpy.ndarray, shape (V, 3)
        The placed vertices, float64, C-contiguous.

    Raises
    ------
    ValueError
        If ``scale`` is not one or three positive finite numbers.
    """
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
        raise ValueError(f"scale must be a positive number or 3 positive numbers (got {scale!r}); "
                         f"mirror a mesh with rotation_deg instead of a negative scale")
    out = np.asarray(vertices, dtype=np.float64) * s
    if rotation_deg is not None:
        out = out @ rotation_matrix_xyz_deg(rotation_deg).T
    if translation is not None:
        out = out + np.asarray(translation, dtype=np.float64)
    return np.ascontiguousarray(out)


# ----------------------------------------------------------------------------- unit quaternions
# q = (w, x, y, z) = (cos(a/2), sin(a/2) k) rotates by angle a about the unit axis k; q1 * q2
# applies q2 first. The rigid-body integrator (solids/rigid.py) keeps orientations as these.

def quaternion_multiply(q1, q2) -> np.ndarray:
    """The Hamilton product q1 q2."""
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quaternion_axis_angle(axis, angle) -> np.ndarray:
    """The unit quaternion of a rotation by ``angle`` (radians) about ``axis`` (any length > 0)."""
    axis = np.asarray(axis, dtype=np.float64)
    return np.concatenate([[np.cos(0.5 * angle)], np.sin(0.5 * angle) * axis / np.linalg.norm(axis)])


def quaternion_to_matrix(q) -> np.ndarray:
    """The rotation matrix of the unit quaternion q."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quaternion_from_matrix(R) -> np.ndarray:
    """A unit quaternion (w >= 0) of the rotation matrix R (Shepperd's method: the largest of
    the four squared components is taken from the diagonal, the others from off-diagonals)."""
    R = np.asarray(R, dtype=np.float64)
    t = np.trace(R)
    squares = np.array([1 + t, 1 + 2 * R[0, 0] - t, 1 + 2 * R[1, 1] - t, 1 + 2 * R[2, 2] - t])
    k = int(np.argmax(squares))
    s = np.sqrt(squares[k])
    off = {0: (R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]),
           1: (R[2, 1] - R[1, 2], R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]),
           2: (R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], R[1, 2] + R[2, 1]),
           3: (R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1])}[k]
    q = np.empty(4)
    q[k] = 0.5 * s
    others = [i for i in range(4) if i != k]
    q[others] = 0.5 * np.asarray(off) / s
    return q if q[0] >= 0 else -q
