"""Shared geometry of the contact skills: box faces and tool frames (conversions: :mod:`impactctl.spatial`).

Conventions are those of :mod:`impactctl.spatial` (4x4 transforms, fixed-axis rpy). A box's frame sits
at its centre (the CoM), with axes along its edges; ``size = (sx, sy, sz)`` are the full edge lengths
[m]. Tool frames follow the arm contract: the tool z-axis is the approach direction of the tool.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from impactctl.errors import ImpactError
from impactctl.spatial import (
    axis_angle,
    finite,
    inverse,
    matrix_to_rpy,
    matrix_to_se3,
    pose_to_se3,
    rot_x,
    rot_y,
    rot_z,
    rpy_to_matrix,
    se3_to_matrix,
    transform,
    twist_at,
    unit,
)

__all__ = ["Face", "box_faces", "face_along", "up_axis", "frame_from_z", "tool_orientations",
           # re-exported from impactctl.spatial (the one home of the conversions)
           "axis_angle", "inverse", "matrix_to_rpy", "matrix_to_se3", "pose_to_se3", "rot_x", "rot_y", "rot_z",
           "rpy_to_matrix", "se3_to_matrix", "transform", "twist_at", "unit"]


def frame_from_z(z: Any, x_hint: Any) -> np.ndarray:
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


def tool_orientations(z: Any, x_hint: Any, n: int = 4) -> list[np.ndarray]:
    """``n`` tool rotations with z-axis ``z``, the first with x along ``x_hint``, the others turned about z."""
    R0 = frame_from_z(z, x_hint)
    return [R0 @ rot_z(2.0 * np.pi * k / n) for k in range(n)]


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


def box_faces(T_world_box: Any, size: Any) -> list[Face]:
    """The six faces of a box of full edge lengths ``size`` [m] at world pose ``T_world_box`` (4x4)."""
    T = finite("box pose", T_world_box, (4, 4))
    s = finite("size", size, (3,))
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


def face_along(T_world_box: Any, size: Any, direction: Any) -> Face:
    """The face whose outward normal is most aligned with ``direction`` (world)."""
    d = unit(direction, "direction")
    return max(box_faces(T_world_box, size), key=lambda f: float(f.normal @ d))


def up_axis(R_world_box: Any, tol: float = 1e-3) -> tuple[int, int] | None:
    """(axis, sign) of the box axis pointing up (world +z) within ``tol`` [rad], or None (not face-down)."""
    R = np.asarray(R_world_box, float)
    k = int(np.argmax(np.abs(R[2, :])))
    if float(np.arccos(min(1.0, abs(R[2, k])))) > tol:
        return None
    return k, int(np.sign(R[2, k]))
