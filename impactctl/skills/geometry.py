"""Shared geometry of the contact skills: rotations, rigid transforms, box faces and tool frames.

Conventions (the same as :mod:`impactctl.robot.description`): ``rpy = (roll, pitch, yaw)`` about fixed
axes X, Y, Z, i.e. ``R = Rz(yaw) Ry(pitch) Rx(roll)``. A box's frame sits at its centre (the CoM), with
axes along its edges; ``size = (sx, sy, sz)`` are the full edge lengths [m]. Tool frames follow the arm
contract: the tool z-axis is the approach direction of the tool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impactctl.errors import ImpactError

_EPS = 1e-12


def _finite(name: str, value, shape) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ImpactError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise ImpactError(f"{name} = {arr.tolist()} is not finite")
    return arr


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw [rad]: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = _finite("rpy", rpy, (3,))
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def matrix_to_rpy(R) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation matrix (pitch in [-pi/2, pi/2]; inverse of :func:`rpy_to_matrix`)."""
    R = _finite("R", R, (3, 3))
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    if abs(abs(pitch) - np.pi / 2) < 1e-9:  # gimbal lock: put everything in yaw
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
        return np.array([0.0, pitch, yaw])
    return np.array([float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))])


def axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    k = unit(_finite("axis", axis, (3,)), "axis")
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def unit(v, name: str = "vector") -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < _EPS:
        raise ImpactError(f"{name} = {v.tolist()} has no direction (zero or non-finite)")
    return v / n


def transform(R, p) -> np.ndarray:
    """Homogeneous 4x4 transform from a rotation and a translation [m]."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def inverse(T) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    T = np.asarray(T, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    return transform(R.T, -R.T @ p)


def frame_from_z(z, x_hint) -> np.ndarray:
    """Rotation whose z-axis is ``z`` and whose x-axis is ``x_hint`` projected onto the plane normal to z.

    Falls back to another hint when ``x_hint`` is (nearly) parallel to ``z``.
    """
    z = unit(z, "z")
    for hint in (np.asarray(x_hint, float), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]),
                 np.array([0.0, 1.0, 0.0])):
        x = hint - (hint @ z) * z
        n = float(np.linalg.norm(x))
        if n > 1e-6:
            x = x / n
            return np.column_stack([x, np.cross(z, x), z])
    raise ImpactError("cannot build a frame from z")  # unreachable: two of the hints are orthogonal


def tool_orientations(z, x_hint, n: int = 4) -> list[np.ndarray]:
    """``n`` tool rotations with z-axis ``z``, the first with x along ``x_hint``, the others turned about z."""
    R0 = frame_from_z(z, x_hint)
    return [R0 @ rot_z(2.0 * np.pi * k / n) for k in range(n)]


def twist_at(twist_ref, p_ref, p) -> np.ndarray:
    """Twist [v; w] of a rigid body at point ``p`` given its twist at ``p_ref`` (world axes)."""
    v, w = np.asarray(twist_ref[:3], float), np.asarray(twist_ref[3:], float)
    return np.concatenate([v + np.cross(w, np.asarray(p, float) - np.asarray(p_ref, float)), w])


# ------------------------------------------------------------------------------------------- box faces
@dataclass(frozen=True)
class Face:
    """One face of a box.

    Attributes:
        axis: Index (0, 1, 2) of the box axis the face is normal to.
        sign: +1 or -1: the face is on the positive or negative side of that axis.
        centre: World position of the face centre [m].
        normal: World outward unit normal.
        half_extents: Half edge lengths of the face along its two in-plane box axes [m].
        in_plane: The two in-plane box axes (world unit vectors), in increasing axis order.
    """

    axis: int
    sign: int
    centre: np.ndarray
    normal: np.ndarray
    half_extents: tuple[float, float]
    in_plane: tuple[np.ndarray, np.ndarray]


def box_faces(T_world_box, size) -> list[Face]:
    """The six faces of a box of full edge lengths ``size`` [m] at world pose ``T_world_box`` (4x4)."""
    T = _finite("box pose", T_world_box, (4, 4))
    s = _finite("size", size, (3,))
    if np.any(s <= 0):
        raise ImpactError(f"box size {s.tolist()} must be > 0")
    R, c = T[:3, :3], T[:3, 3]
    faces = []
    for k in range(3):
        others = [j for j in range(3) if j != k]
        for sign in (1, -1):
            n = sign * R[:, k]
            faces.append(Face(k, sign, c + 0.5 * s[k] * n, n, (0.5 * s[others[0]], 0.5 * s[others[1]]),
                              (R[:, others[0]], R[:, others[1]])))
    return faces


def face_along(T_world_box, size, direction) -> Face:
    """The face whose outward normal is most aligned with ``direction`` (world)."""
    d = unit(direction, "direction")
    return max(box_faces(T_world_box, size), key=lambda f: float(f.normal @ d))


def up_axis(R_world_box, tol: float = 1e-3) -> tuple[int, int] | None:
    """(axis, sign) of the box axis pointing up (world +z) within ``tol`` [rad], or None (not face-down)."""
    R = np.asarray(R_world_box, float)
    k = int(np.argmax(np.abs(R[2, :])))
    if float(np.arccos(min(1.0, abs(R[2, k])))) > tol:
        return None
    return k, int(np.sign(R[2, k]))


# ------------------------------------------------------------------------------------------- Pinocchio
def pose_to_se3(pose):
    """A task-file pose (``position`` [m], ``rpy`` [rad]) as a ``pinocchio.SE3`` (Pinocchio imported lazily)."""
    import pinocchio as pin

    return pin.SE3(rpy_to_matrix(getattr(pose, "rpy", (0.0, 0.0, 0.0))),
                   _finite("position", pose.position, (3,)).copy())


def se3_to_matrix(M) -> np.ndarray:
    """A ``pinocchio.SE3`` as a 4x4 numpy array."""
    return transform(np.asarray(M.rotation, float), np.asarray(M.translation, float))


def matrix_to_se3(T):
    """A rigid 4x4 transform as a ``pinocchio.SE3`` (rotation re-orthonormalised to 1e-12)."""
    import pinocchio as pin

    T = _finite("transform", T, (4, 4))
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        raise ImpactError("transform has a reflection, not a rotation")
    return pin.SE3(R, T[:3, 3].copy())
