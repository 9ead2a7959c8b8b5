"""Two-arm release candidates are pooled, ranked, then checked best first: the checks stop at the first one
accepted (toss_release, deferred acceptance)."""

from __future__ import annotations

import numpy as np
from twoarm import OFF_PLANE_TOSS

from impactctl.planning.run_up import RunUp
from impactctl.robot import load_robot
from impactctl.sequencer import plan_task
from impactctl.skills.ballistics import Landing
from impactctl.skills.toss_release import ReleaseCandidate, _first_accepted
from impactctl.skills.toss_two_arm import TwoArmClearance
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState


def _candidate(objective: float, k: int) -> ReleaseCandidate:
    landing = Landing(0.3, np.zeros(3), np.zeros(3))
    return ReleaseCandidate(JointState(np.full(14, 0.1 * k), np.zeros(14)), objective, np.eye(4), np.zeros(6),
                            (np.zeros(6), np.zeros(6)), (np.zeros(3), np.zeros(3)), landing, None, 0.0)


def test_the_pool_is_checked_best_first_and_the_checks_stop_at_the_first_accepted() -> None:
    pool = [_candidate(0.6, 0), _candidate(0.5, 1), _candidate(0.55, 2), _candidate(0.4, 3)]
    asked: list[float] = []

    def accept(c: ReleaseCandidate) -> str | None:
        asked.append(c.objective)
        return "refused" if c.objective < 0.45 else None

    refusals: list[str] = []
    refused: list[ReleaseCandidate] = []
    inertia = np.array([0.01, 0.02, 0.03])  # principal moments [kg m²]
    kept = _first_accepted(pool, accept, inertia, refusals, refused)
    assert [c.objective for c in kept] == [0.5]
    assert asked == [0.4, 0.5]  # 0.55 and 0.6 never checked
    assert refusals == ["refused"] and [c.objective for c in refused] == [0.4]
    # the checks saw, and the kept candidate keeps, the landing orientation (eq. 10: no spin, no turn)
    assert kept[0].landing_rotation is not None and refused[0].landing_rotation is not None
    np.testing.assert_allclose(kept[0].landing_rotation, np.eye(3), atol=1e-12)
    assert _first_accepted(pool, lambda c: "no", inertia, [], []) == []


def test_a_two_arm_toss_checks_one_candidate_per_refusal_plus_the_one_it_keeps(monkeypatch) -> None:
    answers: list[str | None] = []
    run_ups: list[RunUp] = []
    refusal, reached = TwoArmClearance.refusal, TwoArmClearance.run_up_into

    def counted(self: TwoArmClearance, *args: object) -> str | None:
        why = refusal(self, *args)  # type: ignore[arg-type]
        answers.append(why)
        return why

    def kept(self: TwoArmClearance, state: JointState) -> RunUp | None:
        run = reached(self, state)
        if run is not None:
            run_ups.append(run)
        return run

    monkeypatch.setattr(TwoArmClearance, "refusal", counted)
    monkeypatch.setattr(TwoArmClearance, "run_up_into", kept)
    plan = plan_task(parse_taskfile(OFF_PLANE_TOSS), load_robot("dual_panda"), seed=0)
    toss = plan.steps[1]
    assert toss.prediction["release_candidates"] == 1
    assert answers[-1] is None and all(a is not None for a in answers[:-1])
    assert len(run_ups) == 1  # the one the sequencer reuses
