"""The planner's row scans of edge check points (impactctl.planning.validity.row_scan,
CollisionChecker.first_invalid_row) answer as the configuration check row by row, and the checker's naive
broad phase as checking every collision pair."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.errors import RobotModelError
from impactctl.planning.validity import row_scan
from impactctl.robot import load_robot
from impactctl.robot.collision import AttachedObject, BoxGeometry, CollisionChecker


@pytest.fixture(scope="module")
def checker() -> CollisionChecker:
    """The left arm of the dual cell planned (the right one held still), a table, a box and a held parcel."""
    dual = load_robot("dual_panda")
    table = BoxGeometry("table", np.array([0.43, 0.80, 0.02]), pin.SE3(np.eye(3), np.array([0.44, 0.0, -0.01])))
    box = BoxGeometry("box", np.array([0.12, 0.12, 0.3]), pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.15])))
    held = AttachedObject("parcel", np.array([0.1, 0.2, 0.16]), "left", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])))
    return CollisionChecker(dual, arm_names=["left"], fixtures=[table], objects=[box, held], margin=0.01,
                            ground_z=-0.02)


def _rows(checker: CollisionChecker, n: int, seed: int) -> np.ndarray:
    """Random rows, a few slightly outside the joint limits."""
    lim = checker.limits
    rng = np.random.default_rng(seed)
    span = lim.q_max - lim.q_min
    return rng.uniform(lim.q_min - 0.01 * span, lim.q_max + 0.01 * span, (n, lim.dof))


def test_the_broad_phase_answers_as_every_pair(checker: CollisionChecker) -> None:
    Q = _rows(checker, 400, 0)
    inside = checker.rows_in_limits(Q)
    full = [checker._full(q).copy() for q in Q]
    every_pair = [pin.computeCollisions(checker.model, checker.data, checker.geometry, checker.geom_data, q, True)
                  for q in full]
    valid = [checker.is_valid(q) for q in Q]
    assert valid == [bool(i) and not c for i, c in zip(inside, every_pair, strict=True)]
    assert 0 < sum(valid) < len(valid)  # both answers occur


def test_the_checker_scan_is_the_first_row_is_valid_refuses(checker: CollisionChecker) -> None:
    scan = row_scan(checker.is_valid)
    assert scan == checker.first_invalid_row
    Q = _rows(checker, 600, 1)
    valid = np.array([checker.is_valid(q) for q in Q])
    starts = later = 0
    for a in range(0, 600, 3):
        block = Q[a:a + 4]
        expected = next((k for k, v in enumerate(valid[a:a + 4]) if not v), None)
        assert scan(block) == expected
        starts += expected is None
        later += expected is not None and expected > 0
    assert starts > 0 and later > 0  # some blocks are valid throughout, some refused after their first row
    good = Q[valid][:20]
    assert scan(good) is None


def test_a_nan_row_raises_when_it_is_reached(checker: CollisionChecker) -> None:
    Q = _rows(checker, 50, 2)
    valid = [checker.is_valid(q) for q in Q]
    bad = valid.index(False)
    Q[bad + 1] = np.nan
    assert checker.first_invalid_row(Q) == bad  # stops before the NaN row, as is_valid row by row would
    Q[0] = np.nan
    with pytest.raises(RobotModelError, match="not finite"):
        checker.first_invalid_row(Q)


def test_a_plain_callable_is_scanned_row_by_row() -> None:
    seen: list[float] = []

    def first_coordinate_negative(q: np.ndarray) -> bool:
        seen.append(float(q[0]))
        return bool(q[0] < 0.0)

    Q = np.array([[-1.0, 0.0], [-2.0, 1.0], [3.0, 0.0], [-4.0, 0.0]])
    assert row_scan(first_coordinate_negative)(Q) == 2
    assert seen == [-1.0, -2.0, 3.0]  # none after the first refused row
