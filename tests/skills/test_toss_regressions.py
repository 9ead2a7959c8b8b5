"""Regressions of tosses written the way a user writes them (one test per reported case).

The default throw, collision-aware release, the braking leg after a release and the toss warnings
(docs/skills.md, "Toss").
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.errors import InfeasibleSkill
from impactctl.robot import load_robot
from impactctl.sequencer import Sequencer
from impactctl.skills.base import ObjectState, Pose, SkillContext, WorldState
from impactctl.skills.geometry import rpy_to_matrix, se3_to_matrix
from impactctl.skills.toss import DEFAULT_THROWS, TossSkill
from impactctl.skills.toss_limits import orientation_error_rad
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

ROOT = Path(__file__).resolve().parents[2]
HELD_CUBE = "{size: [0.08, 0.08, 0.08], mass: 0.3, held_by: panda}"


def _task_text(target, extra: str = "", obj: str = HELD_CUBE, rpy=None) -> str:
    orientation = "" if rpy is None else f", rpy: {list(rpy)}"
    return f"""
cell: panda
objects:
  p: {obj}
steps:
  - {{skill: toss, robot: panda, object: p, target: {{position: {list(target)}{orientation}}}{extra}}}
"""


@pytest.fixture(scope="module")
def cell():
    return load_robot("panda")


def _skill_plan(cell, text: str, seed: int = 0):
    task = parse_taskfile(text)
    arm = cell.arms["panda"]
    grasp = np.eye(4)
    grasp[2, 3] = 0.04
    T = se3_to_matrix(arm.fk(arm.home)) @ grasp
    obj = ObjectState("p", Pose(T[:3, 3], T[:3, :3]), ("panda",), {"panda": grasp}, resting=False)
    world = WorldState(0.0, {"panda": JointState(arm.home)}, {"p": obj})
    return TossSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(seed)))


def _run(tmp_path: Path, text: str, name: str = "task.yaml") -> tuple[int, dict]:
    path = tmp_path / name
    path.write_text(text)
    report = tmp_path / (name + ".report.json")
    code = main(["run", str(path), "--report", str(report)])
    return code, json.loads(report.read_text()) if report.exists() else {}


def test_default_toss_descends_at_least_30_deg_at_1_m_s_and_lands(tmp_path):
    """No landing_velocity: a real throw (not a pop 0.05 mm over the target plane), landing in simulation."""
    text = _task_text([0.8, 0.3, 0.2])
    code, report = _run(tmp_path, text)
    assert code == 0, report
    (step,) = report["steps"]
    v = np.asarray(step["outcome"]["predicted_landing_velocity"])
    assert -v[2] >= DEFAULT_THROWS[0].descent_speed - 1e-6
    assert np.degrees(np.arctan2(-v[2], np.linalg.norm(v[:2]))) >= DEFAULT_THROWS[0].descent_deg - 1e-6
    release = np.asarray(step["outcome"]["release_position"])  # measured: within 2 mm of the planned one
    assert np.linalg.norm(release[:2] - [0.8, 0.3]) >= DEFAULT_THROWS[0].release_distance_m - 2e-3
    assert step["outcome"]["landing_error_m"] <= 0.02


@pytest.mark.slow
def test_toss_yaml_without_its_landing_velocities_lands(tmp_path):
    lines = (ROOT / "tasks" / "toss.yaml").read_text().splitlines()
    code, report = _run(tmp_path, "\n".join(ln for ln in lines if "landing_velocity" not in ln))
    assert code == 0, [s["message"] for s in report.get("steps", [])]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_far_low_toss_without_obstacles_plans(cell, seed):
    """[1.0, 0.25, 0.05] in an empty cell: the release leg timed out for 2 of 3 seeds."""
    task = parse_taskfile(_task_text([1.0, 0.25, 0.05], obj="{size: [0.06, 0.06, 0.06], mass: 0.3, held_by: panda}"))
    plan = Sequencer(task, cell, seed).plan()
    assert [p.phase for p in plan.pieces["panda"]][-2:] == ["brake", "retreat"]


def test_toss_from_a_table_cell_is_refused_naming_the_collision(cell):
    """A parcel picked from the table and tossed to [1.0, 0.3, 0.0]: its CoM cannot cross z = 0 (the
    ground) without the parcel meeting the ground first — refused with exit 2, naming what collides."""
    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.10, 0.08, 0.06], mass: 0.2, pose: {position: [0.45, -0.15, 0.03]}}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
steps:
  - {skill: pick, robot: panda, object: p}
  - {skill: toss, robot: panda, object: p, target: {position: [1.0, 0.3, 0.0]}}
""")
    with pytest.raises(InfeasibleSkill) as exc:
        Sequencer(task, cell, 0).plan()
    assert exc.value.exit_code == 2
    assert "meets the ground" in str(exc.value)
    assert "time_budget" not in str(exc.value)


def test_release_from_a_fast_state_gets_back_to_safety(cell):
    """A far throw (a fast release): the arm brakes to rest inside its limits, then goes home."""
    task = parse_taskfile(_task_text([1.15, 0.0, 0.1], ", landing_velocity: [1.6, 0.0, -2.2]"))
    plan = Sequencer(task, cell, 0).plan()
    phases = [p.phase for p in plan.pieces["panda"]]
    assert phases[-2:] == ["brake", "retreat"]
    brake, retreat = plan.pieces["panda"][-2:]
    release = brake.trajectory.start_state
    assert np.abs(release.qd).max() > 1.0  # fast
    lim = cell.arms["panda"].limits
    lo, hi = brake.trajectory.position_extrema()
    assert np.all(lo >= lim.q_min) and np.all(hi <= lim.q_max)
    np.testing.assert_allclose(brake.trajectory.end_state.qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(retreat.trajectory.end_state.q, cell.arms["panda"].home, atol=1e-9)


def test_unreachable_landing_velocity_is_warned_with_the_binding_limit(cell):
    plan = _skill_plan(cell, _task_text([0.9, 0.0, 0.1], ", landing_velocity: [2.0, 0.0, -2.5]"))
    (warning,) = [w for w in plan.warnings if w.startswith("landing velocity")]
    assert "out of reach: achievable" in warning
    # the release optimum rides a limit of eq. 12's constraints; the warning names it
    assert re.search(r"binding limit: (tool speed 1\.7 m/s|panda_joint\d speed [\d.]+ rad/s)", warning), warning


def test_default_throw_in_the_open_gives_no_warning(cell):
    plan = _skill_plan(cell, _task_text([0.8, 0.3, 0.2]))
    assert plan.warnings == ()


def test_target_rpy_is_honoured(cell):
    """target.rpy with default weights turns the orientation term on (it was ignored: landed 48 deg off)."""
    rpy = (0.0, 0.0, 0.8)
    plan = _skill_plan(cell, _task_text([0.8, 0.2, 0.2], rpy=rpy))
    R = rpy_to_matrix(plan.prediction["predicted_landing_rpy"])
    err = orientation_error_rad(rpy_to_matrix(rpy), R)
    warned = any("orientation" in w for w in plan.warnings)
    assert err <= 0.1
    assert not warned
