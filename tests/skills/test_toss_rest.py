"""Where a tossed parcel comes to rest (toss_rest): the drop and slide after the landing, the walls and the
parcels already there that stop it, the refusal of landings that would leave the container, and the skill
choosing only releases whose parcel is predicted to stay in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills import toss_probe, toss_rest
from impactctl.skills.base import ObjectState, Pose, SkillContext, WorldState
from impactctl.skills.geometry import se3_to_matrix
from impactctl.skills.toss import TossSkill
from impactctl.skills.toss_outcome import TossMonitor
from impactctl.skills.toss_rest import Obstacle, RestCheck, predict_rest
from impactctl.spatial import rpy_to_matrix
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

G = 9.81
SIZE = np.array([0.08, 0.06, 0.05])
BIN = {"kind": "container", "size": [0.44, 0.44, 0.12], "wall": 0.01, "pose": {"position": [0.0, 0.0, 0.06]}}


def _fixtures(**extra: dict) -> dict:
    task = parse_taskfile(f"""
cell: panda
objects: {{p: {{size: {SIZE.tolist()}, mass: 0.3, pose: {{position: [0.1, 1.1, 0.025]}}}}}}
fixtures: {{bin: {BIN}, table: {{kind: box, size: [0.4, 0.4, 0.02], pose: {{position: [0.0, 1.0, -0.01]}}}}}}
steps: [{{skill: move, robot: panda, q: [0, 0, 0, -2, 0, 2, 0.785]}}]
""".replace("'", '"'))
    return dict(task.fixtures, **extra)


def test_a_landing_on_open_ground_drops_then_slides_v2_over_2_mu_g():
    fixtures = _fixtures()
    p, v = np.array([0.0, 1.0, 0.12]), np.array([1.5, 0.0, -2.0])
    pred = predict_rest(p, v, np.eye(3), SIZE, 0.6, fixtures)
    z_rest = 0.025  # on the table top (z = 0) under the landing
    t_drop = (math.sqrt(4.0 + 2 * G * (0.12 - z_rest)) - 2.0) / G
    expected = 0.0 + 1.5 * t_drop + 1.5**2 / (2 * 0.6 * G)
    assert pred.container is None and pred.stop is None
    assert pred.rest[0] == pytest.approx(expected, abs=1e-9)
    assert pred.rest[1] == pytest.approx(1.0) and pred.rest[2] == pytest.approx(z_rest)
    assert pred.touchdown[0] == pytest.approx(1.5 * t_drop, abs=1e-9)


def test_the_wall_stops_the_slide_with_the_footprint_touching_its_inside():
    pred = predict_rest(np.array([0.1, 0.0, 0.12]), np.array([1.6, 0.0, -2.5]), np.eye(3), SIZE, 0.6, _fixtures())
    assert pred.container is not None and pred.container.name == "bin"
    assert pred.stop is not None and pred.stop.what == "bin"
    assert pred.rest[0] == pytest.approx(0.21 - 0.04, abs=1e-9)  # inner half 0.21, parcel half length 0.04
    assert pred.rest[2] == pytest.approx(0.01 + 0.025)  # on the container's floor
    x = pred.rest[0] - pred.touchdown[0]
    assert pred.stop.speed == pytest.approx(math.sqrt(1.6**2 - 2 * 0.6 * G * x), rel=1e-9)


def test_a_fast_landing_near_the_far_wall_is_refused_a_slow_one_is_not():
    check = RestCheck(SIZE, 0.6, _fixtures())
    fast = check.refusal(np.array([0.1, 0.0, 0.12]), np.array([1.7, 0.0, -1.0]), np.eye(3))
    assert fast is not None and fast.startswith(toss_rest.REFUSAL) and "wall of bin" in fast
    assert check.refusal(np.array([0.1, 0.0, 0.12]), np.array([0.5, 0.0, -1.0]), np.eye(3)) is None
    # the same fast landing on open ground is no container's business
    assert check.refusal(np.array([0.0, 1.0, 0.12]), np.array([1.7, 0.0, -1.0]), np.eye(3)) is None


def test_a_parcel_in_the_way_stops_the_slide_and_a_fast_meeting_is_refused():
    lying = Obstacle("q", np.array([[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0.035], [0, 0, 0, 1.0]]), SIZE)
    check = RestCheck(SIZE, 0.6, _fixtures(), [lying])
    p = np.array([-0.1, 0.0, 0.12])
    pred = check.predict(p, np.array([1.6, 0.0, -2.5]), np.eye(3))
    assert pred.stop is not None and pred.stop.what == "q"
    assert pred.rest[0] < 0.1 - 0.08 + toss_rest.PATH_STEP_M  # stopped short of it, not through it
    why = check.refusal(p, np.array([1.6, 0.0, -2.5]), np.eye(3))
    assert why is not None and "would meet q" in why
    slow = np.array([1.2, 0.0, -2.5])  # meets it at 0.7 m/s, under the ramp's bound (0.91 m/s)
    assert check.predict(p, slow, np.eye(3)).stop is not None and check.refusal(p, slow, np.eye(3)) is None


def test_the_monitor_follows_the_parcel_to_rest_after_the_landing():
    mon = TossMonitor("p", [0.3, 0.0, 0.12], predicted_rest=[0.5, 0.0, 0.035])
    mon.on_release(0.0, [0.0, 0.0, 0.4], [1.0, 0.0, 0.0])
    dt, t, x, v = 1e-3, 0.0, 0.0, 1.0
    z, vz = 0.4, 0.0
    while z > 0.035:  # flight and drop
        t += dt
        z, vz, x = z + vz * dt - 0.5 * G * dt * dt, vz - G * dt, x + v * dt
        mon.update(t, np.array([x, 0.0, max(z, 0.035)]), np.array([v, 0.0, vz]))
    assert mon.landed and not mon.done  # landed at the plane, still sliding
    while v > 0.0:  # the slide
        t += dt
        v = max(v - 0.6 * G * dt, 0.0)
        x += v * dt
        mon.update(t, np.array([x, 0.0, 0.035]), np.array([v, 0.0, 0.0]), omega=np.zeros(3))
    assert not mon.done  # still for less than the hold time
    for _ in range(200):
        t += dt
        mon.update(t, np.array([x, 0.0, 0.035]), np.zeros(3), omega=np.zeros(3))
    out = mon.result()
    assert mon.done and out.rest_position is not None
    assert out.rest_position[0] == pytest.approx(x)
    assert out.rest_error_m == pytest.approx(abs(x - 0.5), abs=1e-12)
    assert out.landing_position[2] == pytest.approx(0.12)  # the landing is still the plane crossing


TASK = """
cell: panda
objects:
  parcel: {size: [0.08, 0.06, 0.05], mass: 0.3, held_by: panda}
  lying: {size: [0.08, 0.06, 0.05], mass: 0.3, pose: {position: [-0.08, 0.78, 0.035]}}
fixtures:
  bin: {kind: container, size: [0.44, 0.44, 0.12], wall: 0.01, pose: {position: [0.063, 0.717, 0.06]}}
steps:
  - {skill: toss, robot: panda, object: parcel, target: {position: [0.063, 0.717, 0.12]}, tolerance_m: 0.05,
     objective: cycle}
  - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
"""


def _plan(monkeypatch: pytest.MonkeyPatch, rest_model: bool, bound: bool = False) -> tuple:
    """The toss's plan and the rest check's verdict on each of its candidates (``rest_model=False``: the skill
    plans as if the check let everything through; the verdicts are still recorded; ``bound``: the verdicts of
    the energy bound alone, its refusals not settled in the contact simulation)."""
    cell = load_robot("panda")
    task = parse_taskfile(TASK)
    arm = cell.arms["panda"]
    grasp = np.eye(4)
    grasp[2, 3] = 0.025
    q = np.array([0.0, 0.1, 0.0, -2.2, 0.0, 2.3, 0.785])  # above a table in front of the arm
    T = se3_to_matrix(arm.fk(q)) @ grasp
    lying = np.asarray(task.objects["lying"].pose.position, float)
    world = WorldState(0.0, {"panda": JointState(q)},
                       {"parcel": ObjectState("parcel", Pose(T[:3, 3], T[:3, :3]), ("panda",), {"panda": grasp},
                                              resting=False),
                        "lying": ObjectState("lying", Pose(lying))})
    verdicts: dict[tuple, str | None] = {}
    real = RestCheck.refusal

    def recording(self: RestCheck, p: np.ndarray, v: np.ndarray, R: np.ndarray) -> str | None:
        if bound:
            self = RestCheck(self.size, self.friction, self.fixtures, self.obstacles, self.wall_fraction,
                             self.object_fraction, self.body, settling=False)
        why = real(self, p, v, R)
        verdicts[tuple(np.round(p, 9))] = why
        return why if rest_model else None

    with monkeypatch.context() as m:
        m.setattr(RestCheck, "refusal", recording)
        plan = TossSkill().plan(task.steps[0], SkillContext(cell, task, world, 0, np.random.default_rng(0)))
    chosen = [verdicts.get(tuple(np.round(c["predicted_landing_position"], 9)), "unchecked")
              for c in plan.via_points[0].candidate_predictions]
    return plan, chosen


def test_the_toss_keeps_only_releases_whose_parcel_stays_in_the_container(monkeypatch):
    plan, chosen = _plan(monkeypatch, rest_model=True)
    assert chosen and all(why is None for why in chosen)
    assert not any("come to rest" in w for w in plan.warnings)
    rest = np.asarray(plan.prediction["predicted_rest_position"])
    assert np.all(np.abs(rest[:2] - [0.063, 0.717]) <= 0.21 - 0.03)  # inside the container's walls
    assert plan.objects_after["parcel"].pose.position == pytest.approx(rest)  # where the next steps see it


def test_without_the_rest_model_the_quickest_release_would_meet_a_wall_or_parcel_faster_than_the_bound(monkeypatch):
    _, chosen = _plan(monkeypatch, rest_model=False, bound=True)
    assert any(why is not None and why.startswith(toss_rest.REFUSAL) for why in chosen)


# the touchdown's rebound: the parcel of benchmarks/throughput.py --seed 4's first toss into a container, at
# its landing (position relative to the container's centre, velocity, orientation; restitution 0.1)
MASS = 0.3
BODY = toss_rest.Body(tuple(SIZE.tolist()), MASS, tuple((MASS / 12 * np.array(
    [SIZE[1] ** 2 + SIZE[2] ** 2, SIZE[0] ** 2 + SIZE[2] ** 2, SIZE[0] ** 2 + SIZE[1] ** 2])).tolist()), 0.6, 0.1)
EDGE_LANDING = (np.array([0.017, -0.073, 0.12]), np.array([-1.10, 1.33, -3.20]))
EDGE_RPY = [0.296, -0.630, 1.161]  # tilted 39° from lying on a face


def test_an_edge_touchdown_rebounds_far_above_the_restitution_a_flat_one_does_not():
    p, v = EDGE_LANDING
    flat = toss_rest.touchdown_rebound(BODY, p, v, np.eye(3), 0.01)
    edge = toss_rest.touchdown_rebound(BODY, p, v, rpy_to_matrix(EDGE_RPY), 0.01)
    impact = math.sqrt(3.2**2 + 2 * G * (0.12 - 0.01 - 0.025))  # [m/s] down at the floor, 3.45
    assert np.max(flat.velocities[:, 2]) < 0.6  # 0.48 measured (restitution 0.1: 0.35)
    assert np.max(edge.velocities[:, 2]) > 0.35 * impact  # 1.38 measured: the rotation turned back up
    assert np.max(edge.positions[:, 2]) > 0.12  # the CoM rises over the rim's height in the open


def test_a_landing_whose_rebound_rises_over_the_rim_at_a_wall_is_refused():
    p, v = EDGE_LANDING
    R = rpy_to_matrix(EDGE_RPY)
    assert RestCheck(SIZE, 0.6, _fixtures()).refusal(p, v, R) is None  # the slide alone stops short of the wall
    why = RestCheck(SIZE, 0.6, _fixtures(), body=BODY).refusal(p, v, R)
    assert why is not None and why.startswith(toss_rest.REFUSAL) and "rebound" in why and "wall of bin" in why
    assert RestCheck(SIZE, 0.6, _fixtures(), body=BODY).refusal(p, v, np.eye(3)) is None  # landing flat: no


def test_rest_check_computes_the_rebound_with_the_task_files_parcel():
    task = parse_taskfile("""
cell: panda
objects: {p: {size: [0.08, 0.06, 0.05], mass: 0.3, restitution: 0.2, friction: 0.5,
              pose: {position: [0.1, 1.1, 0.025]}}}
steps: [{skill: move, robot: panda, q: [0, 0, 0, -2, 0, 2, 0.785]}]
""")
    check = toss_rest.rest_check(task.fixtures, task.objects, {}, "p")
    assert check.body == toss_rest.Body((0.08, 0.06, 0.05), 0.3, task.objects["p"].principal_inertia(), 0.5, 0.2)


def test_a_touchdown_does_not_depend_on_the_touchdowns_computed_before_it():
    p, v = EDGE_LANDING
    R = rpy_to_matrix(EDGE_RPY)
    first = toss_rest.touchdown_rebound(BODY, p, v, R, 0.01)
    toss_rest.touchdown_rebound(BODY, np.array([0.0, 0.0, 0.12]), np.array([1.0, 0.0, -2.0]), np.eye(3), 0.01)
    again = toss_rest.touchdown_rebound(BODY, p, v, R, 0.01)
    assert np.array_equal(first.positions, again.positions) and np.array_equal(first.velocities, again.velocities)


def test_the_touchdowns_client_is_never_pybullets_default_one():
    """Calls that name no client go to client 0, the simulation's: the rest check's own client stays off it."""
    from impactctl.sim import pybullet_

    p = pybullet_.load()
    toss_rest.touchdown_rebound(BODY, *EDGE_LANDING, np.eye(3), 0.01)
    probe = toss_probe._Probe._client
    assert probe is not None and probe != 0 and p.isConnected(physicsClientId=probe)
    sim = p.connect(p.DIRECT)  # the next client a simulation opens takes a free id; 0 whenever 0 is free
    try:
        assert sim != probe
        assert p.isConnected(physicsClientId=0)
    finally:
        p.disconnect(physicsClientId=sim)


# the settling probe: a landing the energy bound refuses is settled in the contact simulation
def _bin_parts() -> list:
    from impactctl import scene

    return [b for b in scene.scene_boxes(_fixtures()) if b.fixture == "bin"]


def _lying_at(x: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, 0.035]  # on the container's floor (top at 0.01)
    return T


def test_a_wall_meeting_the_bound_refuses_is_let_through_when_the_parcel_settles_inside():
    p, v = np.array([0.1, 0.0, 0.12]), np.array([1.7, 0.0, -1.0])  # meets the far wall low, at 1.7 m/s
    assert RestCheck(SIZE, 0.6, _fixtures()).refusal(p, v, np.eye(3)) is not None  # the bound: 1.29 m/s at most
    assert RestCheck(SIZE, 0.6, _fixtures(), body=BODY).refusal(p, v, np.eye(3)) is None
    run = toss_probe.settle(BODY, p, v, np.eye(3), _bin_parts())
    assert run.still and abs(run.positions[-1][0]) < 0.21 - 0.025  # at rest inside the walls
    assert np.max(run.positions[:, 2]) < 0.12  # the CoM never rose above the landing plane


def test_a_parcel_meeting_the_wall_with_its_cog_near_the_rim_is_still_refused():
    p, v = np.array([0.1, 0.0, 0.12]), np.array([3.5, 0.0, -0.5])  # meets the wall before the floor
    why = RestCheck(SIZE, 0.6, _fixtures(), body=BODY).refusal(p, v, np.eye(3))
    assert why is not None and why.startswith(toss_rest.REFUSAL) and "in the contact simulation" in why
    assert "rises to" in why and "at a wall of bin" in why


def test_settling_problem_names_what_keeps_a_landing_from_staying_in():
    box = toss_rest.container_under(np.array([0.0, 0.0, 0.05]), _fixtures())
    assert box is not None
    k = 5
    inside = np.tile([0.0, 0.0, 0.035], (k, 1))

    def run(positions: np.ndarray, still: bool = True, ends: dict | None = None) -> toss_probe.Settling:
        return toss_probe.Settling(positions, np.zeros((k, 3)), np.tile(np.eye(3), (k, 1, 1)), ends or {}, still)

    assert toss_rest.settling_problem(box, run(inside), SIZE, 0.025) is None
    assert "come to rest" in str(toss_rest.settling_problem(box, run(inside, still=False), SIZE, 0.025))
    assert "q comes to rest outside" in str(toss_rest.settling_problem(
        box, run(inside, ends={"q": np.array([0.3, 0.0, 0.035])}), SIZE, 0.025))
    at_wall = inside.copy()
    at_wall[2] = [0.21 - 0.04, 0.0, 0.01 + 0.09]  # footprint at the wall, CoM 0.09 over the floor
    assert "rises to 0.090 m" in str(toss_rest.settling_problem(box, run(at_wall), SIZE, 0.025))
    assert toss_rest.settling_problem(box, run(at_wall), SIZE, 0.015) is None  # under rim − margin
    mid = inside.copy()
    mid[2] = [0.0, 0.0, 0.01 + 0.1]  # as high, away from the walls: no harm
    assert toss_rest.settling_problem(box, run(mid), SIZE, 0.025) is None


def test_a_lying_parcel_is_a_body_the_landing_pushes_not_a_wall():
    p = np.array([-0.1, 0.0, 0.12])
    slow = toss_probe.settle(BODY, p, np.array([1.6, 0.0, -2.5]), np.eye(3), _bin_parts(),
                             [toss_probe.Lying("q", BODY, _lying_at(0.1))])
    assert slow.still and slow.lying_ends["q"][0] == pytest.approx(0.1, abs=1e-3)  # stopped short of it
    fast = toss_probe.settle(BODY, p, np.array([2.5, 0.0, -1.0]), np.eye(3), _bin_parts(),
                             [toss_probe.Lying("q", BODY, _lying_at(0.1))])
    assert fast.still and fast.lying_ends["q"][0] > 0.1 + 0.02  # pushed on towards the wall
    assert fast.positions[-1][0] < fast.lying_ends["q"][0] - 0.07  # behind it, not through it
    again = toss_probe.settle(BODY, p, np.array([2.5, 0.0, -1.0]), np.eye(3), _bin_parts(),
                              [toss_probe.Lying("q", BODY, _lying_at(0.1))])
    assert np.array_equal(fast.positions, again.positions)  # the probe's world is reset for every call


def test_a_parcel_put_at_its_landing_orientation_lies_on_its_face_nearest_down():
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix([0.3, -0.2, 0.5])
    T[:3, 3] = [0.0, 0.0, 0.05]
    flat = toss_probe.lying_flat(T, SIZE)
    assert np.allclose(np.abs(flat[2, :3]), [0.0, 0.0, 1.0])  # the 0.05 m edge vertical
    assert np.allclose(flat[:3, :3].T @ flat[:3, :3], np.eye(3))
    low = 0.05 - float(np.abs(T[2, :3]) @ (SIZE / 2))
    assert flat[2, 3] - 0.025 == pytest.approx(low, abs=1e-12)  # its lowest point where it was
    assert flat[:2, 3] == pytest.approx(T[:2, 3])


def test_rest_check_gives_the_parcels_lying_there_their_bodies():
    task = parse_taskfile(TASK)
    world = {"lying": ObjectState("lying", Pose(np.asarray(task.objects["lying"].pose.position, float)))}
    check = toss_rest.rest_check(task.fixtures, task.objects, world, "parcel")
    assert [ob.name for ob in check.obstacles] == ["lying"]
    assert check.obstacles[0].body == toss_rest.body_of(task.objects["lying"])


def test_a_non_finite_landing_is_refused_before_any_simulation():
    """NaN/inf from upstream must not reach PyBullet (which passes them silently): refused where it enters."""
    check = RestCheck(np.array([0.1, 0.1, 0.1]), 0.5, {})
    for bad in (np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0])):
        why = check.refusal(np.array([0.5, 0.0, 0.1]), bad, np.eye(3))
        assert why is not None and why.startswith(toss_rest.REFUSAL) and "non-finite" in why


def test_the_probes_static_boxes_are_built_as_the_simulations_and_settle_alike(monkeypatch):
    """The settling probe builds the container as the simulation builds fixtures (rigid bodies,
    impactctl.sim.world.STATIC_RIGID); a multibody box is the same physics to the bit: landings among walls and
    lying parcels settle identically either way (so the probe's verdicts do not hang on the choice)."""
    import impactctl.sim.world as world

    rng = np.random.default_rng(3)
    lying = [toss_probe.Lying("other", BODY, _lying_at(-0.1))]
    for _ in range(4):
        p = np.array([rng.uniform(-0.05, 0.12), rng.uniform(-0.05, 0.05), 0.12])
        v = np.array([rng.uniform(0.5, 2.5), rng.uniform(-0.5, 0.5), rng.uniform(-2.5, -0.5)])
        runs = []
        for rigid in (True, False):
            monkeypatch.setattr(world, "STATIC_RIGID", rigid)
            runs.append(toss_probe.settle(BODY, p, v, np.eye(3), _bin_parts(), lying))
        a, b = runs
        assert a.still == b.still
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
        assert np.array_equal(a.rotations, b.rotations)
        assert a.lying_ends.keys() == b.lying_ends.keys()
        assert all(np.array_equal(a.lying_ends[k], b.lying_ends[k]) for k in a.lying_ends)
