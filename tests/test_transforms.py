"""Rotation matrices and vertex placement (taichi_tube.geometry.transforms)."""
import math

import numpy as np
import pytest

from taichi_tube.geometry.transforms import rotation_matrix_axis_angle, rotation_matrix_xyz_deg, transform_vertices


def test_euler_xyz_is_x_then_y_then_z_about_fixed_axes():
    def rodrigues(axis, deg):
        k = np.asarray(axis, float)
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        a = math.radians(deg)
        return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx

    angles = (30.0, -45.0, 70.0)
    v = np.array([0.3, -1.2, 0.7])
    expected = rodrigues([1, 0, 0], angles[0]) @ v            # about x first, then the fixed y, then z
    expected = rodrigues([0, 0, 1], angles[2]) @ (rodrigues([0, 1, 0], angles[1]) @ expected)
    np.testing.assert_allclose(rotation_matrix_xyz_deg(angles) @ v, expected, atol=1e-12)


def test_axis_angle_is_right_handed_and_normalises_the_axis():
    R = rotation_matrix_axis_angle([0.0, 0.0, 2.0], math.pi / 2)        # a quarter turn about +z
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    axis, angle = np.array([1.0, -2.0, 0.5]), 0.7
    R = rotation_matrix_axis_angle(axis, angle)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(R @ axis, axis, atol=1e-15)                  # the axis stays put
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(rotation_matrix_axis_angle([0, 1, 0], math.radians(-45.0)),
                               rotation_matrix_xyz_deg([0.0, -45.0, 0.0]), atol=1e-15)


def test_transform_vertices_scales_then_rotates_then_translates():
    x = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    out = transform_vertices(x, scale=[2.0, 3.0, 1.0], rotation_deg=[0, 0, 90], translation=[0, 0, 5])
    np.testing.assert_allclose(out, [[0.0, 2.0, 5.0], [-3.0, 0.0, 5.0]], atol=1e-15)
    assert out.dtype == np.float64 and out.flags.c_contiguous
    with pytest.raises(ValueError, match="scale must be a positive number"):
        transform_vertices(x, scale=0.0)
