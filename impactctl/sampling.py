"""Orders in which to sample a discretised edge (shared by the planner's and the collision checker's edge checks)."""

from __future__ import annotations

from functools import lru_cache

__all__ = ["bisection_order"]


@lru_cache(maxsize=256)
def bisection_order(n: int) -> tuple[int, ...]:
    """Interior indices 1..n-1 of an edge sampled at n+1 points, coarse to fine (midpoint first).

    Collisions are found after a few checks instead of a sweep from one end.
    """
    order: list[int] = []
    queue = [(0, n)]
    head = 0
    while head < len(queue):
        a, b = queue[head]
        head += 1
        if b - a < 2:
            continue
        m = (a + b) // 2
        order.append(m)
        queue.append((a, m))
        queue.append((m, b))
    return tuple(order)
