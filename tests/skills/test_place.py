"""The place skill: set a held parcel down at rest (planning, validation, its monitor and a simulated run)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from impactctl.pipeline import run_file
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.geometry import matrix_to_rpy, rot_x, se3_to_matrix
from impactctl.skills.lifecycle import TrackingStats
from impactctl.skills.place import PlaceSkill, release_rotations
from impactctl.skills.place_outcome import REST_HOLD_S, PlaceMonitor, judge_place
from impactctl.taskfile import parse_taskfile

TASK = """
cell: panda
objects:
  parcel: {size: [0.10, 0.08, 0.06], mass: 0.3, held_by: panda}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
steps:
  - {skill: place, robot: panda, object: parcel, target: {position: [0.45, 0.10, 0.03]}}
  - {skill: pick, robot: panda, object: parcel}
  - {skill: place, robot: panda, object: parcel, target: {position: [0.50, -0.15, 0.03], yaw: 0.7}}
"""


@pytest.fixture(scope="module")
def env():
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    return cell, task, initial_world(task, cell)


def test_place_releases_the_parcel_level_just_above_its_rest(env):
    cell, task, world = env
    plan = PlaceSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    pre, release, lift = plan.via_points
    assert (pre.event, release.event, lift.event) == (None, "release", None)
    arm = cell.arms["panda"]
    G = world.objects["parcel"].tool_T_object["panda"]
    for c in release.candidates:
        T_tool = se3_to_matrix(arm.fk(c.q))
        T_obj = T_tool @ G
        np.testing.assert_allclose(T_obj[:3, 3], [0.45, 0.10, 0.03 + 0.01], atol=1e-6)  # drop_height 0.01
        np.testing.assert_allclose(T_tool[:3, 2], [0.0, 0.0, -1.0], atol=1e-6)  # tool pointing down
        np.testing.assert_allclose(np.abs(T_obj[:3, 2]), [0.0, 0.0, 1.0], atol=1e-6)  # parcel level
        np.testing.assert_allclose(c.qd, 0.0)
    for c in pre.candidates + lift.candidates:
        tool = arm.fk(c.q).translation
        np.testing.assert_allclose(tool, T_tool[:3, 3] + [0.0, 0.0, 0.10], atol=1e-6)
    after = plan.objects_after["parcel"]
    assert after.resting and not after.held_by
    np.testing.assert_allclose(after.pose.position, [0.45, 0.10, 0.03], atol=1e-9)
    assert plan.retreat == {"panda": None}


def test_place_passes_its_pre_place_moving_down_and_its_lift_moving_up(env):
    """As the pick (impactctl.skills.approach): the release at rest is the only stop of the place."""
    cell, task, world = env
    arm = cell.arms["panda"]
    plan = PlaceSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    pre, release, lift = plan.via_points
    for p, r, up in zip(pre.candidates, release.candidates, lift.candidates, strict=True):
        assert np.allclose(r.qd, 0.0)
        assert arm.twist(p.q, p.qd)[2] < -0.1 and arm.twist(up.q, up.qd)[2] > 0.1
    last = PlaceSkill().plan(task.steps[2], SkillContext(cell, task, world, 2, np.random.default_rng(0)))
    assert all(np.all(c.qd == 0.0) for c in last.via_points[2].candidates)  # the task's last step ends at rest


def test_place_turns_the_parcel_to_the_target_yaw():
    G = np.diag([1.0, -1.0, -1.0])  # the suction grasp of a pick (tool z into the top face)
    for R_tool in release_rotations(G, np.eye(3), 0.7):
        yaw = matrix_to_rpy(R_tool @ G)[2]
        assert min(abs(np.angle(np.exp(1j * (yaw - 0.7 - k * np.pi)))) for k in (-1, 0, 1)) < 1e-9


def test_a_grasp_that_cannot_hold_the_parcel_level_gives_no_release():
    tilted = np.diag([1.0, -1.0, -1.0]) @ rot_x(0.4)  # the tool axis 0.4 rad off the parcel's box axes
    assert release_rotations(tilted, np.eye(3), None) == []
    assert len(release_rotations(np.diag([1.0, -1.0, -1.0]), np.eye(3), None)) == 4


def test_validate_names_the_rest_height_to_write(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(TASK.replace("target: {position: [0.45, 0.10, 0.03]}", "target: {position: [0.45, 0.10, 0.20]}"))
    proc = subprocess.run([sys.executable, "-m", "impactctl", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert f"{path}:" in proc.stderr and "steps[0].target.position" in proc.stderr
    assert "set target.position[2] to 0.030" in proc.stderr


def test_validate_refuses_a_target_inside_a_fixture(tmp_path):
    path = tmp_path / "inside.yaml"
    path.write_text(TASK.replace("target: {position: [0.45, 0.10, 0.03]}", "target: {position: [0.45, 0.10, -0.01]}"))
    proc = subprocess.run([sys.executable, "-m", "impactctl", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "steps[0].target.position" in proc.stderr and "table" in proc.stderr


class _Still:
    """Synthetic samples: a parcel falling for 50 ms, then at rest at ``rest``."""

    def __init__(self, rest):
        self.rest = np.asarray(rest, float)

    def feed(self, monitor, t_end):
        quat = np.array([0.0, 0.0, 0.0, 1.0])
        for k in range(int(round(t_end * 1000))):
            t = 1.0 + k * 1e-3
            moving = k < 50
            v = np.array([0.0, 0.0, -0.2]) if moving else np.zeros(3)
            pos = self.rest + (np.array([0.0, 0.0, 0.01 * (50 - k) / 50]) if moving else 0.0)
            monitor.update(t, pos, quat, v, np.zeros(3))


def test_monitor_reports_the_rest_pose_after_the_object_stays_still():
    monitor = PlaceMonitor("parcel", [0.45, 0.10, 0.03], step_index=0)
    monitor.released_at = 1.0
    _Still([0.452, 0.10, 0.03]).feed(monitor, 0.5)
    assert monitor.done
    out = monitor.result()
    assert out.rested
    assert out.settle_time_s == pytest.approx(0.05 + REST_HOLD_S, abs=2e-3)
    assert out.placement_error_m == pytest.approx(0.002, abs=1e-9)


def test_judge_says_what_went_wrong(env):
    _, task, _ = env
    step = task.steps[0]
    tracking = TrackingStats(0.0, 0.0, 0.001, 0.0)
    moving = PlaceMonitor("parcel", [0.45, 0.10, 0.03], step_index=0)
    moving.released_at = 1.0
    moving.update(1.2, [0.45, 0.10, 0.03], [0, 0, 0, 1], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0])
    verdict = judge_place(step, None, moving.result(), tracking)
    assert verdict.status == "failed" and "still moving" in verdict.message
    far = PlaceMonitor("parcel", [0.45, 0.10, 0.03], step_index=0)
    far.released_at = 1.0
    _Still([0.50, 0.10, 0.03]).feed(far, 0.5)
    verdict = judge_place(step, None, far.result(), tracking)
    assert verdict.status == "failed" and "50.0 mm from the target" in verdict.message
    assert "never released" in judge_place(step, None, PlaceMonitor("parcel", [0, 0, 0], 0).result(), tracking).message


def test_place_then_pick_then_place_runs_and_rests_where_planned(tmp_path: Path):
    path = tmp_path / "place.yaml"
    path.write_text(TASK)
    outcome = run_file(path, seed=0)
    assert outcome.success, [s.message for s in outcome.report.steps]
    for index in (0, 2):
        o = outcome.report.steps[index].outcome
        assert o["rested"] is True
        assert o["placement_error_m"] < 1e-4  # measured 1.2e-5 m (the parcel drops 1 cm onto the table, level)
    assert abs(outcome.report.steps[2].outcome["rest_rpy"][2] % np.pi - 0.7) < 1e-3  # measured 3e-6 rad
