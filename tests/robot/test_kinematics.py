"""FK, Jacobians, twists, dynamics and the CasADi model against Pinocchio directly and finite differences."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from impactctl.errors import RobotModelError
from impactctl.robot import load_robot
from impactctl.robot.description import erd_robots_dir, erd_share_dir


@pytest.fixture(scope="module")
def dual():
    return load_robot("dual_panda")


@pytest.fixture(scope="module")
def raw_panda():
    """The ERD URDF loaded with plain Pinocchio, fingers locked closed: the reference."""
    urdf = str(erd_robots_dir() / "panda_description/urdf/panda.urdf")
    full = pin.buildModelFromUrdf(urdf)
    model = pin.buildReducedModel(full, [full.getJointId("panda_finger_joint1"),
                                         full.getJointId("panda_finger_joint2")], pin.neutral(full))
    return model, model.createData()


def _random_qs(arm, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.limits.q_min, arm.limits.q_max, size=(n, arm.nq))


def test_cell_structure(dual):
    assert dual.arm_names == ["left", "right"]
    left = dual.arms["left"]
    assert left.nq == 7 and left.model.nq == 7
    lim = dual.limits()
    assert lim.dof == 14 and lim.names[0] == "left/panda_joint1" and lim.names[7] == "right/panda_joint1"
    np.testing.assert_allclose(left.limits.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(left.limits.v_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(left.limits.j_max, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    assert (left.ee_v_max, left.ee_w_max) == (1.7, 2.5)
    q = dual.home()
    a, b = dual.split(q, ["left", "right"])
    np.testing.assert_array_equal(a, left.home)
    assert dual.split(q[7:], "right")[0].shape == (7,)
    with pytest.raises(RobotModelError, match="has no arm"):
        dual.limits(["middle"])
    assert left.urdf_path.is_file() and left.srdf_path.is_file()
    assert left.package_dirs == [str(erd_share_dir())]


def test_fk_matches_pinocchio_with_base(dual, raw_panda):
    model, data = raw_panda
    tcp = model.getFrameId("panda_hand_tcp")
    for arm in dual.arms.values():
        for q in _random_qs(arm, 20, 1):
            pin.framesForwardKinematics(model, data, q)
            offset = pin.SE3(np.eye(3), np.array(arm.description.tool_offset.position))  # the tool point
            expected = arm.base * data.oMf[tcp] * offset
            got = arm.fk(q)
            np.testing.assert_allclose(got.translation, expected.translation, atol=1e-12)
            np.testing.assert_allclose(got.rotation, expected.rotation, atol=1e-12)
            link3 = arm.base * data.oMf[model.getFrameId("panda_link3")]
            np.testing.assert_allclose(arm.frame_pose(q, "panda_link3").homogeneous, link3.homogeneous, atol=1e-12)
            poses = arm.link_poses(q)
            np.testing.assert_allclose(poses["panda_link0"].homogeneous, arm.base.homogeneous, atol=1e-15)
            np.testing.assert_allclose((poses["panda_hand_tcp"] * offset).homogeneous, got.homogeneous, atol=1e-12)


def test_bases_side_by_side(dual):
    left, right = dual.arms["left"], dual.arms["right"]
    np.testing.assert_allclose(left.base.translation, [0, 0.45, 0])
    np.testing.assert_allclose(right.base.translation, [0, -0.45, 0])
    np.testing.assert_allclose(left.base.rotation[:, 0], [1, 0, 0], atol=1e-12)  # both face +x
    np.testing.assert_allclose(right.base.rotation[:, 0], [1, 0, 0], atol=1e-12)
    # A parcel top in the shared work area in front of the arms is reachable by both, tool down.
    down = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0, 0), np.array([0.5, 0.0, 0.10]))
    rng = np.random.default_rng(0)
    assert left.ik(down, rng, n_solutions=1) and right.ik(down, rng, n_solutions=1)


def test_tool_offset(tmp_path):
    src = Path(__file__).resolve().parents[2] / "robots" / "panda.yaml"
    (tmp_path / "c.yaml").write_text(src.read_text().replace(
        "tool_offset: {position: [0.0, 0.0, 0.0095]", "tool_offset: {position: [0.0, 0.0, 0.0595]"))
    base = load_robot("panda").arms["panda"]
    off = load_robot(tmp_path / "c.yaml").arms["panda"]
    q = base.home
    np.testing.assert_allclose(off.fk(q).translation, base.fk(q).translation + 0.05 * base.fk(q).rotation[:, 2],
                               atol=1e-12)
    p, _ = off.symbolic().fk(q)
    np.testing.assert_allclose(np.array(p).ravel(), off.fk(q).translation, atol=1e-12)


def test_jacobian_against_finite_differences(dual):
    arm = dual.arms["right"]
    h = 1e-6
    for q in _random_qs(arm, 25, 2):
        J = arm.jacobian(q)
        assert J.shape == (6, 7)
        T0 = arm.fk(q)
        for i in range(arm.nq):
            dq = np.zeros(arm.nq)
            dq[i] = h
            Tp, Tm = arm.fk(q + dq), arm.fk(q - dq)
            v = (Tp.translation - Tm.translation) / (2 * h)  # linear part first, world axes
            w = (pin.log3(Tp.rotation @ T0.rotation.T) - pin.log3(Tm.rotation @ T0.rotation.T)) / (2 * h)
            np.testing.assert_allclose(J[:3, i], v, atol=1e-8)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-8)


def test_twist(dual):
    arm = dual.arms["left"]
    rng = np.random.default_rng(3)
    q = arm.home
    qd = rng.uniform(-1, 1, 7)
    dt = 1e-6
    T0, T1 = arm.fk(q - qd * dt / 2), arm.fk(q + qd * dt / 2)
    tw = arm.twist(q, qd)
    np.testing.assert_allclose(tw[:3], (T1.translation - T0.translation) / dt, atol=1e-7)
    np.testing.assert_allclose(tw[3:], pin.log3(T1.rotation @ T0.rotation.T) / dt, atol=1e-7)


def test_dynamics_consistent_with_rnea(dual):
    arm = dual.arms["left"]
    rng = np.random.default_rng(4)
    for q in _random_qs(arm, 5, 5):
        qd, qdd = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
        tau = pin.rnea(arm.model, arm.model.createData(), q, qd, qdd)
        M = arm.mass_matrix(q)
        np.testing.assert_allclose(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        np.testing.assert_allclose(M @ qdd + arm.nonlinear_effects(q, qd), tau, atol=1e-9)
        np.testing.assert_allclose(arm.gravity(q), pin.rnea(arm.model, arm.model.createData(), q,
                                                            np.zeros(7), np.zeros(7)), atol=1e-12)
    # the base yaw does not change gravity torques
    right = dual.arms["right"]
    np.testing.assert_allclose(arm.gravity(arm.home), right.gravity(right.home), atol=1e-10)


def test_symbolic_matches_pinocchio(dual):
    for arm in dual.arms.values():
        sym = arm.symbolic()
        assert arm.symbolic() is sym
        for q in _random_qs(arm, 30, 6):
            p, R = sym.functions.fk_fun(q)
            T = arm.fk(q)
            assert np.abs(np.array(p).ravel() - T.translation).max() < 1e-10
            assert np.abs(np.array(R) - T.rotation).max() < 1e-10
            assert np.abs(np.array(sym.functions.jac_fun(q)) - arm.jacobian(q)).max() < 1e-10


def test_symbolic_accepts_sx_and_mx(dual):
    sym = dual.arms["left"].symbolic()
    q = dual.arms["left"].home
    for kind in (ca.SX, ca.MX):
        qs = kind.sym("q", 7)
        p, R = sym.fk(qs)
        J = sym.jacobian(qs)
        assert isinstance(p, kind) and R.shape == (3, 3) and J.shape == (6, 7)
        f = ca.Function("f", [qs], [p, J])
        pv, Jv = f(q)
        np.testing.assert_allclose(np.array(pv).ravel(), dual.arms["left"].fk(q).translation, atol=1e-12)
        np.testing.assert_allclose(np.array(Jv), dual.arms["left"].jacobian(q), atol=1e-12)
    # the AD Jacobian of the symbolic position equals the geometric linear rows
    qs = ca.SX.sym("q", 7)
    Jp = ca.Function("jp", [qs], [ca.jacobian(sym.fk(qs)[0], qs)])(q)
    np.testing.assert_allclose(np.array(Jp), dual.arms["left"].jacobian(q)[:3], atol=1e-12)


def test_bad_inputs_raise(dual):
    arm = dual.arms["left"]
    with pytest.raises(RobotModelError, match="not finite"):
        arm.fk([0, 0, np.nan, -1, 0, 1, 0])
    with pytest.raises(RobotModelError, match="shape"):
        arm.jacobian(np.zeros(6))
    with pytest.raises(RobotModelError, match="no frame"):
        arm.frame_pose(arm.home, "panda_tail")


def test_stacked_limits_are_shared_and_cannot_be_changed():
    """Cell.limits stacks an arm list once and hands every caller the same limits: they cannot be written to, so
    no caller changes another's (a slower copy is made with dataclasses.replace), and they are the arms' own."""
    cell = load_robot("dual_panda")
    both = cell.limits(["right", "left"])
    assert cell.limits(("right", "left")) is both and cell.limits(["left", "right"]) is not both
    for values in (both.q_min, both.q_max, both.v_max, both.a_max, both.tau_max):
        with pytest.raises(ValueError):
            values[0] = 0.0
    right, left = cell.arms["right"].limits, cell.arms["left"].limits
    np.testing.assert_array_equal(both.a_max, np.concatenate([right.a_max, left.a_max]))
    assert both.names[:2] == ("right/" + right.names[0], "right/" + right.names[1])
