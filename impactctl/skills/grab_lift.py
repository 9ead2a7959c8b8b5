"""Whether a grab can go on from a contact candidate: its lift, carried when someone asks (paper sec. V).

The leg to the grab's ``lift`` via-point is a carry of the parcel in its task space
(:func:`impactctl.planning.carry.carry`). The contact leg may end at a candidate only when the step can go on
from there, which asks three things of it (:meth:`LiftChecks.refusal`, the whole truth):

1. the arms can follow the lift: an IK branch that folds a joint into its limit on the way up cannot;
2. the squeeze fits the torque budget at the contact state: the static joint torques |Jᵀ F n| + |g(q)|, g with
   the arm's share of the parcel at its pad as the tracker carries it from the contact on
   (:func:`impactctl.planning.torque.held_loads`), within ``TORQUE_FRACTION`` of the limits (:func:`squeeze_over`);
3. the lift leg fits it: the carry's inverse-dynamics torques τ = M q̈ + h + J_tᵀ F n with those shares and the
   pads' squeeze (:func:`impactctl.planning.torque.torque_excess`) at every 1 ms sample, the carry planned
   slower while over the budget, as the sequencer plans that leg. A lift over the budget but within the limits
   passes only when no candidate lifts within the budget: the sequencer keeps such a leg then too, and refuses
   one over the limits.

Carrying every candidate before the contact leg is planned costs one carry per candidate (8 mirrored pairs on
dual_panda) while the planner picks one. :class:`LiftChecks` carries a candidate the first time it is asked
about and keeps the answer:

* the skill takes the best-ranked candidate that passes (:meth:`LiftChecks.choice`, the candidates judged in
  ranking order up to it — and every one, once a candidate's lift is over the budget, to learn whether another
  lifts within it; its lifted state stands for the lift via-point and its grasp for the step's
  ``tool_T_object``), and refuses the step when none does;
* the planner asks about the candidate its contact leg reaches (``ViaPoint.goal_checks``) and, when that one
  is refused, plans the leg again to the others; a lift only over the budget is refused as a
  :class:`~impactctl.skills.base.Preference`, kept when the leg reaches no other candidate.

The candidates share one :class:`~impactctl.planning.carry.FollowMemo` (mirrored pairs share an arm's contact
state, hence its followed path), so a carry asked for later is the carry the skill would have planned first.
Both checks of the torques judge the lift from the contact state at rest; the sequencer carries the parcel from
the state the squeeze ends in, a few mm deeper into the faces (docs/skills_contact.md, "Lift").
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import PlanningError, UnreachableTarget
from impactctl.planning.carry import FollowMemo, carry
from impactctl.planning.torque import (
    TORQUE_FRACTION,
    HeldLoad,
    TorqueExcess,
    held_loads,
    holding_torque,
    limit_excess,
    loaded_model,
)
from impactctl.skills.base import Preference
from impactctl.types import JointState

if TYPE_CHECKING:
    from impactctl.robot import Cell

__all__ = ["LiftChecks", "Lifted", "PadLoad", "TorqueOver", "squeeze_over"]


@dataclass(frozen=True)
class PadLoad:
    """What a grab's two pads hold and press: a parcel of ``mass`` [kg], principal ``inertia`` [kg m²] and edge
    lengths ``size`` [m], squeezed with ``force`` [N] per pad along each arm's inward face ``normals`` (world,
    in the arms' stacking order)."""

    mass: float
    inertia: np.ndarray
    size: np.ndarray
    force: float
    normals: tuple[np.ndarray, np.ndarray]

    def shares(self, grasps: dict[str, np.ndarray]) -> list[HeldLoad]:
        """Each arm's share at its pad and its pad's Jᵀ F n for the grasp ``grasps`` (per arm, ``tool_T_object``)."""
        return held_loads(grasps, self.mass, self.inertia, self.size, self.force)


@dataclass(frozen=True)
class TorqueOver:
    """A joint asked for more than it is allowed: by ``cause`` (``"squeeze"`` at the contact state, ``"lift"``
    along the lift leg), at ``joint`` of ``arm``, |τ| = ``torque_nm`` against ``allowed_nm`` [N m], the budget
    (``TORQUE_FRACTION`` of the limit) or, ``of_limit``, the limit itself."""

    cause: str
    arm: str
    joint: str
    torque_nm: float
    allowed_nm: float
    of_limit: bool = False

    @property
    def ratio(self) -> float:
        """|τ| over what the joint is allowed (> 1)."""
        return self.torque_nm / self.allowed_nm

    def __str__(self) -> str:
        allowed = "limit" if self.of_limit else f"budget ({TORQUE_FRACTION:.0%} of the limit)"
        where = "at the contact state" if self.cause == "squeeze" else "along the lift leg"
        return (f"the {self.cause} needs {self.torque_nm:.1f} N m at {self.joint} of {self.arm} {where}, over its "
                f"{allowed} of {self.allowed_nm:.1f} N m")

    @classmethod
    def of_lift(cls, excess: TorqueExcess, of_limit: bool) -> TorqueOver:
        """The lift leg's worst sample (:func:`~impactctl.planning.torque.torque_excess`, joint ``arm/joint``)."""
        arm, _, joint = excess.joint.partition("/")
        return cls("lift", arm, joint, excess.torque_nm, excess.limit_nm, of_limit)


def squeeze_over(cell: Cell, arms: tuple[str, str], q: np.ndarray, grasps: dict[str, np.ndarray],
                 load: PadLoad) -> TorqueOver | None:
    """At the contact state ``q`` (stacked), with the parcel in the tools' frames ``grasps``, the squeeze's
    largest static joint torque |Jᵀ F n| + |g(q)| relative to the budget (``TORQUE_FRACTION`` of the limit), g with
    the arm's share of the parcel at its pad (module doc, check 2); None when every joint is within it."""
    shares = {ld.arm: ld for ld in load.shares(grasps)}
    over = None
    for name, qa, n in zip(arms, np.split(np.asarray(q, float), 2), load.normals, strict=True):
        A = cell.arms[name]
        if A.limits.tau_max is None:
            continue
        gravity = holding_torque(loaded_model(A, [shares[name]]), JointState(qa))
        tau = np.abs(A.jacobian(qa)[:3].T @ (load.force * np.asarray(n, float))) + np.abs(gravity)
        budget = TORQUE_FRACTION * np.asarray(A.limits.tau_max, float)
        k = int(np.argmax(tau / budget))
        if not tau[k] <= budget[k] and (over is None or tau[k] / budget[k] > over.ratio):  # NaN: over
            joint = A.limits.names[k] if A.limits.names else str(k + 1)
            over = TorqueOver("squeeze", name, joint, float(tau[k]), float(budget[k]))
    return over


@dataclass(frozen=True)
class Lifted:
    """What one contact candidate allows: the arms' state with the parcel lifted, or why they cannot lift it, and
    the torques over what the joints are allowed there (module doc, checks 2 and 3).

    Attributes:
        state: The stacked joint state at the end of the lift (at rest), None when the carry failed.
        failure: The carry's error message when it failed, else None.
        squeeze: The squeeze over the budget at the contact state, else None.
        lift_limit: The lift leg over the torque limits, else None.
        lift_budget: The lift leg over the budget (within the limits or not), else None.
    """

    state: JointState | None
    failure: str | None
    squeeze: TorqueOver | None = None
    lift_limit: TorqueOver | None = None
    lift_budget: TorqueOver | None = None

    @property
    def passes(self) -> bool:
        """Lifts, and neither the squeeze is over the budget nor the lift over the limits."""
        return self.state is not None and self.squeeze is None and self.lift_limit is None

    @property
    def fits(self) -> bool:
        """Passes, and its lift is within the budget too."""
        return self.passes and self.lift_budget is None


class LiftChecks:
    """The lift from each of a grab's contact candidates, judged on demand and kept (module doc).

    Args:
        cell: The robot cell. arms: The two arms, in the candidates' stacking order.
        grasps: Per candidate, per arm, the parcel's pose in the tool frame (``tool_T_object``, 4x4).
        contact: The contact candidates (stacked joint states; the lift starts from them at rest).
        T_obj: The parcel's pose at the contact (4x4). T_lift: its lifted pose (4x4).
        rng: The plan's generator (the carry's global IK fallback draws from it).
        load: What the pads hold and press (the torque checks 2 and 3); None: only whether the arms can lift.
    """

    def __init__(self, cell: Cell, arms: tuple[str, str], grasps: Sequence[dict[str, np.ndarray]],
                 contact: Sequence[JointState], T_obj: np.ndarray, T_lift: np.ndarray,
                 rng: np.random.Generator, load: PadLoad | None = None) -> None:
        if len(grasps) != len(contact):
            raise ValueError(f"LiftChecks: {len(grasps)} grasps for {len(contact)} contact candidates (one each)")
        self._cell, self._arms, self._rng, self._load = cell, arms, rng, load
        self._grasps, self._contact = tuple(grasps), tuple(contact)
        self._T_obj, self._T_lift = np.asarray(T_obj, float), np.asarray(T_lift, float)
        self._memo = FollowMemo()  # candidates sharing one arm's contact state share that arm's path
        self._lifted: dict[int, Lifted] = {}

    def __len__(self) -> int:
        return len(self._contact)

    def lift(self, j: int) -> Lifted:
        """Candidate ``j``'s lift and torques: judged the first time it is asked for, then kept."""
        done = self._lifted.get(j)
        if done is None:
            done = self._judge(j)
            self._lifted[j] = done
        return done

    def _judge(self, j: int) -> Lifted:
        """Carry candidate ``j``'s lift (with the pads' loads: slower while over the budget) and check its torques."""
        grasps, load = self._grasps[j], self._load
        loads = None if load is None else load.shares(grasps)
        try:
            res = carry(self._cell, self._arms, grasps, JointState(self._contact[j].q), self._T_obj, self._T_lift,
                        rng=self._rng, memo=self._memo, loads=loads)
        except (PlanningError, UnreachableTarget) as err:
            return Lifted(None, str(err))
        lifted = JointState(res.trajectory.end_state.q)
        if load is None or loads is None:  # no load given: only whether the arms can lift
            return Lifted(lifted, None)
        limit = limit_excess([self._cell.arms[a] for a in self._arms], res.trajectory, loads, res.torque)
        return Lifted(lifted, None, squeeze_over(self._cell, self._arms, self._contact[j].q, grasps, load),
                      None if limit is None else TorqueOver.of_lift(limit, of_limit=True),
                      None if res.torque is None else TorqueOver.of_lift(res.torque, of_limit=False))

    def refusal(self, j: int) -> str | None:
        """Why the step cannot go on from candidate ``j`` (module doc: checks 1-3), or None when it can."""
        done = self.lift(j)
        if done.failure is not None:
            return f"the arms cannot lift the parcel from this contact state: {done.failure}"
        over = done.squeeze or done.lift_limit
        if over is not None:
            return f"the arms cannot hold the parcel from this contact state: {over}"
        if done.lift_budget is not None and self._some_fit():
            return Preference(f"another contact state lifts the parcel within the torque budget, this one not: "
                              f"{done.lift_budget}")
        return None

    def _some_fit(self) -> bool:
        """Whether any candidate lifts within the budget (judged in ranking order up to the first that does)."""
        return any(self.lift(k).fits for k in range(len(self._contact)))

    def choice(self) -> int | None:
        """The best-ranked candidate the step can go on from (:meth:`refusal` None), or None when there is none."""
        return next((j for j in range(len(self._contact)) if self.refusal(j) is None), None)

    def checks(self) -> tuple[Callable[[], str | None], ...]:
        """Per candidate, its check for the contact via-point (``ViaPoint.goal_checks``)."""
        return tuple(functools.partial(self.refusal, j) for j in range(len(self._contact)))
