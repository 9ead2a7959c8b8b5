"""The resting-contacts probe (impactctl.robot.collision.resting_contacts_at): the supports a held object rests on,
found without building the full checker, are those the full checker's resting_contacts finds."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.robot import load_robot
from impactctl.robot.collision import (
    AttachedObject,
    BoxGeometry,
    CollisionChecker,
    ContainerGeometry,
    resting_contacts_at,
)

TABLE_TOP = 0.0


@pytest.fixture(scope="module")
def dual():
    return load_robot("dual_panda")


def _scene(dual, q_left: np.ndarray, exempt: tuple[str, ...] = ()) -> tuple[list, list]:
    """A table, a bin and a free box; a parcel held by the left arm's tool standing on the table at ``q_left``, a
    second one held by the right arm."""
    table = BoxGeometry("table", np.array([0.6, 1.4, 0.04]), pin.SE3(np.eye(3), np.array([0.5, 0.0, TABLE_TOP - 0.02])))
    bin_ = ContainerGeometry("bin", np.array([0.3, 0.3, 0.2]), 0.01, pin.SE3(np.eye(3), np.array([0.5, -0.6, 0.1])))
    box = BoxGeometry("box", np.array([0.1, 0.1, 0.2]), pin.SE3(np.eye(3), np.array([0.7, 0.3, 0.1])))
    size = np.array([0.12, 0.1, 0.08])
    tool = dual.arms["left"].fk(q_left).homogeneous
    on_table = np.eye(4)
    on_table[:3, 3] = [tool[0, 3], tool[1, 3], TABLE_TOP + size[2] / 2]
    grasp = np.linalg.inv(tool) @ on_table
    left = AttachedObject("parcel", size, "left", pin.SE3(grasp[:3, :3], grasp[:3, 3]), exempt=exempt)
    right = AttachedObject("other", np.array([0.08] * 3), "right", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.06])))
    return [table, bin_], [box, left, right]


@pytest.mark.parametrize("arms", [("left", "right"), ("right", "left"), ("left",), ("right",)])
def test_the_probe_finds_the_full_checkers_supports(dual, arms):
    rng = np.random.default_rng(4)
    lim = dual.arms["left"].limits
    q_rest = np.array(dual.arms["left"].home)
    found = {"resting": 0, "free": 0}
    on_table, parcel_seen = [], []  # the parcel's supports where it stands on the table; anywhere
    for k in range(25):
        q_left = q_rest if k % 3 == 0 else rng.uniform(lim.q_min, lim.q_max)
        q_right = rng.uniform(lim.q_min, lim.q_max)
        for exempt in ((), ("table",)):
            fixtures, objects = _scene(dual, q_rest, exempt)
            qs = {"left": q_left, "right": q_right}
            fixed = {a: qs[a] for a in dual.arm_names if a not in arms}
            q = np.concatenate([qs[a] for a in arms])
            full = CollisionChecker(dual, arm_names=list(arms), fixtures=fixtures, objects=objects, fixed_arms=fixed,
                                    margin=0.005, ground_z=-0.5)
            want = full.resting_contacts(q)
            assert resting_contacts_at(dual, arms, q, fixtures, objects, fixed, 0.005, -0.5) == want
            found["resting" if want else "free"] += 1
            on_table += [want.get("parcel")] * (k % 3 == 0 and not exempt)
            parcel_seen += ["parcel" in want]
    moving_parcel = "left" in arms  # held by an arm held still, it does not move against the table: no pair
    assert on_table == [("table",) if moving_parcel else None] * 9
    assert any(parcel_seen) == moving_parcel
    assert found["resting"] >= (9 if moving_parcel else 0) and found["free"] >= 20
