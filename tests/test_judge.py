"""Judging: every skill's failure verdicts (and its ok one), and the run-level judge with a divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impactctl.judge import judge_run, measurements
from impactctl.plan_types import StepRecord
from impactctl.sim.outcomes import Divergence, SimResult, StepResult
from impactctl.skills import registry
from impactctl.skills.box_outcome import BoxOutcome
from impactctl.skills.grab_outcome import GrabOutcome
from impactctl.skills.lifecycle import VIA_POINT_TOLERANCE_M, TrackingStats, Verdict
from impactctl.skills.steps import BoxStep, GrabStep, MoveStep, PickStep, TossStep
from impactctl.skills.toss_outcome import TossOutcome

TRACK = TrackingStats(0.01, 0.1, 0.001, 0.01)
TARGET = [0.8, 0.0, 0.1]
V_PRED = [1.0, 0.0, -2.0]


def _record(index, skill, prediction=None, robots=("panda",)):
    return StepRecord(index=index, skill=skill, robots=tuple(robots), t_start_s=0.0, t_end_s=1.0, via_points=[],
                      trajectory_duration_s=1.0, lower_bound_s=1.0, planning_time_s=0.0,
                      prediction=dict(prediction or {}))


def _toss_step(**kw):
    return TossStep(robot="panda", object="p", target={"position": TARGET, **kw.pop("target", {})}, **kw)


def _landed(error=0.005, v=V_PRED, orientation_error=None):
    return TossOutcome(released_at_s=1.0, release_position=np.zeros(3), release_velocity=np.ones(3),
                       flight_time_s=0.4, landing_time_s=1.4, landing_position=np.array(TARGET) + [error, 0, 0],
                       landing_velocity=np.array(v, float), landing_rpy=np.zeros(3), landing_error_m=error,
                       landing_orientation_error_rad=orientation_error, peak_height_m=0.5)


def _judge(skill, step, outcome, prediction=None, tracking=TRACK) -> Verdict:
    return registry.get(skill).judge(step, _record(0, skill, prediction), outcome, tracking)


TOSS_PRED = {"target_position": TARGET, "predicted_landing_velocity": V_PRED}


def test_toss_within_tolerance_is_ok():
    assert _judge("toss", _toss_step(), _landed(), TOSS_PRED) == Verdict("ok", "")


def test_toss_missed():
    v = _judge("toss", _toss_step(tolerance_m=0.02), _landed(error=0.05), TOSS_PRED)
    assert v.status == "failed" and v.message == "landing error 0.050 m > tolerance 0.020 m"


def test_toss_never_descended():
    out = TossOutcome(released_at_s=1.0, peak_height_m=0.6)  # above the plane z = 0.1, no crossing seen
    v = _judge("toss", _toss_step(), out, TOSS_PRED)
    assert v.status == "failed" and "never descended through the target plane z = 0.100 m" in v.message


def test_toss_peaked_short_says_by_how_much():
    out = TossOutcome(released_at_s=1.0, peak_height_m=0.0996)
    v = _judge("toss", _toss_step(), out, TOSS_PRED)
    assert v.status == "failed" and "peaked at z = 0.0996 m, 0.4 mm short" in v.message


def test_toss_never_released():
    assert "never released" in _judge("toss", _toss_step(), TossOutcome(), TOSS_PRED).message


def test_toss_landing_speed_is_judged_against_the_prediction_not_the_request():
    step = _toss_step(landing_velocity=(2.0, 0.0, -2.5))  # the request the plan could not meet (3.2 m/s)
    assert _judge("toss", step, _landed(v=V_PRED), TOSS_PRED).status == "ok"
    fast = [1.2, 0.0, -2.4]  # 20 % faster than predicted
    v = _judge("toss", step, _landed(v=fast), TOSS_PRED)
    assert v.status == "failed" and "from the predicted 2.236 m/s (tolerance 5 %)" in v.message


def test_toss_orientation_is_judged_only_with_a_target_rpy():
    step = _toss_step(target={"rpy": (0.0, 0.0, 0.5)}, orientation_tolerance_rad=0.2)
    v = _judge("toss", step, _landed(orientation_error=0.3), TOSS_PRED)
    assert v.status == "failed" and "landing orientation 0.300 rad from target.rpy > tolerance 0.200" in v.message
    assert _judge("toss", step, _landed(orientation_error=0.1), TOSS_PRED).status == "ok"
    assert _toss_step().orientation_tolerance_rad == pytest.approx(0.26)


BOX = BoxStep(robot="panda", object="p")


def test_box_tilted_is_ok_and_not_tilted_fails():
    assert _judge("box", BOX, BoxOutcome(math.pi / 2, True, True, 0.4, 4.0, 1e-3, 0.0, 4.0)).status == "ok"
    v = _judge("box", BOX, BoxOutcome(0.3, False, True, 0.4))
    assert v.status == "failed" and "did not tilt onto the next face (final tilt 0.300 rad, desired 1.571" in v.message
    v = _judge("box", BOX, BoxOutcome(1.2, False, False, 2.0))
    assert "had not settled" in v.message
    assert "not measured" in _judge("box", BOX, BoxOutcome(None, False, False, None)).message


GRAB = GrabStep(robots=["left", "right"], object="p")


def test_grab_simultaneous_and_held_is_ok():
    out = GrabOutcome(0.001, {"left": 1.0, "right": 1.001}, True, 1e-4, [0.2, 0.2], 20.0, [21.0, 19.5], 3e-3)
    assert _judge("grab", GRAB, out).status == "ok"


def test_grab_pad_force_off_by_more_than_15_percent_or_tracking_off_fails():
    def judge(out: GrabOutcome) -> Verdict:
        return registry.get("grab").judge(GRAB, _record(0, "grab", robots=("left", "right")), out, TRACK)

    out = GrabOutcome(0.001, {"left": 1.0, "right": 1.001}, True, 1e-4, [0.2, 0.2], 20.0, [23.2, 20.0], 3e-3)
    v = judge(out)
    assert v.status == "failed" and v.message == "left pad pressed 23.2 N on average, not 20.0 N within 15 %"
    out = GrabOutcome(0.001, {"left": 1.0, "right": 1.001}, True, 1e-4, [0.2, 0.2], 20.0, [20.0, 20.0], 0.012)
    v = judge(out)
    assert v.status == "failed"
    assert "joint tracking error 0.0120 rad while held in the grab > its tolerance 0.01" in v.message


def test_grab_faster_than_the_impact_speed_bound_fails():
    out = GrabOutcome(0.001, {"left": 1.0, "right": 1.001}, True, 1e-4, [0.2, 0.31], 20.0, [20.0, 20.0], 3e-3)
    v = registry.get("grab").judge(GRAB, _record(0, "grab", {"impact_velocity_cap_m_s": 0.3}, ("left", "right")),
                                   out, TRACK)
    assert v.status == "failed" and v.message == "right hit at 0.3100 m/s > the impact-speed bound 0.3000 m/s"


def test_grab_not_simultaneous():
    out = GrabOutcome(0.005, {"left": 1.0, "right": 1.005}, True, 1e-4, [0.2, 0.2])
    v = _judge("grab", GRAB, out)
    assert v.status == "failed" and v.message.startswith("arrival time difference 5.0 ms > 2 ms")


def test_grab_not_held_and_one_pad_missing():
    v = _judge("grab", GRAB, GrabOutcome(None, {"left": 1.0}, False, 0.05))
    assert v.status == "failed"
    assert "both pads did not touch the parcel (touched: left)" in v.message
    assert "not held for 1 s of lifting (largest slip 50.0 mm, allowed 20 mm)" in v.message


@pytest.mark.parametrize("skill, step", [("move", MoveStep(robot="panda", q=[0.0] * 7)),
                                         ("pick", PickStep(robot="panda", object="p"))])
def test_reaching_skills_fail_when_a_via_point_is_missed(skill, step):
    assert _judge(skill, step, None).status == "ok"
    missed = TrackingStats(0.3, 1.0, 2 * VIA_POINT_TOLERANCE_M, 0.1)
    v = _judge(skill, step, None, tracking=missed)
    assert v.status == "failed" and v.message.startswith("the tool missed its via-point by 0.020 m (> 0.010 m)")
    assert "max joint error 0.300 rad" in v.message


class _Task:
    steps = [MoveStep(robot="panda", q=[0.0] * 7), BOX, MoveStep(robot="panda", q=[0.0] * 7)]


class _Plan:
    steps = [_record(0, "move"), _record(1, "box", {"desired_tilt_rad": math.pi / 2}), _record(2, "move")]


def test_measurements_judge_every_executed_step_and_a_divergence_fails_its_step():
    ok = SimResult([StepResult(0, "move", ("panda",), TRACK),
                    StepResult(1, "box", ("panda",), TRACK,
                               BoxOutcome(math.pi / 2, True, True, 0.3, 4.0, 1e-3, 0.0, 4.0)),
                    StepResult(2, "move", ("panda",), TRACK)], 3.0, 1.0, 3000)
    assert [m.status for m in measurements(_Task(), _Plan(), ok)] == ["ok", "ok", "ok"]
    stopped = SimResult(ok.steps[:2], 1.5, 1.0, 1500,
                        stopped=Divergence(1, 1.234, "p moves at 25.0 m/s > 20.0 m/s"))
    run = judge_run(_Task(), _Plan(), stopped)
    assert [m.index for m in run.steps] == [0, 1] and run.simulated_time_s == 1.5
    assert run.steps[0].status == "ok"
    assert run.steps[1].status == "failed"
    assert run.steps[1].message == ("the simulation diverged at t = 1.234 s and was stopped: "
                                    "p moves at 25.0 m/s > 20.0 m/s")
    assert run.steps[1].outcome == {"final_tilt_rad": math.pi / 2, "tilted": True, "settled": True,
                                    "settle_time_s": 0.3, "post_impact_angular_velocity_rad_s": 4.0,
                                    "contact_duration_s": 1e-3, "separation_tilt_rad": 0.0}
