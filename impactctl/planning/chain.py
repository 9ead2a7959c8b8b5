"""Non-stop chaining of plans through via-points, then back to a safe state (paper sec. III, Fig. 3).

Each leg starts from the previous leg's exact end state (the chosen via-point state: position and
velocity, possibly moving), and each via-point offers alternative states (several IK solutions) of which
the planner picks the cheapest. The legs are joined into one continuous trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from impactctl.errors import PlanningError
from impactctl.planning.birrt import BiRRT
from impactctl.planning.options import PlannerOptions
from impactctl.planning.result import PlanResult, PlanStatus
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointLimits, JointState


@dataclass(frozen=True)
class ChainResult:
    """Result of :func:`plan_through`.

    Attributes:
        status: FOUND when every leg was found, else the status of the first failing leg.
        trajectory: The whole trajectory start -> via 1 -> ... -> final (None unless FOUND).
        via_times: Time [s] at which each via-point is passed (from the start of ``trajectory``).
        via_choices: Index of the chosen candidate in each via-point's list of alternatives.
        legs: The :class:`PlanResult` of each leg planned (the failing one last).
        failed_leg: Index of the leg that failed (None when FOUND).
    """

    status: PlanStatus
    trajectory: Trajectory | None
    via_times: tuple[float, ...]
    via_choices: tuple[int, ...]
    legs: tuple[PlanResult, ...]
    failed_leg: int | None = None

    @property
    def found(self) -> bool:
        return self.status is PlanStatus.FOUND

    @property
    def duration(self) -> float:
        return math.inf if self.trajectory is None else float(self.trajectory.duration)

    @property
    def lower_bound(self) -> float:
        """Sum of the legs' obstacle-free lower bounds [s]."""
        return float(sum(leg.lower_bound for leg in self.legs))

    @property
    def planning_time_s(self) -> float:
        return float(sum(leg.planning_time_s for leg in self.legs))

    def to_dict(self) -> dict:
        return {"status": self.status.value, "found": self.found,
                "duration": None if self.trajectory is None else self.duration,
                "via_times": list(self.via_times), "via_choices": list(self.via_choices),
                "failed_leg": self.failed_leg, "legs": [leg.to_dict() for leg in self.legs]}


def plan_through(start: JointState, via_goal_sets: list[list[JointState]], final: JointState | None,
                 limits: JointLimits, is_valid: Callable[[np.ndarray], bool], rng: np.random.Generator,
                 options: PlannerOptions = PlannerOptions()) -> ChainResult:
    """Plan start -> via 1 (alternatives) -> via 2 ... -> final without stopping at the via-points.

    Args:
        start: Start state (may be moving, e.g. the end of a previous plan).
        via_goal_sets: For each via-point, its alternative joint states (q [rad], qd [rad/s]).
        final: Back-to-safety state (normally at rest), or None to end at the last via-point.
        limits, is_valid, options: As for :class:`BiRRT`.
        rng: Source of randomness, shared by the legs in order.

    Returns:
        A :class:`ChainResult`. Each leg starts from the exact chosen state of the previous via-point
        (with the acceleration the previous leg ends with in jerk-limited mode).
    """
    sets = [list(s) for s in via_goal_sets]
    if final is not None:
        if not isinstance(final, JointState):
            raise PlanningError("final must be a JointState or None")
        sets.append([final])
    if not sets:
        raise PlanningError("nothing to plan: no via-points and no final state",
                            hint="give at least one via-point or a final state")
    planner = BiRRT(limits, is_valid, options)
    n_via = len(via_goal_sets)
    legs: list[PlanResult] = []
    pieces: list[Trajectory] = []
    via_times: list[float] = []
    choices: list[int] = []
    current, t = start, 0.0
    for k, goals in enumerate(sets):
        res = planner.plan(current, goals, rng)
        legs.append(res)
        if not res.found:
            return ChainResult(res.status, None, tuple(via_times), tuple(choices), tuple(legs), k)
        traj = res.trajectory
        assert traj is not None and res.goal_index is not None  # a FOUND result carries both
        pieces.append(traj)
        t += float(traj.duration)
        g = goals[res.goal_index]
        end_qdd = traj.end_state.qdd if options.steering == "ruckig" else None
        current = JointState(g.q, g.qd, end_qdd)
        if k < n_via:
            via_times.append(t)
            choices.append(int(res.goal_index))
    return ChainResult(PlanStatus.FOUND, Trajectory.concat(*pieces), tuple(via_times), tuple(choices),
                       tuple(legs))
