"""The squeeze loop's and the grab monitor's per-tick arithmetic is the same as the plain formulas, bit for
bit (issue 14.2: a cheaper tick with the same outcomes): the relative twist's cross product, the one-pass
reference kinematics, the measured-state Jacobian handed in by the runner, the monitor's midpoint and slip,
and the pad force sensor read in the one pass over a step's contact points."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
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


class _PlainLoop:
    """The squeeze loop's tick written plainly (module doc of impactctl.sim.squeeze: one dict per tick, the
    references' slices indexed each time, the pseudo-inverse and the twists formed anew), state kept here."""

    def __init__(self, reg: SqueezeRegulator) -> None:
        self.reg = reg
        self.offset: dict[str, float] = {}
        self.filtered: dict[str, float] = {}
        self.relative: dict[str, pin.SE3] = {}

    def tick(self, q: np.ndarray, refs: list[np.ndarray], forces: dict[str, float],
             turns: dict[str, np.ndarray]) -> np.ndarray:
        reg, (q_ref, qd_ref, qdd_ref) = self.reg, refs
        g, dt, sl = reg.gains, reg.dt, reg.slices
        pads = reg.pads
        planned = {}
        for a in pads:
            A = reg.arms[a]
            J = pin.computeFrameJacobian(A.model, A.data, q_ref[sl[a]], A.tool_frame_id,
                                         pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            planned[a] = (J, A.data.oMf[A.tool_frame_id].copy())
        shift = {}
        for a, pad in pads.items():
            b = pad.partner
            if b is None or b not in pads or not a < b:
                continue
            (Ja, Xa), (Jb, Xb) = planned[a], planned[b]
            if a not in self.relative:
                self.relative[a] = Xa.inverse() * Xb
            C = self.relative[a]
            half = 0.5 * pin.log6(C.inverse() * (Xa.inverse() * Xb)).vector
            la, lb = C.toActionMatrix().dot(half), -half
            xi_a = np.concatenate((Xa.rotation.dot(la[:3]), Xa.rotation.dot(la[3:])))
            xi_b = np.concatenate((Xb.rotation.dot(lb[:3]), Xb.rotation.dot(lb[3:])))
            r = (Xb.translation - Xa.translation).tolist()
            rel_d = _relative_twist(Ja.dot(qd_ref[sl[a]]), Jb.dot(qd_ref[sl[b]]), r)
            rel_dd = _relative_twist(Ja.dot(qdd_ref[sl[a]]), Jb.dot(qdd_ref[sl[b]]), r)
            shift[a] = (xi_a, 0.5 * rel_d, 0.5 * rel_dd)
            shift[b] = (xi_b, -0.5 * rel_d, -0.5 * rel_dd)
        alpha = dt / (g.filter_s + dt)
        for a, pad in pads.items():
            measured = min(float(forces.get(a, 0.0)), 2.0 * pad.force_n)
            last = self.filtered.get(a, measured)
            self.filtered[a] = last + alpha * (measured - last)
        tau = np.zeros(q.size)
        for a, pad in pads.items():
            s, b = sl[a], pad.partner
            own = self.filtered[a]
            squeezing = 0.5 * (own + self.filtered[b]) if b in pads else own
            n = turns[pad.obj].dot(pad.normal_obj)
            err = min(max(pad.force_n - squeezing, -pad.force_n), pad.force_n)
            u = self.offset[a] = min(max(self.offset.get(a, 0.0) + g.k_i * err * dt, -g.max_offset_m),
                                     g.max_offset_m)
            zero = np.zeros(6)
            xi, xi_d, xi_dd = shift.get(a, (zero, zero, zero))
            J = planned[a][0]
            Jp = J.T.dot(np.linalg.inv(J.dot(J.T) + 1e-6 * np.eye(6)))
            push = np.concatenate((u * n, np.zeros(3)))
            q_ref[s] = q_ref[s] + Jp.dot(xi + push)
            qd_ref[s] = qd_ref[s] + Jp.dot(xi_d)
            qdd_ref[s] = qdd_ref[s] + Jp.dot(xi_dd)
            tau[s] = reg.arms[a].jacobian(q[s])[:3].T.dot((pad.force_n + g.k_p * err) * n)
        return tau


def test_loop_tick_is_the_plain_formulas_bit_for_bit_as_pads_start_and_stop():
    """The regulator's tick (views of the runner's buffers made once, pairs and objects cached between a
    pad's start and stop) against the plain formulas over 90 ticks: a pair, then a lone pad after its partner
    lets go, then the pair again; the same buffers every tick, as the runner passes them."""
    rng = np.random.default_rng(3)
    reg, _, q, n = squeeze_pair()
    plain = _PlainLoop(squeeze_pair()[0])
    turns = {"parcel": np.eye(3)}
    bufs = [np.zeros(14) for _ in range(3)]
    for k in range(90):
        if k == 30:
            for r in (reg, plain.reg):
                r.stop("right")
            plain.offset.pop("right"), plain.filtered.pop("right")
        if k == 60:
            for r in (reg, plain.reg):
                r.start("right", "parcel", 20.0, -n, "left")
        assert reg.objects() == {a: "parcel" for a in reg.pads}
        q_k = q + 0.002 * rng.normal(size=14)
        refs = [q + 0.001 * k + 0.003 * rng.normal(size=14), rng.normal(size=14), rng.normal(size=14)]
        forces = {"left": 20.0 + 3 * rng.normal(), "right": 20.0 + 3 * rng.normal()}
        for buf, ref in zip(bufs, refs, strict=True):
            buf[:] = ref
        theirs = [x.copy() for x in refs]
        tau = reg.apply(q_k, *bufs, forces, turns)
        assert np.array_equal(tau, plain.tick(q_k, theirs, forces, turns))
        for mine, other in zip(bufs, theirs, strict=True):
            assert np.array_equal(mine, other)
        assert not np.array_equal(bufs[0], refs[0])  # the offset along the normal moved the reference
        assert np.array_equal(bufs[1], refs[1]) == (len(reg.pads) == 1)  # a lone pad keeps q̇_ref
