"""What a planner run returns: a status (failure is a value, not an exception) and the trajectory."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from impactctl.steering.trajectory import Trajectory


class PlanStatus(enum.StrEnum):
    """Outcome of one planning query.

    FOUND: a valid trajectory start -> one of the goals was found.
    TIMEOUT: the iteration cap or the time budget ran out before a valid trajectory was found.
    START_INVALID: the start state is outside the limits (q, qd, qdd) or ``is_valid(start.q)`` is False.
    GOAL_INVALID: every goal state is outside the limits or in collision.
    NO_GOAL: the list of goals is empty.
    """

    FOUND = "found"
    TIMEOUT = "timeout"
    START_INVALID = "start_invalid"
    GOAL_INVALID = "goal_invalid"
    NO_GOAL = "no_goal"


@dataclass(frozen=True)
class PlanResult:
    """Result of :meth:`impactctl.planning.BiRRT.plan`.

    Attributes:
        status: See :class:`PlanStatus`.
        trajectory: The planned :class:`impactctl.steering.trajectory.Trajectory` (None unless FOUND). In
            ``steering="ruckig"`` mode this is the jerk-limited retimed trajectory.
        duration: Duration of the planned acceleration-limited (DIMIT) path [s] (inf unless FOUND).
        lower_bound: Obstacle-free minimum time [s]: the synchronised DIMIT minimum time of the direct
            steer start -> best goal (the smallest over the valid goals; inf if none has a profile).
        planning_time_s: Wall-clock time spent in ``plan`` [s].
        n_nodes_forward: Nodes of the forward tree (rooted at the start).
        n_nodes_backward: Nodes of the backward tree (rooted at the goals).
        iterations: BiRRT iterations run (0 when the direct steer was optimal and valid).
        seed: ``PlannerOptions.seed`` (recorded, informative), or None.
        goal_index: Index into ``goals`` of the goal that was reached (None unless FOUND).
        jerk_limited_duration: Duration of the jerk-limited retimed trajectory [s] (None in dimit mode).
        shortcut_iterations: Shortcut attempts made (for replaying a run; see docs/planning.md).
        first_solution_time_s: Wall-clock time from the call to the first valid start -> goal path [s]
            (the direct steer or the first tree connection; inf when none was found).
        first_solution_duration: Duration of that first path [s], before any improvement (inf when
            none was found).
        time_capped: A wall-clock safety cap (``time_budget_s`` or ``shortcut_time_s``) ended the tree search
            or the shortcutting before its iteration criteria: the result then depends on the machine's speed
            and load, not only on the seed.
        planning_cpu_s: CPU time of this process spent in ``plan`` [s] (``time.process_time``: what a
            shared machine's load changes least; benchmark ratios use it).
        first_solution_cpu_s: CPU time from the call to the first solution [s] (inf when none was found).
    """

    status: PlanStatus
    trajectory: Trajectory | None
    duration: float
    lower_bound: float
    planning_time_s: float
    n_nodes_forward: int
    n_nodes_backward: int
    iterations: int
    seed: int | None
    goal_index: int | None
    jerk_limited_duration: float | None = None
    shortcut_iterations: int = 0
    first_solution_time_s: float = math.inf
    first_solution_duration: float = math.inf
    time_capped: bool = False
    planning_cpu_s: float = math.nan
    first_solution_cpu_s: float = math.inf

    @property
    def found(self) -> bool:
        return self.status is PlanStatus.FOUND

    @property
    def ratio(self) -> float:
        """duration / lower_bound (>= 1 up to rounding; inf unless FOUND)."""
        if not self.found or not math.isfinite(self.lower_bound) or self.lower_bound <= 0.0:
            return math.inf if not self.found else 1.0
        return self.duration / self.lower_bound

    def to_dict(self, include_trajectory: bool = False) -> dict[str, Any]:
        """JSON-ready summary (inf becomes None); the trajectory only when asked for."""
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        d: dict[str, Any] = {
            "status": self.status.value,
            "found": self.found,
            "duration": num(self.duration),
            "lower_bound": num(self.lower_bound),
            "planning_time_s": float(self.planning_time_s),
            "n_nodes_forward": int(self.n_nodes_forward),
            "n_nodes_backward": int(self.n_nodes_backward),
            "iterations": int(self.iterations),
            "shortcut_iterations": int(self.shortcut_iterations),
            "seed": self.seed,
            "goal_index": self.goal_index,
            "jerk_limited_duration": num(self.jerk_limited_duration),
            "first_solution_time_s": num(self.first_solution_time_s),
            "first_solution_duration": num(self.first_solution_duration),
            "time_capped": self.time_capped,
            "planning_cpu_s": num(self.planning_cpu_s),
            "first_solution_cpu_s": num(self.first_solution_cpu_s),
        }
        if include_trajectory and self.trajectory is not None:
            d["trajectory"] = self.trajectory.to_dict()
        return d
