"""IK round trips on random reachable poses, and joint velocities for tool twists."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest

from impactctl.errors import RobotModelError
from impactctl.robot import load_robot
from impactctl.robot.ik import TwistSolution


@pytest.fixture(scope="module")
def arm():
    return load_robot("dual_panda").arms["left"]  # a rotated, displaced base: the harder case


def test_ik_round_trip_200_poses(arm):
    rng = np.random.default_rng(2024)
    n_poses, found, multi, n_solutions = 200, 0, 0, 0
    t0 = time.perf_counter()
    for _ in range(n_poses):
        q_true = rng.uniform(arm.limits.q_min, arm.limits.q_max)
        target = arm.fk(q_true)
        sols = arm.ik(target, rng, n_solutions=2, max_restarts=20)
        found += bool(sols)
        multi += len(sols) >= 2
        n_solutions += len(sols)
        for q in sols:
            err = pin.log6(arm.fk(q).actInv(target)).vector
            assert np.abs(err[:3]).max() < 1e-6 and np.abs(err[3:]).max() < 1e-6
            assert np.all(q >= arm.limits.q_min) and np.all(q <= arm.limits.q_max)
        for a in range(len(sols)):
            for b in range(a + 1, len(sols)):
                assert np.abs(sols[a] - sols[b]).max() >= 1e-2  # deduplicated
    elapsed = time.perf_counter() - t0
    print(f"\nIK: {found}/{n_poses} poses solved, {multi}/{n_poses} with >= 2 distinct solutions, "
          f"{elapsed / max(n_solutions, 1) * 1e3:.2f} ms per solution")
    assert found >= 0.97 * n_poses
    assert multi >= 0.9 * n_poses


def test_ik_sorted_by_seed_and_deterministic(arm):
    target = arm.fk(np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.4]))
    seed = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.4]) + 0.05
    a = arm.ik(target, np.random.default_rng(7), n_solutions=4, q_seed=seed)
    b = arm.ik(target, np.random.default_rng(7), n_solutions=4, q_seed=seed)
    assert len(a) == 4
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    d = [np.linalg.norm(s - seed) for s in a]
    assert d == sorted(d)
    assert d[0] < 0.2  # from the seed, the nearby solution is found first


def test_ik_unreachable_returns_empty(arm):
    far = pin.SE3(np.eye(3), np.array([2.0, 2.0, 2.0]))
    assert arm.ik(far, np.random.default_rng(0), max_restarts=5) == []
    with pytest.raises(RobotModelError, match="rotation"):
        arm.ik(pin.SE3(2 * np.eye(3), np.zeros(3)), np.random.default_rng(0))
    with pytest.raises(RobotModelError, match="Generator"):
        arm.ik(arm.fk(arm.home), 0)


def test_twist_achievable(arm):
    q = arm.home
    twist = np.array([0.3, -0.2, 0.1, 0.2, 0.1, -0.3])
    sol = arm.joint_velocity_for_twist(q, twist)
    assert isinstance(sol, TwistSolution) and sol.achievable and sol.message == ""
    np.testing.assert_allclose(arm.jacobian(q) @ sol.qd, twist, atol=1e-9)
    assert sol.residual < 1e-9


def _max_twist_scale(arm, q, direction) -> float:
    """Largest s such that some joint velocity within the limits gives the tool twist s * direction: a
    linear program (scipy's HiGHS), independent of the bounded least squares under test."""
    from scipy.optimize import linprog

    J, vmax = arm.jacobian(q), arm.limits.v_max
    res = linprog(np.r_[np.zeros(arm.nq), -1.0], A_eq=np.c_[J, -np.asarray(direction, dtype=float)],
                  b_eq=np.zeros(6), bounds=[(-v, v) for v in vmax] + [(0, None)])
    assert res.status == 0, res.message
    return float(res.x[-1])


def test_twist_uses_redundancy_within_velocity_limits(arm):
    q = arm.home
    # tool speed along world y: the minimum-norm joint velocity J^+ twist exceeds a joint limit at 0.98 of
    # the largest feasible speed (1.36 m/s, by the LP), but the null space brings it within the limits
    along_y = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    twist = 0.98 * _max_twist_scale(arm, q, along_y) * along_y
    assert np.linalg.norm(twist[:3]) < arm.ee_v_max
    assert np.any(np.abs(np.linalg.pinv(arm.jacobian(q)) @ twist) > arm.limits.v_max)  # min-norm violates
    sol = arm.joint_velocity_for_twist(q, twist)
    assert sol.achievable, sol.message
    assert np.all(np.abs(sol.qd) <= arm.limits.v_max + 1e-12)
    np.testing.assert_allclose(arm.jacobian(q) @ sol.qd, twist, atol=1e-9)


def test_twist_achievability_agrees_with_a_linear_program(arm):
    # random twists within the Cartesian limits whose minimum-norm solution violates a joint limit:
    # achievable exactly when the LP finds a joint velocity within the limits (closest case: 0.4 % from
    # the boundary, far above the 1e-6 tolerance)
    q = arm.home
    rng = np.random.default_rng(11)
    verdicts = []
    for _ in range(200):
        twist = np.r_[rng.uniform(-1, 1, 3) * 1.6 / np.sqrt(3), rng.uniform(-1, 1, 3) * 2.4 / np.sqrt(3)]
        if not np.any(np.abs(np.linalg.pinv(arm.jacobian(q)) @ twist) > arm.limits.v_max):
            continue  # the minimum-norm solution is within the limits: covered by test_twist_achievable
        sol = arm.joint_velocity_for_twist(q, twist)
        feasible = _max_twist_scale(arm, q, twist) >= 1.0
        assert sol.achievable == feasible, (twist, sol.residual)
        assert np.all(np.abs(sol.qd) <= arm.limits.v_max + 1e-12)
        assert sol.achievable or (sol.residual > 1e-6 and "residual" in sol.message)
        verdicts.append(sol.achievable)
    assert len(verdicts) == 104 and sum(verdicts) == 1  # measured: both verdicts occur


def test_twist_not_achievable(arm):
    q = arm.home
    too_fast = arm.joint_velocity_for_twist(q, np.array([2.0, 0, 0, 0, 0, 0]))
    assert not too_fast.achievable and "1.7 m/s" in too_fast.message
    # within the Cartesian limit but beyond the joint velocity limits: 1.2 x the largest feasible tool
    # speed along world x (0.69 m/s by the LP), i.e. 0.83 m/s < 1.7 m/s
    along_x = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    twist = 1.2 * _max_twist_scale(arm, q, along_x) * along_x
    assert np.linalg.norm(twist[:3]) < arm.ee_v_max
    sol = arm.joint_velocity_for_twist(q, twist)
    assert not sol.achievable and "joint velocity limits" in sol.message
    assert np.all(np.abs(sol.qd) <= arm.limits.v_max + 1e-12) and sol.residual > 0.1  # measured 0.131
    # the same direction at 0.9 x the largest feasible speed (0.75 x 1.2) is achievable
    assert arm.joint_velocity_for_twist(q, 0.75 * twist).achievable
    # straight arm (q4 near its upper limit, singular): no motion along the arm
    q_sing = np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 0.0698, 0.0])
    axis = arm.fk(q_sing).translation - arm.frame_pose(q_sing, "panda_link2").translation
    along = np.r_[axis / np.linalg.norm(axis) * 0.5, 0, 0, 0]
    sol = arm.joint_velocity_for_twist(q_sing, along)
    assert not sol.achievable and sol.residual > 0.01
    with pytest.raises(RobotModelError, match="6 finite"):
        arm.joint_velocity_for_twist(q, [0, 0, np.inf, 0, 0, 0])


def test_stall_abandonment_rarely_changes_the_solutions(arm, monkeypatch):
    """Giving up stalled starts early (ik.STALL_STEPS) gives up a few starts that would have converged later
    (about 2 % of random converging starts): multi-start IK of random poses finds the same solutions, from
    the same random restarts, for nearly every pose, and as many solutions."""
    from impactctl.robot import ik

    rng = np.random.default_rng(7)
    poses = [arm.fk(rng.uniform(arm.limits.q_min, arm.limits.q_max)) for _ in range(40)]

    def solutions():
        return [arm.ik(pose, np.random.default_rng(k), n_solutions=3, max_restarts=12)
                for k, pose in enumerate(poses)]

    with_stall = solutions()
    monkeypatch.setattr(ik, "STALL_RATIO", np.inf)  # never stalled
    without = solutions()
    same = sum(len(a) == len(b) and all(np.array_equal(qa, qb) for qa, qb in zip(a, b, strict=True))
               for a, b in zip(with_stall, without, strict=True))
    print(f"\nsame solutions for {same}/40 poses; {sum(map(len, with_stall))} vs {sum(map(len, without))} solutions")
    assert same >= 34
    assert sum(map(len, with_stall)) >= sum(map(len, without)) - 2


def test_stalled_starts_are_abandoned_before_the_iteration_limit(arm, monkeypatch):
    """Random (reachable pose, start) pairs: some starts stall (the full steps stop reducing the error) and
    are given up before ik.GIVE_UP_ITER; with the stall rule off the same starts fail too, at the limit."""
    from impactctl.robot import ik

    steps = []
    real = ik.solve_small
    monkeypatch.setattr(ik, "solve_small", lambda A, b: steps.append(1) or real(A, b))
    rng = np.random.default_rng(0)
    pairs = [(arm.fk(rng.uniform(arm.limits.q_min, arm.limits.q_max)), rng.uniform(arm.limits.q_min, arm.limits.q_max))
             for _ in range(30)]

    def iterations(pose, q0):
        steps.clear()
        return ik._solve_from(arm, pose, q0, 1e-9, 100), len(steps)

    runs = [iterations(pose, q0) for pose, q0 in pairs]
    stalled = [k for k, (q, n) in enumerate(runs) if q is None and n <= ik.GIVE_UP_ITER]
    assert len(stalled) >= 3
    monkeypatch.setattr(ik, "STALL_RATIO", np.inf)
    for k in stalled:
        q, n = iterations(*pairs[k])
        assert q is None and n == ik.GIVE_UP_ITER + 1


def _textbook_solve_from(arm, target, q0, tol, max_iter):
    """The Levenberg-Marquardt run of ``ik._solve_from`` written as in its docstring (J = -Jlog6 J_local,
    dq = -Jᵀ (J Jᵀ + λI)⁻¹ e with ``@`` and the same LAPACK solve): the reference it must match."""
    from impactctl.robot import ik

    model, data, fid = arm.model, arm.data, arm.tool_frame_id
    q, e2_before, full_steps = q0.copy(), [np.inf] * ik.STALL_STEPS, 0
    for it in range(max_iter):
        pin.computeJointJacobians(model, data, q)
        iMd = pin.updateFramePlacement(model, data, fid).actInv(target)
        err = pin.log6(iMd).vector
        e2 = float(err @ err)
        if e2 < tol * tol:
            return q
        if e2 > ik.GIVE_UP_E2 and (it > ik.GIVE_UP_ITER or (full_steps >= ik.STALL_STEPS
                                                            and e2 > ik.STALL_RATIO * e2_before[it % ik.STALL_STEPS])):
            return None
        e2_before[it % ik.STALL_STEPS] = e2
        J = -pin.Jlog6(iMd.inverse()) @ pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
        dq = -J.T @ ik.solve_small(J @ J.T + (1e-3 * e2 + 1e-12) * np.eye(6), err)
        step = np.abs(dq).max()
        full_steps = 0 if step > ik.MAX_STEP_RAD else full_steps + 1
        dq = dq * (ik.MAX_STEP_RAD / step) if step > ik.MAX_STEP_RAD else dq
        q = np.clip(q + dq, arm.limits.q_min, arm.limits.q_max)
    pin.computeJointJacobians(model, data, q)
    err = pin.log6(pin.updateFramePlacement(model, data, fid).actInv(target)).vector
    return q if float(err @ err) < tol * tol else None


def test_lm_run_is_bit_identical_to_the_textbook_form(arm):
    """The optimised iteration (``ndarray.dot``, the sign of J folded in) changes no bit of any iterate: the
    same converged configurations, and the same starts given up, on reachable and unreachable poses."""
    from impactctl.robot.ik import _solve_from

    rng = np.random.default_rng(11)
    lo, hi = arm.limits.q_min, arm.limits.q_max
    outcomes = {True: 0, False: 0}
    for k in range(60):
        target = arm.fk(rng.uniform(lo, hi))
        if k % 3 == 0:  # out of reach: every start is given up
            target = pin.SE3(target.rotation, 1.8 * target.translation)
        q0 = rng.uniform(lo, hi)
        fast = _solve_from(arm, target, q0, 1e-9, 100)
        ref = _textbook_solve_from(arm, target, q0, 1e-9, 100)
        assert (fast is None) == (ref is None)
        if fast is not None:
            assert np.array_equal(fast, ref)
        outcomes[fast is not None] += 1
    assert outcomes[True] >= 10 and outcomes[False] >= 20  # both branches exercised


def test_a_seed_at_home_is_solved_from_once(arm, monkeypatch):
    """q_seed at home makes the first two starts the same configuration: it is solved from once, and the
    solutions and the generator's state afterwards are those of solving from it twice (random poses, reachable
    and out of reach, few restarts so that the seed's starts decide)."""
    from impactctl.robot import ik

    rng = np.random.default_rng(11)
    poses = [arm.fk(rng.uniform(arm.limits.q_min, arm.limits.q_max)) for _ in range(12)]
    poses += [pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5])), arm.fk(arm.home)]
    starts: list[bytes] = []
    real = ik._solve_from

    def counted(arm_: object, target: pin.SE3, q0: np.ndarray, tol: float, max_iter: int) -> np.ndarray | None:
        starts.append(q0.tobytes())
        return real(arm_, target, q0, tol, max_iter)

    def textbook(pose: pin.SE3, g: np.random.Generator) -> list[np.ndarray]:
        """solve_ik's loop as it was, every start solved from."""
        found: list[np.ndarray] = []
        for k in range(3):
            q0 = np.array(arm.home) if k < 2 else g.uniform(arm.limits.q_min, arm.limits.q_max)
            q = real(arm, pose, q0, 1e-9, 100)
            if q is not None and all(np.abs(q - s).max() >= 1e-2 for s in found):
                found.append(q)
                if len(found) >= 2:
                    break
        return sorted(found, key=lambda s: float(np.linalg.norm(s - arm.home)))

    monkeypatch.setattr(ik, "_solve_from", counted)
    for k, pose in enumerate(poses):
        g_new, g_old = np.random.default_rng(k), np.random.default_rng(k)
        starts.clear()
        got = arm.ik(pose, g_new, n_solutions=2, max_restarts=3, q_seed=arm.home)
        want = textbook(pose, g_old)
        assert len(got) == len(want) and all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
        assert g_new.bit_generator.state == g_old.bit_generator.state
        assert starts.count(np.asarray(arm.home, dtype=float).tobytes()) == 1
