"""Two-arm release helpers of the toss skill: the mirror-symmetric case and carried initial guesses."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from impactctl.robot.model import Arm

__all__ = ["carried_seeds", "mirror_offset_of"]


def mirror_offset_of(arms: Sequence[Arm], current: Sequence[np.ndarray], target: npt.ArrayLike) -> np.ndarray | None:
    """The last-joint offset when the two arms hold the parcel as mirror images of each other about
    their symmetry plane and the target lies in that plane (then the release is searched among mirrored
    states, see toss_nlp); None otherwise."""
    from impactctl.skills.mirror import PANDA_MIRROR, mirror_plane_of

    if len(arms) != 2:
        return None
    plane = mirror_plane_of(arms[0], arms[1])
    if plane is None or abs(plane.distance(target)) > 1e-6:
        return None
    off = np.asarray(current[1]) - PANDA_MIRROR * np.asarray(current[0])
    if np.abs(off[:-1]).max() > 1e-6:
        return None
    return np.r_[np.zeros(off.size - 1), off[-1]]

def carried_seeds(arms: Sequence[Arm], current: Sequence[np.ndarray], rng: np.random.Generator,
              tool_T_object: np.ndarray, target: npt.ArrayLike, grasp2: np.ndarray) -> list[list[np.ndarray]]:
    """Initial guesses of a two-arm release: the parcel carried (same orientation) towards the target and up: both arms'
    grasp-consistent IK near their current configurations (a natural two-arm swing)."""
    from impactctl.spatial import matrix_to_se3

    T_now = np.asarray(arms[0].fk(current[0]).homogeneous) @ np.asarray(tool_T_object)
    d = np.asarray(target, dtype=float)[:2] - T_now[:2, 3]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    tool1 = np.linalg.inv(np.asarray(tool_T_object))
    seeds = []
    for ahead, up in ((0.10, 0.15), (0.15, 0.25), (0.05, 0.30), (0.20, 0.10)):
        T = T_now.copy()
        T[:2, 3] += ahead * d
        T[2, 3] += up
        qs = []
        for arm, q0, T_tool in ((arms[0], current[0], T @ tool1), (arms[1], current[1], T @ grasp2)):
            sol = arm.ik(matrix_to_se3(T_tool), rng, n_solutions=1, max_restarts=3, q_seed=q0)
            if not sol:
                break
            qs.append(sol[0])
        if len(qs) == 2:
            seeds.append(qs)
    return seeds
