"""A two-arm release candidate refused once is refused again without planning its run-up a second time."""

from __future__ import annotations

import numpy as np

from impactctl.errors import PlanningError
from impactctl.robot import load_robot
from impactctl.skills.toss_two_arm import SAME_CANDIDATE_TOL, TwoArmClearance
from impactctl.types import JointState


def test_the_same_optimum_reached_from_another_start_gets_the_same_answer() -> None:
    cell = load_robot("dual_panda")
    arms = [cell.arms["left"], cell.arms["right"]]
    planned: list[JointState] = []

    def reached(release: JointState) -> None:  # the run-up planner: none reaches this release
        planned.append(release)
        raise PlanningError(f"no run-up into candidate {len(planned)}")

    clearance = TwoArmClearance(arms, ("left", "right"), None, None, [], -10.0, np.array([0.1, 0.2, 0.1]),
                                np.array([1e-3, 1e-3, 1e-3]), [np.eye(4), np.eye(4)], np.full(14, 5.0),
                                reached)  # type: ignore[arg-type]
    q = np.concatenate([a.home for a in arms])
    candidate = JointState(q, np.full(14, 0.2))
    T_release = np.eye(4)
    T_release[2, 3] = 0.5
    twist = np.array([0.5, 0.0, 0.5, 0.0, 0.0, 0.0])
    first = clearance.refusal(candidate, T_release, twist, 0.3)
    assert first == "no run-up into candidate 1"
    again = JointState(q + 0.5 * SAME_CANDIDATE_TOL, candidate.qd)
    assert clearance.refusal(again, T_release, twist, 0.3) == first
    assert len(planned) == 1
    other = JointState(q + 1e-3, candidate.qd)  # another optimum: planned and answered on its own
    assert clearance.refusal(other, T_release, twist, 0.3) == "no run-up into candidate 2"
    assert len(planned) == 2
