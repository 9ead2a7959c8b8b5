"""Whether two squeezing pads hold a parcel along a motion (paper sec. V: the hold of a grab, generalised to
any acceleration the held parcel is given — a carry, a two-arm run-up).

Two pads press on opposite faces of the parcel (inward normals ±n, the faces a width w apart) with the
internal force F (the squeeze regulation, :mod:`impactctl.sim.squeeze`, keeps ½ (N_a + N_b) = F). The pads'
forces on the parcel must give it the acceleration the arms move it with: with the parcel's CoM
acceleration a, its angular velocity ω and angular acceleration α (all of the rigid grasp: the holding
tool's),

    f_a + f_b = m (a − g) = L,                       (the load)
    (w/2) n × (f_a − f_b) = I α + ω × I ω = τ,       (the turning load, about the CoM)

split into the normal parts, carried by the normal forces N_a,b = F ± ½ L·n (the pair's difference), and the
tangential parts, carried by friction: t_a + t_b = L_t = L − (L·n) n and t_a − t_b = d with |d| = 2 |τ_⊥| / w
(τ_⊥ the part of τ normal to n; the twist about n itself is the pads' torsional friction, not modelled). With
t_a,b = ½ (L_t ± d), each pad holds when ½ (|L_t| + |d|) <= μ N_a,b, so the grasp holds when

    ``HOLD_SAFETY`` (|L_t| + 2 |τ_⊥| / w) <= 2 μ (F − ½ |L·n|)                                  (G1)

(the same safety factor as the grab's hold: at rest with n horizontal, (G1) is the grab's
2 μ F >= ``HOLD_SAFETY`` m g). :func:`grip_excess` evaluates (G1) along a joint trajectory of one holding arm
every ``period``: :func:`worst_grip` is its worst instant, :func:`grip_excess` that instant when (G1) fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from impactctl.spatial import GRAVITY

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.base import ObjectState
    from impactctl.steering.trajectory import Trajectory
    from impactctl.taskfile.models import ObjectSpec

__all__ = ["HOLD_SAFETY", "Grip", "GripInstant", "GripLoad", "grip_excess", "grip_load", "squeezed_grip",
           "worst_grip"]

#: Friction must hold this many times the load, 2 μ F >= HOLD_SAFETY m (g + a) (the grab's validate and
#: plan, and (G1) along every motion of a squeezed parcel).
HOLD_SAFETY = 1.5
#: How often a motion's grip is evaluated [s].
GRIP_PERIOD_S = 4e-3


@dataclass(frozen=True)
class Grip:
    """A squeezing two-pad grasp of a parcel.

    Attributes:
        mass: Parcel mass [kg]. inertia: Its inertia about the CoM in its own frame (3x3) [kg m^2].
        friction: Pad-parcel friction coefficient μ. squeeze_force: The pads' internal force F [N].
        normal: The grasp axis n in the parcel's frame (unit; either pad's normal: (G1) is symmetric).
        width: Distance between the pressed faces w [m].
        safety: The factor on the load (the grab's ``HOLD_SAFETY``).
    """

    mass: float
    inertia: np.ndarray
    friction: float
    squeeze_force: float
    normal: np.ndarray
    width: float
    safety: float = HOLD_SAFETY

    def __post_init__(self) -> None:
        values = (self.mass, self.friction, self.squeeze_force, self.width, self.safety)
        if not all(math.isfinite(v) for v in values) or min(values) < 0 or self.width == 0:
            raise ValueError(f"grip: mass, friction, squeeze force, width and safety must be finite, >= 0 "
                             f"(width > 0), got {values}")
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.isfinite(n).all() or abs(float(np.linalg.norm(n)) - 1.0) > 1e-6:
            raise ValueError(f"grip: the normal must be a unit 3-vector, got {self.normal!r}")


@dataclass(frozen=True)
class GripLoad:
    """(G1) at one instant: ``load`` = ``HOLD_SAFETY`` (|L_t| + 2 |τ_⊥| / w) and ``capacity`` = 2 μ (F − ½ |L·n|)
    [N]; ``ratio`` = load / capacity (inf when the normal load alone opens a pad)."""

    load: float
    capacity: float

    @property
    def ratio(self) -> float:
        return self.load / self.capacity if self.capacity > 0 else math.inf


@dataclass(frozen=True)
class GripInstant:
    """The worst instant of (G1) along a motion: ``time_s`` [s] from the motion's start, its load and
    capacity [N]."""

    time_s: float
    load: GripLoad

    def message(self, obj: str) -> str:
        return (f"the pads cannot hold {obj}: at t = {self.time_s:.3f} s of the motion its load needs "
                f"{self.load.load:.1f} N of friction (safety included) and the squeeze gives "
                f"{self.load.capacity:.1f} N (ratio {self.load.ratio:.2f})")


def squeezed_grip(obj: ObjectState, spec: ObjectSpec, tool_T_object: np.ndarray) -> Grip | None:
    """The grip of a parcel two pads squeeze (``obj.squeeze_force`` set by a grab), the grasp axis the
    holding tool's z-axis (the pad's inward normal) in the parcel's frame; None when nothing squeezes it."""
    if obj.squeeze_force is None:
        return None
    normal = np.asarray(tool_T_object, float)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    width = float(np.abs(normal) @ np.asarray(spec.size, float))
    return Grip(float(spec.mass), np.diag(np.asarray(spec.principal_inertia(), float)), float(spec.friction),
                float(obj.squeeze_force), normal / np.linalg.norm(normal), width)


def grip_load(grip: Grip, rotation: np.ndarray, acceleration: np.ndarray, omega: np.ndarray,
              alpha: np.ndarray) -> GripLoad:
    """(G1) for the parcel at world orientation ``rotation`` with CoM acceleration ``acceleration`` [m/s^2],
    angular velocity ``omega`` [rad/s] and angular acceleration ``alpha`` [rad/s^2] (world axes)."""
    load, capacity = _grip_loads(grip, np.asarray(rotation, float)[None], np.asarray(acceleration, float)[None],
                                 np.asarray(omega, float)[None], np.asarray(alpha, float)[None])
    return GripLoad(float(load[0]), float(capacity[0]))


def _grip_loads(grip: Grip, R: np.ndarray, a: np.ndarray, w: np.ndarray, al: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(G1)'s load and capacity [N] of N instants: rotations R (N, 3, 3), CoM accelerations a, angular
    velocities w and accelerations al (N, 3), world axes."""
    n = R @ grip.normal
    L = grip.mass * (a - np.array([0.0, 0.0, -GRAVITY]))
    Ln = np.einsum("ij,ij->i", L, n)
    L_t = L - Ln[:, None] * n
    I_w = R @ grip.inertia @ np.transpose(R, (0, 2, 1))
    tau = np.einsum("nij,nj->ni", I_w, al) + np.cross(w, np.einsum("nij,nj->ni", I_w, w))
    tau_perp = tau - np.einsum("ij,ij->i", tau, n)[:, None] * n
    load = grip.safety * (np.linalg.norm(L_t, axis=1) + 2.0 * np.linalg.norm(tau_perp, axis=1) / grip.width)
    capacity = 2.0 * grip.friction * (grip.squeeze_force - 0.5 * np.abs(Ln))
    return load, capacity


def worst_grip(arm: Arm, tool_T_object: np.ndarray, trajectory: Trajectory, grip: Grip,
               period: float = GRIP_PERIOD_S) -> GripInstant:
    """The instant of the largest (G1) ratio along ``trajectory`` (its first ``arm.nq`` columns are the
    holding ``arm``'s joints; the parcel at ``tool_T_object`` in its tool frame, 4x4), sampled every
    ``period`` [s] and at the end (the first of equal ratios)."""
    model, data, frame = arm.model, arm.data, arm.tool_frame_id
    nq = arm.nq
    grasp = np.asarray(tool_T_object, float)
    offset, R_grasp = grasp[:3, 3], grasp[:3, :3]
    n = max(1, math.ceil(trajectory.duration / period))
    ts = np.linspace(0.0, trajectory.duration, n + 1)
    qs, qds, qdds = (np.atleast_2d(x)[:, :nq] for x in trajectory.at_time(ts))
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    R = np.empty((ts.size, 3, 3))
    a_tool, omega, alpha = np.empty((ts.size, 3)), np.empty((ts.size, 3)), np.empty((ts.size, 3))
    for k, (q, qd, qdd) in enumerate(zip(qs, qds, qdds, strict=True)):
        pin.forwardKinematics(model, data, q, qd, qdd)
        R[k] = pin.updateFramePlacement(model, data, frame).rotation
        acc = pin.getFrameClassicalAcceleration(model, data, frame, world)
        a_tool[k], alpha[k] = acc.linear, acc.angular
        omega[k] = pin.getFrameVelocity(model, data, frame, world).angular
    r = R @ offset  # the CoM from the tool point, world axes
    a_com = a_tool + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
    load, capacity = _grip_loads(grip, R @ R_grasp, a_com, omega, alpha)
    ratio = np.divide(load, capacity, out=np.full_like(load, np.inf), where=capacity > 0)  # GripLoad.ratio
    k = int(np.argmax(ratio))
    return GripInstant(float(ts[k]), GripLoad(float(load[k]), float(capacity[k])))


def grip_excess(arm: Arm, tool_T_object: np.ndarray, trajectory: Trajectory, grip: Grip,
                period: float = GRIP_PERIOD_S) -> GripInstant | None:
    """:func:`worst_grip` when (G1) fails there (ratio > 1), None when the grip holds throughout."""
    worst = worst_grip(arm, tool_T_object, trajectory, grip, period)
    return worst if worst.load.ratio > 1.0 else None
