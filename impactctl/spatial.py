"""Spatial maths in one convention: rotations, rigid transforms, quaternions, twists and gravity.

Every module of impactctl uses these helpers (and nothing else) to convert between representations.
Conventions:

* **Rotation matrices** ``R`` (3x3) map body axes to world axes: a body vector ``b`` is ``R @ b`` in the world.
* **Rigid transforms** are 4x4 homogeneous numpy matrices ``T = [[R, p], [0, 1]]`` (``world_T_body``: the
  pose of a body frame in the world); :class:`pinocchio.SE3` only at the Pinocchio boundary
  (:func:`se3_to_matrix`, :func:`matrix_to_se3`).
* **Quaternions** are arrays ``(x, y, z, w)``: the order of PyBullet and of ``pin.Quaternion.coeffs()``
  (the constructor ``pin.Quaternion(w, x, y, z)`` is the only place the scalar comes first).
* **rpy** = ``(roll, pitch, yaw)`` [rad] about the *fixed* axes X, Y, Z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``
  (URDF and task files; :mod:`pinocchio.rpy`). :func:`matrix_to_rpy` returns pitch in [-π/2, π/2].
* **Rotation vectors** φ [rad]: ``R = Exp(φ)`` (:func:`exp3`), ``φ = Log(R)`` (:func:`log3`, |φ| ≤ π);
  the right Jacobian ``Jr(φ)`` gives d/dt Exp(φ) = Exp(φ) [Jr(φ) φ̇]^ (:func:`right_jacobian`).
* **Twists** ``[v; ω]`` (6,) are world-axis linear velocity [m/s] of a stated point and angular velocity [rad/s].
* **Gravity** is :data:`GRAVITY` [m/s²] along world -z (:data:`GRAVITY_VECTOR`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from impactctl.errors import ImpactError

#: Standard gravity [m/s²], pointing along world -z (the planner, the skills and the simulation).
GRAVITY = 9.81
#: The gravity acceleration vector in world axes [m/s²].
GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])

_EPS = 1e-12

__all__ = ["GRAVITY", "GRAVITY_VECTOR", "finite", "unit", "skew", "rot_x", "rot_y", "rot_z", "rpy_to_matrix",
           "matrix_to_rpy", "axis_angle", "exp3", "log3", "right_jacobian", "quat_from_matrix",
           "matrix_from_quat", "transform", "inverse", "pose_matrix", "se3_to_matrix", "matrix_to_se3",
           "pose_to_se3", "pose_to_matrix", "twist_at"]


def finite(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape``, all finite; raises ImpactError naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ImpactError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise ImpactError(f"{name} = {arr.tolist()} is not finite")
    return arr


def unit(v: Any, name: str = "vector") -> np.ndarray:
    """``v`` normalised; raises ImpactError when it is zero or not finite."""
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < _EPS:
        raise ImpactError(f"{name} = {v.tolist()} has no direction (zero or non-finite)")
    return v / n


def skew(r: Any) -> np.ndarray:
    """The cross-product matrix [r]^: ``skew(r) @ x == np.cross(r, x)``."""
    return np.asarray(pin.skew(np.asarray(r, dtype=float).reshape(3)), dtype=float)


# ------------------------------------------------------------------------------------------- rotations
def rot_x(a: float) -> np.ndarray:
    """Rotation about world X by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about world Y by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about world Z by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: Any) -> np.ndarray:
    """Rotation matrix of fixed-axis roll-pitch-yaw [rad]: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = finite("rpy", rpy, (3,))
    return np.asarray(pin.rpy.rpyToMatrix(float(r), float(p), float(y)), dtype=float)


def matrix_to_rpy(R: Any) -> np.ndarray:
    """Fixed-axis roll-pitch-yaw [rad] of a rotation matrix (pitch in [-π/2, π/2]; :func:`rpy_to_matrix`⁻¹)."""
    return np.asarray(pin.rpy.matrixToRpy(finite("R", R, (3, 3))), dtype=float)


def exp3(phi: Any) -> np.ndarray:
    """Rotation matrix Exp(φ) of a rotation vector φ [rad]."""
    return np.asarray(pin.exp3(np.asarray(phi, dtype=float).reshape(3)), dtype=float)


def log3(R: Any) -> np.ndarray:
    """Rotation vector φ = Log(R) [rad], |φ| ≤ π."""
    return np.asarray(pin.log3(np.asarray(R, dtype=float)), dtype=float)


def right_jacobian(phi: Any) -> np.ndarray:
    """Right Jacobian of Exp: d/dt Exp(φ) = Exp(φ) [Jr(φ) φ̇]^."""
    return np.asarray(pin.Jexp3(np.asarray(phi, dtype=float).reshape(3)), dtype=float)


def axis_angle(axis: Any, angle: float) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle`` [rad]."""
    return exp3(unit(finite("axis", axis, (3,)), "axis") * float(angle))


def quat_from_matrix(R: Any) -> np.ndarray:
    """Rotation matrix -> quaternion ``(x, y, z, w)``."""
    return np.asarray(pin.Quaternion(np.asarray(R, dtype=float)).coeffs(), dtype=float)


def matrix_from_quat(quat: Any) -> np.ndarray:
    """Quaternion ``(x, y, z, w)`` (normalised here) -> rotation matrix."""
    x, y, z, w = (float(v) for v in quat)
    return np.asarray(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(), dtype=float)


# ------------------------------------------------------------------------------------------- transforms
def transform(R: Any, p: Any) -> np.ndarray:
    """Homogeneous 4x4 transform from a rotation matrix and a translation [m]."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def inverse(T: Any) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    T = np.asarray(T, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    return transform(R.T, -R.T @ p)


def pose_matrix(position: Any, quat: Any) -> np.ndarray:
    """4x4 transform from a position [m] and an ``(x, y, z, w)`` quaternion (PyBullet's pose pair)."""
    return transform(matrix_from_quat(quat), position)


def se3_to_matrix(M: pin.SE3) -> np.ndarray:
    """A ``pinocchio.SE3`` as a 4x4 numpy array."""
    return transform(np.asarray(M.rotation, float), np.asarray(M.translation, float))


def matrix_to_se3(T: Any) -> pin.SE3:
    """A rigid 4x4 transform as a ``pinocchio.SE3`` (rotation re-orthonormalised to 1e-12)."""
    T = finite("transform", T, (4, 4))
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        raise ImpactError("transform has a reflection, not a rotation")
    return pin.SE3(R, T[:3, 3].copy())


def pose_to_se3(pose: Any) -> pin.SE3:
    """A task-file pose (``position`` [m], optional ``rpy`` [rad]) as a ``pinocchio.SE3``."""
    rpy = getattr(pose, "rpy", None)
    return pin.SE3(rpy_to_matrix((0.0, 0.0, 0.0) if rpy is None else rpy),
                   finite("position", pose.position, (3,)).copy())


def pose_to_matrix(pose: Any) -> np.ndarray:
    """A task-file pose (``position`` [m], optional ``rpy`` [rad]) as a 4x4 transform."""
    return se3_to_matrix(pose_to_se3(pose))


def twist_at(twist_ref: Any, p_ref: Any, p: Any) -> np.ndarray:
    """Twist [v; ω] of a rigid body at point ``p`` given its twist at ``p_ref`` (world axes)."""
    v, w = np.asarray(twist_ref[:3], float), np.asarray(twist_ref[3:], float)
    return np.concatenate([v + np.cross(w, np.asarray(p, float) - np.asarray(p_ref, float)), w])
