"""A robot cell: the arms of a description, loaded as Pinocchio models, and their stacked joint space."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from impactctl.errors import RobotModelError
from impactctl.robot.description import CellDescription, load_description
from impactctl.robot.model import Arm
from impactctl.types import JointLimits


class Cell:
    """The arms of a cell, ordered as in the description file.

    Attributes:
        name: Cell name.
        arms: ``{arm name: Arm}`` in file order.
        description: The validated :class:`CellDescription`.
    """

    def __init__(self, description: CellDescription) -> None:
        self.description = description
        self.name = description.name
        self.arms: dict[str, Arm] = {name: Arm(name, arm) for name, arm in description.arms.items()}
        self._limits: dict[tuple[str, ...], JointLimits] = {}

    def __repr__(self) -> str:
        return f"Cell({self.name!r}, arms={self.arm_names})"

    @property
    def arm_names(self) -> list[str]:
        return list(self.arms)

    def _select(self, arm_names: Sequence[str] | str | None) -> list[str]:
        if arm_names is None:
            return self.arm_names
        if isinstance(arm_names, str):
            arm_names = [arm_names]
        for name in arm_names:
            if name not in self.arms:
                raise RobotModelError(f"cell {self.name} has no arm {name!r}", hint=f"arms: {self.arm_names}")
        if len(set(arm_names)) != len(arm_names):
            raise RobotModelError(f"arm names repeat: {list(arm_names)}")
        return list(arm_names)

    def limits(self, arm_names: Sequence[str] | str | None = None) -> JointLimits:
        """Joint limits of the stacked joint space of ``arm_names`` (default: all arms); names ``arm/joint``.

        Stacked once per arm list (~0.1 ms, some 25 times per plan): a :class:`JointLimits` is immutable (frozen,
        read-only arrays), so every caller can share it."""
        names = tuple(self._select(arm_names))
        stacked = self._limits.get(names)
        if stacked is None:
            out = []
            for name in names:
                lim = self.arms[name].limits
                out.append(JointLimits(lim.q_min, lim.q_max, lim.v_max, lim.a_max, lim.j_max, lim.tau_max,
                                       tuple(f"{name}/{j}" for j in lim.names)))
            stacked = self._limits[names] = JointLimits.stack(*out)
        return stacked

    def home(self, arm_names: Sequence[str] | str | None = None) -> np.ndarray:
        """Stacked home configuration [rad]."""
        return np.concatenate([self.arms[n].home for n in self._select(arm_names)])

    def dof(self, arm_names: Sequence[str] | str | None = None) -> int:
        return sum(self.arms[n].nq for n in self._select(arm_names))

    def split(self, q_stacked: npt.ArrayLike, arm_names: Sequence[str] | str | None = None) -> list[np.ndarray]:
        """Split a stacked vector (q, qd, ...) into one array per arm of ``arm_names``."""
        names = self._select(arm_names)
        q = np.asarray(q_stacked, dtype=float).reshape(-1)
        sizes = [self.arms[n].nq for n in names]
        if q.size != sum(sizes):
            raise RobotModelError(f"stacked vector has {q.size} entries, arms {names} have {sum(sizes)} joints")
        return np.split(q, np.cumsum(sizes)[:-1])


def load_robot(name_or_path: str | Path, base_dir: str | Path | None = None) -> Cell:
    """Load a cell: a built-in name (``panda``, ``dual_panda``) or a description path (relative to ``base_dir``).

    The URDF is parsed once per process (models and collision meshes are cached per URDF path); each call
    returns a fresh Cell with its own Pinocchio data, so callers never share mutable state.
    """
    return Cell(load_description(name_or_path, base_dir))
