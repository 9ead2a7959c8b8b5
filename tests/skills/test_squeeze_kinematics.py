"""The squeeze loop's and the grab monitor's per-tick arithmetic is the same as the plain formulas, bit for
bit (issue 14.2: a cheaper tick with the same outcomes): the relative twist's cross product, the one-pass
reference kinematics, the measured-state Jacobian handed in by the runner, the monitor's midpoint and slip,
and the pad force sensor read in the one pass over a step's contact points."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from twoarm import squeeze_pair

from impactctl.robot import load_robot
from impactctl.sim.outcomes import WorldView
from impactctl.sim.squeeze import SqueezeRegulator, _relative_twist
from impactctl.skills.grab_outcome import GrabMonitor, _mean

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim"))
from simkit import task_text  # noqa: E402


def test_relative_twist_is_the_cross_product_formula_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        Va, Vb, r = rng.normal(size=6), rng.normal(size=6), rng.normal(size=3)
        plain = np.concatenate([Vb[:3] - Va[:3] - np.cross(Va[3:], r), Vb[3:] - Va[3:]])
        assert np.array_equal(_relative_twist(Va, Vb, r.tolist()), plain)


def _pair_at(q_offset: float) -> tuple[SqueezeRegulator, np.ndarray, np.ndarray]:
    reg, _, q, n = squeeze_pair()
    return reg, q + q_offset, n


def test_measured_jacobians_handed_in_give_the_same_tick():
    """A pair squeezing with moving references over 50 ticks: the torques and corrected references are the
    same whether the runner hands in the measured-state Jacobians or the loop computes them."""
    rng = np.random.default_rng(1)
    a, q, _ = _pair_at(0.01)
    b, _, _ = _pair_at(0.01)
    turns = {"parcel": np.eye(3)}
    for k in range(50):
        q_k = q + 0.002 * rng.normal(size=14)
        refs = [q + 0.001 * k + 0.003 * rng.normal(size=14), rng.normal(size=14), rng.normal(size=14)]
        forces = {"left": 20.0 + rng.normal(), "right": 20.0 + rng.normal()}
        ra, rb = [x.copy() for x in refs], [x.copy() for x in refs]
        tau_a = a.apply(q_k, *ra, forces, turns)
        jac = {arm: b.arms[arm].jacobian(q_k[b.slices[arm]]) for arm in b.pads}
        tau_b = b.apply(q_k, *rb, forces, turns, jac)
        assert np.array_equal(tau_a, tau_b)
        for x, y, ref in zip(ra, rb, refs, strict=True):
            assert np.array_equal(x, y)
            assert not np.array_equal(x, ref)  # the pair's references were corrected


def test_reference_kinematics_in_one_pass_are_fk_and_jacobian():
    reg, q, _ = _pair_at(0.05)
    for arm, s in reg.slices.items():
        J, X = reg._kinematics(arm, q[s])
        A = reg.arms[arm]
        assert np.array_equal(J, A.jacobian(q[s]))
        assert np.array_equal(X.homogeneous, A.fk(q[s]).homogeneous)


def test_world_view_jacobian_is_the_arm_view_pass():
    cell = load_robot("dual_panda")
    sl = {"left": slice(0, 7), "right": slice(7, 14)}
    view = WorldView(None, cell, sl)
    q = np.concatenate([cell.arms["left"].home, cell.arms["right"].home]) + 0.1
    qd = np.linspace(-1.0, 1.0, 14)
    view.set_state(q, qd)
    for arm, s in sl.items():
        A = cell.arms[arm]
        J = view.tool_jacobian(arm)
        assert np.array_equal(J, A.jacobian(q[s]))
        v = view.arm(arm)
        assert np.array_equal(v.tool_position, A.fk(q[s]).translation)
        assert np.array_equal(v.tool_velocity, (A.jacobian(q[s]) @ qd[s])[:3])
    q += 0.1  # the runner writes the next tick's state in place, then sets it
    view.set_state(q, qd)
    assert np.array_equal(view.tool_jacobian("left"), cell.arms["left"].jacobian(q[sl["left"]]))


def test_monitor_midpoint_and_slip_are_numpy_mean_and_norm():
    rng = np.random.default_rng(2)
    for count in (1, 2, 3):
        for _ in range(100):
            points = [rng.normal(size=3) for _ in range(count)]
            assert np.array_equal(_mean(points), np.mean(points, axis=0))
    mon = GrabMonitor("parcel", ("left", "right"), 0.0)
    mon.on_lift(0.0)
    tools = [np.array([0.0, 0.1, 0.2]), np.array([0.0, -0.1, 0.2])]
    mon.update(0.0, np.array([0.0, 0.0, 0.2]), tools, True)
    moved = np.array([0.003, -0.004, 0.2123])
    mon.update(0.1, moved, tools, True)
    assert mon.result().max_slip_m == float(np.linalg.norm(moved - np.array([0.0, 0.0, 0.2])))


def test_pad_force_of_the_contact_pass_is_the_pair_query():
    """A cube pressed into the closed fingertips: each step's pad force read in the one pass over the contact
    points equals the sum over PyBullet's query of that arm–object pair, and the points are counted."""
    from impactctl.sim.world import build_world
    from impactctl.taskfile import parse_taskfile

    panda_cell = load_robot("panda")
    arm = panda_cell.arms["panda"]
    X = arm.fk(arm.home)
    c = X.translation + 0.015 * X.rotation[:, 2]
    objects = f"  cube: {{size: [0.04, 0.04, 0.04], mass: 0.2, pose: {{position: [{c[0]}, {c[1]}, {c[2]}]}}}}\n"
    fixtures = (f"  stand: {{kind: box, size: [0.1, 0.1, 0.02], "
                f"pose: {{position: [{c[0]}, {c[1]}, {c[2] - 0.03}]}}}}\n")  # the cube rests on it
    task = parse_taskfile(task_text("panda", objects=objects, fixtures=fixtures, settle=0.0))
    world = build_world(task, panda_cell)
    try:
        h, body = world.arms["panda"], world.objects["cube"]
        pressed = 0
        for _ in range(2):  # the unpowered arm sinks away from the cube after a few ms
            world.step()
            pts = world.p.getContactPoints(h.body, body, physicsClientId=world.client)
            pair = float(sum(pt[9] for pt in pts if pt[3] in h.pad_links))
            assert world.tool_normal_force("panda", "cube") == pair
            assert world.tool_contacts("panda", "cube") == sum(pt[3] in h.pad_links for pt in pts)
            pressed += pair > 0
        assert pressed == 2
    finally:
        world.close()
