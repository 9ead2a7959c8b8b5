"""Small typed values shared by every layer: joint states and joint limits."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from impactctl.errors import SteeringError


def _vec(name: str, value: npt.ArrayLike, n: int | None = None) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True).reshape(-1)
    if n is not None and arr.shape != (n,):
        raise SteeringError(f"{name} has shape {arr.shape}, expected ({n},)")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise SteeringError(f"{name}[{i}] = {arr[i]} is not finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class JointState:
    """A joint-space state: position [rad], velocity [rad/s] and (optionally) acceleration [rad/s^2]."""

    q: np.ndarray
    qd: np.ndarray = None  # type: ignore[assignment]
    qdd: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = _vec("q", self.q)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "qd", np.zeros_like(q) if self.qd is None else _vec("qd", self.qd, q.size))
        if self.qdd is not None:
            object.__setattr__(self, "qdd", _vec("qdd", self.qdd, q.size))

    @property
    def dof(self) -> int:
        return int(self.q.size)

    @property
    def acceleration(self) -> np.ndarray:
        """qdd, or zeros when not given."""
        return np.zeros_like(self.q) if self.qdd is None else self.qdd

    def to_dict(self) -> dict:
        d = {"q": self.q.tolist(), "qd": self.qd.tolist()}
        if self.qdd is not None:
            d["qdd"] = self.qdd.tolist()
        return d

    @staticmethod
    def concat(*states: JointState) -> JointState:
        """Stack several robots' states into one (e.g. two 7-DoF arms into 14 DoF)."""
        qdd = None
        if any(s.qdd is not None for s in states):
            qdd = np.concatenate([s.acceleration for s in states])
        return JointState(np.concatenate([s.q for s in states]), np.concatenate([s.qd for s in states]), qdd)

    def split(self, sizes: list[int]) -> list[JointState]:
        """Inverse of :meth:`concat`."""
        out, i = [], 0
        for n in sizes:
            out.append(JointState(self.q[i:i + n], self.qd[i:i + n],
                                  None if self.qdd is None else self.qdd[i:i + n]))
            i += n
        return out


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits. Arrays of one length n; ``jerk``/``torque`` may be None (not limited).

    Attributes:
        q_min, q_max: Position limits [rad].
        v_max: Velocity limits [rad/s] (symmetric).
        a_max: Acceleration limits [rad/s^2] (symmetric).
        j_max: Jerk limits [rad/s^3] (symmetric) or None.
        tau_max: Torque limits [N m] (symmetric) or None.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray | None = None
    tau_max: np.ndarray | None = None
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        q_min = _vec("q_min", self.q_min)
        n = q_min.size
        object.__setattr__(self, "q_min", q_min)
        object.__setattr__(self, "q_max", _vec("q_max", self.q_max, n))
        for name in ("v_max", "a_max", "j_max", "tau_max"):
            val = getattr(self, name)
            if val is None:
                continue
            arr = _vec(name, val, n)
            bad = np.flatnonzero(arr <= 0)
            if bad.size:
                i = int(bad[0])
                raise SteeringError(f"{name}[{i}] = {arr[i]} must be > 0")
            object.__setattr__(self, name, arr)
        bad = np.flatnonzero(self.q_max <= q_min)
        if bad.size:
            i = int(bad[0])
            raise SteeringError(f"q_max[{i}] = {self.q_max[i]} must be > q_min[{i}] = {q_min[i]}")
        if self.names and len(self.names) != n:
            raise SteeringError(f"names has {len(self.names)} entries, expected {n}")

    @property
    def dof(self) -> int:
        return int(self.q_min.size)

    @staticmethod
    def stack(*limits: JointLimits) -> JointLimits:
        """Limits of the stacked joint space of several robots."""
        def cat(attr: str) -> np.ndarray:
            return np.concatenate([getattr(lim, attr) for lim in limits])

        def cat_optional(attr: str) -> np.ndarray | None:
            vals = [getattr(lim, attr) for lim in limits]
            return None if any(v is None for v in vals) else np.concatenate(vals)
        names: tuple[str, ...] = ()
        if all(lim.names for lim in limits):
            names = tuple(n for lim in limits for n in lim.names)
        return JointLimits(cat("q_min"), cat("q_max"), cat("v_max"), cat("a_max"), cat_optional("j_max"),
                           cat_optional("tau_max"), names)

    def subset(self, index: slice | Sequence[int] | np.ndarray) -> JointLimits:
        """Limits of the joints selected by ``index`` (slice or index array)."""
        def sel(v: np.ndarray | None) -> np.ndarray | None:
            return None if v is None else v[index]
        names = tuple(np.array(self.names, dtype=object)[index]) if self.names else ()
        return JointLimits(self.q_min[index], self.q_max[index], self.v_max[index], self.a_max[index],
                           sel(self.j_max), sel(self.tau_max), names)
