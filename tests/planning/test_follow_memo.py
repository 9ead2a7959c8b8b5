"""The carry's follow memo (impactctl.planning.carry.FollowMemo): a carry that replays arms' paths from the memo
is the carry planned without it, bit for bit, and leaves the generator where that one does."""

from __future__ import annotations

import numpy as np
import pytest
from twoarm import ARMS, grabbed

from impactctl.planning.carry import CarryResult, FollowMemo, carry
from impactctl.types import JointState


@pytest.fixture(scope="module")
def setup():
    grab = grabbed()
    goal = grab.T0.copy()
    goal[2, 3] += 0.1
    starts = [(JointState(q), grab.grasps(q)) for q in grab.contacts[:2]]
    return grab.cell, grab.T0, goal, starts


def _same(a: CarryResult, b: CarryResult) -> None:
    assert a.duration == b.duration and a.max_velocity_ratio == b.max_velocity_ratio
    assert a.max_acceleration_ratio == b.max_acceleration_ratio
    np.testing.assert_array_equal(a.q_samples, b.q_samples)
    np.testing.assert_array_equal(a.trajectory.segments[0].coeffs, b.trajectory.segments[0].coeffs)


def test_a_replayed_carry_is_the_carry_planned_anew(setup):
    cell, T0, goal, starts = setup
    start, G = starts[0]
    rng_plain, rng_memo = np.random.default_rng(5), np.random.default_rng(5)
    plain = carry(cell, ARMS, G, start, T0, goal, rng=rng_plain)
    memo = FollowMemo()
    first = carry(cell, ARMS, G, start, T0, goal, rng=rng_memo, memo=memo)
    kept = len(memo.paths)
    assert kept > 0 and kept % 2 == 0  # one path per arm and attempt (the limits halved after an attempt)
    replayed = carry(cell, ARMS, G, start, T0, goal, rng=rng_memo, memo=memo)
    assert len(memo.paths) == kept  # every path replayed
    _same(plain, first)
    _same(plain, replayed)
    plain_again = carry(cell, ARMS, G, start, T0, goal, rng=rng_plain)
    _same(plain_again, replayed)
    assert rng_plain.bit_generator.state == rng_memo.bit_generator.state


def test_carries_from_other_starts_do_not_take_each_others_paths(setup):
    cell, T0, goal, starts = setup
    memo = FollowMemo()
    sizes = []
    for start, G in starts:
        with_memo = carry(cell, ARMS, G, start, T0, goal, rng=np.random.default_rng(0), memo=memo)
        _same(carry(cell, ARMS, G, start, T0, goal, rng=np.random.default_rng(0)), with_memo)
        sizes.append(len(memo.paths))
    assert len({start.q.tobytes() for start, _ in starts}) == 2
    assert sizes[1] > sizes[0]  # the second start's paths are its own


def test_the_object_motion_is_sampled_once_per_motion(setup):
    cell, T0, goal, starts = setup
    memo = FollowMemo()
    (start0, G0), (start1, G1) = starts
    first = carry(cell, ARMS, G0, start0, T0, goal, rng=np.random.default_rng(0), memo=memo)
    sampled = len(memo.motions)
    assert sampled >= 1  # one motion per attempt (the Cartesian limits halved after an attempt too fast)
    second = carry(cell, ARMS, G1, start1, T0, goal, rng=np.random.default_rng(0), memo=memo)
    assert second.limits == first.limits
    assert len(memo.motions) == sampled  # the other start carries the object along the same motions
    for res in (first, second):
        (motion,) = [m for key, m in memo.motions.items() if key[4] == res.limits]
        np.testing.assert_array_equal(res.times, motion.times)
        np.testing.assert_array_equal(res.object_poses, np.array(motion.poses))
        np.testing.assert_array_equal(motion.poses[-1], goal)  # the last sample lands on the goal exactly
    higher = goal.copy()
    higher[2, 3] += 0.05
    carry(cell, ARMS, G0, start0, T0, higher, rng=np.random.default_rng(0), memo=memo)
    assert len(memo.motions) > sampled  # another goal: its own motions


def test_the_followers_iterates_are_those_of_the_textbook_minimum_norm_step(setup):
    """The follower's Gauss-Newton (carry._follow_ik, its products written with ndarray.dot) lands on the
    configuration and Jacobian of the textbook iteration q <- q + Jᵀ (J Jᵀ)⁻¹ e, bit for bit."""
    import pinocchio as pin

    from impactctl.planning.carry import _follow_ik
    from impactctl.robot.ik import min_norm_step
    from impactctl.spatial import se3_to_matrix

    arm = setup[0].arms[ARMS[0]]
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def textbook(T: np.ndarray, q_prev: np.ndarray, qd_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        q = q_prev + 0.01 * qd_prev
        for _ in range(30):
            pin.computeJointJacobians(arm.model, arm.data, q)
            M = pin.updateFramePlacement(arm.model, arm.data, arm.tool_frame_id)
            J = pin.getFrameJacobian(arm.model, arm.data, arm.tool_frame_id, world).copy()
            e = np.concatenate([T[:3, 3] - M.translation, pin.log3(T[:3, :3] @ M.rotation.T)])
            if float(e @ e) < 1e-20:
                break
            q = q + min_norm_step(J, e)
        else:
            return None
        return None if (q < arm.limits.q_min).any() or (q > arm.limits.q_max).any() else (q, J)

    rng = np.random.default_rng(7)
    found = 0
    for _ in range(200):
        q = rng.uniform(0.9 * arm.limits.q_min, 0.9 * arm.limits.q_max)
        qd = rng.normal(0.0, 0.5, arm.nq)
        T = se3_to_matrix(arm.fk(q + 0.01 * qd + rng.normal(0.0, 1e-3, arm.nq)))
        expected, got = textbook(T, q, qd), _follow_ik(arm, T, q, qd, 0.01)
        assert (expected is None) == (got is None)
        if got is not None:
            found += 1
            np.testing.assert_array_equal(got[0], expected[0])
            np.testing.assert_array_equal(got[1], expected[1])
    assert found > 190
