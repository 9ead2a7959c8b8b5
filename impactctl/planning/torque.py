"""Torque feasibility of a planned leg: inverse dynamics with the held payloads against the torque limits.

The planner's legs respect the joint acceleration limits, not the torque limits; with a heavy parcel held
far out, a minimum-time leg (most often its last stretch, accelerating into a fast release) can ask joint 2
for more than the Panda's 87 N m: the 1 kHz tracker's torque rows then cap the command, it lags, and the
parcel is released off its planned state. :func:`torque_excess` evaluates, at every 1 ms sample of a leg,

    τ = M(q) q̈ + h(q, q̇)     (RNEA, each arm's model with its held payloads added to the tool's body)

and reports the worst ratio |τ_i| / (``TORQUE_FRACTION`` τ_max,i) above 1, with the acceleration scale that
would bring that sample within the limit, s = min_i (τ_lim,i − |h_i|) / |(M q̈)_i| over the violated
joints. The sequencer re-plans such a leg with the acceleration limits scaled by s (:func:`slower`); a leg still
over the budget after its slower re-plans is asked whether it stays within the limits themselves
(:func:`limit_excess`): the tracker caps a torque over the limit, while one over the budget only uses its
feedback headroom.

A load may also press on what it holds (:attr:`HeldLoad.tool_force`: a grab's pad squeezing the parcel with its
force F along the face's inward normal n, constant in the tool frame); the joints then apply

    τ = M(q) q̈ + h(q, q̇) + J_t(q)ᵀ f     (J_t: the tool point's linear Jacobian in the tool frame, f = F n)

as the simulation's tracker commands them (its squeeze feed-forward Jᵀ [F n; 0], :mod:`impactctl.sim.squeeze`).
Jᵀ f needs the kinematics of every sample; it is evaluated only at the samples the rigorous bound
|(J_tᵀ f)_j| ≤ |f| ρ_j does not clear (ρ_j: the chain's length from joint j to the tool point, a revolute joint's
lever arm can be no longer), so the verdict, the worst sample and the scale are those of the full evaluation.
:func:`held_loads` gives each holder's share of a held object as the tracker carries it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from impactctl.planning.validity import tracking_states

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.steering.trajectory import Trajectory
    from impactctl.types import JointLimits, JointState

__all__ = ["TORQUE_FRACTION", "HeldLoad", "TorqueExcess", "batch_rnea", "face_normal", "held_loads", "holding_torque",
           "limit_excess", "loaded_model", "pad_share_pose", "slower", "tool_force_torque", "torque_excess"]

#: A leg may use this fraction of the torque limits (the rest is the tracker's feedback headroom).
TORQUE_FRACTION = 0.9
MIN_SCALE = 0.2  # the acceleration limits are never scaled below this fraction by one re-plan


@dataclass(frozen=True)
class HeldLoad:
    """A rigid object carried by one arm: mass [kg] (its share), principal inertia [kg m²] about its CoM
    and the CoM frame in the tool frame (4x4); ``tool_force``: the force [N] the tool presses on it with at the
    tool point, in the tool frame (a squeezing pad's F n; None: it only carries it)."""

    arm: str
    mass: float
    inertia: np.ndarray
    tool_T_object: np.ndarray
    tool_force: np.ndarray | None = None

    def __post_init__(self) -> None:
        # checked where a load enters: a NaN mass, pose or force would pass every comparison below as within
        # the budget (NaN > 1 is False)
        values = [np.asarray(self.mass, float), np.asarray(self.inertia, float), np.asarray(self.tool_T_object, float)]
        if self.tool_force is not None:
            values.append(np.asarray(self.tool_force, float))
        if not all(np.isfinite(v).all() for v in values):
            raise ValueError(f"the load held by {self.arm!r} is not finite (mass {self.mass}, inertia "
                             f"{self.inertia}, pose or tool force): give the held object a finite mass, size "
                             "and grasp")


@dataclass(frozen=True)
class TorqueExcess:
    """The worst sample of a leg over the torque limit (time [s], arm/joint name, |τ| / τ_lim) and the
    acceleration scale that would bring every sample over the limit within it; ``torque_nm`` the joint's
    |τ| there and ``limit_nm`` the τ_lim it was held to [N m] (``fraction`` of the joint's limit)."""

    time_s: float
    joint: str
    ratio: float
    scale: float
    torque_nm: float = math.nan
    limit_nm: float = math.nan

    def __str__(self) -> str:
        return f"{self.joint} needs {self.ratio:.2f} x its torque budget at t = {self.time_s:.3f} s"


def torque_excess(arms: Sequence[Arm], trajectory: Trajectory, loads: Sequence[HeldLoad] = (),
                  fraction: float = TORQUE_FRACTION) -> TorqueExcess | None:
    """The worst 1 ms sample of ``trajectory`` (stacked over ``arms``) whose inverse-dynamics torque
    exceeds ``fraction`` of the torque limits, or None (also when the arms give no torque limits)."""
    states = tracking_states(trajectory)  # the leg check's samples (evaluated once)
    times, Q, QD, QDD = states.times, states.q, states.qd, states.qdd
    worst: tuple[float, float, str, float, float] | None = None  # (ratio, time, joint, |τ|, τ_lim)
    scale = 1.0
    offset = 0
    for arm in arms:
        name, n, lim = arm.name, arm.nq, arm.limits
        cols = slice(offset, offset + n)
        offset += n
        if lim.tau_max is None:
            continue
        tau_lim = fraction * np.asarray(lim.tau_max, float)
        own = [ld for ld in loads if ld.arm == name]
        model = loaded_model(arm, own)
        data = model.createData()
        zero = np.zeros(n)
        Qa, QDa, QDDa = Q[:, cols], QD[:, cols], QDD[:, cols]
        tau = batch_rnea(model, Qa, QDa, QDDa)
        push = _pressed(own)
        pressed = np.zeros_like(tau)  # J_tᵀ f at the samples it may matter at (module doc), else 0
        if push is not None:
            bound = (np.abs(tau) + float(np.linalg.norm(push)) * _lever_arms(arm)) / tau_lim
            for i in np.flatnonzero(bound.max(axis=1) > 1.0):
                pressed[i] = tool_force_torque(arm, data, Qa[i], push)
            tau += pressed
        ratio = np.abs(tau) / tau_lim
        peak = ratio.max(axis=1)
        for i in np.flatnonzero(~(peak <= 1.0)):  # only the samples over the budget need h(q, q̇) (NaN: over)
            h = pin.rnea(model, data, Qa[i], QDa[i], zero) + pressed[i]
            over = ratio[i] > 1.0
            room = np.maximum(tau_lim[over] - np.abs(h[over]), 0.0)
            scale = min(scale, float(np.min(room / np.maximum(np.abs(tau[i][over] - h[over]), 1e-9))))
            if worst is None or peak[i] > worst[0]:
                k = int(np.argmax(ratio[i]))
                worst = (float(peak[i]), float(times[i]), f"{name}/{lim.names[k] if lim.names else k + 1}",
                         float(abs(tau[i][k])), float(tau_lim[k]))
    if worst is None:
        return None
    return TorqueExcess(worst[1], worst[2], worst[0], scale, worst[3], worst[4])


def limit_excess(arms: Sequence[Arm], trajectory: Trajectory, loads: Sequence[HeldLoad],
                 over_budget: TorqueExcess | None) -> TorqueExcess | None:
    """Of a leg kept after its slower re-plans, ``over_budget`` its :func:`torque_excess` over the budget (None:
    within it), the worst 1 ms sample over the torque limits themselves (``fraction`` 1), or None: a leg within
    the budget is within the limits and is not evaluated again (module doc)."""
    return None if over_budget is None else torque_excess(arms, trajectory, loads, fraction=1.0)


def tool_force_torque(arm: Arm, data: pin.Data, q: np.ndarray, force: np.ndarray) -> np.ndarray:
    """J_t(q)ᵀ f [N m]: the joint torques with which the tool point presses with ``force`` [N] (tool frame) on
    what it holds (J_t: the linear rows of the tool frame's local Jacobian; ``data`` of the arm's model or a
    loaded copy, whose kinematics are the same)."""
    J = pin.computeFrameJacobian(arm.model, data, q, arm.tool_frame_id, pin.ReferenceFrame.LOCAL)
    return np.asarray(J[:3].T.dot(force))


def _pressed(loads: Sequence[HeldLoad]) -> np.ndarray | None:
    """The total force [N] (tool frame) an arm's tool presses on what it holds, None when it presses on nothing."""
    forces = [np.asarray(ld.tool_force, float).reshape(3) for ld in loads if ld.tool_force is not None]
    total = np.sum(forces, axis=0) if forces else None
    return total if total is not None and np.any(total != 0.0) else None


def held_loads(grasps: Mapping[str, np.ndarray], mass: float, inertia: npt.ArrayLike, size: npt.ArrayLike,
               squeeze_force: float | None = None) -> list[HeldLoad]:
    """Each holder's share of one held object as the simulation's tracker carries it (:mod:`impactctl.sim.runner`):
    mass / holders with the object's principal ``inertia`` [kg m²] at its CoM (``grasps``: per arm, the object in
    the tool frame, 4x4). Pads that squeeze it (``squeeze_force`` F > 0 [N], a grab) press with F along their
    face's inward normal (:func:`face_normal`), the force the grab commands (``ContactData``), and two or more of
    them carry their shares at the pads (:func:`pad_share_pose`, the tracker's own placement: the weight as a
    force at each contact, no moment)."""
    share = float(mass) / len(grasps)
    press = float(squeeze_force or 0.0)  # [N] per pad (runner: a contact event with squeeze_force > 0)
    out = []
    for arm, grasp in grasps.items():
        T = np.asarray(grasp, float)
        force = press * face_normal(size, T) if press > 0.0 else None
        at = pad_share_pose(T) if press > 0.0 and len(grasps) > 1 else T
        out.append(HeldLoad(arm, share, np.asarray(inertia, float), at, force))
    return out


def pad_share_pose(tool_T_object: np.ndarray) -> np.ndarray:
    """Where a squeezing pad's share of the object sits in the tracker's dynamics model (and in this module's
    torque check: one model): at the pad (the tool point), in the object's orientation. Two pads on opposite
    faces each carry half the weight as a force at their contact, with no moment (the two pads' moments about
    the CoM cancel); half the mass at the CoM would make each arm push a moment m g W / 4 into a flat contact
    that does not need it (it tilted the pads by 7 mrad)."""
    T = np.array(tool_T_object, dtype=float)
    T[:3, 3] = 0.0
    return T


def face_normal(size: npt.ArrayLike, tool_T_object: np.ndarray) -> np.ndarray:
    """The inward normal (unit, tool frame) of the face of a box of edge lengths ``size`` [m] (CoM frame at its
    centre) that the tool point touches: the face whose plane lies nearest the tool point relative to the box's
    half extents (a grab's pad presses a face centre, or a point raised on it)."""
    T = np.asarray(tool_T_object, float)
    R = T[:3, :3]
    p = -R.T @ T[:3, 3]  # the tool point in the object frame
    k = int(np.argmax(np.abs(p) / (0.5 * np.asarray(size, float))))
    inward = np.zeros(3)
    inward[k] = -1.0 if p[k] > 0 else 1.0
    return R @ inward


def _lever_arms(arm: Arm) -> np.ndarray:
    """ρ_j per joint [m]: the length of the kinematic chain from joint j's origin to the tool point (the sum of
    the joint placements' and the tool frame's translations after it), an upper bound of the distance from the
    joint's axis to the tool point in every configuration, so |(J_tᵀ f)_j| ≤ |f| ρ_j for a revolute joint; inf
    for a joint of another kind (always evaluated); 0 for a joint the tool does not ride on."""
    model = arm.model
    frame = model.frames[arm.tool_frame_id]
    rho = np.zeros(model.nv)
    reach = float(np.linalg.norm(frame.placement.translation))
    j = int(frame.parentJoint)
    while j > 0:
        joint = model.joints[j]
        revolute = joint.shortname().startswith(("JointModelR", "JointModelRevolute"))
        rho[joint.idx_v:joint.idx_v + joint.nv] = reach if revolute else math.inf
        reach += float(np.linalg.norm(model.jointPlacements[j].translation))
        j = int(model.parents[j])
    return rho


def batch_rnea(model: pin.Model, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
    """τ = RNEA(q, q̇, q̈) of ``model`` at every row of ``Q``, ``QD``, ``QDD`` (samples × nv) [N m], one row per
    sample: Pinocchio's batched RNEA on one thread (``rneaInParallel``: the same algorithm per column, the same
    values to the bit as a ``pin.rnea`` per sample, without its per-call overhead of ~1 µs). Pinocchio sets the
    OpenMP default of the libgomp it links to that one thread (``omp_set_num_threads``); nothing else in the
    package runs OpenMP regions of that library (CasADi bundles its own)."""
    if len(Q) == 0:
        return np.zeros((0, model.nv))
    pool = pin.ModelPool(model, 1)
    return np.asarray(pin.rneaInParallel(1, pool, np.asfortranarray(Q.T), np.asfortranarray(QD.T),
                                         np.asfortranarray(QDD.T))).reshape(model.nv, len(Q)).T


def slower(limits: JointLimits, excess: TorqueExcess) -> JointLimits:
    """``limits`` with the accelerations scaled so that the samples of ``excess`` would fit (5 % more
    room, never below ``MIN_SCALE`` in one step)."""
    scale = min(max(0.95 * excess.scale, MIN_SCALE), 0.95)
    return replace(limits, a_max=np.asarray(limits.a_max, float) * scale)


def loaded_model(arm: Arm, loads: Sequence[HeldLoad]) -> pin.Model:
    """A copy of the arm's model with the loads' inertia added to the body carrying the tool frame."""
    model = arm.model.copy()
    frame = model.frames[arm.tool_frame_id]
    joint = int(frame.parentJoint)
    for ld in loads:
        T = np.asarray(ld.tool_T_object, float)
        placement = frame.placement * pin.SE3(T[:3, :3], T[:3, 3])
        body = pin.Inertia(float(ld.mass), np.zeros(3), np.diag(np.asarray(ld.inertia, float)))
        model.inertias[joint] = model.inertias[joint] + placement.act(body)
    return model


def holding_torque(model: pin.Model, state: JointState) -> np.ndarray:
    """h(q, q̇) = C(q, q̇) q̇ + g(q) of ``model`` (e.g. :func:`loaded_model`) [N m]: what the joints need at
    ``state`` without accelerating (a release state whose h alone exceeds the torque budget cannot be
    tracked)."""
    q = np.asarray(state.q, float)
    return np.asarray(pin.rnea(model, model.createData(), q, np.asarray(state.qd, float), np.zeros_like(q)))
