"""Non-stop straight legs of pick and place: the velocity a pre-grasp or lift via-point is passed with.

A pick descends onto a face along the tool axis and lifts straight back up; a place descends into its
container and lifts out empty. With every via-point at rest the arm stops four times per parcel on legs a
few centimetres long. The paper's via-points carry a position **and** a velocity and are chained without
stopping (sec. III): the pre-grasp (pre-place) is passed moving towards the contact (release) and the lift
point moving away from it, so only the contact itself (the attach, the release at rest) is a stop.

The velocity points along the joint-space chord ``Δq = q_to − q_from`` of the short leg — over a few
centimetres of tool travel the chord is the straight tool line to well within the planning margin — and its
magnitude ``λ`` (``q̇ = λ Δq``) is the largest for which

    λ² Δq_i² / (2 s a_i) ≤ |Δq_i|    every joint stops (starts) within its own share of the leg,
    λ |Δq_i| ≤ s v_i,   λ ‖J Δq‖ ≤ s v_ee    within the joint and tool speed limits,

and the moving state is one a joint can be in without leaving its position limits: a via-point passed
towards the contact was reached by accelerating from behind it, a lift continues beyond it and must stop,

    λ² Δq_i² / (2 s a_i) ≤ room_i,

``room_i`` the distance from the via-point to the limit behind it (pre-grasp: the side the joint comes from)
or ahead of it (lift: the side it goes on to), less ``LIMIT_MARGIN_RAD`` (a pre-grasp at joint 2's lower
limit passed at 1.7 rad/s away from it could only be reached from beyond the limit: the planner's leg to it
timed out); with ``s = SHARE`` of the planning acceleration ``a_i`` (the task's ``planner.acceleration_fraction``
of the limit). The minimum-time leg from the pre-grasp to the contact at rest then never has to overshoot the
contact (the tool does not press through the face), and the lift never has to back down before it rises.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl.skills.base import Event, ViaPoint
from impactctl.skills.geometry import matrix_to_se3
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.base import SkillContext
    from impactctl.skills.payloads import EventData
    from impactctl.types import JointLimits

#: Share of the planning acceleration and speed limits a straight leg's via-point velocity leaves room for:
#: the stop onto the contact at 0.8 of the acceleration the leg may use, the rest for the tracker's jerk limit.
SHARE = 0.8
#: A straight leg's chord keeps the tool this close to the straight line [m] (the planning margin).
STRAIGHT_TOL_M = 0.005
#: Room kept between a moving via-point's braking (or run-in) distance and the position limit [rad].
LIMIT_MARGIN_RAD = 0.02


def chord_velocity(arm: Arm, q_from: np.ndarray, q_to: np.ndarray, a_max: np.ndarray,
                   share: float = SHARE, *, at_start: bool = True) -> np.ndarray:
    """Joint velocity [rad/s] ``λ (q_to − q_from)`` along the straight leg from ``q_from`` to ``q_to``.

    Used at ``q_from`` for a leg that ends at rest (the pre-grasp above a contact, ``at_start``) and at ``q_to``
    for one that starts at rest (the lift above it, ``at_start=False``); ``λ`` is the largest the module's
    inequalities allow with the planning accelerations ``a_max`` [rad/s²], the limit room measured behind
    ``q_from`` or ahead of ``q_to``. Zero when the two states coincide.
    """
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    dq = q_to - q_from
    moving = np.abs(dq) > 1e-9
    if not np.any(moving):
        return np.zeros_like(dq)
    a = share * np.asarray(a_max, dtype=float)[moving]
    lim = arm.limits
    forward = dq[moving] > 0
    if at_start:  # came from behind q_from
        room = np.where(forward, q_from[moving] - lim.q_min[moving], lim.q_max[moving] - q_from[moving])
    else:  # goes on beyond q_to
        room = np.where(forward, lim.q_max[moving] - q_to[moving], q_to[moving] - lim.q_min[moving])
    room = np.maximum(room - LIMIT_MARGIN_RAD, 0.0)
    bounds = [np.sqrt(2.0 * a / np.abs(dq[moving])), share * lim.v_max[moving] / np.abs(dq[moving]),
              np.sqrt(2.0 * a * room) / np.abs(dq[moving])]
    tool_speed = float(np.linalg.norm(arm.jacobian(q_from)[:3] @ dq))
    lam = float(min(np.min(b) for b in bounds))
    if tool_speed > 0:
        lam = min(lam, share * arm.ee_v_max / tool_speed)
    return lam * dq


def chord_deviation(arm: Arm, q_from: np.ndarray, q_to: np.ndarray, samples: int = 5) -> float:
    """Largest distance [m] of the tool point from the straight line between its two end positions while
    the joints move along the chord from ``q_from`` to ``q_to`` (``samples`` interior points)."""
    p0, p1 = arm.fk(q_from).translation, arm.fk(q_to).translation
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    out = 0.0
    for s in np.linspace(0.0, 1.0, samples + 2)[1:-1]:
        d = arm.fk((1.0 - s) * np.asarray(q_from) + s * np.asarray(q_to)).translation - p0
        off = d if length == 0 else d - (d @ axis) / length**2 * axis
        out = max(out, float(np.linalg.norm(off)))
    return out


def contact_pairs(arm: Arm, pre: Sequence[np.ndarray], T_contact: np.ndarray,
                  rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each pre-pose configuration of ``pre`` with the IK solution of the contact pose ``T_contact`` (4x4)
    nearest to it; a pre-pose from which the contact is out of reach is left out."""
    target = matrix_to_se3(T_contact)
    return [(q, c[0]) for q in pre if (c := arm.ik_near(target, rng, [q]))]


def valid_states(checker: Any, states: Sequence[np.ndarray]) -> tuple[list[bool], list[str]]:
    """(whether the planner's checker accepts each of ``states``, what the refused ones collide with): the
    full pair search of ``first_collision`` runs only for the states ``is_valid`` refuses."""
    ok = [bool(checker.is_valid(q)) for q in states]
    return ok, [c for q, v in zip(states, ok, strict=True) if not v and (c := checker.first_collision(q)) is not None]


def descending_states(arm: Arm, pairs: Sequence[tuple[np.ndarray, np.ndarray]],
                      ctx: SkillContext) -> list[JointState]:
    """Each pair's pre-pose passed moving towards its contact (:func:`chord_velocity`, the module doc)."""
    a_plan = planning_accelerations(arm, ctx)
    return [JointState(q, chord_velocity(arm, q, c, a_plan)) for q, c in pairs]


def straight_pairs(arm: Arm, pairs: list[tuple[np.ndarray, np.ndarray]],
                   tol: float = STRAIGHT_TOL_M) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (pre-pose, contact) pairs whose chord keeps the tool within ``tol`` [m] of the straight approach
    line (an IK solution of the contact on another branch than its pre-pose makes a long, curved leg); all
    of them when none does."""
    straight = [p for p in pairs if chord_deviation(arm, p[0], p[1]) <= tol]
    return straight or pairs


def continues_with(ctx: SkillContext, arm: str) -> bool:
    """True when the next step moves ``arm`` alone, so this step may hand it over moving (its first leg
    starts from the state this step ends in); otherwise the step ends at rest."""
    later = ctx.task.steps[ctx.step_index + 1:]
    return bool(later) and tuple(later[0].robots_used()) == (arm,)


def planning_limits(ctx: SkillContext, names: Sequence[str]) -> JointLimits:
    """The arms' (``names``, stacked) joint limits the planner's legs use: the acceleration bound scaled by
    ``planner.acceleration_fraction`` (:meth:`impactctl.sequencer.Sequencer.planning_limits`)."""
    limits = ctx.cell.limits(list(names))
    return replace(limits, a_max=ctx.task.planner.acceleration_fraction * limits.a_max)


def planning_accelerations(arm: Arm, ctx: SkillContext) -> np.ndarray:
    """The accelerations [rad/s²] the planner's legs use: ``planner.acceleration_fraction`` of the limits."""
    return ctx.task.planner.acceleration_fraction * np.asarray(arm.limits.a_max, dtype=float)


def straight_via_points(arm: Arm, robot: str, pairs: Sequence[tuple[np.ndarray, np.ndarray]], ctx: SkillContext,
                        T_pre: np.ndarray, T_contact: np.ndarray, *, event: Event, labels: tuple[str, str],
                        event_data: EventData) -> tuple[ViaPoint, ViaPoint, ViaPoint]:
    """The three via-points of a pick's or place's straight legs, one candidate per (pre-pose, contact) pair:
    the pre-pose passed moving towards the contact (``labels[0]``), the contact at rest with its ``event``
    (``labels[1]``, ``event_data``), and the lift back at the pre-pose passed moving away from it — at rest when
    the next step does not move this arm alone (:func:`continues_with`). ``T_pre``, ``T_contact``: the tool
    poses (4x4) above and at the contact."""
    a_plan = planning_accelerations(arm, ctx)
    moving_on = continues_with(ctx, robot)
    descend = descending_states(arm, pairs, ctx)
    lift = [JointState(q, chord_velocity(arm, c, q, a_plan, at_start=False) if moving_on else np.zeros_like(q))
            for q, c in pairs]
    above = tuple((T_pre[:3, 3],) for _ in pairs)
    return (
        ViaPoint((robot,), tuple(descend), None, labels[0], tuple((arm.twist(s.q, s.qd),) for s in descend), above),
        ViaPoint((robot,), tuple(JointState(c) for _, c in pairs), event, labels[1],
                 tuple((np.zeros(6),) for _ in pairs), tuple((T_contact[:3, 3],) for _ in pairs),
                 event_data=event_data),
        ViaPoint((robot,), tuple(lift), None, "lift", tuple((arm.twist(s.q, s.qd),) for s in lift), above),
    )


__all__ = ["LIMIT_MARGIN_RAD", "SHARE", "STRAIGHT_TOL_M", "chord_deviation", "chord_velocity", "contact_pairs",
           "continues_with", "descending_states", "planning_accelerations", "planning_limits", "straight_pairs",
           "straight_via_points", "valid_states"]
