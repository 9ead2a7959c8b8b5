"""Options of the kinodynamic BiRRT (one frozen value, validated on construction).

This dataclass is the single source of the planner's options and defaults: the task file's ``planner:``
section (:class:`impactctl.taskfile.PlannerOptions`) is generated from its fields, so an option added
here is settable from task files too. Defaults are those task runs use.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal, get_args

from impactctl.errors import PlanningError

__all__ = ["STEERINGS", "PlannerOptions", "Steering"]

#: Steering functions of the trees: acceleration-limited minimum time, or its jerk-limited retiming.
Steering = Literal["dimit", "ruckig"]
STEERINGS: tuple[str, ...] = get_args(Steering)


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings.

    Attributes:
        steering: ``"dimit"`` (acceleration-limited, the trees' steering) or ``"ruckig"`` (the DIMIT
            path retimed jerk-limited with Ruckig; needs ``JointLimits.j_max``).
        max_iterations: BiRRT iterations at most (one sample per iteration).
        time_budget_s: Wall-clock cap of the tree search [s] (a safety cap; see determinism below).
        stall_iterations: Stop the anytime improvement once a solution exists and the best cost has not
            improved for this many iterations (None: run to ``max_iterations``).
        edge_resolution_rad: Largest motion of any joint between two validity checks of an edge [rad].
        shortcut_iterations: Shortcut attempts at most (Hauser & Ng-Thow-Hing 2010).
        shortcut_time_s: Wall-clock cap of shortcutting [s].
        shortcut_stall: Stop shortcutting after this many consecutive batches of 16 pairs without a kept
            shortcut (None: use the whole ``shortcut_iterations``). Default 10: on the benchmark scenes
            the same durations in (a)-(c) and the cell at ~2/3 of the time (docs/benchmarks.md).
        k_nearest_exact: Nodes (best cheap lower bounds) whose exact synchronised go-to time is computed;
            they are also the parents tried, nearest first, until one edge is valid.
        parent_attempts: Of those, how many are steered and checked at most per extension.
        sample_velocity_scale: Sampled velocities are uniform in this fraction of the stoppable range
            (|qd| <= min(vmax, sqrt(2 amax d)), d the distance to the limit ahead); 1 samples the whole
            range. Slower samples give straighter edges that pass narrow passages more often (the
            trajectory still reaches vmax between nodes).
        stall_fraction: Anytime budget of the tree search relative to the first solution: once the
            first solution came at iteration i1, the search stops after
            ``min(stall_iterations, max(1, ceil(stall_fraction * i1)))`` iterations without improvement
            -- little further growth where the first solution came at once, up to ``stall_iterations``
            where it was hard to find (narrow passages). None: ``stall_iterations`` alone.
        shortcut_effort: Anytime budget of shortcutting relative to the first solution: it stops once it
            has made ``shortcut_effort`` times the validity checks the first solution needed (checks are
            the planner's unit of effort; deterministic, unlike a wall-clock budget). None: no such cap.
        shortcut_tries: Shortcut pairs steered and checked at most per batch of 16 (largest saving
            first; a pair overlapping a stretch already replaced in the batch is skipped).
        seed: Recorded in the result (the randomness itself comes from the ``rng`` given to ``plan``).

    Determinism: the result is a function of the inputs, the options and the rng state whenever the
    search ends by an iteration criterion (``max_iterations``, ``stall_iterations``,
    ``shortcut_iterations``). The time budgets are safety caps; a run they cut short reports its
    ``iterations`` and ``shortcut_iterations``, and re-running with those as caps (and infinite time
    budgets) reproduces it bit for bit.
    """

    steering: Steering = "dimit"
    max_iterations: int = 5000
    time_budget_s: float = 2.0
    stall_iterations: int | None = 5
    edge_resolution_rad: float = 0.02
    shortcut_iterations: int = 200
    shortcut_time_s: float = 0.3
    shortcut_stall: int | None = 10
    k_nearest_exact: int = 8
    parent_attempts: int = 2
    sample_velocity_scale: float = 0.2
    seed: int | None = None
    stall_fraction: float | None = 0.1
    shortcut_effort: float | None = 2.0
    shortcut_tries: int = 4

    def __post_init__(self) -> None:
        if self.steering not in STEERINGS:
            raise PlanningError(f"steering = {self.steering!r} is unknown",
                                hint=f"choose one of {', '.join(STEERINGS)}")
        for name in ("max_iterations", "shortcut_iterations"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise PlanningError(f"{name} = {v!r} must be an integer >= 0")
        if self.stall_iterations is not None and (not isinstance(self.stall_iterations, int)
                                                  or self.stall_iterations < 1):
            raise PlanningError(f"stall_iterations = {self.stall_iterations!r} must be an integer >= 1 "
                                "or None")
        if self.shortcut_stall is not None and (not isinstance(self.shortcut_stall, int)
                                                or self.shortcut_stall < 1):
            raise PlanningError(f"shortcut_stall = {self.shortcut_stall!r} must be an integer >= 1 or None")
        if not isinstance(self.k_nearest_exact, int) or self.k_nearest_exact < 1:
            raise PlanningError(f"k_nearest_exact = {self.k_nearest_exact!r} must be an integer >= 1")
        if not isinstance(self.parent_attempts, int) or self.parent_attempts < 1:
            raise PlanningError(f"parent_attempts = {self.parent_attempts!r} must be an integer >= 1")
        for name in ("time_budget_s", "shortcut_time_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or math.isnan(v) or v < 0:
                raise PlanningError(f"{name} = {v!r} [s] must be >= 0 (inf allowed)")
        for name in ("stall_fraction", "shortcut_effort"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                                  or v < 0):
                raise PlanningError(f"{name} = {v!r} must be a finite number >= 0 or None")
        if not isinstance(self.shortcut_tries, int) or self.shortcut_tries < 1:
            raise PlanningError(f"shortcut_tries = {self.shortcut_tries!r} must be an integer >= 1")
        v = self.sample_velocity_scale
        if not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
            raise PlanningError(f"sample_velocity_scale = {v!r} must be in [0, 1]")
        r = self.edge_resolution_rad
        if not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
            raise PlanningError(f"edge_resolution_rad = {r!r} [rad] must be a finite number > 0")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
