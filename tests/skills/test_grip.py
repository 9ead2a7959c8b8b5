"""The grip condition (G1) of two squeezing pads (impactctl/skills/grip.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.skills.grab import HOLD_SAFETY
from impactctl.skills.grip import Grip, grip_excess, grip_load, worst_grip
from impactctl.spatial import GRAVITY
from impactctl.steering.trajectory import Segment

MASS, MU, WIDTH = 1.2, 0.5, 0.2
INERTIA = np.diag([4e-3, 5e-3, 6e-3])
X = np.array([1.0, 0.0, 0.0])


def grip(force: float, normal: np.ndarray = X) -> Grip:
    return Grip(MASS, INERTIA, MU, force, normal, WIDTH, HOLD_SAFETY)


def load(g: Grip, a: np.ndarray = np.zeros(3), omega: np.ndarray = np.zeros(3), alpha: np.ndarray = np.zeros(3),
         rotation: np.ndarray = np.eye(3)) -> tuple[float, float]:
    out = grip_load(g, rotation, a, omega, alpha)
    return out.load, out.capacity


def test_at_rest_with_a_horizontal_axis_it_is_the_grabs_hold_condition() -> None:
    force = HOLD_SAFETY * MASS * GRAVITY / (2 * MU)  # 2 μ F = HOLD_SAFETY m g
    need, cap = load(grip(force))
    assert need == pytest.approx(HOLD_SAFETY * MASS * GRAVITY, rel=1e-12)
    assert cap == pytest.approx(2 * MU * force, rel=1e-12)
    assert grip_load(grip(force * 1.01), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)).ratio < 1.0
    assert grip_load(grip(force * 0.99), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)).ratio > 1.0


def test_an_upward_acceleration_adds_to_the_weight() -> None:
    need, _ = load(grip(30.0), a=np.array([0.0, 0.0, 4.0]))
    assert need == pytest.approx(HOLD_SAFETY * MASS * (GRAVITY + 4.0), rel=1e-12)
    free_fall, _ = load(grip(30.0), a=np.array([0.0, 0.0, -GRAVITY]))
    assert free_fall == pytest.approx(0.0, abs=1e-12)


def test_an_acceleration_along_the_axis_is_carried_by_the_normal_forces() -> None:
    need0, cap0 = load(grip(30.0))
    need, cap = load(grip(30.0), a=np.array([5.0, 0.0, 0.0]))
    assert need == pytest.approx(need0, rel=1e-12)  # nothing tangential added
    assert cap == pytest.approx(cap0 - MU * MASS * 5.0, rel=1e-12)  # one pad presses less: F - m a / 2
    opened = grip_load(grip(2.0), np.eye(3), np.array([5.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    assert opened.capacity < 0 and opened.ratio == math.inf


def test_pads_above_and_below_carry_the_weight_by_their_normal_forces() -> None:
    need, cap = load(grip(30.0, normal=np.array([0.0, 0.0, 1.0])))
    assert need == pytest.approx(0.0, abs=1e-12)
    assert cap == pytest.approx(2 * MU * (30.0 - 0.5 * MASS * GRAVITY), rel=1e-12)


def test_the_turning_load_needs_a_friction_couple() -> None:
    alpha = np.array([0.0, 0.0, 20.0])  # about z, normal to the grasp axis x
    need0, _ = load(grip(30.0))
    need, _ = load(grip(30.0), alpha=alpha)
    assert need == pytest.approx(need0 + HOLD_SAFETY * 2 * INERTIA[2, 2] * 20.0 / WIDTH, rel=1e-12)
    twist, _ = load(grip(30.0), alpha=np.array([20.0, 0.0, 0.0]))  # about the axis: torsional friction
    assert twist == pytest.approx(need0, rel=1e-12)


def test_the_grasp_axis_turns_with_the_parcel() -> None:
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # x -> y
    need, cap = load(grip(30.0), a=np.array([0.0, 5.0, 0.0]), rotation=Rz)
    assert need == pytest.approx(HOLD_SAFETY * MASS * GRAVITY, rel=1e-12)
    assert cap == pytest.approx(2 * MU * (30.0 - 0.5 * MASS * 5.0), rel=1e-12)


@pytest.mark.parametrize("bad", [dict(mass=math.nan), dict(width=0.0), dict(friction=-0.1),
                                 dict(normal=np.array([1.0, 1.0, 0.0]))])
def test_bad_values_are_refused(bad: dict) -> None:
    values = dict(mass=MASS, inertia=INERTIA, friction=MU, squeeze_force=20.0, normal=X, width=WIDTH)
    values.update(bad)
    with pytest.raises(ValueError):
        Grip(**values)


def test_a_turning_base_joint_loads_the_grip_as_its_circular_motion_does() -> None:
    """Only joint 1 (the vertical base axis) accelerates from rest at α for T: the parcel at radius ρ from
    the axis has a tangential acceleration ρ α and a centripetal one ρ ω² — (G1) on the sampled motion
    equals the formula of that circle at its worst instant (the end)."""
    arm = load_robot("panda").arms["panda"]
    q0 = arm.home.copy()
    alpha, T = 6.0, 0.4
    qdd = np.zeros(7)
    qdd[0] = alpha
    coeffs = np.stack([q0, np.zeros(7), 0.5 * qdd, np.zeros(7)], axis=-1)[None]
    motion = Segment(np.array([0.0, T]), coeffs)
    tool_T_object = np.eye(4)
    tool_T_object[2, 3] = 0.05  # the parcel's centre 5 cm ahead of the tool point
    g = Grip(MASS, INERTIA, MU, 25.0, np.array([0.0, 1.0, 0.0]), WIDTH, HOLD_SAFETY)
    M = arm.fk(q0)
    com = M.translation + M.rotation @ tool_T_object[:3, 3]
    base = arm.base.translation
    rho = float(np.hypot(*(com - base)[:2]))
    omega_end = alpha * T
    radial = (com - base)[:2] / rho
    a_end = np.zeros(3)
    a_end[:2] = rho * alpha * np.array([-radial[1], radial[0]]) - rho * omega_end**2 * radial
    Rz = np.array([[math.cos(omega_end * T / 2), -math.sin(omega_end * T / 2), 0.0],
                   [math.sin(omega_end * T / 2), math.cos(omega_end * T / 2), 0.0], [0.0, 0.0, 1.0]])
    # at T the parcel has turned by α T² / 2 about z: the formula's instant, in the turned frame
    R_end = Rz @ M.rotation
    a_world = Rz @ a_end
    expected = grip_load(g, R_end, a_world, np.array([0.0, 0.0, omega_end]), np.array([0.0, 0.0, alpha]))
    worst = worst_grip(arm, tool_T_object, motion, g)
    assert worst.time_s == pytest.approx(T)
    assert worst.load.load == pytest.approx(expected.load, rel=1e-9)
    assert worst.load.capacity == pytest.approx(expected.capacity, rel=1e-9)
    assert 0.5 < worst.load.ratio < 1.0
    assert grip_excess(arm, tool_T_object, motion, g) is None  # 25 N holds it, 15 N does not
    weaker = Grip(MASS, INERTIA, MU, 15.0, np.array([0.0, 1.0, 0.0]), WIDTH, HOLD_SAFETY)
    failing = grip_excess(arm, tool_T_object, motion, weaker)
    assert failing is not None and failing.load.ratio > 1.0


TWO_ARM_TOSS = """
cell: dual_panda
objects:
  parcel: {size: [0.139, 0.166, 0.122], mass: 1.0, friction: 0.5, restitution: 0.1,
           pose: {position: [0.351, -0.03, 0.061], rpy: [0.0, 0.0, -0.2]}}
fixtures:
  table: {kind: box, size: [0.25, 0.36, 0.02], pose: {position: [0.375, 0.0, -0.01]}}
  floor: {kind: box, size: [1.0, 1.6, 0.02], pose: {position: [1.02, 0.0, -0.31]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel, lift_height: 0.1, squeeze_force: 20}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.72, 0.0, -0.1]}, tolerance_m: 0.03}
"""


def test_a_two_arm_run_up_keeps_the_squeezed_parcel_within_its_grip(tmp_path: Path) -> None:
    """20 N with μ 0.5 holds 1 kg carried at 3 m/s² (the grab's check), but the run-up the release solve
    ranks first accelerates it harder (G1 ratio 1.05 before the run-up was checked): the planned run-up
    must keep (G1) along the leader's whole leg."""
    from impactctl.pipeline import plan_file

    path = tmp_path / "toss.yaml"
    path.write_text(TWO_ARM_TOSS, encoding="utf-8")
    planned = plan_file(path, 0)
    assert planned.success and planned.plan is not None
    grab = planned.plan.steps[0]
    tool_T_object = np.asarray(grab.data["tool_T_object"]["left"], float)
    spec = planned.task.objects["parcel"]
    normal = tool_T_object[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    g = Grip(spec.mass, np.diag(spec.principal_inertia()), spec.friction, 20.0, normal,
             float(np.abs(normal) @ np.asarray(spec.size)))
    run_up = next(p for p in planned.plan.pieces["left"] if p.phase.startswith("release"))
    assert run_up.robots[0] == "left"  # the stacked run-up's first columns are the left arm's
    worst = worst_grip(planned.cell.arms["left"], tool_T_object, run_up.trajectory, g)
    assert 0.5 < worst.load.ratio <= 1.0
