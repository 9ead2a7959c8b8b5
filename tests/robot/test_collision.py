"""Collision checking: self, table, containers, arm-arm, held and free objects, edges and paths."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.errors import RobotModelError
from impactctl.robot import load_robot
from impactctl.robot.collision import AttachedObject, BoxGeometry, CollisionChecker, ContainerGeometry


def at(x, y, z, R=None):
    return pin.SE3(np.eye(3) if R is None else R, np.array([x, y, z], dtype=float))


DOWN = pin.rpy.rpyToMatrix(np.pi, 0, 0)  # tool z axis pointing down


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def dual():
    return load_robot("dual_panda")


@pytest.fixture(scope="module")
def table():
    return BoxGeometry("table", [1.6, 1.6, 0.02], at(0, 0, -0.01))  # the bases stand on it (top at z = 0)


def test_home_is_free_and_self_collision(panda):
    cc = CollisionChecker(panda)
    home = panda.home()
    assert cc.is_valid(home) and cc.first_collision(home) is None
    folded = home.copy()
    folded[1] = 1.76  # shoulder fully forward with the elbow bent: link5 comes down onto the base
    assert not cc.is_valid(folded)
    assert cc.first_collision(folded) == "panda/panda_link0_0 <-> panda/panda_link5_0"


def test_srdf_disabled_pairs_are_not_checked(panda):
    cc = CollisionChecker(panda)
    names = {frozenset((cc.geometry.geometryObjects[p.first].name, cc.geometry.geometryObjects[p.second].name))
             for p in cc.geometry.collisionPairs}
    assert frozenset(("panda/panda_link0_0", "panda/panda_link1_0")) not in names  # adjacent
    assert frozenset(("panda/panda_link3_0", "panda/panda_link6_0")) not in names  # "Never" in the SRDF
    assert frozenset(("panda/panda_link0_0", "panda/panda_link5_0")) in names


def test_joint_limits_are_invalid(panda):
    cc = CollisionChecker(panda)
    q = panda.home()
    q[3] = 0.1  # joint 4 upper limit is -0.0698
    assert not cc.is_valid(q)
    assert cc.first_collision(q).startswith("joint limit: panda/panda_joint4")
    with pytest.raises(RobotModelError, match="not finite"):
        cc.is_valid(np.r_[q[:6], np.nan])
    with pytest.raises(RobotModelError, match="shape"):
        cc.is_valid(q[:6])


def test_arm_vs_table_base_on_support(panda, table):
    cc = CollisionChecker(panda, fixtures=[table])  # link0 touches the table top: its support, ignored
    q = panda.home()
    assert cc.is_valid(q)
    q[1] = 0.88  # reaching forward and down through the table top
    assert panda.arms["panda"].fk(q).translation[2] < 0.02
    assert not cc.is_valid(q)
    assert "table" in cc.first_collision(q)
    q[1] = 0.44  # tool 0.1 m above the table
    assert cc.is_valid(q)


def test_base_inside_a_fixture_is_an_error(panda):
    block = BoxGeometry("block", [0.2, 0.2, 0.2], at(0, 0, 0.1))
    for _ in range(2):  # every build (the static pairs found clear are kept per cell, a failing one is not)
        with pytest.raises(RobotModelError, match="intersects block"):
            CollisionChecker(panda, fixtures=[block])
    CollisionChecker(panda, fixtures=[BoxGeometry("block", [0.2, 0.2, 0.2], at(0.6, 0, 0.1))])  # moved away: clear
    with pytest.raises(RobotModelError, match="intersects block"):  # a box of the same pose, larger
        CollisionChecker(panda, fixtures=[BoxGeometry("block", [1.4, 0.2, 0.2], at(0.6, 0, 0.1))])


def test_container_is_open_at_the_top(panda, table):
    arm = panda.arms["panda"]
    box = ContainerGeometry("bin", [0.3, 0.3, 0.2], 0.01, at(0.5, 0.0, 0.1))  # pose: bounding-box centre
    cc = CollisionChecker(panda, fixtures=[table, box])
    rng = np.random.default_rng(0)
    inside = arm.ik(at(0.5, 0.0, 0.15, DOWN), rng, n_solutions=4)  # tool between the walls
    assert any(cc.is_valid(q) for q in inside)
    on_wall = arm.ik(at(0.5 + 0.145, 0.0, 0.15, DOWN), rng, n_solutions=4)  # tool in the +x wall
    assert on_wall and not any(cc.is_valid(q) for q in on_wall)
    assert "bin/wall+x" in cc.first_collision(on_wall[0])


def test_free_and_held_objects(panda, table):
    arm = panda.arms["panda"]
    rng = np.random.default_rng(1)
    parcel = BoxGeometry("parcel", [0.2, 0.15, 0.1], at(0.5, 0.0, 0.05))
    cc = CollisionChecker(panda, fixtures=[table], objects=[parcel])  # parcel resting on the table: fine
    assert cc.is_valid(panda.home())
    q_in = arm.ik(at(0.5, 0.0, 0.05, DOWN), rng, n_solutions=1)[0]  # tool inside the parcel
    assert cc.first_collision(q_in).endswith("<-> parcel")
    # held by the tool: moves with it, never collides with the hand holding it
    held = AttachedObject("parcel", [0.2, 0.15, 0.1], "panda", at(0, 0, 0.05))
    cc.set_objects([held])
    assert cc.is_valid(panda.home())
    q_low = arm.ik(at(0.5, 0.0, 0.06, DOWN), rng, n_solutions=1)[0]  # tool above table, box through it
    assert cc.is_valid(q_low) is False
    assert set(cc.first_collision(q_low).split(" <-> ")) == {"parcel", "table"}
    cc.set_attached([])
    assert cc.is_valid(q_low)


def test_dual_arm_arm_collision(dual, table):
    left, right = dual.arms["left"], dual.arms["right"]
    rng = np.random.default_rng(0)
    cc = CollisionChecker(dual, fixtures=[table])
    assert cc.is_valid(dual.home())
    same = at(0.45, 0.0, 0.3, DOWN)  # both tools at the same point: the wrists collide
    q = np.r_[left.ik(same, rng, n_solutions=1)[0], right.ik(same, rng, n_solutions=1)[0]]
    assert cc.is_valid(q[:7].tolist() + dual.home("right").tolist()) and not cc.is_valid(q)
    a, b = cc.first_collision(q).split(" <-> ")
    assert a.startswith("left/") and b.startswith("right/")
    apart = np.r_[left.ik(at(0.45, 0.12, 0.3, DOWN), rng, n_solutions=1)[0],
                  right.ik(at(0.45, -0.12, 0.3, DOWN), rng, n_solutions=1)[0]]
    assert cc.is_valid(apart)
    # planning one arm with the other held still as an obstacle
    single = CollisionChecker(dual, arm_names=["right"], fixtures=[table], fixed_arms={"left": q[:7]})
    assert not single.is_valid(q[7:]) and single.is_valid(dual.home("right"))
    assert not single.edge_valid(dual.home("right"), q[7:])
    # the order of arm_names defines the stacked layout
    swapped = CollisionChecker(dual, arm_names=["right", "left"], fixtures=[table])
    assert not swapped.is_valid(np.r_[q[7:], q[:7]]) and swapped.is_valid(np.r_[apart[7:], apart[:7]])


def test_held_object_vs_other_arm(dual, table):
    left, right = dual.arms["left"], dual.arms["right"]
    rng = np.random.default_rng(3)
    ql = left.ik(at(0.0, 0.12, 0.3, DOWN), rng, n_solutions=1)[0]
    qr = right.ik(at(0.0, -0.12, 0.3, DOWN), rng, n_solutions=1)[0]
    long_box = AttachedObject("plank", [0.02, 0.6, 0.02], "right", at(0, 0, -0.02))  # 0.3 m each side
    cc = CollisionChecker(dual, fixtures=[table], objects=[long_box])
    assert CollisionChecker(dual, fixtures=[table]).is_valid(np.r_[ql, qr])
    assert not cc.is_valid(np.r_[ql, qr])
    assert "plank" in cc.first_collision(np.r_[ql, qr]) and "left/" in cc.first_collision(np.r_[ql, qr])


def test_edge_and_path(panda, table):
    cc = CollisionChecker(panda, fixtures=[table])
    a = panda.home()
    b = a.copy()
    b[0] = 1.0
    assert cc.edge_valid(a, b, resolution=0.02)
    down = a.copy()
    down[1] = 0.88  # through the table
    # both ends above the table, the middle dips through it
    lo, hi = a.copy(), a.copy()
    lo[1], hi[1] = 0.44, 0.44
    mid = a.copy()
    mid[1] = 0.88
    assert cc.is_valid(lo) and not cc.is_valid(mid)
    assert not cc.path_valid(np.array([lo, mid, hi]))
    assert cc.path_valid(np.array([a, b, lo]))
    assert not cc.edge_valid(b, down)
    with pytest.raises(RobotModelError, match="resolution"):
        cc.edge_valid(a, b, resolution=0.0)


def test_fixture_geometries_are_the_scene_boxes_the_simulation_builds():
    """One decomposition: the collision model's fixture parts are exactly impactctl.scene's boxes (the
    simulation's bodies, tests/sim/test_sim_world.py), with the task file's pose convention."""
    from types import SimpleNamespace

    from impactctl.robot.collision import fixture_geometries
    from impactctl.scene import scene_boxes

    def pose(position, rpy):
        return SimpleNamespace(position=position, rpy=rpy)

    fixtures = {"bin": SimpleNamespace(kind="container", size=(0.35, 0.3, 0.15), wall=0.01,
                                       pose=pose((0.5, -0.4, -0.1), (0.0, 0.1, 0.5))),
                "table": SimpleNamespace(kind="box", size=(0.4, 0.4, 0.02), wall=None,
                                         pose=pose((0.5, 0.3, -0.01), (0.0, 0.0, 0.0)))}
    parts = [p for g in fixture_geometries(fixtures) for p in g.parts()]
    boxes = scene_boxes(fixtures)
    assert [name for name, _, _ in parts] == [b.name for b in boxes]
    for (_, size, se3), box in zip(parts, boxes, strict=True):
        np.testing.assert_allclose(size, box.size, atol=1e-15)
        np.testing.assert_allclose(se3.homogeneous, box.pose, atol=1e-12)


def test_a_containers_parts_are_computed_once_and_handed_out_as_copies():
    """ContainerGeometry.parts keeps its five boxes per container: the same values as computing them anew
    (impactctl.scene.fixture_boxes, re-orthonormalised), and a caller changing its copy changes no other's."""
    from impactctl.scene import fixture_boxes
    from impactctl.spatial import matrix_to_se3, se3_to_matrix

    pose = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.7), np.array([0.5, -0.3, 0.1]))
    bin_ = ContainerGeometry("bin", np.array([0.3, 0.4, 0.2]), 0.01, pose)
    fresh = [(b.name, b.size, matrix_to_se3(b.pose))
             for b in fixture_boxes("bin", "container", bin_.size, se3_to_matrix(pose), 0.01)]
    first = bin_.parts()
    first[0][2].translation[:] = 9.0  # a caller's own copy
    first[0][1][:] = 9.0
    for parts in (bin_.parts(), ContainerGeometry("bin", np.array([0.3, 0.4, 0.2]), 0.01, pose).parts()):
        assert [name for name, _, _ in parts] == [name for name, _, _ in fresh] and len(parts) == 5
        for (_, size, placement), (_, size0, placement0) in zip(parts, fresh, strict=True):
            np.testing.assert_array_equal(size, size0)
            np.testing.assert_array_equal(placement.homogeneous, placement0.homogeneous)
    moved = ContainerGeometry("bin", np.array([0.3, 0.4, 0.2]), 0.01, pin.SE3(pose.rotation, np.zeros(3))).parts()
    assert not np.array_equal(moved[0][2].translation, fresh[0][2].translation)  # another pose, other parts
