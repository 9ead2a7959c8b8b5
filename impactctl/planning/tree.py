"""The search trees of the BiRRT (:mod:`impactctl.planning.birrt`): append-only node arrays."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.planning.lazy import DeferredChecks
    from impactctl.steering.trajectory import Segment

__all__ = ["Tree"]


class Tree:
    """Append-only tree in preallocated arrays (grown by doubling).

    ``edges[i]`` is the segment between node i and its parent, always in forward time: parent -> i in
    the forward tree, i -> parent in the backward tree. ``cost[i]`` is the time to the root [s].
    ``pending[i]``: the check points of edge i not checked yet (:mod:`impactctl.planning.lazy`);
    ``born[i]``: the search iteration that added node i (0 for the roots).
    """

    def __init__(self, n: int, capacity: int) -> None:
        capacity = max(int(capacity), 4)
        self.Q = np.empty((capacity, n))
        self.QD = np.empty((capacity, n))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.cost = np.empty(capacity)
        self.root = np.empty(capacity, dtype=np.int64)
        self.born = np.empty(capacity, dtype=np.int64)
        self.edges: list[Segment | None] = []
        self.pending: list[DeferredChecks | None] = []
        self.size = 0

    def _grow(self) -> None:
        cap = 2 * self.cost.size
        for name in ("Q", "QD"):
            old = getattr(self, name)
            new = np.empty((cap, old.shape[1]))
            new[: self.size] = old[: self.size]
            setattr(self, name, new)
        for name in ("parent", "cost", "root", "born"):
            old = getattr(self, name)
            new = np.empty(cap, dtype=old.dtype)
            new[: self.size] = old[: self.size]
            setattr(self, name, new)

    def add(self, q: np.ndarray, qd: np.ndarray, parent: int, cost: float, root: int,
            edge: Segment | None, pending: DeferredChecks | None = None, born: int = 0) -> int:
        """Append a node (its edge from/to ``parent``); returns its index."""
        if self.size == self.cost.size:
            self._grow()
        i = self.size
        self.Q[i] = q
        self.QD[i] = qd
        self.parent[i] = parent
        self.cost[i] = cost
        self.root[i] = root
        self.born[i] = born
        self.edges.append(edge)
        self.pending.append(pending)
        self.size += 1
        return i

    def truncate(self, size: int) -> None:
        """Forget the nodes from index ``size`` on (those added after the tree had ``size`` nodes)."""
        self.size = size
        del self.edges[size:]
        del self.pending[size:]

    def deferred(self) -> int:
        """Number of deferred check points of the tree's edges."""
        return sum(p.count for p in self.pending if p is not None)

    def state(self, i: int) -> JointState:
        return JointState(self.Q[i], self.QD[i])

    def branch(self, i: int) -> list:
        """Edges from node i up to its root (node i's edge first)."""
        out = []
        while self.parent[i] >= 0:
            out.append(self.edges[i])
            i = int(self.parent[i])
        return out
