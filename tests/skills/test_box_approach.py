"""The least joint-speed sticking approach into a box impact (box_approach): the impulse is the plastic,
sticking impact's for the chosen pre-impact pad velocity, within the cone, the pivot's and the arm's limits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.robot import load_robot
from impactctl.skills.box import predict
from impactctl.skills.box_approach import (
    FRICTION_USE,
    MAX_PAD_YAW_RAD_S,
    TOP_TURN_FRACTION,
    YAW_SPREAD,
    sticking_approach,
)
from impactctl.skills.box_candidates import pad_friction, pivot_slides, sticking_problem
from impactctl.skills.box_impact import contact_inertia, contact_jacobian, pad_face, solve_impact
from impactctl.skills.geometry import matrix_to_se3, tool_orientations, transform
from impactctl.taskfile import parse_taskfile

# 0.5 m in front of the Panda, pushed away from it: no joint velocity moves the pad along v_M+ without
# turning it (the approach of the earlier skill), so this was refused
TASK = """
cell: panda
objects:
  parcel: {size: [0.12, 0.20, 0.20], mass: 0.4, friction: 0.6, pose: {position: [0.50, 0.0, 0.10]}}
steps:
  - {skill: box, robot: panda, object: parcel, push_direction: [1.0, 0.0]}
"""


A_BRAKE = 0.9  # planner.acceleration_fraction's default


@pytest.fixture(scope="module")
def impact():
    task = parse_taskfile(TASK)
    arm = load_robot("panda").arms["panda"]
    spec = task.objects["parcel"]
    T = transform(np.eye(3), spec.pose.position)
    pred = predict(task.steps[0], spec, T, arm.base.translation, arm.ee_v_max)
    r = np.cross(pred.axis, pred.impact_point - pred.pivot)
    prob = sticking_problem(pred, spec, r, pad_friction(spec))
    R = tool_orientations(pred.push_direction, [0.0, 0.0, -1.0], 8)[0]
    offset, _ = pad_face(arm).edge(R)
    (q,) = arm.ik(matrix_to_se3(transform(R, pred.impact_point - offset)), np.random.default_rng(0), n_solutions=1)
    return arm, q, offset, prob, pred, spec


def test_the_chosen_approach_is_the_sticking_impact_of_its_pad_velocity(impact):
    arm, q, offset, prob, pred, spec = impact
    sol = sticking_approach(arm, q, offset, prob, A_BRAKE * arm.limits.a_max)
    assert not isinstance(sol, str), sol
    np.testing.assert_allclose(contact_jacobian(arm, q, offset) @ sol.qd, sol.pad_velocity, atol=1e-9)
    # the contact solver's model (box_impact) for that pad velocity: the pad sticks, the face turns at ω+
    imp = solve_impact(np.linalg.inv(contact_inertia(arm, q, offset)), prob.lever, prob.inertia_pivot,
                       sol.pad_velocity, prob.push, prob.pad_friction)
    assert imp is not None and imp.sticking
    np.testing.assert_allclose(imp.impulse, sol.impulse, rtol=1e-6, atol=1e-9)
    assert imp.omega == pytest.approx(pred.omega_plus, rel=1e-6)
    # the pad's velocity is not along v_M+ (it need not be) and the impulse lies inside the cone
    v_M = pred.impact_velocity
    assert np.degrees(np.arccos(sol.pad_velocity @ v_M / np.linalg.norm(sol.pad_velocity) / np.linalg.norm(v_M))) > 1
    Jn = float(sol.impulse @ prob.push)
    assert np.linalg.norm(sol.impulse - Jn * prob.push) <= FRICTION_USE * prob.pad_friction * Jn + 1e-9
    assert abs(sol.impulse @ prob.axis) < 1e-9  # none along the pivot edge
    assert sol.impulse[2] <= prob.max_up_impulse + 1e-9  # the pivot stays on the table (eq. 14)
    assert not pivot_slides(pred, spec, sol.impulse)  # and does not slide on it


def test_the_approach_is_within_the_arms_limits(impact):
    arm, q, offset, prob, _, _ = impact
    sol = sticking_approach(arm, q, offset, prob, A_BRAKE * arm.limits.a_max)
    assert not isinstance(sol, str), sol
    after = sol.qd - np.linalg.solve(arm.mass_matrix(q), contact_jacobian(arm, q, offset).T @ sol.impulse)
    for qd in (sol.qd, after):
        assert np.all(np.abs(qd) <= sol.use * arm.limits.v_max + 1e-9)
        w = arm.jacobian(q)[3:] @ qd
        assert np.all(np.abs(w) <= arm.ee_w_max)
    # after the impact the pad hardly yaws (one end of its edge would press on); before it, the yaw spreads
    # the approach speed along the edge (half length 15.2 mm here) by at most YAW_SPREAD
    assert abs(arm.jacobian(q)[3:] @ after @ [0.0, 0.0, 1.0]) <= MAX_PAD_YAW_RAD_S + 1e-9
    yaw_before = abs(arm.jacobian(q)[3:] @ sol.qd @ [0.0, 0.0, 1.0])
    assert 0.015 * yaw_before <= YAW_SPREAD * (sol.pad_velocity @ prob.push) + 1e-9
    assert sol.use <= 1.0
    assert np.linalg.norm(arm.jacobian(q)[:3] @ sol.qd) <= arm.ee_v_max + 1e-9
    assert arm.jacobian(q)[3:] @ after @ prob.axis <= TOP_TURN_FRACTION * prob.omega_plus + 1e-9


def test_a_pad_that_cannot_turn_cannot_reach_it(impact):
    """The translation along v_M+ (what the skill tries first) is out of the joint velocity limits here."""
    arm, q, _, _, pred, _ = impact
    twist = np.concatenate([pred.impact_velocity * pred.speed_factor, np.zeros(3)])
    assert not arm.joint_velocity_for_twist(q, twist).achievable


def test_tilts_as_one_impulse_in_simulation(tmp_path: Path):
    """Refused before (the pad along v_M+ out of reach): now one impulse, measured ω+ +3.2 %, 1 ms."""
    path = tmp_path / "box.yaml"
    path.write_text(TASK)
    report = tmp_path / "r.json"
    assert main(["run", str(path), "--report", str(report), "--seed", "0"]) == 0
    o = json.loads(report.read_text())["steps"][0]["outcome"]
    assert o["tilted"] and o["contact_duration_s"] <= 0.002 + 1e-9
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    assert abs(o["post_impact_angular_velocity_rad_s"] - want) / want <= 0.06


def test_no_impulse_refuses_only_what_the_linear_program_would(impact):
    """``no_impulse`` (the conditions on J alone, relaxed) never refuses a problem the linear program solves;
    the problems it refuses the linear program finds infeasible too (the same reason)."""
    from dataclasses import replace

    from impactctl.skills.box_approach import no_impulse, no_impulse_reason

    arm, q, offset, prob, _, _ = impact
    assert not no_impulse(prob) and not isinstance(sticking_approach(arm, q, offset, prob, A_BRAKE * arm.limits.a_max),
                                                    str)
    refused = 0
    for mu in (0.05, 0.2, 0.6, 1.2):
        for up in (-0.5, -0.05, 0.0, 0.05, 0.5):
            for table in (0.1, 0.6):
                variant = replace(prob, pad_friction=mu, max_up_impulse=up, table_friction=table)
                sol = sticking_approach(arm, q, offset, variant, A_BRAKE * arm.limits.a_max)
                if no_impulse(variant):
                    refused += 1
                    assert sol == no_impulse_reason(variant)
    assert 0 < refused < 40
