"""Torque feasibility of a planned leg: inverse dynamics with the held payloads against the torque limits.

The planner's legs respect the joint acceleration limits, not the torque limits; with a heavy parcel held
far out, a minimum-time leg (most often its last stretch, accelerating into a fast release) can ask joint 2
for more than the Panda's 87 N m: the 1 kHz tracker's torque rows then cap the command, it lags, and the
parcel is released off its planned state. :func:`torque_excess` evaluates, at every 1 ms sample of a leg,

    τ = M(q) q̈ + h(q, q̇)     (RNEA, each arm's model with its held payloads added to the tool's body)

and reports the worst ratio |τ_i| / (``TORQUE_FRACTION`` τ_max,i) above 1, with the acceleration scale that
would bring that sample within the limit, s = min_i (τ_lim,i − |h_i|) / |(M q̈)_i| over the violated
joints. The sequencer re-plans such a leg with the acceleration limits scaled by s (:func:`slower`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from impactctl.planning.validity import tracking_states

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.steering.trajectory import Trajectory
    from impactctl.types import JointLimits, JointState

__all__ = ["TORQUE_FRACTION", "HeldLoad", "TorqueExcess", "batch_rnea", "holding_torque", "loaded_model", "slower",
           "torque_excess"]

#: A leg may use this fraction of the torque limits (the rest is the tracker's feedback headroom).
TORQUE_FRACTION = 0.9
MIN_SCALE = 0.2  # the acceleration limits are never scaled below this fraction by one re-plan


@dataclass(frozen=True)
class HeldLoad:
    """A rigid object carried by one arm: mass [kg] (its share), principal inertia [kg m²] about its CoM
    and the CoM frame in the tool frame (4x4)."""

    arm: str
    mass: float
    inertia: np.ndarray
    tool_T_object: np.ndarray


@dataclass(frozen=True)
class TorqueExcess:
    """The worst sample of a leg over the torque limit (time [s], arm/joint name, |τ| / τ_lim) and the
    acceleration scale that would bring every sample over the limit within it."""

    time_s: float
    joint: str
    ratio: float
    scale: float

    def __str__(self) -> str:
        return f"{self.joint} needs {self.ratio:.2f} x its torque budget at t = {self.time_s:.3f} s"


def torque_excess(arms: Sequence[Arm], trajectory: Trajectory, loads: Sequence[HeldLoad] = (),
                  fraction: float = TORQUE_FRACTION) -> TorqueExcess | None:
    """The worst 1 ms sample of ``trajectory`` (stacked over ``arms``) whose inverse-dynamics torque
    exceeds ``fraction`` of the torque limits, or None (also when the arms give no torque limits)."""
    states = tracking_states(trajectory)  # the leg check's samples (evaluated once)
    times, Q, QD, QDD = states.times, states.q, states.qd, states.qdd
    worst: tuple[float, float, str] | None = None  # (ratio, time, joint)
    scale = 1.0
    offset = 0
    for arm in arms:
        name, n, lim = arm.name, arm.nq, arm.limits
        cols = slice(offset, offset + n)
        offset += n
        if lim.tau_max is None:
            continue
        tau_lim = fraction * np.asarray(lim.tau_max, float)
        model = loaded_model(arm, [ld for ld in loads if ld.arm == name])
        data = model.createData()
        zero = np.zeros(n)
        Qa, QDa, QDDa = Q[:, cols], QD[:, cols], QDD[:, cols]
        tau = batch_rnea(model, Qa, QDa, QDDa)
        ratio = np.abs(tau) / tau_lim
        peak = ratio.max(axis=1)
        for i in np.flatnonzero(peak > 1.0):  # only the samples over the budget need h(q, q̇)
            h = pin.rnea(model, data, Qa[i], QDa[i], zero)
            over = ratio[i] > 1.0
            room = np.maximum(tau_lim[over] - np.abs(h[over]), 0.0)
            scale = min(scale, float(np.min(room / np.maximum(np.abs(tau[i][over] - h[over]), 1e-9))))
            if worst is None or peak[i] > worst[0]:
                k = int(np.argmax(ratio[i]))
                worst = (float(peak[i]), float(times[i]), f"{name}/{lim.names[k] if lim.names else k + 1}")
    if worst is None:
        return None
    return TorqueExcess(worst[1], worst[2], worst[0], scale)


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
