"""The PyBullet world and the runner: tracking accuracy, ballistic release, resting objects."""

from __future__ import annotations

import numpy as np
import pytest
from simkit import CosineMove, simple_plan, task_text

from impactctl import scene
from impactctl.plan_types import TimedEvent
from impactctl.sim.runner import run_sequence
from impactctl.sim.world import build_world
from impactctl.skills.base import ObjectState, Pose
from impactctl.skills.payloads import AttachData, ContactData, ReleaseData
from impactctl.spatial import GRAVITY as G
from impactctl.spatial import pose_matrix
from impactctl.taskfile import parse_taskfile


def test_pinocchio_and_pybullet_agree_on_kinematics(panda_cell):
    """Same URDF in both: link 7's frame from PyBullet equals Pinocchio's FK at random q."""
    task = parse_taskfile(task_text("panda"))
    arm = panda_cell.arms["panda"]
    rng = np.random.default_rng(1)
    with build_world(task, panda_cell) as world:
        for _ in range(5):
            q = rng.uniform(arm.limits.q_min, arm.limits.q_max)
            world.set_arm_state("panda", q)
            T_pb = world.link_frame("panda", world.arms["panda"].last_link)
            T_pin = arm.frame_pose(q, "panda_link7")
            assert np.allclose(T_pb[:3, 3], T_pin.translation, atol=1e-6)
            assert np.allclose(T_pb[:3, :3], T_pin.rotation, atol=1e-6)
            assert np.allclose(world.read_arm("panda")[0], q, atol=1e-12)


def test_smooth_trajectory_is_tracked(panda_cell):
    """Cosine moves of every joint (up to 1.2 rad/s, 3.6 rad/s²) for 1.5 s: paper-level accuracy or better."""
    task = parse_taskfile(task_text("panda"))
    q0 = panda_cell.arms["panda"].home
    traj = CosineMove(q0, [0.4, 0.3, 0.4, 0.3, 0.4, 0.3, 0.4], [3.0, 2.5, 3.0, 2.0, 3.0, 2.5, 3.0], 1.5)
    res = run_sequence(task, panda_cell, simple_plan(panda_cell, {"panda": traj}))
    tr = res.steps[0].tracking
    print(f"panda tracking: |e_q| <= {tr.max_position_error_rad:.2e} rad, |e_qd| <= "
          f"{tr.max_velocity_error_rad_s:.2e} rad/s, {res.ticks_per_s:.0f} ticks/s")
    assert tr.max_position_error_rad <= 5e-4  # measured 1.8e-4 rad (the paper's robot: 1e-3)
    assert tr.max_velocity_error_rad_s <= 5e-3  # measured 1.7e-3 rad/s
    assert res.ticks == pytest.approx(1500 + 500, abs=1)  # plan + settle_time_s (no monitor to wait for)


def _toss_plan(cell, release_time, target_z):
    arm = cell.arms["panda"]
    q0 = arm.home.copy()
    traj = CosineMove(q0, [0.5, -0.25, 0, 0.3, 0, -0.3, 0], [2.5, 2.5, 0, 2.5, 0, 2.5, 0], 1.2)
    tool_T_object = np.eye(4)
    tool_T_object[2, 3] = 0.03  # box centre 3 cm beyond the suction point, along the tool z axis
    T0 = arm.fk(q0).homogeneous @ tool_T_object
    obj = ObjectState("box", Pose(T0[:3, 3], T0[:3, :3]), held_by=("panda",),
                      tool_T_object={"panda": tool_T_object}, resting=False)
    ev = TimedEvent(release_time, "release", ("panda",), "box", 0, ReleaseData(0.0))
    # closed-form landing from the planned release state (reference at the release time)
    q, qd, _ = traj.at_time(release_time)
    T = arm.fk(q).homogeneous @ tool_T_object
    V = arm.jacobian(q) @ qd  # tool point [v; w] (world axes)
    r = T[:3, 3] - arm.fk(q).translation
    p, v = T[:3, 3], V[:3] + np.cross(V[3:], r)
    t_land = (v[2] + np.sqrt(v[2] ** 2 + 2 * G * (p[2] - target_z))) / G
    target = p + v * t_land + 0.5 * np.array([0, 0, -G]) * t_land**2
    plan = simple_plan(cell, {"panda": traj}, skill="toss", events=[ev],
                       prediction={"target_position": target.tolist()}, data={"object": "box"},
                       objects={"box": obj})
    return plan, target


def test_released_object_flies_ballistically(panda_cell):
    objects = "  box: {size: [0.06, 0.06, 0.06], mass: 0.3, held_by: panda}\n"
    task = parse_taskfile(task_text("panda", objects=objects, settle=1.0))
    plan, target = _toss_plan(panda_cell, release_time=0.5, target_z=0.1)
    res = run_sequence(task, panda_cell, plan)
    out = res.steps[0].outcome
    print(f"toss: landing error {out['landing_error_m'] * 1e3:.2f} mm vs the planned release state, "
          f"release at {out['released_at_s']:.3f} s")
    assert out["released_at_s"] == pytest.approx(0.5, abs=1.5e-3)
    assert out["landing_position"][2] == pytest.approx(0.1, abs=1e-9)
    # against the closed form from the measured release state: the flight is ballistic up to Bullet's
    # semi-implicit Euler bias ½ g dt t_f (≈ 1.7 mm for a 0.35 s flight)
    p0, v0 = np.array(out["release_position"]), np.array(out["release_velocity"])
    t_f = out["landing_time_s"] - out["released_at_s"]
    expected = p0 + v0 * t_f + 0.5 * np.array([0, 0, -G]) * t_f**2
    err = np.linalg.norm(np.array(out["landing_position"]) - expected)
    print(f"toss: flight time {t_f:.3f} s, landing vs closed form from the measured release: {err * 1e3:.2f} mm")
    assert err < 0.5 * G * 1e-3 * t_f + 2e-4
    assert np.linalg.norm(np.array(out["landing_position"])[:2] - expected[:2]) < 2e-4  # horizontal: exact
    assert np.allclose(out["landing_velocity"], v0 + np.array([0, 0, -G]) * t_f, atol=2e-2)
    # and against the plan (tracking + suction + flight)
    assert out["landing_error_m"] < 1e-3  # measured 0.36 mm


def test_resting_box_stays_put(panda_cell):
    objects = "  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.6, 0.0, 0.05]}}\n"
    fixtures = "  table: {kind: box, size: [0.5, 0.5, 0.02], pose: {position: [0.6, 0.0, -0.01]}}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures))
    with build_world(task, panda_cell) as world:
        p0, q0 = world.object_pose("parcel")
        for _ in range(1000):
            world.step()
        p1, q1 = world.object_pose("parcel")
        v, w = world.object_velocity("parcel")
    assert np.linalg.norm(p1 - p0) < 1e-4
    assert abs(abs(float(np.dot(q0, q1))) - 1.0) < 1e-6
    assert np.linalg.norm(v) < 1e-3 and np.linalg.norm(w) < 1e-2


def _box_of(world, body):
    """(half extents along the world axes of the body's bounding box, its centre, pose 4x4, mass) of a static
    box (a rigid body: PyBullet's collision-shape query covers multibodies only; a static body's box is exact)."""
    p, c = world.p, world.client
    lo, hi = (np.array(v) for v in p.getAABB(body, -1, physicsClientId=c))
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=c)
    return (hi - lo) / 2, (hi + lo) / 2, pose_matrix(pos, quat), p.getDynamicsInfo(body, -1, physicsClientId=c)[0]


def test_fixtures_are_the_scene_boxes_and_the_ground_is_below_the_lowest(panda_cell):
    """The simulation builds exactly impactctl.scene's boxes (the planner's decomposition, one of them turned
    0.5 rad about z: its bounding box pins its half extents) and its ground box, whose top face is at
    scene.ground_height; all static (mass 0)."""
    fixtures = ("  bin: {kind: container, size: [0.35, 0.3, 0.15], wall: 0.01,\n"
                "        pose: {position: [0.5, -0.4, -0.1], rpy: [0.0, 0.0, 0.5]}}\n"
                "  table: {kind: box, size: [0.4, 0.4, 0.02], pose: {position: [0.5, 0.3, -0.01]}}\n")
    task = parse_taskfile(task_text("panda", fixtures=fixtures))
    boxes = scene.scene_boxes(task.fixtures)
    with build_world(task, panda_cell) as world:
        bodies = [b for name in task.fixtures for b in world.fixtures[name]]
        assert len(bodies) == len(boxes) == 6
        for body, box in zip(bodies, boxes, strict=True):
            half, centre, pose, mass = _box_of(world, body)
            np.testing.assert_allclose(half, np.abs(box.pose[:3, :3]) @ np.asarray(box.half_extents), atol=1e-12)
            np.testing.assert_allclose(centre, box.pose[:3, 3], atol=1e-12)
            np.testing.assert_allclose(pose, box.pose, atol=1e-6)
            assert mass == 0.0
        assert world.ground_z == pytest.approx(-0.175) == scene.ground_height(task.fixtures)
        ground = scene.ground_box(world.ground_z)  # the planner's ground box, the same body here
        half, centre, pose, mass = _box_of(world, world.ground)
        np.testing.assert_allclose(half, ground.half_extents, atol=1e-12)
        np.testing.assert_allclose(centre, ground.pose[:3, 3], atol=1e-9)
        np.testing.assert_allclose(pose, ground.pose, atol=1e-9)
        assert mass == 0.0


def test_dual_arm_cell_is_tracked_with_one_stacked_qp(dual_cell):
    task = parse_taskfile(task_text("dual_panda", settle=0.0))
    amp = [0.4, -0.3, 0.4, 0.3, 0.4, 0.3, 0.4]
    trajs = {a: CosineMove(dual_cell.arms[a].home, amp, [3.0, 2.5, 3.0, 2.0, 3.0, 2.5, 3.0], 1.0)
             for a in dual_cell.arm_names}
    res = run_sequence(task, dual_cell, simple_plan(dual_cell, trajs))
    tr = res.steps[0].tracking
    print(f"dual_panda tracking: |e_q| <= {tr.max_position_error_rad:.2e} rad, |e_qd| <= "
          f"{tr.max_velocity_error_rad_s:.2e} rad/s, {res.ticks_per_s:.0f} ticks/s")
    assert res.steps[0].robots == ("left", "right")
    assert tr.max_position_error_rad <= 1e-3 and tr.max_velocity_error_rad_s <= 1e-2


class _Recorder:
    def __init__(self):
        self.ticks, self.events = [], []

    def on_tick(self, t, arm_states, refs, object_poses):
        self.ticks.append((t, {a: s[3].copy() for a, s in arm_states.items()}, set(refs), set(object_poses)))

    def on_event(self, t, event):
        self.events.append((t, event.kind))


def test_recorder_sees_every_tick_and_event(panda_cell):
    objects = "  box: {size: [0.06, 0.06, 0.06], mass: 0.3, held_by: panda}\n"
    task = parse_taskfile(task_text("panda", objects=objects, settle=0.0))
    plan, _ = _toss_plan(panda_cell, release_time=0.3, target_z=0.1)
    rec = _Recorder()
    progress = []
    res = run_sequence(task, panda_cell, plan, recorder=rec, progress=progress.append)
    assert len(rec.ticks) == res.ticks
    assert rec.events == [(pytest.approx(0.3, abs=1e-3), "release")]
    t, taus, refs, objs = rec.ticks[10]
    assert t == pytest.approx(0.010) and refs == {"panda"} and objs == {"box"}
    assert np.isfinite(taus["panda"]).all() and taus["panda"].shape == (7,)
    assert progress[-1] == 1.0 and all(0 <= x <= 1 for x in progress)


def test_nan_in_the_reference_is_a_tracking_error(panda_cell):
    from impactctl.errors import TrackingError

    class Broken(CosineMove):
        def at_time(self, t):
            q, qd, qdd = super().at_time(t)
            if t > 0.05:
                qdd = qdd * np.nan
            return q, qd, qdd

    task = parse_taskfile(task_text("panda", settle=0.0))
    traj = Broken(panda_cell.arms["panda"].home, [0.1] * 7, [2.0] * 7, 0.2)
    with pytest.raises(TrackingError) as info:
        run_sequence(task, panda_cell, simple_plan(panda_cell, {"panda": traj}))
    assert info.value.tick == 51 and info.value.constraint == "input"


class _TauLog:
    def __init__(self):
        self.rows = []

    def on_tick(self, t, arm_states, refs, object_poses):
        self.rows.append((t, *[x.copy() for x in arm_states["panda"]], object_poses["parcel"][1].copy()))

    def on_event(self, t, event):
        pass


def test_contact_event_adds_the_squeeze_feed_forward(panda_cell):
    """A pad pressed on a parcel's top face: τ − (M q̈ + h) = J_vᵀ F n after `contact`, and the first
    tool–object contact is detected."""
    import pinocchio as pin

    objects = "  parcel: {size: [0.1, 0.1, 0.1], mass: 0.5, pose: {position: [0.5, 0.0, 0.05]}}\n"
    fixtures = "  table: {kind: box, size: [0.4, 0.4, 0.02], pose: {position: [0.5, 0.0, -0.01]}}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures, settle=0.0))
    arm = panda_cell.arms["panda"]
    R = arm.fk(arm.home).rotation
    rng = np.random.default_rng(0)
    q_pre = arm.ik(pin.SE3(R, np.array([0.5, 0.0, 0.16])), rng, n_solutions=1, q_seed=arm.home)[0]
    q_on = arm.ik(pin.SE3(R, np.array([0.5, 0.0, 0.095])), rng, n_solutions=1, q_seed=q_pre)[0]  # 5 mm in
    traj = CosineMove(q_pre, (q_on - q_pre) / 2, [np.pi / 0.8] * 7, 1.4)  # reaches q_on at 0.8 s, stays
    traj_at = traj.at_time
    traj.at_time = lambda t: traj_at(min(t, 0.8)) if t < 0.8 else (q_on, np.zeros(7), np.zeros(7))
    F = 20.0
    ev = TimedEvent(0.9, "contact", ("panda",), "parcel", 0, ContactData(F, {"panda": np.array([0, 0, 1.0])}))
    log = _TauLog()
    plan = simple_plan(panda_cell, {"panda": traj}, skill="grab", events=[ev], data={"object": "parcel"})
    res = run_sequence(task, panda_cell, plan, recorder=log)
    commanded = []
    for t, q, qd, qdd, tau, _ in log.rows[::50]:
        ff = tau - (arm.mass_matrix(q) @ qdd + arm.nonlinear_effects(q, qd))
        if t < 0.9:
            assert np.allclose(ff, 0.0, atol=1e-3), t
            continue
        # force-regulated (impactctl.sim.squeeze): J_vᵀ (c n) with c = F + K_P (F - F_measured)
        Jn = arm.jacobian(q)[:3].T @ np.array([0, 0, -1.0])
        c = float(ff @ Jn / (Jn @ Jn))
        assert np.allclose(ff, c * Jn, atol=1e-3), t  # n turns with the (slightly pressed) parcel
        commanded.append(c)
    assert commanded[-1] == pytest.approx(F, rel=0.02)  # the measured force has reached F
    out = res.steps[0].outcome
    assert out["contact_times_s"]["panda"] < 0.85  # the pad touched the top face on the way down
    assert out["arrival_time_difference_s"] == 0.0


class _Segments:
    """Cosine blends between joint configurations: [(t0, t1, qa, qb), ...], holding the last one."""

    def __init__(self, legs):
        self.legs = legs
        self.duration = legs[-1][1]

    def at_time(self, t):
        for t0, t1, qa, qb in self.legs:
            if t <= t1:
                s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
                w = np.pi / (t1 - t0)
                d = (qb - qa) / 2
                return (qa + d * (1 - np.cos(np.pi * s)), d * w * np.sin(np.pi * s),
                        d * w * w * np.cos(np.pi * s))
        return self.legs[-1][3], np.zeros_like(self.legs[-1][3]), np.zeros_like(self.legs[-1][3])


@pytest.mark.parametrize("grasp", ["planned", "measured"])
def test_attach_event_picks_the_parcel_up(panda_cell, grasp):
    """Suction pick at the top face; a planned grasp far from the real one (here: the object frame turned
    by 180° about x) is made where the object is instead of yanking it into place."""
    import pinocchio as pin

    objects = "  parcel: {size: [0.1, 0.1, 0.1], mass: 0.5, pose: {position: [0.5, 0.0, 0.05]}}\n"
    fixtures = "  table: {kind: box, size: [0.4, 0.4, 0.02], pose: {position: [0.5, 0.0, -0.01]}}\n"
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures, settle=0.3))
    arm = panda_cell.arms["panda"]
    R = arm.fk(arm.home).rotation
    rng = np.random.default_rng(0)
    q_up = arm.ik(pin.SE3(R, np.array([0.5, 0.0, 0.25])), rng, n_solutions=1, q_seed=arm.home)[0]
    q_on = arm.ik(pin.SE3(R, np.array([0.5, 0.0, 0.10])), rng, n_solutions=1, q_seed=q_up)[0]
    traj = _Segments([(0.0, 0.8, q_up, q_on), (0.8, 0.9, q_on, q_on), (0.9, 1.7, q_on, q_up)])
    T_obj = np.eye(4)
    T_obj[:3, 3] = [0.5, 0.0, 0.05]
    tool_T_object = np.linalg.inv(arm.fk(q_on).homogeneous) @ T_obj  # grasp at the top face centre
    if grasp == "measured":
        tool_T_object = tool_T_object @ np.diag([1.0, -1.0, -1.0, 1.0])
    ev = TimedEvent(0.85, "attach", ("panda",), "parcel", 0, AttachData({"panda": tool_T_object}))
    plan = simple_plan(panda_cell, {"panda": traj}, skill="pick", events=[ev])
    res = run_sequence(task, panda_cell, plan)
    tr = res.steps[0].tracking
    print(f"pick: |e_q| <= {tr.max_position_error_rad:.2e} rad, |e_qd| <= {tr.max_velocity_error_rad_s:.2e} rad/s")
    # the hand never pushes on the parcel (suction at the tool point): measured 1.5e-4 / 1.7e-4 rad
    assert tr.max_position_error_rad < 5e-4
    assert res.steps[0].outcome["attached_at"] == grasp
    assert res.steps[0].outcome["attach_offset_m"] < 1e-3
    # the parcel now hangs at the tool: re-run the world to read its pose at the end
    from impactctl.sim import runner as rn

    seen = {}

    class Last:
        def on_tick(self, t, arm_states, refs, poses):
            seen["q"], seen["pos"] = arm_states["panda"][0], poses["parcel"][0]

        def on_event(self, t, e):
            pass

    rn.run_sequence(task, panda_cell, plan, recorder=Last())
    expected = (arm.fk(seen["q"]).homogeneous @ tool_T_object)[:3, 3]  # same position either way
    assert np.linalg.norm(seen["pos"] - expected) < 2e-3
    assert seen["pos"][2] > 0.15


@pytest.mark.parametrize("real_time", [False, True])
def test_real_time_paces_the_ticks_on_the_wall_clock(panda_cell, monkeypatch, real_time):
    """``sim.real_time``: after each tick the runner waits until the wall clock has caught up with the
    simulated time (a frozen fake clock makes every wait the tick's whole simulated time)."""
    import impactctl.sim.runner as runner

    waits: list[float] = []
    monkeypatch.setattr(runner.time, "perf_counter", lambda: 100.0)
    monkeypatch.setattr(runner.time, "sleep", waits.append)
    text = task_text("panda", settle=0.05).replace("sim: {settle_time_s: 0.05}",
                                                   f"sim: {{settle_time_s: 0.05, real_time: {str(real_time).lower()}}}")
    task = parse_taskfile(text)
    q0 = panda_cell.arms["panda"].home
    traj = CosineMove(q0, [0.1] * 7, [2.0] * 7, 0.05)
    res = run_sequence(task, panda_cell, simple_plan(panda_cell, {"panda": traj}))
    if not real_time:
        assert waits == []
        return
    assert len(waits) == res.ticks
    np.testing.assert_allclose(waits, 1e-3 * np.arange(1, res.ticks + 1), atol=1e-12)


def _touching(world):
    """The (arm, arm) pairs of links in contact after a collision pass (arm of link A, arm of link B)."""
    p = world.p
    p.performCollisionDetection(physicsClientId=world.client)
    owner = {h.body: name for name, h in world.arms.items()}
    return {(owner.get(pt[1]), owner.get(pt[2]))
            for pt in p.getContactPoints(physicsClientId=world.client)} - {(None, None)}


def test_the_arms_collide_with_each_other_and_never_with_themselves(dual_cell):
    """Each arm's own link pairs are filtered out of the broad phase, which leaves the collisions as PyBullet has
    them for a body's own links: none. Turning both arms' first joints towards each other brings them into
    contact; folding one arm deep into itself makes none."""
    task = parse_taskfile(task_text("dual_panda"))
    with build_world(task, dual_cell) as world:
        left, right = world.arms["left"], world.arms["right"]
        assert left.body != right.body
        links = tuple(range(-1, world.p.getNumJoints(left.body, physicsClientId=world.client)))  # the base first
        assert set(left.joints) | set(left.pad_links) <= set(links)
        assert _touching(world) == set()
        world.set_arm_state("left", [-1.2, 0.6, 0.0, -1.5, 0.0, 1.5, 0.785])
        world.set_arm_state("right", [1.2, 0.6, 0.0, -1.5, 0.0, 1.5, 0.785])
        assert _touching(world) == {("left", "right")}
        world.set_arm_state("right", dual_cell.arms["right"].home)
        world.set_arm_state("left", [0.0, 1.5, 0.0, -3.0, 0.0, 0.2, 0.785])  # folded: links 5-7 into links 0-1
        overlaps = [(a, b) for i, a in enumerate(links) for b in links[i + 2:]
                    if world.p.getClosestPoints(left.body, left.body, -0.01, a, b, physicsClientId=world.client)]
        assert len(overlaps) >= 5  # measured: 6 pairs of the arm's links more than 1 cm deep in each other ...
        assert _touching(world) == set()  # ... and no contact
