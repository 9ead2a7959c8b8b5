"""A toss planned ahead for the pick before it: the pick's IK branch chosen for the pick and the toss together.

A pick's lift is the toss's start, and the toss's release is solved from its start (eq. 12's multi-start;
with ``objective: cycle`` the release distance, its free posture and joint velocities are chosen for the
estimated cycle from there, :mod:`impactctl.skills.toss_cycle`). So the pick asks the toss, once per
candidate branch, in the world that branch's lift leaves (:func:`impactctl.skills.lookahead.rank_branches`),
for its release states and the estimated way on from each,

    then(r) = min_g T(r → g),

``g`` over the pre-grasp states the pick after the toss will offer after that release
(:func:`toss_cycle.offered_after`), else the next step's ``first_goals``, else the toss's start — flowing on
from the release when the plan's own check of the motion after it (the flying parcel: the via-point's
``flow_checks``, which the sequencer asks too) lets that leg through, else braking to rest first
(:func:`toss_cycle.way_on_time`, what :func:`toss_cycle.cycle_estimate` adds to the run-up). Only a one-arm toss with
``objective: cycle`` tells them: asking costs a whole toss plan, and a landing-objective toss does not
trade its release for time.

The plans made for asking are kept (:func:`planned_ahead`, the last ``KEPT`` of them): when the sequencer
then plans the toss in the world of the branch its planner chose, the toss returns the plan the pick chose
that branch for instead of solving again, so the way the pick estimated is the one planned (and its release
solves are not paid twice). A kept plan is reused only for the same task object, step and world (every
arm's state and every object's state equal to ``MATCH_TOL``; the world's time aside, which no toss uses).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl.errors import InfeasibleSkill, UnreachableTarget
from impactctl.skills import toss_cycle, toss_release
from impactctl.skills.approach import planning_limits
from impactctl.skills.lookahead import WayOn

if TYPE_CHECKING:
    from impactctl.skills.base import ObjectState, Skill, SkillContext, SkillPlan, WorldState
    from impactctl.skills.steps import TossStep
    from impactctl.types import JointState

#: How many plans made for a pick's look-ahead are kept for the sequencer's plan of the same toss (a pick asks
#: about at most ``lookahead.BRANCHES`` branches).
KEPT = 8
#: Joint states [rad, rad/s] and object poses [m, rotation entries] this close count as the same world.
MATCH_TOL = 1e-9


@dataclass(frozen=True)
class _Kept:
    task: Any
    step_index: int
    world: WorldState
    plan: SkillPlan


_kept: deque[_Kept] = deque(maxlen=KEPT)


def asks(step: TossStep) -> bool:
    """Whether a pick before ``step`` asks it for its releases (module doc): one arm, ``objective: cycle``."""
    return step.objective == "cycle" and len(step.robots_used()) == 1


def ways_on(skill: Skill[Any], step: TossStep, ctx: SkillContext) -> tuple[WayOn, ...]:
    """The release states ``skill`` plans for ``step`` from ``ctx.world`` and the estimated way on from each
    (module doc); none when the step does not tell them (:func:`asks`) or no release is found (the sequencer's
    own plan of the step reports why). The plan is kept for :func:`planned_ahead`."""
    if not asks(step):
        return ()
    try:
        plan = skill.plan(step, ctx)
    except (InfeasibleSkill, UnreachableTarget):
        return ()
    _kept.append(_Kept(ctx.task, ctx.step_index, ctx.world, plan))
    name = step.robots_used()[0]
    limits = planning_limits(ctx, [name])
    offered = toss_cycle.offered_after(ctx, name, limits)
    goals = toss_cycle.next_goals(ctx, name)
    start = ctx.world.robots[name]

    release = plan.via_points[0]

    def then(k: int, state: JointState) -> float:
        targets = (offered(state) if offered is not None else ()) or goals or (start.q,)
        check = release.flow_checks[k] if k < len(release.flow_checks) else None
        return toss_cycle.way_on_time(state, limits, targets,
                                      None if check is None else lambda leg: check(leg) is None)

    return tuple(WayOn(c, then(k, c)) for k, c in enumerate(release.candidates))


def planned_ahead(step: TossStep, ctx: SkillContext) -> SkillPlan | None:
    """The plan :func:`ways_on` made for ``step`` in the world of ``ctx`` (the same task, step and world), else
    None."""
    if not asks(step):
        return None
    for kept in reversed(_kept):
        if kept.task is ctx.task and kept.step_index == ctx.step_index and same_world(kept.world, ctx.world):
            return kept.plan
    return None


def forget() -> None:
    """Drop every kept plan (the sequencer does at the end of each plan: a kept plan serves that plan only, so
    what a plan returns never depends on the plans run before it in the process), and the release solves kept
    for those plans (:func:`impactctl.skills.toss_release.forget_solves`: they change no result, but a plan's
    cost must not depend on the plans before it either, nor must a repeated benchmark plan reuse them)."""
    _kept.clear()
    toss_release.forget_solves()


def same_world(a: WorldState, b: WorldState, tol: float = MATCH_TOL) -> bool:
    """Every arm's state and every object's state of ``a`` and ``b`` equal to ``tol`` (the time aside)."""
    if a.robots.keys() != b.robots.keys() or a.objects.keys() != b.objects.keys():
        return False
    for name, s in a.robots.items():
        t = b.robots[name]
        if not (_close(s.q, t.q, tol) and _close(s.qd, t.qd, tol)):
            return False
    return all(_same_object(o, b.objects[name], tol) for name, o in a.objects.items())


def _same_object(a: ObjectState, b: ObjectState, tol: float) -> bool:
    return (a.held_by == b.held_by and a.resting == b.resting and a.squeeze_force == b.squeeze_force
            and _close(a.pose.position, b.pose.position, tol) and _close(a.pose.rotation, b.pose.rotation, tol)
            and a.tool_T_object.keys() == b.tool_T_object.keys()
            and all(_close(T, b.tool_T_object[k], tol) for k, T in a.tool_T_object.items()))


def _close(x: Any, y: Any, tol: float) -> bool:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= tol))


__all__ = ["KEPT", "MATCH_TOL", "asks", "forget", "planned_ahead", "same_world", "ways_on"]
