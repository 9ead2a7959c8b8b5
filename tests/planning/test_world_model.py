"""One world model: the planner knows the ground and held objects at their true size, checks every leg at
1 kHz, and validate refuses targets and resting objects under the ground or inside fixtures."""

from __future__ import annotations

import json

import coal
import numpy as np
import pinocchio as pin
import pytest

from impactctl.cli.app import main
from impactctl.errors import PlanningError
from impactctl.planning.result import PlanStatus
from impactctl.planning.validity import accept_leg, leg_collision, tracking_samples
from impactctl.planning.world_model import PLANNING_MARGIN, planning_checker, task_checker
from impactctl.robot import load_robot
from impactctl.robot.collision import AttachedObject, CollisionChecker, ContainerGeometry
from impactctl.scene import scene_boxes
from impactctl.sequencer import initial_world, plan_task
from impactctl.skills.base import ObjectState, Pose, WorldState
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

DOWN = pin.rpy.rpyToMatrix(np.pi, 0, 0)  # tool z axis pointing down
#: A configuration of the release leg the planner chose before it knew the ground (t = 1.186 s), for a held
#: 5 cm cube tossed to [0.85, -0.55, 0.2] with the default weights: a link origin 0.096 m under the floor.
OLD_LEG_Q = np.array([-0.53, 1.41, -0.017, -1.008, 0.012, 2.836, 0.788])
CUBE_TOSS = """cell: panda
objects:
  cube: {{size: [0.05, 0.05, 0.05], mass: 0.2, held_by: panda}}
steps:
  - {{skill: toss, robot: panda, object: cube, target: {{position: [0.85, -0.55, 0.2]}}{extra}}}
"""


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _geometry_ground_clearance(cell, plan) -> tuple[float, float]:
    """(lowest link-frame origin z, smallest signed distance of any moving collision geometry to the
    plane z = 0) over every 1 ms sample of the plan: an independent measurement (coal half-space)."""
    plane = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    low_origin, low_geom = np.inf, np.inf
    for name in cell.arm_names:
        arm = cell.arms[name]
        model, geom = arm.model, arm.geometry
        data, gdata = model.createData(), pin.GeometryData(geom)
        for piece in plan.pieces[name]:
            k = list(piece.robots).index(name)
            Q = np.atleast_2d(piece.trajectory.at_time(tracking_samples(piece.trajectory.duration))[0])
            for q in Q[:, 7 * k:7 * k + 7]:
                pin.framesForwardKinematics(model, data, q)
                low_origin = min(low_origin, min(data.oMf[i].translation[2] for i, f in enumerate(model.frames)
                                                 if f.parentJoint >= 2))
                pin.updateGeometryPlacements(model, data, geom, gdata, q)
                for i, obj in enumerate(geom.geometryObjects):
                    if obj.parentJoint >= 2:  # the base and link 1 stand on the ground
                        M = gdata.oMg[i]
                        d = coal.distance(obj.geometry, coal.Transform3s(M.rotation, M.translation), plane,
                                          coal.Transform3s(), coal.DistanceRequest(), coal.DistanceResult())
                        low_geom = min(low_geom, d)
    return low_origin, low_geom


# ------------------------------------------------------------------------------------------ the ground
def test_ground_is_an_obstacle_except_for_the_base_links(panda):
    free = CollisionChecker(panda)
    grounded = CollisionChecker(panda, ground_z=0.0)
    assert grounded.is_valid(panda.home())  # the base stands on the ground: not a collision
    assert free.is_valid(OLD_LEG_Q)
    assert not grounded.is_valid(OLD_LEG_Q)
    assert grounded.first_collision(OLD_LEG_Q).endswith("<-> ground")
    assert CollisionChecker(panda, ground_z=-0.5).is_valid(OLD_LEG_Q)  # a floor far below


def test_toss_with_a_held_cube_never_moves_a_link_below_the_ground(panda):
    """Regression (issue: a toss to [0.85, -0.55, 0.2] moved a link origin to z = -0.088 m)."""
    task = parse_taskfile(CUBE_TOSS.format(extra=", landing_velocity: [1.0, -0.65, -2.0]"))
    plan = plan_task(task, panda, seed=0)
    low_origin, low_geom = _geometry_ground_clearance(panda, plan)
    assert low_origin > 0.0
    assert low_geom > 0.0
    checker = task_checker(task, panda, initial_world(task, panda), ["panda"])
    assert all(leg_collision(p.trajectory, checker) is None for p in plan.pieces["panda"] if p.phase != "hold")


def test_the_old_leg_is_refused_by_the_task_checker(panda):
    task = parse_taskfile(CUBE_TOSS.format(extra=""))
    checker = task_checker(task, panda, initial_world(task, panda), ["panda"])
    assert checker.margin == PLANNING_MARGIN and checker.ground_z == 0.0
    assert "ground" in checker.first_collision(OLD_LEG_Q)


# ------------------------------------------------------------------------------------------ held objects
def _held_parcel_world(panda, tool_xyz):
    """A 0.1 m parcel held by suction on its top face, tool pointing down at ``tool_xyz``."""
    arm = panda.arms["panda"]
    q = arm.ik(pin.SE3(DOWN, np.array(tool_xyz, dtype=float)), np.random.default_rng(0), n_solutions=1,
               q_seed=arm.home)[0]
    tool_T_obj = np.eye(4)
    tool_T_obj[2, 3] = 0.05  # the parcel's centre is 5 cm beyond the tool point
    T = arm.fk(q).homogeneous @ tool_T_obj
    obj = ObjectState("parcel", Pose(T[:3, 3], T[:3, :3]), held_by=("panda",), tool_T_object={"panda": tool_T_obj},
                      resting=False)
    return q, WorldState(0.0, {"panda": JointState(q)}, {"parcel": obj}), tool_T_obj


def test_held_parcel_in_a_bin_wall_is_refused_at_true_size(panda):
    """Regression: held parcels were checked 8 mm smaller per side (3 mm under-size with the 5 mm margin):
    a parcel 2 mm into a bin wall was accepted."""
    # the bin's -x wall spans x in [0.55, 0.56]; the parcel (x in [tool - 0.05, tool + 0.05]) is 2 mm into it
    bin_ = ContainerGeometry("bin", [0.3, 0.3, 0.2], 0.01, pin.SE3(np.eye(3), np.array([0.70, 0.0, 0.1])))
    q, world, tool_T_obj = _held_parcel_world(panda, [0.502, 0.0, 0.25])
    checker = planning_checker(panda, ["panda"], world, {"parcel": (0.1, 0.1, 0.1)}, [bin_], 0.0, PLANNING_MARGIN)
    assert set(checker.first_collision(q).split(" <-> ")) == {"parcel", "bin/wall-x"}
    undersized = CollisionChecker(panda, fixtures=[bin_], margin=PLANNING_MARGIN, ground_z=0.0, objects=[
        AttachedObject("parcel", [0.084] * 3, "panda", pin.SE3(tool_T_obj))])
    assert undersized.is_valid(q)  # what the old model accepted
    _, clear, _ = _held_parcel_world(panda, [0.49, 0.0, 0.25])  # 5 mm + 5 mm clear of the wall
    q_clear = clear.robots["panda"].q
    assert planning_checker(panda, ["panda"], clear, {"parcel": (0.1, 0.1, 0.1)}, [bin_], 0.0,
                            PLANNING_MARGIN).is_valid(q_clear)


BIN_TOSS = """cell: panda
objects:
  parcel: {size: [0.10, 0.08, 0.06], mass: 0.3, held_by: panda}
fixtures:
  bin: {kind: container, size: [0.30, 0.30, 0.2], pose: {position: [-0.45, 0.0, 0.1]}}
steps:
  - {skill: toss, robot: panda, object: parcel, target: {position: [-0.45, 0.0, 0.21]},
     landing_velocity: [-0.5, 0.0, -2.0]}
"""


def test_toss_behind_the_base_keeps_the_held_parcel_clear_of_the_bin_wall(panda):
    """Regression: with the held parcel checked under-size, this plan (seed 0) drove it 3.2 mm into the bin's
    +x wall on the way to the release. Measured independently: true-size parcel box vs each wall box."""
    task = parse_taskfile(BIN_TOSS)
    plan = plan_task(task, panda, seed=0)
    world = initial_world(task, panda)
    grasp = world.objects["parcel"].tool_T_object["panda"]
    t_release = next(e.time_s for e in plan.events if e.kind == "release")
    parcel = coal.Box(0.10, 0.08, 0.06)
    walls = [(b.name, coal.Box(*b.size), coal.Transform3s(b.pose[:3, :3], b.pose[:3, 3]))
             for b in scene_boxes(task.fixtures)]
    arm, closest = panda.arms["panda"], np.inf
    for piece in plan.pieces["panda"]:
        t = tracking_samples(piece.trajectory.duration)
        for q in np.atleast_2d(piece.trajectory.at_time(t[piece.t0_s + t <= t_release])[0]):
            T = arm.fk(q).homogeneous @ grasp
            X = coal.Transform3s(T[:3, :3], T[:3, 3])
            closest = min(closest, *(coal.distance(parcel, X, box, Xb, coal.DistanceRequest(), coal.DistanceResult())
                                     for _, box, Xb in walls))
    assert closest >= PLANNING_MARGIN - 1e-6  # every 1 ms sample keeps the margin to the walls


def test_the_support_of_a_just_attached_object_is_exempt_for_that_leg_only(panda):
    """A parcel picked from the floor touches it at the start of the lift: that contact (and only that one)
    is not a collision for the leg; lifted 5 cm, the floor is an obstacle for it again."""
    q_on, world_on, tool_T_obj = _held_parcel_world(panda, [0.5, 0.0, 0.10])  # parcel bottom at z = 0
    full = CollisionChecker(panda, margin=PLANNING_MARGIN, ground_z=0.0,
                            objects=[AttachedObject("parcel", [0.1] * 3, "panda", pin.SE3(tool_T_obj))])
    assert set(full.first_collision(q_on).split(" <-> ")) == {"parcel", "ground"}
    assert full.resting_contacts(q_on) == {"parcel": ("ground",)}
    lift = planning_checker(panda, ["panda"], world_on, {"parcel": (0.1, 0.1, 0.1)}, [], 0.0, PLANNING_MARGIN)
    assert lift.is_valid(q_on)
    q_up, world_up, _ = _held_parcel_world(panda, [0.5, 0.0, 0.15])
    later = planning_checker(panda, ["panda"], world_up, {"parcel": (0.1, 0.1, 0.1)}, [], 0.0, PLANNING_MARGIN)
    assert later.is_valid(q_up) and not later.is_valid(q_on)


# ------------------------------------------------------------------------------------------ 1 kHz check
class _Slab:
    """Joint 0 in (lo, hi) collides: an obstacle 1.5 ms thick at 1 rad/s."""

    def __init__(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi
        self.calls = 0

    def is_valid(self, q) -> bool:
        self.calls += 1
        return not (self.lo < q[0] < self.hi)

    def first_collision(self, q) -> str | None:
        return None if self.is_valid(q) else "arm/link <-> slab"


def _ramp(duration: float = 1.0) -> Trajectory:
    """Joint 0 from 0 to ``duration`` rad at 1 rad/s (a linear piece), joint 1 still."""
    coeffs = np.zeros((1, 2, 4))
    coeffs[0, 0, 1] = 1.0
    return Trajectory((Segment(np.array([0.0, duration]), coeffs),))


def test_tracking_samples_are_every_millisecond_and_the_end():
    t = tracking_samples(0.0125)
    assert len(t) == 14 and t[1] == pytest.approx(1e-3) and t[-1] == 0.0125
    assert len(tracking_samples(0.012)) == 13


def test_leg_check_sees_an_obstacle_between_the_planner_s_edge_checks():
    from impactctl.planning.validity import edge_is_valid

    slab = _Slab(0.5002, 0.5017)
    traj = _ramp()
    assert edge_is_valid(traj.segments[0], slab.is_valid, resolution=0.02, v_bound=1.0, check_end=True)
    hit = leg_collision(traj, slab)
    assert hit is not None and hit.time_s == pytest.approx(0.501) and hit.what == "arm/link <-> slab"
    assert "slab at t = 0.501 s" in str(hit)
    assert leg_collision(_ramp(0.5), slab) is None


class _Result:
    def __init__(self, traj, found=True):
        self.trajectory, self.found = traj, found
        self.status = PlanStatus.FOUND if found else PlanStatus.TIMEOUT


def test_accept_leg_replans_with_finer_edge_checks_and_then_names_what_collides():
    slab = _Slab(0.5002, 0.5017)
    legs = iter([_Result(_ramp()), _Result(_ramp(0.5))])
    asked: list[float] = []

    def plan(resolution: float) -> _Result:
        asked.append(resolution)
        return next(legs)

    assert accept_leg(plan, slab, "leg", 0.02).trajectory.duration == 0.5  # re-planned once
    assert asked == [0.02, 0.01]  # the re-plan checks its edges twice as finely
    last = r"steps\[3\]: the leg to release.*the last at 0\.01 rad.*arm/link <-> slab at t = 0.501 s"
    with pytest.raises(PlanningError, match=last):
        accept_leg(lambda r: _Result(_ramp()), slab, "steps[3]: the leg to release", 0.02, attempts=2)
    failed = _Result(None, found=False)
    assert accept_leg(lambda r: failed, slab, "leg", 0.02) is failed  # the planner's own failure is the caller's


# ------------------------------------------------------------------------------------------ validate
@pytest.mark.parametrize("target, message", [
    ("[0.85, -0.55, -0.05]", "0.050 m below the ground"),
    ("[0.3, -0.5, 0.15]", "inside fixture block"),
])
def test_validate_refuses_a_toss_target_under_the_ground_or_in_a_fixture(tmp_path, capsys, target, message):
    path = tmp_path / "t.yaml"
    path.write_text("cell: panda\nobjects:\n  cube: {size: [0.05, 0.05, 0.05], mass: 0.2, held_by: panda}\n"
                    "fixtures:\n  block: {kind: box, size: [0.2, 0.2, 0.2], pose: {position: [0.3, -0.5, 0.1]}}\n"
                    f"steps:\n  - {{skill: toss, robot: panda, object: cube, target: {{position: {target}}}}}\n")
    assert main(["validate", "--json", str(path)]) == 2
    errors = json.loads(capsys.readouterr().out)["errors"]
    assert [e["path"] for e in errors] == ["steps[0].target.position"]
    assert message in errors[0]["message"] and errors[0]["line"] == 7


@pytest.mark.parametrize("pose, message", [
    ("{position: [0.5, 0.4, 0.03]}", "0.020 m below the ground"),
    ("{position: [0.5, 0.4, 0.06], rpy: [0.785398, 0.0, 0.0]}", "below the ground"),  # tilted: corner 0.011 under
    ("{position: [0.3, -0.5, 0.05]}", "inside fixture block"),
])
def test_validate_refuses_a_resting_object_under_the_ground_or_in_a_fixture(tmp_path, capsys, pose, message):
    path = tmp_path / "t.yaml"
    path.write_text("cell: panda\nobjects:\n"
                    f"  parcel: {{size: [0.1, 0.1, 0.1], mass: 0.2, pose: {pose}}}\n"
                    "fixtures:\n  block: {kind: box, size: [0.2, 0.2, 0.2], pose: {position: [0.3, -0.5, 0.1]}}\n"
                    "steps:\n  - {skill: pick, robot: panda, object: parcel}\n")
    assert main(["validate", "--json", str(path)]) == 2
    errors = json.loads(capsys.readouterr().out)["errors"]
    assert [e["path"] for e in errors] == ["objects.parcel.pose.position"]
    assert message in errors[0]["message"]


def test_validate_accepts_objects_resting_on_the_ground_and_targets_inside_open_bins(tmp_path, capsys):
    path = tmp_path / "t.yaml"
    path.write_text("cell: panda\nobjects:\n  parcel: {size: [0.1, 0.1, 0.1], mass: 0.2, pose: {position: "
                    "[0.5, 0.0, 0.05]}}\nfixtures:\n  bin: {kind: container, size: [0.3, 0.3, 0.15], pose: "
                    "{position: [0.2, -0.7, 0.075]}}\nsteps:\n  - {skill: pick, robot: panda, object: parcel}\n"
                    "  - {skill: toss, robot: panda, object: parcel, target: {position: [0.2, -0.7, 0.15]}}\n")
    assert main(["validate", str(path)]) == 0, capsys.readouterr()
