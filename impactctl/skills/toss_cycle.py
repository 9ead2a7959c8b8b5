"""The toss release chosen for the shortest cycle (``objective: cycle``): sorting parcel after parcel.

The default throw minimises the landing's sensitivity to release errors (:mod:`toss_nlp`), which puts the
release as close to the target as the throw's criterion allows (``release_distance_m``, 0.2 m): the arm
swings most of the way to the container, brakes there and swings back for the next parcel. With
``objective: cycle`` the same throw (descent angle and speed unchanged, every clearance check applied) is
also solved released farther from the target, at each of ``RELEASE_DISTANCES_M`` — a longer, faster throw
let go nearer the arm's start — and the candidates of the distance with the shortest estimated cycle are
kept:

    cycle ≈ T(start → release) + T_brake(release) + T(rest → start)

``T`` is the minimum-time double-integrator leg between two joint states at the planning limits
(:func:`impactctl.steering.dimit.steer`, no obstacles: the planner's leg is never shorter), ``T_brake`` the
sequencer's braking leg after the release (:func:`impactctl.planning.braking.braking_trajectory`), and the
return to the step's start stands for the approach to the next parcel (picked from the same place). A
farther release shortens the run-up but brakes faster and farther out; the estimate weighs both. The price
is a larger landing dispersion (the flight is longer): the default stays ``objective: landing``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from impactctl.planning.braking import braking_trajectory
from impactctl.skills.toss_nlp import ThrowCriterion
from impactctl.skills.toss_release import ReleaseCandidate, ReleaseSolution
from impactctl.steering.dimit import steer
from impactctl.types import JointLimits, JointState

#: Horizontal release distances from the target [m] tried besides the throw's own (the farthest throws a
#: Panda makes into a container 0.6-0.8 m from its base start within about 0.5 m of the parcel's pick).
RELEASE_DISTANCES_M = (0.3, 0.4, 0.5)


def cycle_estimate(start: JointState, release: JointState, limits: JointLimits) -> float:
    """Estimated cycle [s] of a release: run-up from ``start``, braking to rest, return to ``start.q`` (at rest).

    ``limits``: the planning limits (acceleration already scaled by ``planner.acceleration_fraction``);
    inf when a leg has no bounded profile.
    """
    run_up = steer(start, release, limits, check_position_limits=False)
    brake = braking_trajectory(release, limits.a_max)
    back = steer(brake.end_state, JointState(start.q), limits, check_position_limits=False)
    if run_up is None or back is None:
        return float("inf")
    return float(run_up.duration + brake.duration + back.duration)


def quickest_release(solve: Callable[[ThrowCriterion], ReleaseSolution], first: ReleaseSolution,
                     throw: ThrowCriterion, start: JointState, limits: JointLimits) -> ReleaseSolution:
    """The release solution with the shortest estimated cycle among ``first`` (solved with ``throw``) and
    ``solve`` of ``throw`` released at each farther distance of ``RELEASE_DISTANCES_M``; its candidates
    ordered by their estimate, shortest first (the planner still keeps the quickest leg among them)."""
    options = [first] + [solve(replace(throw, release_distance_m=d)) for d in RELEASE_DISTANCES_M
                         if d > throw.release_distance_m]

    def scored(sol: ReleaseSolution) -> list[tuple[float, ReleaseCandidate]]:
        return sorted(((cycle_estimate(start, c.state, limits), c) for c in sol.candidates), key=lambda p: p[0])

    best = min((s for s in (scored(o) for o in options) if s), key=lambda s: s[0][0])
    if not np.isfinite(best[0][0]):
        return first
    return replace(first, candidates=tuple(c for _, c in best))


__all__ = ["RELEASE_DISTANCES_M", "cycle_estimate", "quickest_release"]
