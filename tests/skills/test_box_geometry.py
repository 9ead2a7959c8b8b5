"""Shared geometry helpers of the contact skills (rpy, faces, tool frames) against Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from impactctl.skills.geometry import (
    axis_angle,
    box_faces,
    face_along,
    frame_from_z,
    matrix_to_rpy,
    matrix_to_se3,
    rpy_to_matrix,
    se3_to_matrix,
    tool_orientations,
    twist_at,
    up_axis,
)


@pytest.mark.parametrize("seed", range(5))
def test_rpy_matches_pinocchio_and_round_trips(seed):
    rpy = np.random.default_rng(seed).uniform([-3, -1.5, -3], [3, 1.5, 3])
    R = rpy_to_matrix(rpy)
    np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(*rpy), atol=1e-12)
    np.testing.assert_allclose(matrix_to_rpy(R), rpy, atol=1e-9)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rpy
    np.testing.assert_allclose(se3_to_matrix(matrix_to_se3(T)), T, atol=1e-12)


def test_axis_angle_matches_exp3():
    k = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(axis_angle(k, 0.7), pin.exp3(0.7 * k / np.linalg.norm(k)), atol=1e-12)


def test_faces_of_a_yawed_box():
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix([0, 0, np.pi / 2])
    T[:3, 3] = [1.0, 2.0, 0.05]
    faces = box_faces(T, [0.2, 0.1, 0.1])
    assert len(faces) == 6
    f = face_along(T, [0.2, 0.1, 0.1], [0.0, 1.0, 0.0])  # world +y is the box's +x axis
    assert (f.axis, f.sign) == (0, 1)
    np.testing.assert_allclose(f.centre, [1.0, 2.1, 0.05], atol=1e-12)
    assert up_axis(T[:3, :3]) == (2, 1)
    assert up_axis(rpy_to_matrix([0.2, 0, 0])) is None


def test_tool_frames_and_twist_transport():
    R = frame_from_z([0, 1, 0], [0, 0, -1])
    np.testing.assert_allclose(R[:, 2], [0, 1, 0])
    np.testing.assert_allclose(R[:, 0], [0, 0, -1])
    assert np.linalg.det(R) == pytest.approx(1.0)
    for Rk in tool_orientations([1, 0, 0], [0, 0, -1], 4):
        np.testing.assert_allclose(Rk[:, 2], [1, 0, 0], atol=1e-12)
    tw = twist_at([0, 0, 0, 0, 0, 2.0], [0, 0, 0], [1.0, 0, 0])
    np.testing.assert_allclose(tw, [0, 2.0, 0, 0, 0, 2.0])
