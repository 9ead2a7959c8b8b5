"""impactctl.spatial: one convention (xyzw quaternions, fixed-axis rpy, 4x4 transforms), one gravity."""

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from impactctl import spatial
from impactctl.errors import ImpactError


@pytest.mark.parametrize("seed", range(5))
def test_rpy_is_fixed_axis_and_round_trips(seed):
    rpy = np.random.default_rng(seed).uniform([-3, -1.5, -3], [3, 1.5, 3])
    R = spatial.rpy_to_matrix(rpy)
    np.testing.assert_allclose(R, spatial.rot_z(rpy[2]) @ spatial.rot_y(rpy[1]) @ spatial.rot_x(rpy[0]), atol=1e-14)
    np.testing.assert_allclose(spatial.matrix_to_rpy(R), rpy, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_quaternions_are_xyzw_as_pybullet(seed):
    rpy = np.random.default_rng(seed).uniform(-3, 3, 3)
    R = spatial.rpy_to_matrix(rpy)
    q = spatial.quat_from_matrix(R)
    q_pb = np.array(pb.getQuaternionFromEuler(rpy.tolist()))  # PyBullet: xyzw, fixed-axis rpy
    assert abs(abs(float(q @ q_pb)) - 1.0) < 1e-12  # same rotation (q and -q)
    np.testing.assert_allclose(spatial.matrix_from_quat(q), R, atol=1e-14)
    np.testing.assert_allclose(np.array(pb.getMatrixFromQuaternion(q.tolist())).reshape(3, 3), R, atol=1e-12)


def test_exp_log_and_right_jacobian():
    phi = np.array([0.3, -0.7, 0.4])
    np.testing.assert_allclose(spatial.log3(spatial.exp3(phi)), phi, atol=1e-14)
    np.testing.assert_allclose(spatial.axis_angle(phi, np.linalg.norm(phi)), spatial.exp3(phi), atol=1e-14)
    # d/dt Exp(phi + t dphi) at t = 0 = Exp(phi) [Jr dphi]^ (finite difference)
    dphi, h = np.array([0.2, 0.1, -0.5]), 1e-7
    lhs = (spatial.exp3(phi + h * dphi) - spatial.exp3(phi - h * dphi)) / (2 * h)
    np.testing.assert_allclose(lhs, spatial.exp3(phi) @ spatial.skew(spatial.right_jacobian(phi) @ dphi), atol=1e-7)
    np.testing.assert_allclose(spatial.skew(phi) @ dphi, np.cross(phi, dphi), atol=1e-15)


def test_transforms_and_se3_agree():
    T = spatial.transform(spatial.rpy_to_matrix([0.1, 0.2, 0.3]), [1.0, -2.0, 0.5])
    np.testing.assert_allclose(spatial.inverse(T) @ T, np.eye(4), atol=1e-14)
    M = spatial.matrix_to_se3(T)
    assert isinstance(M, pin.SE3)
    np.testing.assert_allclose(spatial.se3_to_matrix(M), T, atol=1e-14)
    np.testing.assert_allclose(spatial.pose_matrix(T[:3, 3], spatial.quat_from_matrix(T[:3, :3])), T, atol=1e-14)


def test_pose_to_matrix_reads_task_file_poses():
    class P:
        position = (0.1, 0.2, 0.3)
        rpy = (0.0, 0.0, np.pi / 2)

    T = spatial.pose_to_matrix(P())
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], P.position)


def test_bad_input_is_refused():
    with pytest.raises(ImpactError, match="not finite"):
        spatial.rpy_to_matrix([0.0, np.nan, 0.0])
    with pytest.raises(ImpactError, match="reflection"):
        spatial.matrix_to_se3(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ImpactError, match="no direction"):
        spatial.unit([0.0, 0.0, 0.0])


def test_gravity_is_defined_once():
    assert spatial.GRAVITY == 9.81
    np.testing.assert_array_equal(spatial.GRAVITY_VECTOR, [0.0, 0.0, -9.81])
    from impactctl.skills import ballistics
    assert ballistics.G is spatial.GRAVITY
