"""Mirrored contact states of a two-arm grab: when the two arms are mirror images of each other (dual_panda,
:func:`impactctl.skills.mirror.mirror_plane`) and so are the grab's contacts (the parcel on their symmetry
plane), the second arm's joint states are the reflections q₁ = S q₀ of the first arm's (S flips the joints
that turn about axes normal to the plane), which put its pad at its contact exactly.

* :func:`mirror_images`: the second arm's contact states from the first arm's IK solutions, instead of IK
  restarts of its own.
* :func:`mirrored_pairs`: the contact pairs (first arm's state, its image with the last joint offset by a
  constant) handed to the planner: a parcel held that way can be carried and tossed in the symmetry plane by
  mirrored joint motions (:mod:`impactctl.skills.mirror`).
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from impactctl.robot import Cell

__all__ = ["MAX_MIRRORED", "MIRROR_WRIST_OFFSETS", "mirror_images", "mirrored_pairs"]

#: Constant offsets [rad] of the mirrored arm's last joint that are tried (its flange is not symmetric,
#: so some offsets collide where others do not).
MIRROR_WRIST_OFFSETS = (0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi)
#: At most this many mirrored contact pairs are handed to the planner (it drops the colliding ones).
MAX_MIRRORED = 8


def mirrored_pairs(cell: Cell, a0: str, a1: str, first: list[Any], p1: np.ndarray, n1: np.ndarray,
                   tw1: np.ndarray) -> list[Any]:
    """Contact pairs whose second arm is the mirror image of the first (when the arms and the contacts are
    mirror-symmetric): a parcel held that way can be carried and tossed in the symmetry plane by mirrored
    joint motions (see :mod:`impactctl.skills.mirror`). When there are any, they are the candidates."""
    from impactctl.skills.mirror import mirror_plane

    plane = mirror_plane(cell, a0, a1)
    if plane is None:
        return []
    A1 = cell.arms[a1]
    out = []
    for (q0, qd0, R0), c in itertools.product(first, MIRROR_WRIST_OFFSETS):
        # the last joint turns the tool about its own axis: any constant offset keeps the mirror property
        q1, qd1 = plane.signs * q0, plane.signs * qd0
        q1 = q1 + np.r_[np.zeros(q1.size - 1), c]
        M = A1.fk(q1)
        if not (A1.within_limits(q1) and np.all(np.abs(qd1) <= A1.limits.v_max)):
            continue
        if np.abs(M.translation - p1).max() > 1e-7 or np.abs(M.rotation[:, 2] - n1).max() > 1e-7:
            continue  # the contacts are not mirror images of each other
        if np.abs(A1.twist(q1, qd1) - tw1).max() > 1e-7:
            continue
        out.append(((q0, qd0, R0), (q1, qd1, np.asarray(M.rotation))))
    return out


def mirror_images(cell: Cell, a0: str, a1: str, first: list[tuple[np.ndarray, np.ndarray]], p1: np.ndarray,
                  n1: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The second arm's contact states as the mirror images q₁ = S q₀ of the first arm's (with their tool
    rotations), when the arms are mirror images of each other and every image puts the pad at the second
    contact with the tool along its normal (the contacts are mirror images); else [] (the second arm's own IK).
    Mirrored joint states solve the mirrored pose exactly, without the IK's restarts."""
    from impactctl.skills.mirror import mirror_plane

    plane = mirror_plane(cell, a0, a1)
    if plane is None or not first:
        return []
    A1 = cell.arms[a1]
    out = []
    for q0, _ in first:
        q1 = plane.signs * q0
        M = A1.fk(q1)
        if not A1.within_limits(q1) or np.abs(M.translation - p1).max() > 1e-7 \
                or np.abs(M.rotation[:, 2] - n1).max() > 1e-7:
            return []
        out.append((q1, np.asarray(M.rotation)))
    return out
