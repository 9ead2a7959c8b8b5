"""The grab's lift, carried from a contact candidate only when someone asks whether it lifts (paper sec. V).

The leg to the grab's ``lift`` via-point is a carry of the parcel in its task space
(:func:`impactctl.planning.carry.carry`): a contact candidate whose arms cannot follow that carry (an IK branch
that folds a joint into its limit on the way up) cannot lift the parcel, and the planner must not end the
contact leg there. Carrying every candidate before the contact leg is planned costs one carry per candidate
(8 mirrored pairs on dual_panda) while the planner picks one. :class:`LiftChecks` carries a candidate the first
time it is asked about and keeps the answer:

* the skill asks in ranking order until a candidate lifts (the step is refused when none does; that first
  lifted state stands for the lift via-point and its grasp for the step's ``tool_T_object``);
* the planner asks about the candidate its contact leg reaches (``ViaPoint.goal_checks``) and, when that one
  cannot lift, plans the leg again to the others.

The candidates share one :class:`~impactctl.planning.carry.FollowMemo` (mirrored pairs share an arm's contact
state, hence its followed path), so a carry asked for later is the carry the skill would have planned first.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import PlanningError, UnreachableTarget
from impactctl.planning.carry import FollowMemo, carry
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot import Cell

__all__ = ["LiftChecks", "Lifted"]


@dataclass(frozen=True)
class Lifted:
    """One contact candidate's lift: the arms' state with the parcel lifted, or why they cannot lift it.

    Attributes:
        state: The stacked joint state at the end of the lift (at rest), None when the carry failed.
        failure: The carry's error message when it failed, else None.
    """

    state: JointState | None
    failure: str | None


class LiftChecks:
    """The lift from each of a grab's contact candidates, carried on demand and kept (module doc).

    Args:
        cell: The robot cell. arms: The two arms, in the candidates' stacking order.
        grasps: Per candidate, per arm, the parcel's pose in the tool frame (``tool_T_object``, 4x4).
        contact: The contact candidates (stacked joint states; the lift starts from them at rest).
        T_obj: The parcel's pose at the contact (4x4). T_lift: its lifted pose (4x4).
        rng: The plan's generator (the carry's global IK fallback draws from it).
    """

    def __init__(self, cell: Cell, arms: tuple[str, str], grasps: Sequence[dict[str, np.ndarray]],
                 contact: Sequence[JointState], T_obj: np.ndarray, T_lift: np.ndarray,
                 rng: np.random.Generator) -> None:
        if len(grasps) != len(contact):
            raise ValueError(f"LiftChecks: {len(grasps)} grasps for {len(contact)} contact candidates (one each)")
        self._cell, self._arms, self._rng = cell, arms, rng
        self._grasps, self._contact = tuple(grasps), tuple(contact)
        self._T_obj, self._T_lift = np.asarray(T_obj, float), np.asarray(T_lift, float)
        self._memo = FollowMemo()  # candidates sharing one arm's contact state share that arm's path
        self._lifted: dict[int, Lifted] = {}

    def __len__(self) -> int:
        return len(self._contact)

    def lift(self, j: int) -> Lifted:
        """Candidate ``j``'s lift: carried the first time it is asked for, then kept."""
        done = self._lifted.get(j)
        if done is None:
            try:
                res = carry(self._cell, self._arms, self._grasps[j], JointState(self._contact[j].q), self._T_obj,
                            self._T_lift, rng=self._rng, memo=self._memo)
                done = Lifted(JointState(res.trajectory.end_state.q), None)
            except (PlanningError, UnreachableTarget) as err:
                done = Lifted(None, str(err))
            self._lifted[j] = done
        return done

    def refusal(self, j: int) -> str | None:
        """Why the parcel cannot be lifted from candidate ``j`` (the carry's message), or None when it can."""
        failure = self.lift(j).failure
        return None if failure is None else f"the arms cannot lift the parcel from this contact state: {failure}"

    def checks(self) -> tuple[Callable[[], str | None], ...]:
        """Per candidate, its lift check for the contact via-point (``ViaPoint.goal_checks``)."""
        return tuple(functools.partial(self.refusal, j) for j in range(len(self._contact)))
