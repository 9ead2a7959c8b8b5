"""Settled objects leave the dynamics (impactctl.sim.settling): frozen where they were judged, still solid."""

from __future__ import annotations

import numpy as np
import pytest
from simkit import CosineMove, simple_plan, task_text

from impactctl.plan_types import TimedEvent
from impactctl.sim import world as world_module
from impactctl.sim.runner import run_sequence
from impactctl.sim.settling import REST_ANGULAR_RAD_S, REST_S, REST_SPEED_M_S
from impactctl.sim.world import build_world
from impactctl.skills.base import ObjectState, Pose
from impactctl.skills.payloads import ReleaseData
from impactctl.taskfile import parse_taskfile

TABLE = "  table: {kind: box, size: [0.5, 0.5, 0.02], pose: {position: [0.45, 0.0, -0.01]}}\n"  # top at z = 0


def _above(z: float) -> np.ndarray:
    """The pose (4x4) of a box centred over the parcel "low" at height ``z`` [m]."""
    T = np.eye(4)
    T[:3, 3] = [0.45, 0.0, z]
    return T


def test_a_frozen_parcel_is_static_and_still_solid(panda_cell):
    objects = ("  low: {size: [0.1, 0.1, 0.05], mass: 0.5, pose: {position: [0.45, 0.0, 0.025]}}\n"
               "  high: {size: [0.06, 0.06, 0.06], mass: 0.3, pose: {position: [0.60, 0.15, 0.03]}}\n")
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=TABLE))  # resting objects are supported
    with build_world(task, panda_cell) as world:
        for _ in range(200):
            world.step()
        p0, q0 = world.object_pose("low")
        world.freeze("low")
        world.set_object_pose("high", _above(0.3))  # then lifted 0.3 m over "low", to fall onto it
        assert world.p.getDynamicsInfo(world.objects["low"], -1, physicsClientId=world.client)[0] == 0.0
        assert world.fastest_object()[1] != "low"
        for _ in range(1000):  # "high" falls 0.22 m onto the frozen parcel and comes to rest on it
            world.step()
        p1, q1 = world.object_pose("low")
        top, _ = world.object_pose("high")
        v, _ = world.object_velocity("high")
    np.testing.assert_array_equal(p1, p0)  # not pushed by the impact: exactly where it was frozen
    np.testing.assert_allclose(q1, q0, rtol=0, atol=1e-15)  # Bullet re-normalises a static base's quaternion
    assert top[2] == pytest.approx(0.05 + 0.03, abs=1e-3)  # resting on the frozen parcel's top face
    assert np.linalg.norm(v) < 1e-3


def _drop_plan(cell):
    """The arm holds a 6 cm box 0.1 m in front of its tool at home and releases it at t = 0.2 s."""
    arm = cell.arms["panda"]
    traj = CosineMove(arm.home, np.zeros(7), np.ones(7), 0.5)
    tool_T_object = np.eye(4)
    tool_T_object[2, 3] = 0.1
    T0 = arm.fk(arm.home).homogeneous @ tool_T_object
    obj = ObjectState("box", Pose(T0[:3, 3], T0[:3, :3]), held_by=("panda",),
                      tool_T_object={"panda": tool_T_object}, resting=False)
    ev = TimedEvent(0.2, "release", ("panda",), "box", 0, ReleaseData(0.0))
    return simple_plan(cell, {"panda": traj}, skill="toss", events=[ev],
                       prediction={"target_position": [float(T0[0, 3]), float(T0[1, 3]), 0.05]},
                       data={"object": "box"}, objects={"box": obj})


def test_a_released_parcel_is_frozen_once_judged_and_at_rest_and_stays_there(panda_cell):
    objects = "  box: {size: [0.06, 0.06, 0.06], mass: 0.3, held_by: panda}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=TABLE, settle=1.5))
    poses: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    class Poses:
        def on_tick(self, t, arm_states, refs, object_poses):
            pos, quat, v, w = object_poses["box"]
            poses.append((t, pos, quat, v, w))

        def on_event(self, t, event):
            pass

    res = run_sequence(task, panda_cell, _drop_plan(panda_cell), recorder=Poses())
    assert [f.name for f in res.frozen] == ["box"]
    frozen = res.frozen[0]
    landed = res.steps[0].outcome["landing_time_s"]
    assert landed is not None and frozen.time_s >= landed + REST_S - 1e-9
    before = [p for p in poses if frozen.time_s - REST_S - 1e-9 <= p[0] < frozen.time_s]
    after = [p for p in poses if p[0] >= frozen.time_s]
    assert before and after
    for _, _, _, v, w in before:  # at rest while it was judged settled
        assert np.linalg.norm(v) < REST_SPEED_M_S and np.linalg.norm(w) < REST_ANGULAR_RAD_S
    for _, pos, quat, v, _ in after:  # and exactly there, motionless, until the end
        np.testing.assert_array_equal(pos, frozen.position)
        # to the last bit: Bullet re-normalises a static base's quaternion every step, which can flip that bit
        np.testing.assert_allclose(quat, frozen.quaternion, rtol=0, atol=1e-15)
        assert not np.any(v)
    assert frozen.position[2] == pytest.approx(0.03, abs=1e-3)  # on the table top


def test_an_object_a_later_event_names_is_not_frozen(panda_cell):
    """A parcel resting between two of its steps stays dynamic (here: a later attach names it)."""
    objects = "  box: {size: [0.06, 0.06, 0.06], mass: 0.3, held_by: panda}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=TABLE, settle=1.5))
    plan = _drop_plan(panda_cell)
    later = TimedEvent(5.0, "impact", ("panda",), "box", 0, None)
    plan = simple_plan(panda_cell, {"panda": plan.pieces["panda"][0].trajectory}, skill="toss",
                       events=[*plan.events, later], prediction=plan.steps[0].prediction,
                       data=plan.steps[0].data, objects=dict(plan.initial.objects))
    res = run_sequence(task, panda_cell, plan)
    assert res.frozen == ()


@pytest.mark.parametrize("read_all", [0, 10])
def test_idle_objects_are_read_once_touched_or_moving(panda_cell, monkeypatch, read_all):
    """A parcel nothing has touched is idle (its table contacts are not read every step unless there are
    at most IDLE_READ_ALL idle objects); one that falls onto it puts it in play, and an idle object that
    moves is put in play by wake_moving."""
    monkeypatch.setattr(world_module, "IDLE_READ_ALL", read_all)
    objects = ("  low: {size: [0.1, 0.1, 0.05], mass: 0.5, pose: {position: [0.45, 0.0, 0.025]}}\n"
               "  high: {size: [0.06, 0.06, 0.06], mass: 0.3, pose: {position: [0.60, -0.15, 0.03]}}\n"
               "  far: {size: [0.06, 0.06, 0.06], mass: 0.3, pose: {position: [0.3, 0.2, 0.03]}}\n")
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=TABLE))  # resting objects are supported
    with build_world(task, panda_cell) as world:
        world.set_object_pose("high", _above(0.2))  # lifted over "low", to fall onto it once put in play
        world.step()
        assert world.in_play == set()
        table = set(world.fixtures["table"])
        resting = {(pt[1], pt[2]) for pt in world.contact_points()}
        if read_all:  # one query for the world: the idle parcels' resting contacts are in it
            assert {frozenset(pair) for pair in resting} == {frozenset((world.objects[n], *table))
                                                             for n in ("low", "far")}
        else:
            assert resting == set()
        world.put_in_play("high")
        for _ in range(400):  # "high" falls 0.125 m onto "low"
            world.step()
            world.contact_points()
        assert world.in_play == {"high", "low"}
        bodies = {world.objects[n] for n in ("high", "low")}
        pts = world.contact_points()
        assert {pt[1] for pt in pts} | {pt[2] for pt in pts} >= bodies
        assert len({(pt[1], pt[2], pt[5]) for pt in pts}) == len(pts)  # each contact point once
        assert "far" not in world.in_play
        T = np.eye(4)
        T[:3, 3] = [0.3, 0.2, 0.3]
        world.set_object_pose("far", T, v=(0.0, 0.0, -0.5))  # thrown down from 0.3 m
        world.wake_moving(REST_SPEED_M_S)
        assert "far" in world.in_play
