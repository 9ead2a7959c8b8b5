"""One arm: the reduced Pinocchio model (7 DoF), forward kinematics, Jacobians, dynamics and limits.

The arm's base pose is baked into the model (the first joint's placement and the root link's frame and
geometry), so the model's universe frame *is* the world frame: every pose returned here is in the world.
The tool point is an extra frame ``tool`` = ``tool_frame`` * ``tool_offset`` added to the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from impactctl.errors import RobotModelError
from impactctl.robot.description import ArmDescription, Pose, erd_robots_dir, erd_share_dir
from impactctl.types import JointLimits

if TYPE_CHECKING:
    from impactctl.robot.ik import TwistSolution
    from impactctl.robot.symbolic import SymbolicArm

TOOL_FRAME = "tool"


def pose_to_se3(pose: Pose) -> pin.SE3:
    """A description :class:`Pose` as a ``pin.SE3`` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return pin.SE3(pin.rpy.rpyToMatrix(*pose.rpy), np.array(pose.position, dtype=float))


@lru_cache(maxsize=8)
def _load_reduced(urdf: str, srdf: str,
                  locked: tuple[tuple[str, float], ...]) -> tuple[pin.Model, pin.GeometryModel]:
    """Parse the URDF once per (URDF, SRDF, locked joints): reduced model + collision geometry (SRDF pairs)."""
    share = str(erd_share_dir())
    try:
        full = pin.buildModelFromUrdf(urdf)
        geom = pin.buildGeomFromUrdf(full, urdf, pin.COLLISION, package_dirs=[share])
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(f"Pinocchio cannot load {urdf}: {exc}") from exc
    q_lock = pin.neutral(full)
    lock_ids = []
    for name, value in locked:
        if not full.existJointName(name):
            raise RobotModelError(f"{urdf} has no joint {name!r} to lock")
        jid = full.getJointId(name)
        lock_ids.append(jid)
        q_lock[full.joints[jid].idx_q] = value
    model, geom = pin.buildReducedModel(full, geom, lock_ids, q_lock)
    geom.addAllCollisionPairs()
    pin.removeCollisionPairs(model, geom, srdf)
    return model, geom


class Arm:
    """A single arm of a cell.

    Attributes:
        name: Arm name in the cell (e.g. ``left``).
        model, data: Reduced Pinocchio model (universe = world) and its data.
        geometry: Collision geometry model (coal meshes from the URDF), SRDF-disabled pairs removed.
        nq: Number of joints (7).
        limits: Joint limits (positions from the URDF, the rest from the description).
        ee_v_max, ee_w_max: Tool point linear [m/s] and angular [rad/s] speed limits.
        home: Home configuration [rad].
        base: World pose of the arm's root link (world <- base).
        tool_frame_id: Id in ``model`` of the tool point frame.
    """

    def __init__(self, name: str, desc: ArmDescription) -> None:
        self.name = name
        self.description = desc
        robots = erd_robots_dir()
        self.urdf_path = robots / desc.urdf
        self.srdf_path = robots / desc.srdf
        self.package_dirs = [str(erd_share_dir())]
        locked = tuple(sorted(desc.locked_joints.items()))
        model0, geom0 = _load_reduced(str(self.urdf_path), str(self.srdf_path), locked)
        self.base = pose_to_se3(desc.base)
        self.model, self.geometry = _place_base(model0, geom0, self.base)
        if not self.model.existFrame(desc.tool_frame):
            raise RobotModelError(f"arm {name}: the model has no frame {desc.tool_frame!r}")
        parent = self.model.frames[self.model.getFrameId(desc.tool_frame)]
        tool = pin.Frame(TOOL_FRAME, parent.parentJoint, self.model.getFrameId(desc.tool_frame),
                         parent.placement * pose_to_se3(desc.tool_offset), pin.FrameType.OP_FRAME)
        self.tool_frame_id = self.model.addFrame(tool)
        self.data = self.model.createData()
        self.nq = int(self.model.nq)
        if self.nq != len(desc.home):
            raise RobotModelError(f"arm {name}: the reduced model has {self.nq} joints but home has "
                                  f"{len(desc.home)} values", hint="lock the finger joints with locked_joints")
        lim = desc.limits
        self.joint_names = tuple(self.model.names[i] for i in range(1, self.model.njoints))
        self.limits = JointLimits(self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy(),
                                  np.asarray(lim.velocity, dtype=float), np.asarray(lim.acceleration, dtype=float),
                                  None if lim.jerk is None else np.asarray(lim.jerk, dtype=float),
                                  None if lim.torque is None else np.asarray(lim.torque, dtype=float),
                                  self.joint_names)
        self.ee_v_max = float(lim.ee_linear_velocity)
        self.ee_w_max = float(lim.ee_angular_velocity)
        self.home = np.array(desc.home, dtype=float)
        self.home.setflags(write=False)

    def __repr__(self) -> str:
        return f"Arm({self.name!r}, nq={self.nq}, base={self.base.translation.tolist()})"

    # ------------------------------------------------------------------ checks
    def check_q(self, q: npt.ArrayLike, what: str = "q") -> np.ndarray:
        """``q`` as a float array of shape (nq,), all finite; raises RobotModelError otherwise."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise RobotModelError(f"arm {self.name}: {what} has shape {arr.shape}, expected ({self.nq},)")
        if not np.isfinite(arr).all():
            raise RobotModelError(f"arm {self.name}: {what} = {arr.tolist()} is not finite")
        return arr

    def within_limits(self, q: npt.ArrayLike, tol: float = 0.0) -> bool:
        """Whether q is within the URDF position limits (widened by ``tol`` [rad])."""
        arr = np.asarray(q, dtype=float)
        return bool(np.all(arr >= self.limits.q_min - tol) and np.all(arr <= self.limits.q_max + tol))

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: npt.ArrayLike) -> pin.SE3:
        """World pose of the tool point at configuration ``q`` [rad]."""
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.tool_frame_id).copy()

    def frame_pose(self, q: npt.ArrayLike, frame_name: str) -> pin.SE3:
        """World pose of any model frame (link, joint or ``tool``)."""
        q = self.check_q(q)
        if not self.model.existFrame(frame_name):
            raise RobotModelError(f"arm {self.name} has no frame {frame_name!r}")
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.model.getFrameId(frame_name)).copy()

    def link_poses(self, q: npt.ArrayLike) -> dict[str, pin.SE3]:
        """World pose of every link (body) frame, for logging."""
        q = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return {f.name: self.data.oMf[i].copy() for i, f in enumerate(self.model.frames)
                if f.type == pin.FrameType.BODY}

    def jacobian(self, q: npt.ArrayLike) -> np.ndarray:
        """(6, nq) Jacobian of the tool point, world-aligned (LOCAL_WORLD_ALIGNED), rows [v; w]."""
        q = self.check_q(q)
        return pin.computeFrameJacobian(self.model, self.data, q, self.tool_frame_id,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def twist(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> np.ndarray:
        """(6,) tool point twist [v (m/s); w (rad/s)] in world axes at (q, qd)."""
        qd = self.check_q(qd, "qd")
        return self.jacobian(q) @ qd

    # ------------------------------------------------------------------ dynamics (Pinocchio RNEA/CRBA)
    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """Generalised gravity torques g(q) [N m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """Joint-space inertia matrix M(q) (symmetric, CRBA)."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques h(q, qd) = C(q, qd) qd + g(q) [N m]."""
        return pin.nonLinearEffects(self.model, self.data, self.check_q(q), self.check_q(qd, "qd")).copy()

    # ------------------------------------------------------------------ IK and symbolic model
    def ik(self, pose: pin.SE3, rng: np.random.Generator, n_solutions: int = 4, max_restarts: int = 50,
           tol: float = 1e-9, q_seed: npt.ArrayLike | None = None) -> list[np.ndarray]:
        """Several distinct IK solutions for a world pose of the tool point; see :func:`impactctl.robot.ik.solve_ik`."""
        from impactctl.robot.ik import solve_ik
        return solve_ik(self, pose, rng, n_solutions=n_solutions, max_restarts=max_restarts, tol=tol,
                        q_seed=q_seed)

    def ik_near(self, pose: pin.SE3, rng: np.random.Generator, seeds: Sequence[np.ndarray]) -> list[np.ndarray]:
        """One IK solution of ``pose`` near each of ``seeds`` (e.g. the contact below each pre-grasp solution),
        for the seeds it converges from (3 restarts each), in their order."""
        near = (self.ik(pose, rng, n_solutions=1, max_restarts=3, q_seed=q) for q in seeds)
        return [sols[0] for sols in near if sols]

    def joint_velocity_for_twist(self, q: npt.ArrayLike, twist: npt.ArrayLike) -> TwistSolution:
        """Joint velocity for a desired tool twist; see :func:`impactctl.robot.ik.joint_velocity_for_twist`."""
        from impactctl.robot.ik import joint_velocity_for_twist
        return joint_velocity_for_twist(self, q, twist)

    def symbolic(self) -> SymbolicArm:
        """The cached CasADi model (:class:`impactctl.robot.symbolic.SymbolicArm`)."""
        return self._symbolic

    @cached_property
    def geometry_reach(self) -> np.ndarray:
        """Per joint id of ``model``, the largest distance from the joint's origin to a point of the collision
        geometry attached to it directly [m] (:func:`impactctl.robot.swept.direct_reach`; measured once)."""
        from impactctl.robot.swept import direct_reach
        reach = direct_reach(self.geometry, self.model.njoints)
        reach.setflags(write=False)
        return reach

    @cached_property
    def _symbolic(self) -> SymbolicArm:
        from impactctl.robot.symbolic import SymbolicArm
        return SymbolicArm(self)


def _place_base(model0: pin.Model, geom0: pin.GeometryModel,
                base: pin.SE3) -> tuple[pin.Model, pin.GeometryModel]:
    """Copies of model and geometry with the base pose baked in (universe frame = world frame)."""
    model = model0.copy()
    geom = geom0.copy()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = base * frame.placement
    for obj in geom.geometryObjects:
        if obj.parentJoint == 0:
            obj.placement = base * obj.placement
    return model, geom

