"""The toss release chosen for the shortest cycle (``objective: cycle``): sorting parcel after parcel.

The default throw minimises the landing's sensitivity to release errors (:mod:`toss_nlp`), which puts the
release as close to the target as the throw's criterion allows (``release_distance_m``, 0.2 m): the arm
swings most of the way to the container and back for the next parcel. With ``objective: cycle`` the same
throw (descent angle and speed unchanged, every clearance check applied) is also solved released farther
from the target, at each of ``RELEASE_DISTANCES_M`` — a longer, faster throw let go nearer the arm's start —
and the candidates with the shortest estimated cycle are kept:

    cycle ≈ T(start → release) + min_g T(release → g)

``T`` is the minimum-time double-integrator leg between two joint states at the planning limits
(:func:`impactctl.steering.dimit.steer`, no obstacles: the planner's leg is never shorter). The arm's next
step flows on from the moving release (the sequencer's ``FlowOn``), so the way back is one leg from the
release state to where that step goes first: ``g`` over its :meth:`~impactctl.skills.base.Skill.first_goals`
(:func:`next_goals`: a pick's pre-grasp, a move's target), at rest; the step's start configuration when the
next step gives none. A farther release shortens the run-up but turns back faster and farther out; the
estimate weighs both. Candidates within ``CYCLE_SLACK`` of the best estimate go to the planner, which keeps
the quickest run-up among them. The price is a larger landing dispersion (the flight is longer): the default
stays ``objective: landing``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from impactctl.planning.braking import braking_trajectory
from impactctl.skills.toss_nlp import ThrowCriterion
from impactctl.skills.toss_release import ReleaseCandidate, ReleaseSolution
from impactctl.steering.dimit import steer
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.skills.base import SkillContext

#: Horizontal release distances from the target [m] tried besides the throw's own (the farthest throws a
#: Panda makes into a container 0.6-0.8 m from its base start within about 0.5 m of the parcel's pick), every
#: 5 cm: the estimated cycle is no smooth function of the distance (the rest check refuses some releases, the
#: IK branch of a solve changes with it), and 10 cm steps missed the quickest (docs/benchmarks.md, session 6).
RELEASE_DISTANCES_M = (0.25, 0.3, 0.35, 0.4, 0.45, 0.5)
#: Candidates whose estimated cycle is within this fraction of the best one's are handed to the planner.
CYCLE_SLACK = 0.03


def next_goals(ctx: SkillContext, arm: str) -> tuple[np.ndarray, ...]:
    """Where the step after ``ctx``'s goes first (its skill's ``first_goals``), when it moves ``arm`` alone."""
    from impactctl.skills import registry

    i = ctx.step_index + 1
    if i >= len(ctx.task.steps) or tuple(ctx.task.steps[i].robots_used()) != (arm,):
        return ()
    step = ctx.task.steps[i]
    return tuple(registry.get(step.skill).first_goals(step, replace(ctx, step_index=i)))


def _way_on(release: JointState, goals: Sequence[np.ndarray], limits: JointLimits) -> Trajectory | None:
    """The quickest direct leg from ``release`` to one of ``goals`` (at rest), or None."""
    ways = [steer(release, JointState(np.asarray(g, float)), limits, check_position_limits=False) for g in goals]
    best = min((w for w in ways if w is not None), key=lambda w: w.duration, default=None)
    return None if best is None else Trajectory((best,))


def cycle_estimate(start: JointState, release: JointState, limits: JointLimits,
                   goals: Sequence[np.ndarray] = (), clear: Callable[[Trajectory], bool] | None = None) -> float:
    """Estimated cycle [s] of a release (module doc): run-up from ``start``, then the way on to the nearest of
    ``goals`` (at rest; ``start.q`` when none is given) — flowing on from the release when ``clear`` (None:
    unchecked) lets that leg through, else braking to rest (the sequencer's braking leg) first.

    ``limits``: the planning limits (acceleration already scaled by ``planner.acceleration_fraction``);
    inf when a leg has no bounded profile.
    """
    run_up = steer(start, release, limits, check_position_limits=False)
    if run_up is None:
        return float("inf")
    targets = goals or (start.q,)
    way = _way_on(release, targets, limits)
    if way is not None and (clear is None or clear(way)):
        return float(run_up.duration + way.duration)
    brake = braking_trajectory(release, limits.a_max)
    back = _way_on(brake.end_state, targets, limits)
    return float("inf") if back is None else float(run_up.duration + brake.duration + back.duration)


def quickest_release(solve: Callable[[ThrowCriterion], ReleaseSolution], first: ReleaseSolution,
                     throw: ThrowCriterion, start: JointState, limits: JointLimits,
                     goals: Sequence[np.ndarray] = (),
                     clear: Callable[[ReleaseCandidate, Trajectory], bool] | None = None) -> ReleaseSolution:
    """The release candidates of the shortest estimated cycle among ``first`` (solved with ``throw``) and
    ``solve`` of ``throw`` released at each farther distance of ``RELEASE_DISTANCES_M``: those within
    ``CYCLE_SLACK`` of the best estimate, shortest first (the planner keeps the quickest leg among them).

    ``clear(candidate, leg)``: whether the arm may flow on along ``leg`` after the candidate's release (the
    flying parcel, the world). It is asked lazily, best estimate first: a candidate's flowing estimate is a
    lower bound of its braking one, so checking stops once the best estimates are confirmed.
    """
    options = [first] + [solve(replace(throw, release_distance_m=d)) for d in RELEASE_DISTANCES_M
                         if d > throw.release_distance_m]
    scored = sorted(((cycle_estimate(start, c.state, limits, goals), k, c)
                     for k, c in enumerate(c for o in options for c in o.candidates)), key=lambda p: p[:2])
    if not scored or not np.isfinite(scored[0][0]):
        return first
    if clear is not None:
        checked: list[tuple[float, int, ReleaseCandidate]] = []
        while scored and (not checked or scored[0][0] <= checked[0][0] * (1.0 + CYCLE_SLACK)):
            _, k, c = scored.pop(0)
            checked.append((cycle_estimate(start, c.state, limits, goals, partial(clear, c)), k, c))
            checked.sort(key=lambda p: p[:2])
        scored = sorted(checked + scored, key=lambda p: p[:2])
    best = scored[0][0]
    return replace(first, candidates=tuple(c for t, _, c in scored if t <= best * (1.0 + CYCLE_SLACK)))


__all__ = ["CYCLE_SLACK", "RELEASE_DISTANCES_M", "cycle_estimate", "next_goals", "quickest_release"]
