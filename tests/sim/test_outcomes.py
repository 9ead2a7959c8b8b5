"""Outcome monitors on synthetic samples (no PyBullet): landing interpolation, first descent, peaking short,
landing orientation, tilt angle, grab hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impactctl.skills.box_outcome import IMPACT_GRACE_S, BoxMonitor, twist_angle
from impactctl.skills.geometry import rot_z
from impactctl.skills.grab_outcome import GrabMonitor
from impactctl.skills.toss_outcome import LANDING_SLACK_M, TossMonitor

G = np.array([0.0, 0.0, -9.81])


def test_toss_landing_is_interpolated_between_the_bracketing_samples():
    p0, v0 = np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.5, 1.0])
    target = np.array([0.7, 0.35, 0.05])
    mon = TossMonitor("box", target)
    dt = 1e-3
    mon.update(0.0, p0, v0)  # before the release: ignored
    mon.on_release(0.0, p0, v0)
    for k in range(1, 2000):
        t = k * dt
        mon.update(t, p0 + v0 * t + 0.5 * G * t * t, v0 + G * t)
        if mon.done:
            break
    out = mon.result()
    t_land = (v0[2] + math.sqrt(v0[2] ** 2 + 2 * 9.81 * (p0[2] - 0.05))) / 9.81
    exact = p0 + v0 * t_land + 0.5 * G * t_land**2
    assert out.landing_position[2] == pytest.approx(0.05, abs=1e-12)
    assert np.linalg.norm(out.landing_position - exact) < 1e-5  # chord error of a 1 ms parabola arc
    assert out.landing_time_s == pytest.approx(t_land, abs=1e-5)
    assert out.landing_error_m == pytest.approx(np.linalg.norm(exact - target), abs=1e-5)
    assert np.allclose(out.landing_velocity, v0 + G * t_land, atol=1e-9)


def test_toss_without_crossing_has_no_landing():
    mon = TossMonitor("box", [0.0, 0.0, 1.0])
    mon.on_release(0.0, [0.0, 0.0, 0.5], np.zeros(3))
    for k in range(100):
        mon.update(k * 1e-3, np.array([0.0, 0.0, 0.5]), np.zeros(3))  # rests below the target height
    out = mon.result()
    assert out.landing_position is None and out.landing_error_m is None and not mon.done


@pytest.mark.parametrize("angle", [0.3, 1.5708, -0.7, 3.0])
def test_twist_angle_about_an_axis(angle):
    axis = np.array([0.0, 1.0, 0.0])
    q = np.array([*(math.sin(angle / 2) * axis), math.cos(angle / 2)])
    assert twist_angle(q, axis) == pytest.approx(angle)
    # a swing about a perpendicular axis does not count as tilt
    other = np.array([*(math.sin(0.4 / 2) * np.array([0.0, 0.0, 1.0])), math.cos(0.2)])
    assert twist_angle(other, axis) == pytest.approx(0.0, abs=1e-12)


def test_box_monitor_waits_for_settling():
    axis = np.array([1.0, 0.0, 0.0])
    mon = BoxMonitor("parcel", axis, desired_tilt=math.pi / 2, tolerance=0.1, settle_time_s=2.0, dt=1e-3)
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    mon.update(0.0, ident, np.zeros(3), np.zeros(3))  # start pose
    mon.on_impact(0.1)
    t = 0.1
    for _ in range(400):  # rotating about x at 4 rad/s up to ~pi/2
        t += 1e-3
        ang = min(4.0 * (t - 0.1), math.pi / 2)
        w = 4.0 if ang < math.pi / 2 else 0.0
        quat = np.array([math.sin(ang / 2), 0.0, 0.0, math.cos(ang / 2)])
        mon.update(t, quat, np.zeros(3), np.array([w, 0.0, 0.0]))
    assert not mon.done  # still 0.2 s of stillness to wait for
    for _ in range(300):
        t += 1e-3
        mon.update(t, quat, np.zeros(3), np.zeros(3))
    out = mon.result()
    assert out.settled and out.tilted and out.final_tilt_rad == pytest.approx(math.pi / 2, abs=1e-9)


def test_grab_monitor_contacts_and_slip():
    mon = GrabMonitor("parcel", ("left", "right"), 0.0)
    mon.on_contact(1.002, "left")
    mon.on_contact(1.000, "right")
    mon.on_contact(1.010, "left")  # later contacts do not move the first one
    mon.on_lift(1.2)
    for k in range(1100):
        t = 1.2 + k * 1e-3
        tools = [np.array([0.0, 0.1, 0.2 + 0.05 * (t - 1.2)]), np.array([0.0, -0.1, 0.2 + 0.05 * (t - 1.2)])]
        slip = 0.0 if t < 1.9 else 0.1 * (t - 1.9)  # the parcel starts sliding down after 0.7 s
        mon.update(t, np.array([0.0, 0.0, 0.2 + 0.05 * (t - 1.2) - slip]), tools, True)
    out = mon.result()
    assert out.arrival_time_difference_s == pytest.approx(0.002)
    assert not out.held and out.max_slip_m == pytest.approx(0.1 * 0.3, abs=1e-3)


def _flight(mon, p0, v0, n=3000, dt=1e-3, floor=0.0, spin=0.0):
    """Feed a ballistic flight that stops (touches down) on the floor z = floor; yaw rate ``spin`` [rad/s]."""
    mon.on_release(0.0, p0, v0)
    for k in range(1, n):
        t = k * dt
        p, v = p0 + v0 * t + 0.5 * G * t * t, v0 + G * t
        if p[2] <= floor:
            p, v = np.array([p[0], p[1], floor]), np.zeros(3)
        yaw = spin * t
        mon.update(t, p, v, np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]))
        if mon.done:
            break
    return mon.result()


def test_toss_landing_is_the_first_descent_not_the_way_up():
    p0, v0 = np.array([0.0, 0.0, 0.2]), np.array([0.5, 0.0, 2.0])  # released below the plane, rising through it
    out = _flight(TossMonitor("box", [0.0, 0.0, 0.3]), p0, v0)
    t_up = (v0[2] - math.sqrt(v0[2] ** 2 - 2 * 9.81 * 0.1)) / 9.81
    t_down = (v0[2] + math.sqrt(v0[2] ** 2 - 2 * 9.81 * 0.1)) / 9.81
    assert out.flight_time_s == pytest.approx(t_down, abs=1e-5) and out.flight_time_s > t_up + 0.1
    assert out.landing_velocity[2] < 0
    assert out.peak_height_m == pytest.approx(0.2 + v0[2] ** 2 / (2 * 9.81), abs=1e-5)


def test_a_touchdown_below_the_target_plane_is_not_a_landing():
    """Issue 10: a parcel peaking 0.4 mm short of z = 0.5 was reported as landed at z = 0.03."""
    v_z = math.sqrt(2 * 9.81 * (0.5 - 0.0004 - 0.3))  # apex 0.4 mm below the plane
    mon = TossMonitor("box", [0.2, 0.0, 0.5])
    out = _flight(mon, np.array([0.0, 0.0, 0.3]), np.array([0.3, 0.0, v_z]), floor=0.03)
    assert mon.done  # it touched down below the plane: nothing more to wait for
    assert out.landing_position is None and out.landing_error_m is None and out.flight_time_s is None
    assert out.peak_height_m == pytest.approx(0.5 - 0.0004, abs=1e-6)


def test_a_touchdown_just_above_the_plane_counts_as_the_landing():
    mon = TossMonitor("box", [0.3, 0.0, 0.05])
    out = _flight(mon, np.array([0.0, 0.0, 0.3]), np.array([0.6, 0.0, 0.5]), floor=0.05 + 0.5 * LANDING_SLACK_M)
    assert out.landing_position is not None and out.landing_position[2] > 0.05
    assert out.landing_velocity[2] < -1.0  # the flight velocity, not the resting one


def test_toss_landing_orientation_is_measured_against_target_rpy():
    mon = TossMonitor("box", [0.5, 0.0, 0.05], target_rpy=[0.0, 0.0, 0.5])
    out = _flight(mon, np.array([0.0, 0.0, 0.3]), np.array([1.0, 0.0, 1.0]), spin=1.0)
    yaw = 1.0 * out.flight_time_s
    assert out.landing_rpy[2] == pytest.approx(yaw, abs=1e-6)
    assert np.allclose(rot_z(out.landing_rpy[2]), rot_z(yaw), atol=1e-6)
    assert out.landing_orientation_error_rad == pytest.approx(abs(yaw - 0.5), abs=1e-6)
    assert TossMonitor("box", [0.5, 0.0, 0.05]).result().landing_orientation_error_rad is None


class _BoxView:
    """A view of a parcel pushed by a pad, turning about x and coming to rest; counts the state reads."""

    def __init__(self):
        self.t, self.reads = 0.0, 0

    def _angle(self):
        return min(max(4.0 * (self.t - 0.102), 0.0), math.pi / 2)

    def object_pose(self, name):
        self.reads += 1
        ang = self._angle()
        return np.zeros(3), np.array([math.sin(ang / 2), 0.0, 0.0, math.cos(ang / 2)])

    def object_velocity(self, name):
        w = 4.0 if 0.102 <= self.t and self._angle() < math.pi / 2 else 0.0
        return np.zeros(3), np.array([w, 0.0, 0.0])

    def tool_normal_force(self, arm, obj):
        return 30.0 if 0.100 <= self.t < 0.1025 else 0.0  # pressed on the samples at 100, 101 and 102 ms


def test_box_monitor_reads_the_parcel_only_when_a_sample_uses_it_with_the_same_outcome():
    def monitor():
        return BoxMonitor("parcel", np.array([1.0, 0.0, 0.0]), desired_tilt=math.pi / 2, tolerance=0.1,
                          settle_time_s=2.0, dt=1e-3, arm="right")
    sampled, updated = monitor(), monitor()
    view, every = _BoxView(), _BoxView()
    for k in range(1200):
        view.t = every.t = k * 1e-3
        if k == 100:
            sampled.on_impact(view.t)
            updated.on_impact(view.t)
        sampled.sample(view.t, view)
        if not updated.done:  # every sample through update, the state read each time
            _, quat = every.object_pose("parcel")
            v, w = every.object_velocity("parcel")
            updated.update(every.t, quat, v, w, every.tool_normal_force("right", "parcel"))
    a, b = sampled.result(), updated.result()
    assert a == b and a.settled and a.tilted and a.contact_duration_s == pytest.approx(3e-3)
    assert a.post_impact_angular_velocity_rad_s == 4.0
    settled_at = round((a.settle_time_s + 0.1) / 1e-3)
    assert every.reads == settled_at + 1
    # read at the first sample, the first one after the pads let go, and from the impact's grace time on
    settling = sum(1 for k in range(settled_at + 1) if k * 1e-3 >= 0.1 + IMPACT_GRACE_S)
    assert settling > 500 and view.reads == 1 + 1 + settling


def test_world_view_arm_is_the_ticks_state_with_its_tool_velocity_read_when_asked(dual_cell):
    """WorldView.arm: copies of the tick's q, q̇, q_ref; the tool point of FK(q); the tool velocity J(q) q̇ (read
    lazily) bit for bit Arm.jacobian's product, and still that tick's after the buffers are overwritten."""
    from impactctl.sim.outcomes import WorldView

    names = list(dual_cell.arm_names)
    slices = {a: slice(7 * i, 7 * (i + 1)) for i, a in enumerate(names)}
    view = WorldView(None, dual_cell, slices)
    rng = np.random.default_rng(5)
    q, qd, q_ref = np.zeros(14), np.zeros(14), np.zeros(14)
    view.set_reference(q_ref)
    for _ in range(20):
        for a in names:
            s = slices[a]
            q[s] = dual_cell.arms[a].home + rng.uniform(-0.3, 0.3, 7)
        qd[:], q_ref[:] = rng.uniform(-1.0, 1.0, 14), q + rng.uniform(-0.01, 0.01, 14)
        view.set_state(q, qd)
        arms = {a: view.arm(a) for a in names}
        expected = {a: (q[slices[a]].copy(), qd[slices[a]].copy(), q_ref[slices[a]].copy()) for a in names}
        q[:], qd[:], q_ref[:] = 0.0, 0.0, 0.0  # the runner's buffers, written in place at the next tick
        for a, v in arms.items():
            qa, qda, ra = expected[a]
            arm = dual_cell.arms[a]
            assert v.q.tobytes() == qa.tobytes() and v.qd.tobytes() == qda.tobytes()
            assert v.q_ref is not None and v.q_ref.tobytes() == ra.tobytes()
            assert v.tool_velocity.tobytes() == (arm.jacobian(qa) @ qda)[:3].tobytes()
            assert v.tool_position.tobytes() == arm.fk(qa).translation.tobytes()
            assert view.arm(a) is v  # one view per arm and tick
