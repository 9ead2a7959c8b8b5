"""Regressions of tosses written the way a user writes them (issue 10: one test per reported case).

The default throw, collision-aware release, the post-release leg and the toss warnings (docs/skills.md,
"Toss"). The rows of the issue's table and their tests:

1. a held cube tossed to [0.85, -0.55, 0.2] moved a link under the floor:
   tests/planning/test_world_model.py::test_toss_with_a_held_cube_never_moves_a_link_below_the_ground
2. no landing_velocity gave a degenerate pop: test_default_toss_descends_at_least_30_deg_at_1_m_s_and_lands,
   test_toss_yaml_without_its_landing_velocities_lands (slow)
3. [1.0, 0.25, 0.05] without obstacles, release leg TIMEOUT: test_far_low_toss_without_obstacles_plans
4. [1.0, 0.3, 0.0] from a table cell, GOAL_INVALID with "raise time_budget_s":
   test_toss_from_a_table_cell_is_refused_naming_the_collision
5. behind the base into a bin, the held parcel checked under-size:
   tests/planning/test_world_model.py::test_toss_behind_the_base_keeps_the_held_parcel_clear_of_the_bin_wall
6. a release from a fast state, back-to-safety TIMEOUT: test_release_from_a_fast_state_gets_back_to_safety
7. peaked 0.4 mm short, reported as landed at z = 0.030:
   tests/sim/test_outcomes.py::test_a_touchdown_below_the_target_plane_is_not_a_landing,
   tests/test_judge.py::test_toss_peaked_short_says_by_how_much
8. a landing_velocity out of reach silently replaced and judged against the request:
   test_unreachable_landing_velocity_is_warned_with_the_binding_limit,
   tests/test_judge.py::test_toss_landing_speed_is_judged_against_the_prediction_not_the_request
9. target.rpy ignored: test_target_rpy_is_honoured,
   tests/test_judge.py::test_toss_orientation_is_judged_only_with_a_target_rpy
10. a planning failure with --report wrote no report:
    tests/cli/test_run.py::test_failed_plan_with_report_writes_the_report_and_exits_1

And the fidelity benchmark's leftovers: a rising release whose braking ran the tool into the parcel
(test_a_near_vertical_throw_escapes_out_of_the_falling_parcel_s_way), a heavy parcel's leg over the torque
limits (test_a_leg_over_the_torque_limits_is_replanned_within_them), a landing orientation at the edge of
its tolerance (test_orientation_candidates_keep_a_margin_for_release_errors).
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


# ---------------------------------------------------------------------------------------- fidelity leftovers
def test_a_near_vertical_throw_escapes_out_of_the_falling_parcel_s_way(cell, monkeypatch):
    """Fidelity toss_free (seed 0): thrown up to fall back at 4.5 m/s; the plain braking of every release
    candidate ran the tool into the parcel (refused, exit 2). The face now slides out of its way (an escape
    leg) and the sequencer runs exactly the leg the skill checked."""
    from impactctl.skills import toss_clearance

    verdicts: list[tuple[int, str | None]] = []  # (segments of the leg, why refused)
    real = toss_clearance.ReleaseClearance._leg_refusal

    def recorded(self, leg, flight):
        why = real(self, leg, flight)
        verdicts.append((len(leg.segments), why))
        return why

    monkeypatch.setattr(toss_clearance.ReleaseClearance, "_leg_refusal", recorded)
    task = parse_taskfile(_task_text([0.159, -0.383, 0.164], ", landing_velocity: [-0.02, -0.04, -4.49]",
                                     obj="{size: [0.134, 0.141, 0.142], mass: 1.456, held_by: panda}"))
    plan = Sequencer(task, cell, 0).plan()
    plain = [why for n, why in verdicts if n == 1]
    assert plain and all(why is not None for why in plain)  # plain braking never clears this throw
    assert any("runs into the parcel" in why for why in plain if why)
    brake = next(p for p in plan.pieces["panda"] if p.phase == "brake")
    assert len(brake.trajectory.segments) == 2  # slide, then brake
    np.testing.assert_allclose(brake.trajectory.end_state.qd, 0.0, atol=1e-12)
    lim = cell.arms["panda"].limits
    lo, hi = brake.trajectory.position_extrema()
    assert np.all(lo >= lim.q_min) and np.all(hi <= lim.q_max)


HEAVY_MOVE = """
cell: panda
objects:
  p: {size: [0.1, 0.1, 0.1], mass: 2.5, held_by: panda}
steps:
  - {skill: move, robot: panda, q: [0.0, 0.9, 0.0, -0.3, 0.0, 1.2, 0.785]}
"""


def test_a_leg_over_the_torque_limits_is_replanned_within_them(cell, monkeypatch):
    """Fidelity pick_toss: a 1.4 kg parcel's minimum-time release leg asked joint 2 for 1.1 x its 87 N m; the
    tracker capped it, lagged 3 cm and the parcel landed 38 mm off. A leg's inverse-dynamics torques (held
    payload included) now stay within TORQUE_FRACTION of the limits (here: a 2.5 kg parcel swung out)."""
    from impactctl import sequencer
    from impactctl.planning.torque import HeldLoad, torque_excess
    from impactctl.skills.pick import suction_grasp

    task = parse_taskfile(HEAVY_MOVE)
    arm = cell.arms["panda"]
    spec = task.objects["p"]
    loads = [HeldLoad("panda", spec.mass, np.asarray(spec.principal_inertia()), suction_grasp(np.asarray(spec.size)))]
    monkeypatch.setattr(sequencer, "TORQUE_REPLANS", 0)
    # no re-plan and no refusal (a leg still over the limits is refused since): the leg the planner gave
    monkeypatch.setattr(sequencer.Sequencer, "_require_torque", lambda *args: None)
    (old,) = Sequencer(task, cell, 0).plan().pieces["panda"]
    excess = torque_excess([arm], old.trajectory, loads)
    assert excess is not None and excess.ratio > 1.05  # what the acceleration-limited planner gave
    monkeypatch.undo()
    (new,) = Sequencer(task, cell, 0).plan().pieces["panda"]
    assert torque_excess([arm], new.trajectory, loads) is None


def test_orientation_candidates_keep_a_margin_for_release_errors():
    """Fidelity pick_toss: a candidate predicted 0.259 rad from target.rpy (tolerance 0.26) landed 0.267 rad
    off. A candidate is kept only when its predicted error plus the release-error margin fits."""
    from impactctl.skills.ballistics import Landing
    from impactctl.skills.toss_limits import OrientationFilter, orientation_margin_rad
    from impactctl.skills.toss_release import ReleaseCandidate
    from impactctl.spatial import rpy_to_matrix as rpy

    inertia = np.array([1e-3, 1e-3, 1e-3])  # a sphere-like parcel: it keeps turning about z at w_z
    w_z, t = 2.0, 0.3

    def candidate(angle: float) -> ReleaseCandidate:
        """A release that lands ``angle`` about z away from the identity."""
        T = np.eye(4)
        T[:3, :3] = rpy((0.0, 0.0, angle - w_z * t))
        twist = np.array([1.0, 0.0, 0.5, 0.0, 0.0, w_z])
        return ReleaseCandidate(JointState(np.zeros(7), np.zeros(7)), 0.0, T, twist, (), (),
                                Landing(t, np.zeros(3), np.zeros(3)), None, 0.0)

    margin = orientation_margin_rad(t)
    assert 0.01 < margin < 0.02
    oriented = OrientationFilter(np.eye(3), 0.26, inertia)
    assert oriented.refusal(candidate(0.26 - margin - 1e-3)) is None
    assert oriented.refusal(candidate(0.259)) == f"landing orientation 0.259 rad (+ {margin:.3f} rad) from target.rpy"
    with pytest.raises(InfeasibleSkill, match="the best of 1 candidates lands 0.259 rad from it"):
        raise oriented.error("p")


def test_a_step_that_starts_in_collision_is_refused_naming_it(cell):
    """Fidelity toss_container (seed 1): a bin placed over the hand's home pose; the release leg failed
    START_INVALID (exit 1). A step whose arm starts in collision is bad input: exit 2, naming the collision."""
    task = parse_taskfile(_task_text([0.445, 0.213, 0.575], obj="{size: [0.126, 0.091, 0.045], mass: 0.082, "
                                     "held_by: panda}") + """
fixtures:
  bin: {kind: container, size: [0.306, 0.306, 0.159], wall: 0.01, pose: {position: [0.445, 0.213, 0.495]}}
""")
    with pytest.raises(InfeasibleSkill) as exc:
        Sequencer(task, cell, 0).plan()
    assert exc.value.exit_code == 2 and exc.value.yaml_path == "steps[0]"
    assert "panda starts this step in collision: panda/" in str(exc.value) and "bin/" in str(exc.value)
