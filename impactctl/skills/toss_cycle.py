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
release state to where that step goes first: ``g`` over the states that step will be offered after the
release (:func:`offered_after`, :class:`OfferedFirstStates`: the sequencer plans it from where the arm stops
braking from the release, and a pick's pre-grasp IK starts there and at home before any random restart, so
those two moving pre-grasp states are in its plan whatever else it finds — unless that pick is followed by
another cycle toss, when it keeps the branches of the quickest way through that toss,
:mod:`impactctl.skills.toss_ahead`), else over its
:meth:`~impactctl.skills.base.Skill.first_goals` at rest (:func:`next_goals`: a move's target); the step's
start configuration when the next step gives none. Estimating with goals the next step may not offer (its
first goals are other random IK solutions of the same pre-grasp pose) left the planned way back up to 0.3 s
longer than the estimate (docs/benchmarks.md, *Throughput (session 8)*). A farther release shortens the run-up
but turns back faster and farther out; the estimate weighs both. The best-scored candidates then get the
posture and joint velocities that keep their CoM's release state and shorten the estimate most
(:mod:`release_flow`: eq. 12 leaves four of each free). Candidates within ``CYCLE_SLACK`` of the best estimate
go to the planner, which keeps the quickest run-up among them. The price is a larger landing dispersion (the
flight is longer): the default stays ``objective: landing``.

The throw's criterion (descent, release distance, sensitivity) does not depend on the throw's horizontal
direction, so each solve keeps the direction of its start, and the closed-form starts (:mod:`toss_start`) aim
from where the tool is at the step's start: the pick's lift would fix the throw's direction. The farther
releases are therefore started from arcs turned by each of ``THROW_TURNS_DEG`` as well, and their multi-starts
keep up to ``CANDIDATES_PER_DISTANCE`` candidates (docs/benchmarks.md, *Session 11: turned arcs*).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from impactctl.planning.braking import braking_trajectory
from impactctl.skills.approach import continues_with
from impactctl.skills.release_flow import FreeRelease, flowing_release
from impactctl.skills.toss_nlp import ThrowCriterion
from impactctl.skills.toss_release import ReleaseCandidate, ReleaseSolution
from impactctl.steering.dimit import goto_constants, goto_time, steer
from impactctl.steering.goto_scalar import SCALAR_MAX_PAIRS, goto_lists
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.skills.base import SkillContext

#: Horizontal release distances from the target [m] tried besides the throw's own (the farthest throws a
#: Panda makes into a container 0.6-0.8 m from its base start within about 0.5 m of the parcel's pick), every
#: 5 cm: the estimated cycle is no smooth function of the distance (the rest check refuses some releases, the
#: IK branch of a solve changes with it), and 10 cm steps missed the quickest (docs/benchmarks.md, session 6).
RELEASE_DISTANCES_M = (0.25, 0.3, 0.35, 0.4, 0.45, 0.5)
#: The farther releases' arc directions (:func:`impactctl.skills.toss_start.throw_velocities`), turned from
#: the one from the tool's start to the target [deg]: the throw's criterion does not depend on the direction,
#: so a solve keeps its start's, and arcs aimed from the start alone tie the release to where the lift left
#: the tool.
THROW_TURNS_DEG = (0.0, 20.0, -20.0, 40.0, -40.0)
#: The multi-start of each farther release distance stops at this many distinct accepted candidates.
CANDIDATES_PER_DISTANCE = 8
#: Candidates whose estimated cycle is within this fraction of the best one's are handed to the planner.
CYCLE_SLACK = 0.03
#: The free posture and joint velocities (:mod:`release_flow`) are chosen for the candidates whose estimate,
#: as solved, is within this fraction of the best one's (choosing them shortened the estimates by up to 11 %).
FLOW_WINDOW = 0.15
#: ... and among those, at most this many, best first (each costs up to ``release_flow.MAX_EVALUATIONS``).
FLOW_CANDIDATES = 4


def next_goals(ctx: SkillContext, arm: str) -> tuple[np.ndarray, ...]:
    """Where the step after ``ctx``'s goes first (its skill's ``first_goals``), when it moves ``arm`` alone."""
    from impactctl.skills import registry

    if not continues_with(ctx, arm):
        return ()
    i = ctx.step_index + 1
    step = ctx.task.steps[i]
    return tuple(registry.get(step.skill).first_goals(step, replace(ctx, step_index=i)))


@runtime_checkable
class OfferedFirstStates(Protocol):
    """A skill that tells the first states its step's plan offers from the arm's state in ``ctx.world``
    whatever its random restarts find (:meth:`impactctl.skills.pick.PickSkill.offered_first_states`)."""

    def offered_first_states(self, step: Any, ctx: SkillContext) -> tuple[JointState, ...]: ...


def offered_after(ctx: SkillContext, arm: str, limits: JointLimits
                  ) -> Callable[[JointState], tuple[JointState, ...]] | None:
    """The states the step after ``ctx``'s (moving ``arm`` alone) will offer its first leg after a release:
    planned from where the arm stops when it brakes from the release state (the sequencer plans the next step
    from there, then lets it flow on from the release), a function of the release state; None when that skill
    tells none (:class:`OfferedFirstStates`)."""
    from impactctl.skills import registry

    if not continues_with(ctx, arm):
        return None
    i = ctx.step_index + 1
    step = ctx.task.steps[i]
    skill = registry.get(step.skill)
    if not isinstance(skill, OfferedFirstStates):
        return None
    offers = skill

    def offered(release: JointState) -> tuple[JointState, ...]:
        rest = JointState(braking_trajectory(release, limits.a_max).end_state.q)
        world = replace(ctx.world, robots={**ctx.world.robots, arm: rest})
        return offers.offered_first_states(step, replace(ctx, world=world, step_index=i))

    return offered


def as_state(goal: np.ndarray | JointState) -> JointState:
    """``goal`` as a joint state: a configuration at rest, or the state itself."""
    return goal if isinstance(goal, JointState) else JointState(np.asarray(goal, float))


def _way_on(release: JointState, goals: Sequence[np.ndarray | JointState], limits: JointLimits) -> Trajectory | None:
    """The quickest direct leg from ``release`` to one of ``goals`` (configurations at rest, or states), or None."""
    ways = [steer(release, as_state(g), limits, check_position_limits=False) for g in goals]
    best = min((w for w in ways if w is not None), key=lambda w: w.duration, default=None)
    return None if best is None else Trajectory((best,))


def cycle_estimate(start: JointState, release: JointState, limits: JointLimits,
                   goals: Sequence[np.ndarray | JointState] = (),
                   clear: Callable[[Trajectory], bool] | None = None) -> float:
    """Estimated cycle [s] of a release (module doc): run-up from ``start``, then the way on to the nearest of
    ``goals`` (configurations at rest, or states; ``start.q`` when none is given), :func:`way_on_time`.

    ``limits``: the planning limits (acceleration already scaled by ``planner.acceleration_fraction``);
    inf when a leg has no bounded profile.
    """
    run_up = steer(start, release, limits, check_position_limits=False)
    if run_up is None:
        return float("inf")
    return float(run_up.duration + way_on_time(release, limits, goals or (start.q,), clear))


def way_on_time(release: JointState, limits: JointLimits, goals: Sequence[np.ndarray | JointState],
                clear: Callable[[Trajectory], bool] | None = None) -> float:
    """The way on [s] from ``release`` to the nearest of ``goals`` (configurations at rest, or states): flowing
    on from the release when ``clear`` (None: unchecked) lets that leg through, else braking to rest (the
    sequencer's braking leg) first; inf when a leg has no bounded profile."""
    way = _way_on(release, goals, limits)
    if way is not None and (clear is None or clear(way)):
        return float(way.duration)
    brake = braking_trajectory(release, limits.a_max)
    back = _way_on(brake.end_state, goals, limits)
    return float("inf") if back is None else float(brake.duration + back.duration)


def flowing_estimate(start: JointState, limits: JointLimits, goals: Sequence[np.ndarray | JointState] = ()
                     ) -> Callable[[JointState], float]:
    """The estimate of :func:`cycle_estimate` flowing on, as a function of the release state (no trajectory
    built: :func:`impactctl.steering.dimit.goto_time`), for choosing its free velocities."""
    states = [as_state(g) for g in goals] or [JointState(start.q)]
    q_goal, qd_goal = np.array([s.q for s in states]), np.array([s.qd for s in states])

    def estimate(release: JointState) -> float:
        run_up = goto_time(start.q, start.qd, release.q, release.qd, limits)
        back = goto_time(release.q, release.qd, q_goal, qd_goal, limits)
        return float(run_up + np.min(back))

    if len(states) > SCALAR_MAX_PAIRS or any(s.dof != limits.dof for s in [start, *states]):
        return estimate  # goto_time's chunked kernel, or its error
    # goto_time's few-pair kernel on rows made once (the states are finite JointStates: its checks pass)
    c = goto_constants(limits)
    q0, v0, q1, v1 = [start.q.tolist()], [start.qd.tolist()], q_goal.tolist(), qd_goal.tolist()

    def quick(release: JointState) -> float:
        if release.dof != limits.dof:
            return estimate(release)
        q, qd = [release.q.tolist()], [release.qd.tolist()]
        back = goto_lists(q, qd, q1, v1, c, True)
        nearest = min(back)
        if nearest == 0.0:  # np.min's choice among signed zeros
            nearest = float(np.min(back))
        return goto_lists(q0, v0, q, qd, c, True)[0] + nearest

    return quick


def quickest_release(solve: Callable[[ThrowCriterion], ReleaseSolution], first: ReleaseSolution,
                     throw: ThrowCriterion, start: JointState, limits: JointLimits,
                     goals: Sequence[np.ndarray] = (),
                     clear: Callable[[ReleaseCandidate, Trajectory], bool] | None = None,
                     free: FreeRelease | None = None,
                     offered: Callable[[JointState], tuple[JointState, ...]] | None = None) -> ReleaseSolution:
    """The release candidates of the shortest estimated cycle among ``first`` (solved with ``throw``) and
    ``solve`` of ``throw`` released at each farther distance of ``RELEASE_DISTANCES_M``: those within
    ``CYCLE_SLACK`` of the best estimate, shortest first (the planner keeps the quickest leg among them).

    ``clear(candidate, leg)``: whether the arm may flow on along ``leg`` after the candidate's release (the
    flying parcel, the world). It is asked lazily, best estimate first: a candidate's flowing estimate is a
    lower bound of its braking one, so checking stops once the best estimates are confirmed. ``free``: the
    candidates within ``FLOW_WINDOW`` of the best estimate get their free posture and joint velocities chosen
    for it (:mod:`release_flow`); None: as solved. ``offered``: the states the next step will offer after each
    release (:func:`offered_after`), its way on's goals instead of ``goals`` when it offers any.
    """
    options = [first] + [solve(replace(throw, release_distance_m=d)) for d in RELEASE_DISTANCES_M
                         if d > throw.release_distance_m]
    known: dict[bytes, tuple[JointState, ...]] = {}

    def ahead(c: ReleaseCandidate) -> Sequence[np.ndarray | JointState]:
        """The way on's goals after ``c``'s release: what the next step offers from there, else ``goals``."""
        if offered is None:
            return goals
        key = c.state.q.tobytes() + c.state.qd.tobytes()
        if key not in known:
            known[key] = offered(c.state)
        return known[key] or goals

    scored = sorted(((cycle_estimate(start, c.state, limits, ahead(c)), k, c)
                     for k, c in enumerate(c for o in options for c in o.candidates)), key=lambda p: p[:2])
    if free is not None and scored and np.isfinite(scored[0][0]):
        window = scored[0][0] * (1.0 + FLOW_WINDOW)
        flowing = [flowing_release(c, free, flowing_estimate(start, limits, ahead(c)))
                   if t <= window and n < FLOW_CANDIDATES else c for n, (t, _, c) in enumerate(scored)]
        scored = sorted(((cycle_estimate(start, c.state, limits, ahead(c)), k, c) for k, c in enumerate(flowing)),
                        key=lambda p: p[:2])
    if not scored or not np.isfinite(scored[0][0]):
        return first
    if clear is not None:
        checked: list[tuple[float, int, ReleaseCandidate]] = []
        while scored and (not checked or scored[0][0] <= checked[0][0] * (1.0 + CYCLE_SLACK)):
            _, k, c = scored.pop(0)
            checked.append((cycle_estimate(start, c.state, limits, ahead(c), partial(clear, c)), k, c))
            checked.sort(key=lambda p: p[:2])
        scored = sorted(checked + scored, key=lambda p: p[:2])
    best = scored[0][0]
    return replace(first, candidates=tuple(c for t, _, c in scored if t <= best * (1.0 + CYCLE_SLACK)))


__all__ = ["CANDIDATES_PER_DISTANCE", "CYCLE_SLACK", "FLOW_CANDIDATES", "FLOW_WINDOW", "RELEASE_DISTANCES_M",
           "THROW_TURNS_DEG", "OfferedFirstStates",
           "as_state", "cycle_estimate", "flowing_estimate", "next_goals", "offered_after", "quickest_release",
           "way_on_time"]
