"""What a toss's release leaves clear: the braking leg, the parcel's flight against fixtures, box overlap."""

import numpy as np
import pinocchio as pin
import pytest

from impactctl.robot.collision import ContainerGeometry
from impactctl.skills.geometry import rpy_to_matrix
from impactctl.skills.toss_clearance import braking_stop, braking_trajectory, flight_clash, flight_poses, obb_overlap
from impactctl.types import JointState


def test_obb_overlap_matches_point_sampling():
    rng = np.random.default_rng(0)
    agree = 0
    for _ in range(200):
        R1, R2 = rpy_to_matrix(rng.uniform(-3, 3, 3)), rpy_to_matrix(rng.uniform(-3, 3, 3))
        h1, h2 = rng.uniform(0.02, 0.2, 3), rng.uniform(0.02, 0.2, 3)
        c1, c2 = rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3)
        pts = c1 + (rng.uniform(-1, 1, (4000, 3)) * h1) @ R1.T
        inside = bool(np.all(np.abs((pts - c2) @ R2) <= h2, axis=1).any())
        if inside:  # a sampled point of box 1 inside box 2: they overlap
            assert obb_overlap(c1, R1, h1, c2, R2, h2)
            agree += 1
    assert agree > 20
    eye = np.eye(3)
    h = np.full(3, 0.05)
    assert not obb_overlap(np.zeros(3), eye, h, np.array([0.1001, 0, 0]), eye, h)
    assert obb_overlap(np.zeros(3), eye, h, np.array([0.0999, 0, 0]), eye, h)
    # rotated 45 deg about z: the corner reaches 0.05 * sqrt(2) = 0.0707
    Rz = rpy_to_matrix([0, 0, np.pi / 4])
    assert obb_overlap(np.zeros(3), Rz, h, np.array([0.12, 0, 0]), eye, h)
    assert not obb_overlap(np.zeros(3), Rz, h, np.array([0.1215, 0, 0]), eye, h)


def test_braking_leg_decelerates_every_joint_to_rest_where_it_stops():
    a = np.array([15, 7.5, 10, 12.5, 15, 20, 20]) * 0.9
    state = JointState(np.linspace(-1, 1, 7), np.array([1.5, -0.8, 0.0, 2.0, -2.5, 0.3, 1.0]))
    traj = braking_trajectory(state, a)
    np.testing.assert_allclose(traj.start_state.q, state.q)
    np.testing.assert_allclose(traj.start_state.qd, state.qd)
    np.testing.assert_allclose(traj.end_state.qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.end_state.q, braking_stop(state, a), atol=1e-12)
    assert traj.duration == np.max(np.abs(state.qd) / a)
    ts = np.linspace(0, traj.duration, 400)
    _, qd, qdd = traj.at_time(ts)
    assert np.all(np.abs(qdd) <= a + 1e-9)
    assert np.all(qd * np.sign(state.qd) >= -1e-12)  # never reverses


def _bin() -> ContainerGeometry:
    # pose: the centre of the outer bounding box (bottom at z = 0, rim at z = 0.15)
    return ContainerGeometry("bin", np.array([0.3, 0.3, 0.15]), 0.01, pin.SE3(np.eye(3), np.array([0.8, 0.0, 0.075])))


def test_flight_into_a_container_clears_it_and_a_clipped_rim_is_named():
    size = np.array([0.08, 0.08, 0.08])
    target = np.array([0.8, 0.0, 0.15])  # the opening's centre at rim height

    def flight(v_xy: float, t: float):
        """A launch that lands at ``target`` after ``t`` with horizontal speed ``v_xy`` along x."""
        p0 = target - np.array([v_xy * t, 0.0, 0.0])
        p0[2] = target[2] + 0.5 * 9.81 * t**2 - 0.0  # v_z = 0 at release
        T = np.eye(4)
        T[:3, 3] = p0
        return flight_poses(T, np.array([v_xy, 0.0, 0.0, 0.0, 0.0, 0.0]), np.full(3, 1e-3), t - 0.005)

    steep = flight(0.3, 0.30)  # drops in nearly vertically
    assert flight_clash(steep, size, _bin().parts(), ground_z=0.0) is None
    flat = flight(3.0, 0.12)  # 0.36 m horizontal in 0.12 s, 7 cm drop: through the near wall
    clash = flight_clash(flat, size, _bin().parts(), ground_z=0.0)
    assert clash is not None and clash.what == "bin/wall-x"


def test_flight_below_the_ground_is_named():
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.3]
    fl = flight_poses(T, np.zeros(6), np.full(3, 1e-3), 0.25)  # falls 0.31 m: through z = 0
    clash = flight_clash(fl, np.full(3, 0.06), [], ground_z=0.0)
    assert clash is not None and clash.what == "the ground"


def _first_clash_per_sample(flight, size, parts, ground_z, margin):
    """The reference: every sample in time order, the ground first, then every part."""
    h = 0.5 * np.asarray(size, float) + margin
    for t, c, R in zip(flight.times, flight.positions, flight.rotations, strict=True):
        if c[2] - np.sum(h * np.abs(R[2, :])) < ground_z:
            return ("the ground", float(t))
        for name, psize, pose in parts:
            if obb_overlap(c, R, h, np.asarray(pose.translation), np.asarray(pose.rotation), 0.5 * psize):
                return (str(name), float(t))
    return None


def test_flight_clash_names_the_first_contact_in_time_as_a_per_sample_search_does():
    from impactctl.skills.toss_clearance import PARCEL_MARGIN_M

    rng = np.random.default_rng(3)
    parts = _bin().parts()
    seen = set()
    for _ in range(150):
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix(rng.uniform(-3, 3, 3))
        T[:3, 3] = [rng.uniform(0.3, 0.7), rng.uniform(-0.15, 0.15), rng.uniform(0.15, 0.45)]
        twist = np.concatenate([[rng.uniform(0.0, 2.5), rng.uniform(-0.5, 0.5), rng.uniform(-1.0, 2.0)],
                                rng.uniform(-6, 6, 3)])
        size = rng.uniform(0.04, 0.12, 3)
        fl = flight_poses(T, twist, np.array([1e-3, 2e-3, 3e-3]), rng.uniform(0.1, 0.5))
        ground_z = rng.uniform(-0.05, 0.1)
        got = flight_clash(fl, size, parts, ground_z=ground_z)
        want = _first_clash_per_sample(fl, size, parts, ground_z, PARCEL_MARGIN_M)
        assert (None if got is None else (got.what, got.time_s)) == want
        seen.add("none" if want is None else ("ground" if want[0] == "the ground" else "part"))
    assert seen == {"none", "ground", "part"}  # every outcome exercised


def test_braking_leaves_joints_at_rest_alone_and_stops_the_others():
    # a release state whose resting joints carry rounding noise (|q̇| ~ 1e-16): they must not be "braked"
    # at the full deceleration for the whole leg (that reversed them at 13.5 rad/s^2 in a simulated toss)
    qd = np.array([2.7e-16, 1.472, -5.6e-16, 1.78, 0.0, 2.07, -1.8e-11])
    a_max = np.array([13.5, 6.75, 9.0, 11.25, 13.5, 18.0, 18.0])
    traj = braking_trajectory(JointState(np.zeros(7), qd), a_max)
    t = np.linspace(0.0, traj.duration, 400)
    _, v, acc = traj.at_time(t)
    assert np.abs(v[:, [0, 2, 4, 6]]).max() < 1e-10 and np.abs(acc[:, [0, 2, 4, 6]]).max() == 0.0
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)
    assert traj.duration == pytest.approx(float(np.max(np.abs(qd) / a_max)), rel=1e-9)  # joint 4 stops last
    assert (np.abs(acc) <= a_max + 1e-9).all()


class _WallAt:
    """A held-parcel checker stub: joint 1 beyond ``q1`` is in collision with "bin/wall"."""

    def __init__(self, q1: float) -> None:
        self.q1 = q1

    def is_valid(self, q: np.ndarray) -> bool:
        return bool(q[0] < self.q1)

    def first_collision(self, q: np.ndarray) -> str | None:
        return None if self.is_valid(q) else "p <-> bin/wall"


def test_a_release_the_arm_can_only_arrive_at_through_a_wall_is_refused():
    from impactctl.robot import load_robot
    from impactctl.skills.pick import suction_grasp
    from impactctl.skills.toss_clearance import ReleaseClearance

    arm = load_robot("panda").arms["panda"]
    size = np.array([0.08, 0.08, 0.08])
    clearance = ReleaseClearance(arm, "panda", _WallAt(0.5), None, [], 0.0, size, np.full(3, 1e-3),
                                 suction_grasp(size), 0.9 * arm.limits.a_max, 0.0, 0.5)
    q = np.asarray(arm.home, dtype=float).copy()
    q[0] = 0.45
    qd = np.zeros(7)
    qd[0] = -2.0  # it came from q1 = 0.45 + 2 t: inside the wall 25 ms before the release
    why = clearance.refusal(JointState(q, qd), np.eye(4), np.zeros(6), 0.3)
    assert why == "the arm cannot arrive at the release state: 25 ms before it p <-> bin/wall"
    qd[0] = 2.0  # it came from the free side
    assert clearance._arrival_refusal(JointState(q, qd)) is None


def test_obb_overlaps_answers_as_obb_overlap_per_box():
    from impactctl.skills.toss_clearance import obb_overlaps

    rng = np.random.default_rng(6)
    c1 = rng.uniform(-0.15, 0.15, (300, 3))
    R1 = np.stack([rpy_to_matrix(rng.uniform(-3, 3, 3)) for _ in range(300)])
    R1[:20] = np.eye(3)  # axis-aligned with the other box: parallel edges, vanishing cross products
    h1, h2 = np.array([0.05, 0.04, 0.03]), np.array([0.1, 0.02, 0.08])
    for R2 in (np.eye(3), rpy_to_matrix([0.3, -1.1, 2.0])):
        got = obb_overlaps(c1, R1, h1, np.zeros(3), R2, h2)
        want = [obb_overlap(c, R, h1, np.zeros(3), R2, h2) for c, R in zip(c1, R1, strict=True)]
        assert got.tolist() == want
        assert 30 < sum(want) < 270  # both answers exercised


def test_arm_hits_parcel_names_the_first_link_a_per_link_search_names():
    """The probe (every link against the parcel in one pinocchio query) against coal.collide per link and sample."""
    import coal

    from impactctl.robot import load_robot
    from impactctl.robot.collision import CollisionChecker
    from impactctl.skills.toss_clearance import AFTER_RELEASE_S, PARCEL_MARGIN_M, FlightSample, arm_hits_parcel
    from impactctl.steering.trajectory import Trajectory

    cell = load_robot("panda")
    arm = cell.arms["panda"]
    checker = CollisionChecker(cell)
    geom, model = checker.geometry, checker.model
    links = [k for k, o in enumerate(geom.geometryObjects) if o.parentJoint != 0]
    size = np.array([0.1, 0.08, 0.06])
    box = coal.Box(*(size + 2 * PARCEL_MARGIN_M))
    leg = braking_trajectory(JointState(arm.home, np.array([0.8, -0.5, 0.3, 0.6, -0.4, 0.9, 0.2])), arm.limits.a_max)
    assert isinstance(leg, Trajectory)
    times = np.linspace(0.0, max(AFTER_RELEASE_S, leg.duration), 30)
    Q = leg.at_time(np.minimum(times, leg.duration))[0]
    tool = np.array([arm.fk(q).translation for q in Q])
    rng = np.random.default_rng(7)
    outcomes = set()
    for _ in range(40):
        positions = tool + rng.normal(0.0, 0.12, 3) + np.outer(times, rng.normal(0.0, 0.5, 3))
        rotations = np.stack([rpy_to_matrix(rng.uniform(-3, 3, 3))] * times.size)
        flight = FlightSample(times, positions, rotations)
        held = positions + 1.0  # far from every sample: only the link tests decide
        got = arm_hits_parcel(checker, ["panda"], leg, flight, size, held, np.tile([0.0, 0.0, 1.0], (times.size, 1)))
        want = None
        data, gdata = model.createData(), pin.GeometryData(geom)
        for t, q, c, R in zip(times, Q, positions, rotations, strict=True):
            pin.updateGeometryPlacements(model, data, geom, gdata, q)
            for i in links:
                M = gdata.oMg[i]
                if coal.collide(geom.geometryObjects[i].geometry, coal.Transform3s(M.rotation, M.translation), box,
                                coal.Transform3s(R, c), coal.CollisionRequest(), coal.CollisionResult()):
                    want = (geom.geometryObjects[i].name, float(t))
                    break
            if want is not None:
                break
        assert (None if got is None else (got.what, got.time_s)) == want
        outcomes.add(want is None)
    assert outcomes == {True, False}
