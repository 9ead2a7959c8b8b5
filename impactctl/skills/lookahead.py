"""Choosing a pick's (or place's) IK branch by the way on to the next step: planning the legs together.

A pick's pre-grasp has several IK solutions (the Panda is redundant: each is another elbow and wrist
posture over the same tool pose), and the planner keeps the one its approach reaches first. The
parcel leaves the pick at the lift, in the same posture, so the branch also fixes where the next step's
first leg starts — a toss's run-up, a place's carry — and a branch reached quickly may leave a long carry
(docs/benchmarks.md, *Session 6: throughput, round 2*). Here every (pre-pose, contact) pair of a straight
approach is scored by the minimum-time lower bound of the whole way through it to the next step's first
states,

    score_k = T(x₀ → pre_k) + T(pre_k → contact_k) + T(contact_k → lift_k) + min_s T(lift_k → s),

``T`` the minimum-time double-integrator leg at the planning limits (:func:`impactctl.steering.dimit.steer`,
obstacles ignored: the planner's leg is never shorter, and its legs equal the bound unless something is in
the way), ``x₀`` the arm's state at the step's start, ``pre_k`` and ``lift_k`` the moving via-point states of
:mod:`impactctl.skills.approach`, ``s`` over the next step's :meth:`FirstStates.first_states` (a place's
moving pre-place states, a pick's moving pre-grasps; else its ``first_goals`` at rest, a move's ``q``),
computed in the world the step leaves behind with the arm at ``lift_k``; a pick adds the pre-grasp IK
solutions nearest to those states to its candidates (:func:`with_nearest`; a place does not: its extra
branches carried a parcel into one placed before on a leg the planner could not clear, seed 9 of
``benchmarks/throughput.py``). The pairs within ``WAY_ON_SLACK`` of the best score go to the
planner, best first, which keeps the quickest approach among them. Without next states (the next step
moves another arm, or tells nothing) the pairs are left as they are.

A toss tells no first states: its release states cost a release solve (eq. 12), and ranking a pick's
branches by the run-up to them (the default throw released 0.35 m from the target, or the full
``objective: cycle`` choice) measured no quicker sorting cycle (docs/benchmarks.md, *Session 7: throughput*),
so a pick before a toss offers its IK pairs as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from impactctl.skills.approach import (
    chord_velocity,
    contact_pairs,
    continues_with,
    planning_accelerations,
    straight_pairs,
)
from impactctl.skills.geometry import matrix_to_se3
from impactctl.steering.dimit import steer
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.base import SkillContext, WorldState

#: Pairs whose score is within this fraction of the best one's go to the planner.
WAY_ON_SLACK = 0.03


@runtime_checkable
class FirstStates(Protocol):
    """A skill that tells the states (position and velocity) its step's first leg goes to."""

    def first_states(self, step: Any, ctx: SkillContext) -> tuple[JointState, ...]: ...


@dataclass(frozen=True)
class ScoredPair:
    """A (pre-pose, contact) pair of a straight approach and its score [s] (module doc)."""

    pre: np.ndarray
    contact: np.ndarray
    score: float


def next_states(ctx: SkillContext, arm: str, world: WorldState) -> tuple[JointState, ...]:
    """The states the step after ``ctx``'s first goes to when it moves ``arm`` alone, planned in ``world``
    (a skill's :meth:`FirstStates.first_states`, else its ``first_goals`` at rest); none otherwise."""
    from impactctl.skills import registry

    i = ctx.step_index + 1
    if not continues_with(ctx, arm):
        return ()
    step = ctx.task.steps[i]
    skill = registry.get(step.skill)
    sub = replace(ctx, world=world, step_index=i, rng=ctx.rng.spawn(1)[0])
    if isinstance(skill, FirstStates):
        return skill.first_states(step, sub)
    return tuple(JointState(np.asarray(q, float)) for q in skill.first_goals(step, sub))


def with_nearest(arm: Arm, pairs: list[tuple[np.ndarray, np.ndarray]], T_pre: np.ndarray, T_contact: np.ndarray,
                 ahead: Sequence[JointState], rng: np.random.Generator, checker: Any = None
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``pairs`` and the (pre-pose, contact) pairs of the pre-pose IK solutions nearest to each of ``ahead``
    (tool poses ``T_pre`` and ``T_contact``, 4x4), those valid in ``checker``'s world (None: unchecked) and
    new; the straight ones of them all (:func:`impactctl.skills.approach.straight_pairs`)."""
    if not ahead:
        return pairs
    near = [q for q in arm.ik_near(matrix_to_se3(T_pre), rng, [s.q for s in ahead])
            if (checker is None or checker.is_valid(q)) and all(np.abs(q - p).max() > 1e-2 for p, _ in pairs)]
    return straight_pairs(arm, pairs + contact_pairs(arm, near, T_contact, rng))


def _time(a: JointState, b: JointState, ctx: SkillContext, robot: str) -> float:
    limits = ctx.cell.limits([robot])
    limits = replace(limits, a_max=ctx.task.planner.acceleration_fraction * limits.a_max)
    leg = steer(a, b, limits, check_position_limits=False)
    return float("inf") if leg is None else float(leg.duration)


def rank_pairs(arm: Arm, robot: str, pairs: Sequence[tuple[np.ndarray, np.ndarray]], ctx: SkillContext,
               ahead: Sequence[JointState]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The pairs within ``WAY_ON_SLACK`` of the best score (module doc), best first; all of them, in their
    order, when ``ahead`` is empty or no score is finite."""
    if not ahead or len(pairs) < 2:
        return list(pairs)
    a_plan = planning_accelerations(arm, ctx)
    start = ctx.world.robots[robot]
    scored = []
    for pre, contact in pairs:
        down = JointState(pre, chord_velocity(arm, pre, contact, a_plan))
        up = JointState(pre, chord_velocity(arm, contact, pre, a_plan, at_start=False))
        at = JointState(contact)
        way = min(_time(up, s, ctx, robot) for s in ahead)
        total = _time(start, down, ctx, robot) + _time(down, at, ctx, robot) + _time(at, up, ctx, robot) + way
        scored.append(ScoredPair(pre, contact, total))
    best = min(p.score for p in scored)
    if not np.isfinite(best):
        return list(pairs)
    kept = sorted((p for p in scored if p.score <= best * (1.0 + WAY_ON_SLACK)), key=lambda p: p.score)
    return [(p.pre, p.contact) for p in kept]


__all__ = ["WAY_ON_SLACK", "FirstStates", "ScoredPair", "next_states", "rank_pairs", "with_nearest"]
