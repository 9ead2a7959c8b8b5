"""The arm URDF the simulation loads: locked joints rigid, links on fixed joints merged, the planner's dynamics."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from simkit import task_text

from impactctl.errors import SimulationError
from impactctl.sim.sim_urdf import rigid_urdf_text
from impactctl.sim.world import PAD_LINK_NAMES, build_world
from impactctl.spatial import matrix_from_quat
from impactctl.taskfile import parse_taskfile

_TWO_LINKS = """<robot name="r">
  <link name="a"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="package://pkg/b.stl"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_a_locked_joint_is_fixed_at_its_value_and_merged_exactly(tmp_path):
    """A prismatic joint locked at 0.2 m: its child sits 0.2 m along the axis, folded into the parent with the
    combined mass, CoM and parallel-axis inertia; mesh names absolute."""
    urdf = tmp_path / "r.urdf"
    urdf.write_text(_TWO_LINKS)
    text, owners = rigid_urdf_text(urdf, {"slide": 0.2}, tmp_path / "share")
    root = ET.fromstring(text)
    assert [el.get("name") for el in root.iter("link")] == ["a"] and not list(root.iter("joint"))
    assert owners == {"a": "a", "b": "a"}
    inertial = root.find("link/inertial")
    assert float(inertial.find("mass").get("value")) == pytest.approx(3.0)
    com = np.array([float(v) for v in inertial.find("origin").get("xyz").split()])
    b_at = np.array([0.2, 0.0, 0.5])
    assert com == pytest.approx((2 * np.array([0, 0, 0.1]) + 1 * b_at) / 3, abs=1e-12)
    attr = inertial.find("inertia").attrib
    d_a, d_b = np.array([0, 0, 0.1]) - com, b_at - com
    ixx = 0.1 + 0.01 + 2 * (d_a[1] ** 2 + d_a[2] ** 2) + 1 * (d_b[1] ** 2 + d_b[2] ** 2)
    ixz = -2 * d_a[0] * d_a[2] - 1 * d_b[0] * d_b[2]
    assert float(attr["ixx"]) == pytest.approx(ixx, abs=1e-12)
    assert float(attr["ixz"]) == pytest.approx(ixz, abs=1e-12)
    col = root.find("link/collision")
    assert [float(v) for v in col.find("origin").get("xyz").split()] == pytest.approx(b_at.tolist(), abs=1e-12)
    assert col.find("geometry/mesh").get("filename") == str(tmp_path / "share" / "pkg" / "b.stl")
    kept, owners = rigid_urdf_text(urdf, {"slide": 0.2}, tmp_path / "share", keep=("b",))
    assert [el.get("name") for el in ET.fromstring(kept).iter("link")] == ["a", "b"] and owners["b"] == "b"


def test_locking_a_joint_the_urdf_does_not_have_is_refused(tmp_path):
    urdf = tmp_path / "r.urdf"
    urdf.write_text(_TWO_LINKS)
    with pytest.raises(SimulationError, match="no movable joint 'nope'"):
        rigid_urdf_text(urdf, {"nope": 0.0}, tmp_path)


def test_the_simulated_arm_has_the_planners_joints_and_dynamics(panda_cell):
    """PyBullet's arm: the 7 unlocked joints only (fingers rigid, link 8 merged into link 7), the hand and
    fingers their own links (the pads); link 7 with them is one rigid body with the mass, CoM and inertia of
    Pinocchio's reduced link 7 (the planner's and the tracker's model), at any q."""
    import pinocchio as pin

    task = parse_taskfile(task_text("panda"))
    arm = panda_cell.arms["panda"]
    q = np.array([0.3, -0.5, 0.4, -2.0, 0.2, 1.9, -0.4])
    with build_world(task, panda_cell) as world:
        p, h = world.p, world.arms["panda"]
        movable = [j for j in range(p.getNumJoints(h.body)) if p.getJointInfo(h.body, j)[2] != p.JOINT_FIXED]
        assert movable == h.joints == list(range(7))
        links = {p.getJointInfo(h.body, j)[12].decode(): j for j in range(p.getNumJoints(h.body))}
        assert set(links) == {f"panda_link{i}" for i in range(1, 8)} | set(PAD_LINK_NAMES)
        assert h.pad_links == tuple(sorted(links[n] for n in PAD_LINK_NAMES))
        world.set_arm_state("panda", q)
        parts = []
        for link in (h.last_link, *h.pad_links):
            mass, _, diag = p.getDynamicsInfo(h.body, link)[:3]
            com, orn = p.getLinkState(h.body, link, computeForwardKinematics=True)[:2]
            R = matrix_from_quat(orn)
            at_com = pin.Inertia(mass, np.zeros(3), R @ np.diag(diag) @ R.T)
            parts.append(at_com.se3Action(pin.SE3(np.eye(3), np.array(com))))
    total = parts[0]
    for part in parts[1:]:
        total = total + part
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q)
    planned = data.oMi[arm.model.njoints - 1].act(arm.model.inertias[arm.model.njoints - 1])
    assert total.mass == pytest.approx(planned.mass, abs=1e-12)
    assert total.lever == pytest.approx(planned.lever, abs=1e-9)
    assert total.inertia == pytest.approx(planned.inertia, abs=1e-9)
