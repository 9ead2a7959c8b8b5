"""Deferred edge checks of the tree search: a new tree edge is checked at its coarsest check points only,
the rest when the edge is on a path that would become the solution.

An edge's check points (:func:`impactctl.planning.validity.edge_is_valid`: spaced so that no joint moves more
than the edge resolution between two of them, visited coarse to fine) are split into a prefix of the
coarse-to-fine order -- one point in :data:`PREFIX_SHARE`, at least one -- checked when the edge is made,
and the rest, kept with the new node (:class:`DeferredChecks`). A connection of the two trees that would
improve the solution has the deferred points of both its branches checked first (root side first).

An edge that fails them would have been refused when it was made, had it been checked at once. The search
then goes back to the start of the iteration that made it (:class:`Rollback`: the trees cut back to their
sizes then, the generator's state, the incumbent), with that edge known invalid, and goes on from there: the
search is exactly the one with every edge checked at once -- the same nodes, parents and paths, the same
plan for a seed -- at the cost of the iterations done again (rare: the collision must be narrower than the
prefix's spacing).

What it saves: most tree edges never end up on the solution (measured in the benchmark's ``cell`` scene:
about 40 % of the validity checks up to the first solution were the interior of valid edges that stayed off
its path). What it keeps: an edge is only used on a returned path once every one of its check points passed
-- the same guarantee as checking it at once. The planner's effort unit counts what checking every edge at
once would have made (a deferred point counts as made, an edge refused by a deferred point as far as the
coarse-to-fine order got), so the anytime budgets relative to the first solution's effort are the same too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl.planning.validity import RowScan, check_count, check_order, speed_bound

if TYPE_CHECKING:
    from impactctl.steering.trajectory import Segment

__all__ = ["PREFIX_SHARE", "DeferredChecks", "Rollback", "check_edge_prefix"]

#: One check point in this many (the first of the coarse-to-fine order) is checked when an edge is made.
PREFIX_SHARE = 8


@dataclass(frozen=True)
class DeferredChecks:
    """The check points of a tree edge not checked yet: the edge ``segment`` at the times ``t`` [s] (in
    coarse-to-fine order, after the ``made`` points of the prefix). The configurations are evaluated only
    when the points are checked: most deferred points never are (their edge stays off every solution)."""

    segment: Segment
    t: np.ndarray
    made: int

    @property
    def count(self) -> int:
        """Number of deferred check points."""
        return int(self.t.shape[0])

    def first_invalid(self, scan: RowScan) -> int | None:
        """The checks an edge check made at once would have made up to the first invalid point (prefix
        included), or None when every deferred point is valid. ``scan``: :func:`~impactctl.planning.validity.row_scan`
        of the validity check."""
        k = scan(self.segment.positions(self.t))
        return None if k is None else self.made + k + 1


@dataclass(frozen=True)
class Rollback:
    """The search state at the start of an iteration that made an edge with deferred checks: where the
    search goes back to when they fail (module doc). ``rng_state``: the generator's bit-generator state;
    ``sizes``: (forward, backward) tree sizes; ``incumbent``: the loop's own variables (best path, stall
    counters, first solution), restored as they were; ``effort``: the planner's effort count then."""

    iteration: int
    rng_state: Mapping[str, Any]
    sizes: tuple[int, int]
    incumbent: tuple
    effort: int


def check_edge_prefix(segment: Segment, scan: RowScan, resolution: float,
                      v_bound: float) -> tuple[bool, DeferredChecks | None]:
    """Check the coarse prefix of ``segment``'s interior check points (module doc).

    Args:
        segment: A tree edge whose end points are known valid (a tree node and a checked sample).
        scan: The validity check over rows (:func:`~impactctl.planning.validity.row_scan`).
        resolution: Largest motion of any joint between two check points [rad].
        v_bound: Upper bound of every joint's speed [rad/s].

    Returns:
        (False, None) when a prefix point is invalid; (True, the deferred rest or None when nothing is left).
    """
    T = float(segment.duration)
    n = check_count(T, speed_bound(segment, v_bound), resolution)
    order = check_order(n)
    if not order.size:
        return True, None
    t = np.linspace(0.0, T, n + 1)[order]  # the check times in checking order
    k = max(1, -(-order.size // PREFIX_SHARE))
    if scan(segment.positions(t[:k])) is not None:
        return False, None
    return True, (DeferredChecks(segment, t[k:], k) if k < order.size else None)
