"""The torque check of two-arm legs: each arm's share of the held object and the pads' squeeze J_tᵀ f, as the
simulation's tracker commands them (planning.torque); a grab whose lift asks a joint for more than its limit is
refused, and the simulation confirms that such a lift saturates the joint while an accepted one stays within."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

import impactctl.planning.torque as torque
from impactctl.planning.braking import braking_trajectory
from impactctl.planning.torque import (
    HeldLoad,
    face_normal,
    held_loads,
    limit_excess,
    pad_share_pose,
    tool_force_torque,
    torque_excess,
)
from impactctl.robot import load_robot
from impactctl.types import JointState

ROOT = Path(__file__).resolve().parents[2]
GRASP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.1], [0.0, 0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def arm():  # noqa: ANN201
    cell = load_robot("dual_panda")
    return cell.arms["left"]


def test_the_pads_torque_is_the_rnea_of_the_reaction_on_the_tool(arm) -> None:  # noqa: ANN001
    """J_tᵀ f is what the joints add when the tool presses with f (tool frame) on what it holds: RNEA with the
    reaction −f on the tool's body, minus RNEA without it."""
    rng = np.random.default_rng(0)
    model, data = arm.model, arm.model.createData()
    frame = model.frames[arm.tool_frame_id]
    for _ in range(20):
        q = rng.uniform(arm.limits.q_min, arm.limits.q_max)
        f = rng.uniform(-40.0, 40.0, 3)
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        fext[int(frame.parentJoint)] = frame.placement.act(pin.Force(-f, np.zeros(3)))
        zero = np.zeros(model.nv)
        expected = pin.rnea(model, data, q, zero, zero, fext) - pin.rnea(model, data, q, zero, zero)
        assert np.allclose(tool_force_torque(arm, data, q, f), expected, rtol=0.0, atol=1e-10)


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
def test_the_lever_bound_gives_the_verdict_of_evaluating_every_sample(arm, fraction: float,  # noqa: ANN001
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """J_tᵀ f evaluated only where |τ| + |f| ρ exceeds the budget: the same excess (time, joint, ratio, scale,
    torque) as evaluating it at every sample (ρ = inf)."""
    q = 0.5 * (arm.limits.q_min + arm.limits.q_max)
    leg = braking_trajectory(JointState(q, np.array([0.6, -0.8, 0.5, 0.9, -1.2, 1.0, 0.7])), 0.5 * arm.limits.a_max)
    load = HeldLoad(arm.name, 1.5, np.array([0.01, 0.008, 0.006]), GRASP, np.array([0.0, 80.0, 0.0]))
    bounded = torque_excess([arm], leg, [load], fraction=fraction)
    monkeypatch.setattr(torque, "_lever_arms", lambda a: np.full(a.nq, np.inf))
    full = torque_excess([arm], leg, [load], fraction=fraction)
    assert full is not None  # the squeeze puts this leg over these budgets
    assert bounded == full


def test_a_leg_over_the_budget_is_judged_against_the_limits_and_one_within_it_is_not_evaluated_again(
        arm, monkeypatch: pytest.MonkeyPatch) -> None:  # noqa: ANN001
    """limit_excess, the question the sequencer's legs and a grab's lift ask after their slower re-plans: of a leg
    over the budget, its worst sample over the torque limits themselves (None within them); of a leg within the
    budget, None without evaluating it again."""
    q = 0.5 * (arm.limits.q_min + arm.limits.q_max)
    leg = braking_trajectory(JointState(q, np.full(7, 0.3)), 0.5 * arm.limits.a_max)

    def pressing(force: float) -> list[HeldLoad]:
        return [HeldLoad(arm.name, 1.0, np.array([0.01, 0.01, 0.01]), GRASP, np.array([force, 0.0, 0.0]))]

    for force, within_limits in ((40.0, True), (80.0, False)):  # measured: 1.07 and 1.65 x the budget
        over = torque_excess([arm], leg, pressing(force))
        assert over is not None
        limit = limit_excess([arm], leg, pressing(force), over)
        assert limit == torque_excess([arm], leg, pressing(force), fraction=1.0)
        assert (limit is None) == within_limits
    calls: list[object] = []
    monkeypatch.setattr(torque, "torque_excess", lambda *args, **kwargs: calls.append(args))
    assert limit_excess([arm], leg, pressing(40.0), None) is None and calls == []


def test_an_arm_pressing_needs_more_torque_than_one_only_carrying(arm) -> None:  # noqa: ANN001
    q = 0.5 * (arm.limits.q_min + arm.limits.q_max)
    leg = braking_trajectory(JointState(q, np.full(7, 0.3)), 0.5 * arm.limits.a_max)
    carried = HeldLoad(arm.name, 1.0, np.array([0.01, 0.01, 0.01]), GRASP)
    pressing = HeldLoad(arm.name, 1.0, np.array([0.01, 0.01, 0.01]), GRASP, np.array([80.0, 0.0, 0.0]))
    assert torque_excess([arm], leg, [carried]) is None
    excess = torque_excess([arm], leg, [pressing])
    assert excess is not None and excess.joint.startswith("left/")
    assert excess.torque_nm == pytest.approx(excess.ratio * excess.limit_nm)


def test_held_loads_are_the_trackers_payloads_and_the_grabs_squeeze() -> None:
    """Each pad's share is the runner's payload (mass / 2 at pad_share_pose of the grasp, the object's inertia),
    and its force is the grab's squeeze_force along the face's inward normal: the grab's ContactData normal
    turned into the tool frame."""
    from impactctl.pipeline import plan_file

    planned = plan_file(str(ROOT / "tasks" / "grab.yaml"), seed=0)
    assert planned.plan is not None
    grab = planned.plan.steps[0]
    spec = planned.task.objects["parcel"]
    grasps = {a: np.asarray(g, float) for a, g in grab.data["tool_T_object"].items()}
    force = float(grab.data["squeeze_force"])
    loads = held_loads(grasps, spec.mass, spec.principal_inertia(), spec.size, force)
    T_obj = np.eye(4)
    T_obj[:3, 3] = spec.pose.position
    for ld, n_world in zip(loads, grab.data["normals"], strict=True):
        assert ld.mass == spec.mass / 2
        assert np.array_equal(ld.tool_T_object, pad_share_pose(grasps[ld.arm]))
        assert np.array_equal(ld.inertia, np.asarray(spec.principal_inertia()))
        R_tool = (T_obj @ np.linalg.inv(grasps[ld.arm]))[:3, :3]
        assert ld.tool_force is not None
        assert np.allclose(ld.tool_force, force * (R_tool.T @ np.asarray(n_world, float)), atol=1e-9)
    # one suction cup: the share at the CoM, no force (the one-arm legs' loads as before)
    (one,) = held_loads({"left": GRASP}, 0.5, (0.001, 0.001, 0.001), (0.1, 0.1, 0.1))
    assert one.tool_force is None and np.array_equal(one.tool_T_object, GRASP) and one.mass == 0.5


def test_face_normal_points_into_the_face_the_tool_point_is_on() -> None:
    size = (0.25, 0.20, 0.12)
    grasp = np.eye(4)
    grasp[:3, 3] = [0.0, 0.0, 0.1]  # the object 0.1 m along the tool's z: the tool point on its -z face
    assert np.allclose(face_normal(size, grasp), [0.0, 0.0, 1.0])


def _heavy_grab(tmp_path: Path, squeeze_force: float = 50.0) -> Path:
    """tasks/grab.yaml with a 6 kg parcel (the two arms' payload) on grippy pads squeezed with ``squeeze_force``:
    every check of the previous main passes (hold, payload, the squeeze's static torque); at 50 N its lift asks joint 6
    for 13.4 N m of its 12."""
    doc = yaml.safe_load((ROOT / "tasks" / "grab.yaml").read_text())
    doc["objects"]["parcel"].update(mass=6.0, friction=5.0)
    doc["steps"][0]["squeeze_force"] = squeeze_force
    path = tmp_path / f"heavy_grab_{squeeze_force:g}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_lift_over_the_torque_budget_is_carried_slower(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """At 26 N the 6 kg lift at the carry's full speed asks joint 6 for 1.05 x its budget (0.589 s, as main plans
    it; simulated, 0.966 of the limit): it is carried slower (0.759 s), and the simulation commands less
    (measured 0.921 of the limit)."""
    from impactctl.pipeline import plan_file

    path = _heavy_grab(tmp_path, 26.0)
    planned = plan_file(str(path), seed=0)
    assert planned.plan is not None
    (lift,) = [p for p in planned.plan.pieces["left"] if p.phase == "lift"]
    assert lift.trajectory.duration > 0.7
    assert _peak_torque_ratio(path, monkeypatch, bypass=False) < 0.95


def test_a_squeeze_whose_hold_needs_the_parcels_share_past_the_budget_is_refused(tmp_path: Path) -> None:
    """The grab's static squeeze check carries each arm's share at its pad too (as the tracker does from the
    contact on): 6 kg at 50 N needs 12 N m of joint 6's 12 at the contact states (the arms alone: within)."""
    from impactctl.errors import TaskFileError
    from impactctl.pipeline import plan_file

    with pytest.raises(TaskFileError) as err:
        plan_file(str(_heavy_grab(tmp_path)), seed=0)
    text = str(err.value)
    assert "heavy_grab_50.yaml:" in text and "steps[0].squeeze_force: squeezing parcel with 50.0 N per pad" in text
    assert "needs 12 N m at panda_joint6 of left, over its budget" in text and "smaller squeeze_force" in text


def _without_the_grabs_static_check(monkeypatch: pytest.MonkeyPatch) -> None:
    """The grab's own torque checks per contact candidate off (its LiftChecks without the pads' load: the lift only)."""
    import impactctl.skills.grab as grab
    from impactctl.skills.grab_lift import LiftChecks

    monkeypatch.setattr(grab, "LiftChecks", lambda *args: LiftChecks(*args[:7]))


def test_a_lift_past_the_torque_limits_is_refused_naming_arm_joint_time_and_fix(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The sequencer's check of the lift itself, should a skill let such a grab through."""
    from impactctl.pipeline import plan_file

    _without_the_grabs_static_check(monkeypatch)
    planned = plan_file(str(_heavy_grab(tmp_path)), seed=0)
    assert planned.plan is None and planned.failure is not None
    assert planned.failure.step_index == 0 and planned.failure.skill == "grab"
    text = f"{planned.failure.message} {planned.failure.hint}"
    assert "steps[0]: the two-arm leg to lift needs" in text
    assert "left/panda_joint6" in text and "at t = 0.290 s" in text and "limit 12.0 N m" in text
    assert "13.4 N m" in text and "shares held left 3 kg, right 3 kg, pads squeezing left 50 N, right 50 N" in text
    assert "smaller squeeze_force" in text and "lighter parcel" in text


def _peak_torque_ratio(task_path: Path, monkeypatch: pytest.MonkeyPatch, *, bypass: bool) -> float:
    """The largest |τ| / τ_max the simulation's tracker commands over the run of ``task_path``'s plan (``bypass``:
    planned without refusing a squeeze or two-arm leg over the limits, as the previous main planned it)."""
    import impactctl.sim.runner as runner
    from impactctl.pipeline import plan_file
    from impactctl.robot import load_robot
    from impactctl.sequencer import Sequencer

    if bypass:
        _without_the_grabs_static_check(monkeypatch)
        monkeypatch.setattr(Sequencer, "_within_limit", lambda self, i, label, over, arms, loads: over[0][:3])
    planned = plan_file(str(task_path), seed=0)
    assert planned.plan is not None
    peak = [0.0]
    build = runner.build_tracker

    def recording(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        tracker = build(*args, **kwargs)
        step, limit = tracker.step_stacked, np.asarray(tracker.tau_max, float)

        def tracked(*a):  # noqa: ANN002, ANN202
            out = step(*a)
            peak[0] = max(peak[0], float(np.max(np.abs(out.tau) / limit)))
            return out

        tracker.step_stacked = tracked
        return tracker

    monkeypatch.setattr(runner, "build_tracker", recording)
    runner.run_sequence(planned.task, load_robot(planned.task.cell), planned.plan)
    return peak[0]


def test_the_simulation_saturates_the_refused_lift_and_not_the_accepted_grab(tmp_path: Path,
                                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """One world: the refused lift, simulated as main plans it, drives a joint to its torque limit (the tracker's
    torque rows cap it; measured 1.000), while tasks/grab.yaml, accepted, stays within the planner's budget
    (measured 0.68 of the limit)."""
    assert _peak_torque_ratio(ROOT / "tasks" / "grab.yaml", monkeypatch, bypass=False) < torque.TORQUE_FRACTION
    assert _peak_torque_ratio(_heavy_grab(tmp_path), monkeypatch, bypass=True) >= 1.0 - 1e-6


@pytest.mark.parametrize("field", ["mass", "inertia", "tool_T_object", "tool_force"])
def test_a_load_that_is_not_finite_is_refused_where_it_enters(field: str) -> None:
    """A NaN in a held load would pass the budget comparisons as within the limits (NaN > 1 is False): the
    load refuses it when it is made, naming the arm."""
    values = {"mass": 1.0, "inertia": np.full(3, 0.01), "tool_T_object": GRASP.copy(),
              "tool_force": np.array([0.0, 0.0, 20.0])}
    bad = np.asarray(values[field], float).copy()
    bad.flat[0] = np.nan
    values[field] = float(bad) if field == "mass" else bad
    with pytest.raises(ValueError, match="'left' is not finite"):
        HeldLoad("left", **values)
