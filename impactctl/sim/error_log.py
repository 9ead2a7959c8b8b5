"""The tracking errors of a run, kept per tick and arm: the largest |e_q| and |e_q̇| over the arm's joints.

Each tick's errors are written into a block of ``ERROR_BLOCK`` rows and reduced per arm when the block is
full: a long run keeps one number per arm and tick instead of one per joint (a 40-pair task file simulates
~105 s: 1.7 MB instead of 12 MB), and a step's maximum is exactly the per-joint one.
"""

from __future__ import annotations

import numpy as np

#: Ticks buffered before the per-arm reduction: 2 x 256 x n floats.
ERROR_BLOCK = 256

__all__ = ["ERROR_BLOCK", "ErrorLog"]


class ErrorLog:
    """Per tick and arm, the largest |e_q| [rad] and |e_q̇| [rad/s] over the arm's joints.

    (module doc).
    """

    def __init__(self, cap: int, n: int, slices: list[slice]) -> None:
        self.slices = slices
        self.n = n
        self.q = np.zeros((cap, len(slices)))
        self.qd = np.zeros((cap, len(slices)))
        self._b = np.zeros((ERROR_BLOCK, 2 * n))  # rows [q − q_ref; q̇ − q̇_ref]
        self._rows = list(self._b)  # (its rows as views, made once: indexing the block each tick makes one)
        self._k0 = 0  # first tick of the current block
        self.ticks = 0
        self._views: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (buffer, [q; q̇], [q_ref; q̇_ref])

    def _row(self, k: int) -> np.ndarray:
        """The block row of tick ``k`` (ticks in order from 0; a full block is reduced first)."""
        j = k - self._k0
        if j == ERROR_BLOCK:
            self._reduce()
            j = 0
        self.ticks = k + 1
        return self._rows[j]

    def record(self, k: int, q: np.ndarray, q_ref: np.ndarray, qd: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
        """Store tick ``k``'s errors (ticks in order from 0); returns e_q [rad] of this tick (a view)."""
        row = self._row(k)
        n = self.n
        np.subtract(qd, qd_ref, out=row[n:])
        return np.subtract(q, q_ref, out=row[:n])

    def record_stacked(self, k: int, stacked: np.ndarray) -> np.ndarray:
        """:meth:`record` from the runner's stacked tick buffer [q; q̇; q_ref; q̇_ref; ...] (one subtraction);
        returns this tick's [e_q; e_q̇] (a view, valid until the next tick). The buffer's two halves are
        viewed once per buffer (the runner hands the same one every tick)."""
        views = self._views
        if views is None or views[0] is not stacked:
            n2 = 2 * self.n
            views = self._views = (stacked, stacked[:n2], stacked[n2:2 * n2])
        return np.subtract(views[1], views[2], out=self._row(k))

    def _reduce(self) -> None:
        """The block's rows into the per-arm maxima: each arm's largest |e_q| and |e_q̇| over its joints, as
        running maxima over its columns (a maximum is exact, so it is ``np.abs(...).max(axis=1)``'s value at a
        tenth of its cost: a reduction along rows of 7 is slow in NumPy)."""
        m = self.ticks - self._k0
        n = self.n
        size = np.abs(self._b[:m])
        for col, s in enumerate(self.slices):
            for out, first in ((self.q, s.start), (self.qd, n + s.start)):
                top = out[self._k0:self.ticks, col]
                np.copyto(top, size[:, first])
                for j in range(first + 1, first + s.stop - s.start):
                    np.maximum(top, size[:, j], out=top)
        self._k0 = self.ticks

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """(|e_q|, |e_q̇|) per tick (rows) and arm (columns), for the ticks recorded."""
        self._reduce()
        return self.q[:self.ticks], self.qd[:self.ticks]
