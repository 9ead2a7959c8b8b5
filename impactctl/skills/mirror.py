"""Mirror symmetry of two arms: when one arm is the other's mirror image about a plane, mirrored joint
motions keep a parcel held between them rigidly, as long as it moves in that plane.

For the Franka Panda, reflecting a configuration through the plane that contains both base x and z axes
is ``q' = [-q1, q2, -q3, q4, -q5, q6, -q7]`` (joints 1, 3, 5, 7 turn about axes normal to the plane's
direction of reflection, 2, 4, 6 about axes in it): the tool point and tool z-axis reflect exactly, the
tool frame up to a constant turn about its z-axis, and the tool twist reflects (v' = S v, w' = -S w).
:func:`mirror_plane` checks this numerically for a given pair of arms instead of assuming it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from impactctl.robot import Cell
    from impactctl.robot.model import Arm

#: Sign pattern of the joint-space reflection of a Panda arm.
PANDA_MIRROR = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class MirrorPlane:
    """The symmetry plane of two arms: a point on it and its unit normal (world frame)."""

    point: np.ndarray
    normal: np.ndarray
    signs: np.ndarray  # joint-space reflection: q_second = signs * q_first

    def reflect_point(self, p: npt.ArrayLike) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        return p - 2.0 * float(np.dot(p - self.point, self.normal)) * self.normal

    def reflect_vector(self, v: npt.ArrayLike) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        return v - 2.0 * float(np.dot(v, self.normal)) * self.normal

    def distance(self, p: npt.ArrayLike) -> float:
        return float(np.dot(np.asarray(p, dtype=float) - self.point, self.normal))


_CACHE: dict[tuple, MirrorPlane | None] = {}


def mirror_plane(cell: Cell, first: str, second: str, tol: float = 1e-9) -> MirrorPlane | None:
    """The plane about which arm ``second`` of ``cell`` is the mirror image of arm ``first``, or None."""
    return mirror_plane_of(cell.arms[first], cell.arms[second], tol)


def mirror_plane_of(A: Arm, B: Arm, tol: float = 1e-9) -> MirrorPlane | None:
    """The plane about which arm ``B`` is the mirror image of arm ``A``, or None.

    Checked at a few fixed configurations: tool point, tool z-axis and tool twist of ``B`` at the
    reflected configuration equal the reflections of ``A``'s (to ``tol``).
    """
    key = (id(A.model), id(B.model), A.name, B.name, tuple(A.base.translation), tuple(B.base.translation))
    if key in _CACHE:
        return _CACHE[key]
    result = None
    if A.nq == B.nq == PANDA_MIRROR.size:
        d = B.base.translation - A.base.translation
        if np.linalg.norm(d) > 1e-9:
            plane = MirrorPlane(0.5 * (A.base.translation + B.base.translation), d / np.linalg.norm(d),
                                PANDA_MIRROR)
            rng = np.random.default_rng(1234)  # fixed probe configurations (not a planning random draw)
            ok = True
            for _ in range(4):
                q = rng.uniform(A.limits.q_min, A.limits.q_max)
                qd = rng.uniform(-1.0, 1.0, A.nq)
                if not B.within_limits(PANDA_MIRROR * q):
                    continue
                MA, MB = A.fk(q), B.fk(PANDA_MIRROR * q)
                tA, tB = A.twist(q, qd), B.twist(PANDA_MIRROR * q, PANDA_MIRROR * qd)
                errs = [plane.reflect_point(MA.translation) - MB.translation,
                        plane.reflect_vector(MA.rotation[:, 2]) - MB.rotation[:, 2],
                        plane.reflect_vector(tA[:3]) - tB[:3], -plane.reflect_vector(tA[3:]) - tB[3:]]
                if max(float(np.abs(e).max()) for e in errs) > tol:
                    ok = False
                    break
            result = plane if ok else None
    _CACHE[key] = result
    return result
