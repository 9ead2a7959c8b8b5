"""CasADi forward kinematics and Jacobian of an arm, built from the Pinocchio model.

The ``pin`` wheels have no ``pinocchio.casadi``, so the kinematic chain is rebuilt here from
``model.jointPlacements`` (constant parent-joint <- joint transforms, which include the arm's base pose)
and each joint's axis, then the tool frame's placement on its parent joint:

    oMi = oM(parent i) * jointPlacement_i * X_i(q_i),   oMtool = oM(parent tool) * placement_tool.

The Jacobian is the geometric one (world-aligned at the tool point, rows [v; w]):
column i = [a_i x (p_tool - p_i); a_i] for a revolute joint, [a_i; 0] for a prismatic one, with a_i the
joint axis in world axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import casadi as ca
import numpy as np
import numpy.typing as npt

from impactctl.errors import RobotModelError

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _joint_kind(joint: Any) -> tuple[str, np.ndarray]:
    """("revolute" | "prismatic", unit axis in the joint frame) of a 1-DoF Pinocchio joint."""
    short = joint.shortname()
    if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return "revolute", _AXES[short[-1]]
    if short in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "prismatic", _AXES[short[-1]]
    if short in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(joint.extract().axis, dtype=float).reshape(3)
        return ("revolute" if "Revolute" in short else "prismatic"), axis / np.linalg.norm(axis)
    raise RobotModelError(f"symbolic kinematics supports 1-DoF revolute/prismatic joints, not {short}")


def _axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` about a unit ``axis`` (Rodrigues), exact for the coordinate axes."""
    c, s = ca.cos(angle), ca.sin(angle)
    if np.count_nonzero(axis) == 1:  # coordinate axis: the textbook matrix, no round-off from K^2
        i = int(np.flatnonzero(axis)[0])
        s = s * float(np.sign(axis[i]))
        j, k = (i + 1) % 3, (i + 2) % 3
        return ca.vertcat(*[ca.horzcat(*[_rot_entry(r, col, i, j, k, c, s) for col in range(3)])
                            for r in range(3)])
    x, y, z = (float(a) for a in axis)
    K = ca.DM([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return ca.DM.eye(3) + s * K + (1.0 - c) * ca.mtimes(K, K)


def _rot_entry(r: int, col: int, i: int, j: int, k: int, c: ca.SX, s: ca.SX) -> ca.SX | float:
    """Entry (r, col) of the rotation about coordinate axis i (cyclic j, k) by an angle with cos c, sin s."""
    if r == i and col == i:
        return 1.0
    if r == i or col == i:
        return 0.0
    if r == col:
        return c
    return -s if (r, col) == (j, k) else s


@dataclass(frozen=True)
class SymbolicFunctions:
    """Compiled CasADi functions: ``fk_fun(q) -> (p (3,1), R (3,3))`` and ``jac_fun(q) -> J (6, n)``."""

    fk_fun: ca.Function
    jac_fun: ca.Function


class SymbolicArm:
    """CasADi FK and Jacobian of an :class:`~impactctl.robot.model.Arm` tool point, in the world frame."""

    def __init__(self, arm: Arm) -> None:
        model = arm.model
        self.nq = int(model.nq)
        self.arm_name = arm.name
        self._joints = []
        for j in range(1, model.njoints):
            kind, axis = _joint_kind(model.joints[j])
            if model.joints[j].nq != 1:
                raise RobotModelError(f"joint {model.names[j]} has {model.joints[j].nq} coordinates")
            M = model.jointPlacements[j]
            self._joints.append((int(model.parents[j]), int(model.joints[j].idx_q), kind, axis,
                                 np.array(M.rotation), np.array(M.translation)))
        frame = model.frames[arm.tool_frame_id]
        self._tool_parent = int(frame.parentJoint)
        self._tool_R = np.array(frame.placement.rotation)
        self._tool_p = np.array(frame.placement.translation)
        q = ca.SX.sym("q", self.nq)
        p, R = self._fk_expr(q)
        J = self._jac_expr(q)
        self.functions = SymbolicFunctions(
            fk_fun=ca.Function("tool_fk", [q], [p, R], ["q"], ["p", "R"]),
            jac_fun=ca.Function("tool_jacobian", [q], [J], ["q"], ["J"]),
        )

    def _chain(self, q: ca.SX) -> list[tuple[ca.SX | ca.DM, ca.SX | ca.DM]]:
        """World poses (R, p) of every joint frame, index 0 = universe."""
        poses: list[tuple[ca.SX | ca.DM, ca.SX | ca.DM]] = [(ca.DM.eye(3), ca.DM.zeros(3, 1))]
        for parent, iq, kind, axis, Rj, pj in self._joints:
            R0, p0 = poses[parent]
            Rm = ca.mtimes(R0, ca.DM(Rj))
            pm = p0 + ca.mtimes(R0, ca.DM(pj))
            if kind == "revolute":
                poses.append((ca.mtimes(Rm, _axis_rotation(axis, q[iq])), pm))
            else:
                poses.append((Rm, pm + ca.mtimes(Rm, ca.DM(axis)) * q[iq]))
        return poses

    def _fk_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:
        poses = self._chain(q)
        R0, p0 = poses[self._tool_parent]
        return p0 + ca.mtimes(R0, ca.DM(self._tool_p)), ca.mtimes(R0, ca.DM(self._tool_R))

    def _jac_expr(self, q: ca.SX) -> ca.SX:
        poses = self._chain(q)
        R0, p0 = poses[self._tool_parent]
        p_tool = p0 + ca.mtimes(R0, ca.DM(self._tool_p))
        cols: list[ca.SX | ca.DM] = [ca.DM.zeros(6, 1) for _ in range(self.nq)]
        ancestors = set()
        j = self._tool_parent
        while j > 0:  # only the joints between the root and the tool frame move it
            ancestors.add(j)
            j = self._joints[j - 1][0]
        for j in sorted(ancestors):
            _, iq, kind, axis, _, _ = self._joints[j - 1]
            Rj, pj = poses[j]
            a = ca.mtimes(Rj, ca.DM(axis))
            if kind == "revolute":
                cols[iq] = ca.vertcat(ca.cross(a, p_tool - pj), a)
            else:
                cols[iq] = ca.vertcat(a, ca.DM.zeros(3, 1))
        return ca.horzcat(*cols)

    def _check(self, q: ca.SX | ca.MX | ca.DM | npt.ArrayLike) -> ca.SX | ca.MX | ca.DM | np.ndarray:
        if isinstance(q, (ca.SX, ca.MX, ca.DM)):
            if q.shape not in ((self.nq, 1), (1, self.nq)):
                raise RobotModelError(f"symbolic q has shape {q.shape}, expected ({self.nq}, 1)")
            return q if q.shape == (self.nq, 1) else q.T
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.shape != (self.nq,) or not np.isfinite(arr).all():
            raise RobotModelError(f"q must be {self.nq} finite values")
        return arr

    def fk(self, q: ca.SX | ca.MX | ca.DM | npt.ArrayLike) -> tuple[Any, Any]:
        """Tool point (p (3,1), R (3,3)) in the world frame, for a casadi SX/MX/DM or numeric q [rad]."""
        # casadi's stubs type a Function call as one matrix; a two-output Function returns a (p, R) tuple.
        return cast("tuple[Any, Any]", self.functions.fk_fun(self._check(q)))

    def jacobian(self, q: ca.SX | ca.MX | ca.DM | npt.ArrayLike) -> Any:
        """(6, nq) world-aligned tool Jacobian [v; w] for a casadi SX/MX/DM or numeric q."""
        return self.functions.jac_fun(self._check(q))
