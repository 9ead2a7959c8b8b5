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

A toss's first states are its release states, and they depend on where the pick leaves the arm: the release
is solved from the toss's start (eq. 12's multi-start, and ``objective: cycle`` chooses the release and its
free posture for the run-up from there, :mod:`impactctl.skills.toss_cycle`). A proxy set of releases solved
from one branch's lift favours that branch (docs/benchmarks.md, *Session 7: throughput*). So a step whose
first states depend on the start (:class:`WaysOn`) is asked once per branch, in the world that branch's lift
leaves, for its first states and the estimated way on from each (:class:`WayOn`: a toss's way back to the
pick after it), and the branches are scored by the whole way through the pick and that next step,

    score_k = T(x₀ → pre_k) + T(pre_k → contact_k) + T(contact_k → lift_k) + min_w [T(lift_k → w) + then_w],

for the ``BRANCHES`` pairs of quickest approach (``T(x₀ → … → lift_k)``) within ``BRANCH_WINDOW`` of the
quickest (:func:`rank_branches`); the others are dropped, and a branch from whose lift the step finds no way on
(a toss with no release from there) scores infinite. A toss without ``objective: cycle`` tells none
(:meth:`WaysOn.tells_ways`, asked before any branch is), and the pick ranks its IK pairs as before a step
without first states.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from impactctl.skills.approach import (
    chord_velocity,
    contact_pairs,
    continues_with,
    planning_accelerations,
    planning_limits,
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
#: :func:`rank_branches` asks the next step about the pairs whose approach bound is within this fraction of the
#: quickest one's ...
BRANCH_WINDOW = 0.15
#: ... and at most this many of them, quickest first (each costs the next step's plan: a toss's release solves).
BRANCHES = 3


@runtime_checkable
class FirstStates(Protocol):
    """A skill that tells the states (position and velocity) its step's first leg goes to."""

    def first_states(self, step: Any, ctx: SkillContext) -> tuple[JointState, ...]: ...


@dataclass(frozen=True)
class WayOn:
    """A state the next step's first leg goes to, and the estimated time from it on [s] (module doc)."""

    state: JointState
    then_s: float


@runtime_checkable
class WaysOn(Protocol):
    """A skill whose first states depend on where the step before leaves the arm: it tells them, with the
    estimated way on from each, for the world in ``ctx`` (none: no way on from there), for the steps it
    :meth:`tells_ways` for."""

    def tells_ways(self, step: Any) -> bool:
        """Whether it tells its ways on for ``step`` at all (before any is asked: an empty answer from a
        skill that tells them means no way on from that state)."""
        ...

    def ways_on(self, step: Any, ctx: SkillContext) -> tuple[WayOn, ...]: ...


@dataclass(frozen=True)
class NextStep:
    """The step after a pick or place that moves the same arm alone: its model, its skill, and its context
    (its index, a generator of its own) for :meth:`at` to place in a world."""

    step: Any
    skill: Any
    ctx: SkillContext

    def fresh_skill(self) -> Any:
        """A new instance of the step's skill, as the sequencer plans each step with one: a skill may keep
        state between its plans (a toss warm-starts its release solves from its previous releases), and one
        branch's plan must not steer another's."""
        from impactctl.skills import registry

        return registry.get(self.step.skill)

    def at(self, world: WorldState, rng: np.random.Generator | None = None) -> SkillContext:
        """The step's context in ``world`` (``rng``: else its own generator), with the planner's checker for
        that world (:func:`impactctl.planning.world_model.task_checker`, as the sequencer builds it) when
        the step before had one."""
        from impactctl.planning.world_model import task_checker

        c = self.ctx
        arms, exclude = tuple(self.step.robots_used()), set(self.step.objects_used())

        def checker() -> Any:
            return task_checker(c.task, c.cell, world, arms, exclude)

        return replace(c, world=world, rng=c.rng if rng is None else rng,
                       checker=None if c.checker is None else checker)


@dataclass(frozen=True)
class ScoredPair:
    """A (pre-pose, contact) pair of a straight approach and its score [s] (module doc)."""

    pre: np.ndarray
    contact: np.ndarray
    score: float


def next_step(ctx: SkillContext, arm: str) -> NextStep | None:
    """The step after ``ctx``'s when it moves ``arm`` alone (a generator spawned for it), else None."""
    from impactctl.skills import registry

    if not continues_with(ctx, arm):
        return None
    i = ctx.step_index + 1
    step = ctx.task.steps[i]
    return NextStep(step, registry.get(step.skill), replace(ctx, step_index=i, rng=ctx.rng.spawn(1)[0]))


def next_states(ctx: SkillContext, arm: str, world: WorldState, after: NextStep | None = None
                ) -> tuple[JointState, ...]:
    """The states the step after ``ctx``'s first goes to when it moves ``arm`` alone, planned in ``world``
    (a skill's :meth:`FirstStates.first_states`, else its ``first_goals`` at rest); none otherwise.
    ``after``: that step, when :func:`next_step` found it already."""
    after = after or next_step(ctx, arm)
    if after is None:
        return ()
    sub = replace(after.ctx, world=world)
    if isinstance(after.skill, FirstStates):
        return after.skill.first_states(after.step, sub)
    return tuple(JointState(np.asarray(q, float)) for q in after.skill.first_goals(after.step, sub))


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
    leg = steer(a, b, planning_limits(ctx, [robot]), check_position_limits=False)
    return float("inf") if leg is None else float(leg.duration)


def _through(arm: Arm, robot: str, pre: np.ndarray, contact: np.ndarray, ctx: SkillContext,
             a_plan: np.ndarray) -> tuple[float, JointState]:
    """(the lower bound of the way from the step's start through the pair's pre-pose, contact and lift [s], the
    lift's moving state)."""
    down = JointState(pre, chord_velocity(arm, pre, contact, a_plan))
    up = JointState(pre, chord_velocity(arm, contact, pre, a_plan, at_start=False))
    at = JointState(contact)
    start = ctx.world.robots[robot]
    return _time(start, down, ctx, robot) + _time(down, at, ctx, robot) + _time(at, up, ctx, robot), up


def _kept(scored: list[ScoredPair], pairs: Sequence[tuple[np.ndarray, np.ndarray]]
          ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The scored pairs within ``WAY_ON_SLACK`` of the best, best first; ``pairs`` when no score is finite."""
    best = min((p.score for p in scored), default=float("inf"))
    if not np.isfinite(best):
        return list(pairs)
    kept = sorted((p for p in scored if p.score <= best * (1.0 + WAY_ON_SLACK)), key=lambda p: p.score)
    return [(p.pre, p.contact) for p in kept]


def rank_pairs(arm: Arm, robot: str, pairs: Sequence[tuple[np.ndarray, np.ndarray]], ctx: SkillContext,
               ahead: Sequence[JointState]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The pairs within ``WAY_ON_SLACK`` of the best score (module doc), best first; all of them, in their
    order, when ``ahead`` is empty or no score is finite."""
    if not ahead or len(pairs) < 2:
        return list(pairs)
    a_plan = planning_accelerations(arm, ctx)
    scored = []
    for pre, contact in pairs:
        through, up = _through(arm, robot, pre, contact, ctx, a_plan)
        scored.append(ScoredPair(pre, contact, through + min(_time(up, s, ctx, robot) for s in ahead)))
    return _kept(scored, pairs)


def rank_branches(arm: Arm, robot: str, pairs: Sequence[tuple[np.ndarray, np.ndarray]], ctx: SkillContext,
                  ways: Callable[[JointState], tuple[WayOn, ...]]
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The pairs scored by the way through them and on through the next step asked from each one's lift (module
    doc: ``ways(lift state)`` gives that step's :class:`WayOn` states in the world the lift leaves),
    those within ``WAY_ON_SLACK`` of the best, best first; a pair from whose lift the next step finds no way on
    scores infinite. All of them, in their order, when no score is finite."""
    if not pairs:
        return []
    a_plan = planning_accelerations(arm, ctx)
    through = [(*_through(arm, robot, pre, contact, ctx, a_plan), k) for k, (pre, contact) in enumerate(pairs)]
    through.sort(key=lambda t: (t[0], t[2]))
    quickest = through[0][0]
    asked = [t for t in through if t[0] <= quickest * (1.0 + BRANCH_WINDOW)][:BRANCHES]
    scored: list[ScoredPair] = []
    for bound, up, k in asked:
        on = ways(up)  # none: the next step finds no way on from this lift
        score = bound + min((_time(up, w.state, ctx, robot) + w.then_s for w in on), default=float("inf"))
        scored.append(ScoredPair(pairs[k][0], pairs[k][1], score))
    return _kept(scored, pairs)


__all__ = ["BRANCHES", "BRANCH_WINDOW", "WAY_ON_SLACK", "FirstStates", "NextStep", "ScoredPair", "WayOn", "WaysOn",
           "next_states", "next_step", "rank_branches", "rank_pairs", "with_nearest"]
