"""The box skill: via-point at M arriving at v_M+ + Λ⁻¹J, check() at validate time, refusals."""

import numpy as np
import pytest

from impactctl.errors import UnreachableTarget
from impactctl.planning.braking import BRAKE_FRACTION, braking_stop
from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills.base import SkillContext
from impactctl.skills.box import BoxSkill
from impactctl.skills.box_impact import contact_inertia, contact_jacobian, pad_face
from impactctl.taskfile import parse_taskfile

TASK = """
cell: dual_panda
objects:
  parcel: {{size: {size}, mass: 0.5, friction: {mu}, pose: {{position: [0.0, 0.05, {z}]}}}}
steps:
  - {{skill: box, robot: right, object: parcel{extra}}}
"""


def make(size=(0.2, 0.1, 0.2), mu=0.6, extra="", **step_fields):
    """A parsed task file; ``step_fields`` are swapped in after parsing (parse_taskfile runs check())."""
    task = parse_taskfile(TASK.format(size=list(size), mu=mu, z=size[2] / 2, extra=extra))
    if not step_fields:
        return task
    return task.model_copy(update={"steps": [task.steps[0].model_copy(update=step_fields)]})


def unchecked(size, mu):
    """A task whose parcel violates a condition (built past the validation that would refuse it)."""
    task = make()
    spec = task.objects["parcel"]
    pose = spec.pose.model_copy(update={"position": (0.0, 0.05, size[2] / 2)})
    bad = spec.model_copy(update={"size": tuple(size), "friction": mu, "pose": pose})
    return task.model_copy(update={"objects": {"parcel": bad}})


@pytest.fixture(scope="module")
def cell():
    return load_robot("dual_panda")


@pytest.fixture(scope="module")
def planned(cell):
    task = make()
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    return task, BoxSkill().plan(task.steps[0], ctx)


def test_via_point_hits_M_with_the_impact_velocity(cell, planned):
    _, plan = planned
    (via,) = plan.via_points
    assert via.event == "impact" and via.robots == ("right",)
    assert len(via.candidates) >= 2  # several IK solutions
    M = np.array(plan.prediction["impact_point"])
    v_M = np.array(plan.prediction["contact_point_velocity"])
    np.testing.assert_allclose(M, [0.0, 0.0, 0.15], atol=1e-12)  # near face (facing the right arm)
    arm = cell.arms["right"]
    J = plan.data["tool_impulse"]
    assert len(via.candidate_predictions) == len(via.candidates)
    pad = pad_face(arm)
    for c, extra in zip(via.candidates, via.candidate_predictions, strict=True):
        T = arm.fk(c.q)
        # the pad's lowest edge (where the impulse acts on a face turning about its bottom pivot) is at M
        offset, _ = pad.edge(T.rotation)
        np.testing.assert_allclose(T.translation + offset, M, atol=1e-6)
        assert offset[2] < -5e-3  # the tool point sits above M by half the pad
        np.testing.assert_allclose(T.rotation[:, 2], [0.0, 1.0, 0.0], atol=1e-6)  # tool z = push direction
        # each candidate arrives at its own v_tool along v_M+, fast enough that after the plastic sticking
        # impact (the arm's inertia at the pad's edge) pad and face share v_M+
        v = np.array(extra["impact_velocity"])
        np.testing.assert_allclose(arm.twist(c.q, c.qd)[:3], v, atol=1e-6)
        Lam = contact_inertia(arm, c.q, offset)
        np.testing.assert_allclose(Lam @ (v - v_M), extra["data"]["tool_impulse"], atol=1e-6)
        assert extra["speed_factor"] > 1.0
        assert np.all(np.abs(c.qd) <= arm.limits.v_max)
        assert arm.within_limits(c.q)
        # the joints can brake to rest inside their limits right after the impact (the pad leaves the face)
        assert arm.within_limits(braking_stop(c, BRAKE_FRACTION * arm.limits.a_max))
    np.testing.assert_allclose(J, via.candidate_predictions[0]["data"]["tool_impulse"])


def test_prediction_retreat_and_object_after(cell, planned):
    _, plan = planned
    pr = plan.prediction
    assert pr["desired_tilt_rad"] == pytest.approx(np.pi / 2)
    assert pr["omega_plus"] == pytest.approx(3.99740, rel=1e-5)
    assert pr["predicted_post_impact_angular_velocity_rad_s"] == pr["omega_plus"]
    assert pr["energy_margin"] == 0.15
    np.testing.assert_allclose(plan.retreat["right"].q, cell.arms["right"].home)
    np.testing.assert_allclose(plan.retreat["right"].qd, 0.0)
    after = plan.objects_after["parcel"]
    assert after.resting and not after.held_by
    np.testing.assert_allclose(after.pose.position, [0.0, 0.2, 0.05], atol=1e-12)


def test_check_reports_conditions_on_fields():
    assert BoxSkill().check(make().steps[0], make()) == []
    thin = unchecked((0.2, 0.15, 0.02), 0.6)  # l <= 1.8 cm at every height tried: the pad would hit the table
    issues = BoxSkill().check(thin.steps[0], thin)
    assert issues and issues[0].field == "impact_height_ratio" and "eq. 19 (thickness)" in issues[0].message
    half = make(tilt=3.14159)
    issues = BoxSkill().check(half.steps[0], half)
    assert [i.field for i in issues][:1] == ["tilt"]


def test_friction_cone_is_judged_per_impact_configuration_not_at_validate_time():
    """Eq. 20 (the pad's friction cone) depends on the arm's inertia at the impact configuration, so
    validate no longer refuses on it; plan does, per candidate, naming the condition."""
    flat = unchecked((0.2, 0.15, 0.1), 0.6)  # x_M / l = 2 > μ_pad = 1.5 x 0.6
    assert BoxSkill().check(flat.steps[0], flat) == []


@pytest.mark.parametrize("size,mu", [((0.2, 0.15, 0.1), 0.6), ((0.2, 0.16, 0.2), 0.4)])
def test_plan_refuses_infeasible_parcels(cell, size, mu):
    task = unchecked(size, mu)
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    with pytest.raises(UnreachableTarget) as err:
        BoxSkill().plan(task.steps[0], ctx)
    # the sticking approach needs more than the arm's joint velocities at every impact height tried
    assert "with one impulse at any impact height" in str(err.value) and "m/s" in str(err.value)


def test_validation_runs_the_check():
    from impactctl.errors import TaskFileError

    with pytest.raises(TaskFileError) as err:
        parse_taskfile(TASK.format(size=[0.2, 0.15, 0.02], mu=0.6, z=0.01, extra=", impact_height_ratio: 0.5"))
    assert "steps[0].impact_height_ratio" in str(err.value) and "eq. 19 (thickness)" in str(err.value)


def test_push_direction_override(cell):
    task = make(extra=", push_direction: [1.0, 0.0]", size=(0.1, 0.2, 0.2))
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(1))
    plan = BoxSkill().plan(task.steps[0], ctx)
    np.testing.assert_allclose(plan.data["push_direction"], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(plan.prediction["impact_point"], [-0.05, 0.05, 0.15], atol=1e-12)


def test_a_refusal_names_the_stated_field_whose_default_makes_it_feasible():
    """A tall 1.86 kg parcel hit at a stated 0.82 of its height: no sticking approach at that height is
    within the joint velocity limits (the face leaves M faster there, ω⁺|OM|); left out, the skill's own
    height boxes it. The refusal says so, on that field."""
    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.146, 0.251, 0.295], mass: 1.855, friction: 0.66,
      pose: {position: [0.767, 0.197, 0.1475], rpy: [0.0, 0.0, 0.45]}}
fixtures:
  table: {kind: box, size: [0.8, 1.4, 0.02], pose: {position: [0.65, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: p, impact_height_ratio: 0.82}
""")
    cell = load_robot("panda")
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    with pytest.raises(UnreachableTarget) as err:
        BoxSkill().plan(task.steps[0], ctx)
    assert err.value.field == "impact_height_ratio"
    assert (err.value.hint or "").startswith("leave impact_height_ratio out: the skill then boxes it")
    assert "joint velocity limits" in str(err.value)


#: 0.29 kg, hit at a stated 0.87 of its 16.8 cm height with a stated margin 0.33 (fidelity box_table seed 0
#: #1): refused until session 7, when the retry's norm bound on the tool's turn gave up after 6 cuts.
HIGH_HIT = """
cell: panda
objects:
  p: {size: [0.132, 0.245, 0.168], mass: 0.287, friction: 0.83, restitution: 0.18,
      pose: {position: [0.601, 0.518, 0.084], rpy: [0.0, 0.0, 0.51]}}
fixtures:
  table: {kind: box, size: [0.8, 1.4, 0.02], pose: {position: [0.65, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: p, push_direction: [0.873, 0.488], impact_height_ratio: 0.87,
     energy_margin: 0.33}
"""


def test_a_stated_high_impact_is_honoured_with_the_tools_turn_within_its_norm_bound():
    """The stated 0.87 is boxed (no field changed): the retry bounds the tool's turn |w| by the angular
    speed limit, cut along each violating turn until the LP's optimum meets it, before and after the
    impact; the joint velocities within their limits on both sides."""
    task = parse_taskfile(HIGH_HIT)
    cell = load_robot("panda")
    arm = cell.arms["panda"]
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    plan = BoxSkill().plan(task.steps[0], ctx)
    assert plan.prediction["impact_height_ratio"] == 0.87
    for state, per in zip(plan.via_points[0].candidates, plan.via_points[0].candidate_predictions, strict=True):
        J = np.asarray(per["data"]["tool_impulse"])
        offset = np.asarray(per["impact_pad_point"]) - arm.fk(state.q).translation
        Jc = contact_jacobian(arm, state.q, offset)
        qd_after = state.qd - np.linalg.solve(arm.mass_matrix(state.q), Jc.T @ J)
        for qd in (state.qd, qd_after):
            assert np.all(np.abs(qd) <= arm.limits.v_max * (1 + 1e-6))
            assert np.linalg.norm(arm.jacobian(state.q)[3:] @ qd) <= arm.ee_w_max * (1 + 1e-6)


def test_a_refusal_quotes_the_least_joint_speed_of_every_candidate():
    """The reason quoted is the least joint speed any (push, height, pad roll, IK solution) needs, not the last
    one tried (seed 2 #0 of the fidelity family quoted 1.57 where 1.36 had been found)."""
    import re

    from impactctl.skills.box import _refusal, search_impacts

    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.227, 0.274, 0.292], mass: 1.205, friction: 0.86,
      pose: {position: [0.471, -0.284, 0.146], rpy: [0.0, 0.0, 2.43]}}
fixtures:
  table: {kind: box, size: [0.8, 1.4, 0.02], pose: {position: [0.65, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: p}
""")
    cell = load_robot("panda")
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(0))
    found = search_impacts(task.steps[0], ctx)
    assert not found.candidates
    uses = [float(m.group(1)) for r in found.reasons
            if (m := re.match(r"the least joint speed of a sticking approach is ([0-9.]+)", r))]
    assert len(uses) >= 2 and uses[-1] > min(uses)  # the last one tried is not the least
    error = _refusal(task.steps[0], ctx, found)
    refusal = str(error)
    quoted = re.search(r"the least joint speed of a sticking approach is ([0-9.]+)", refusal)
    assert quoted is not None and float(quoted.group(1)) == min(uses)
    # nothing stated to leave out: the hint is on the object and states where it stands, not a way to move it
    assert error.field == "object"
    assert "it stands 0.55 m from the arm's base" in str(error.hint)
    assert f"ω+ {found.pred.omega_plus:.2f} rad/s" in str(error.hint) and "farther" not in str(error.hint)


def test_the_last_search_lets_the_pad_end_the_impulses_drop_closer_to_the_face():
    """A 1.75 kg parcel near the base (fidelity box_table seed 5 #4): every sticking approach within the
    limits leaves the pad 0.2-0.3 mm into the turning face at the end of the impulse's 2-tick drop, so no
    search at the 0.2 mm bound has a candidate with a clear run-up; the last search (0.4 mm) boxes it
    (simulated: 2 ms of contact, ω⁺ −1.2 %)."""
    from impactctl.skills.box import search_impacts
    from impactctl.skills.box_candidates import IK_RETRY_PER_ORIENTATION, SEPARATION_TOL_M

    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.168, 0.234, 0.241], mass: 1.754, friction: 0.8,
      pose: {position: [0.517, 0.445, 0.1205], rpy: [0.0, 0.0, 3.65]}}
fixtures:
  table: {kind: box, size: [0.8, 1.4, 0.02], pose: {position: [0.65, 0.0, -0.01]}}
steps:
  - {skill: box, robot: panda, object: p, push_direction: [0.874, 0.487], impact_height_ratio: 0.76}
""")
    cell = load_robot("panda")
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(5))
    strict = search_impacts(task.steps[0], ctx, IK_RETRY_PER_ORIENTATION, full_turn=True,
                            separation_tol=SEPARATION_TOL_M)
    assert not any(c.clear_run_up for c in strict.candidates)
    assert any("the pad would stay on the face" in r for r in strict.reasons)
    ctx = SkillContext(cell, task, initial_world(task, cell), 0, np.random.default_rng(5))
    plan = BoxSkill().plan(task.steps[0], ctx)
    assert plan.prediction["impact_height_ratio"] == 0.76
    assert all(after is not None for after in plan.via_points[0].after_event)


def test_the_post_impact_legs_are_handed_over_unbuilt(planned):
    """Each candidate's post-impact leg is a function that builds it (the planner calls the chosen one's):
    a trajectory from that candidate's impact state, built once."""
    from impactctl.skills.box_separation import PostImpactLeg
    from impactctl.steering.trajectory import Trajectory

    (via,) = planned[1].via_points
    assert len(via.after_event) == len(via.candidates)
    for leg, state in zip(via.after_event, via.candidates, strict=True):
        assert isinstance(leg, PostImpactLeg)
        built = leg()
        assert isinstance(built, Trajectory) and leg() is built
        np.testing.assert_array_equal(built.start_state.q, state.q)
        np.testing.assert_array_equal(built.start_state.qd, state.qd)
