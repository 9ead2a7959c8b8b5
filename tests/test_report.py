"""Run/plan report: exactly the documented keys, finite JSON only, status logic, the table."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
from pydantic import ValidationError
from rich.console import Console

from impactctl.plan_types import StepRecord, ViaPointRecord
from impactctl.report import (
    PlanReport,
    RunReport,
    StepMeasurement,
    StepReport,
    TrackingReport,
    plan_report,
    render_table,
    run_report,
)

RUN_KEYS = {"task_file", "seed", "success", "planning_time_s", "simulated_time_s", "wall_time_s", "steps"}
STEP_KEYS = {"index", "skill", "robots", "status", "message", "via_points", "trajectory_duration_s",
             "lower_bound_s", "tracking", "outcome", "warnings"}
VIA_KEYS = {"robot", "time_s", "q", "qd", "event"}
TRACK_KEYS = {"max_position_error_rad", "max_velocity_error_rad_s", "via_point_position_error_m",
              "via_point_velocity_error_m_s", "free_motion_position_error_rad", "free_motion_velocity_error_rad_s"}
Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def _step(index, skill, robots, prediction, **kw):
    vias = [ViaPointRecord(r, 0.5 + index, tuple(Q), (0.1,) * 7, "impact") for r in robots]
    base = dict(index=index, skill=skill, robots=tuple(robots), t_start_s=float(index), t_end_s=index + 1.0,
                via_points=vias, trajectory_duration_s=1.0, lower_bound_s=0.7, planning_time_s=0.01,
                prediction=prediction)
    base.update(kw)
    return StepRecord(**base)


TOSS_PREDICTION = {"target_position": np.array([0.0, 0.85, 0.05]), "desired_landing_velocity": [0.0, 0.5, -2.0],
                   "predicted_release_position": [0.0, 0.5, 0.3], "predicted_release_velocity": [0.0, 1.0, 1.0],
                   "predicted_flight_time_s": 0.35, "predicted_landing_position": [0.0, 0.85, 0.05],
                   "predicted_landing_velocity": [0.0, 0.5, -2.0], "predicted_landing_error_m": 1e-4,
                   "predicted_rest_position": [0.0, 0.9, 0.025]}
TOSS_MEASURED = {"released_at_s": 2.1, "release_position": [0.0, 0.5, 0.3], "release_velocity": [0.0, 1.0, 1.0],
                 "flight_time_s": 0.36, "landing_time_s": 2.46, "landing_velocity": [0.0, 0.52, -1.98],
                 "landing_rpy": [0.0, 0.0, 0.1], "landing_orientation_error_rad": None, "peak_height_m": 0.35,
                 "rest_time_s": 2.9, "rest_position": [0.0, 0.88, 0.025], "rest_error_m": 0.02}


def _plan():
    steps = [
        _step(0, "box", ["right"], {"desired_tilt_rad": 1.5708, "impact_speed_m_s": np.float64(0.9),
                                    "predicted_post_impact_angular_velocity_rad_s": 4.5}),
        _step(1, "grab", ["left", "right"], {"predicted_arrival_time_difference_s": 0.0,
                                             "predicted_impact_velocities_m_s": [0.2, 0.2]}),
        _step(2, "toss", ["left", "right"], TOSS_PREDICTION, warnings=("v unreachable",)),
    ]
    return SimpleNamespace(steps=steps)


@dataclass(frozen=True)
class Sim:
    steps: list
    simulated_time_s: float


TRACK = {"max_position_error_rad": 2e-3, "max_velocity_error_rad_s": 1e-2, "via_point_position_error_m": 1e-3,
         "via_point_velocity_error_m_s": 5e-3}


def _sim(toss_error=0.012):
    return Sim([
        StepMeasurement(0, TRACK, {"final_tilt_rad": 1.55, "tilted": True, "settled": True, "settle_time_s": 0.4,
                                   "post_impact_angular_velocity_rad_s": 4.4, "contact_duration_s": 0.001,
                                   "separation_tilt_rad": 0.01}),
        StepMeasurement(1, TRACK, {"arrival_time_difference_s": 0.0008, "impact_velocities_m_s": [0.2, 0.19],
                                   "held": np.bool_(True), "contact_times_s": {"left": 1.0, "right": 1.0008},
                                   "max_slip_m": 1e-4, "squeeze_force_n": 20.0, "pad_normal_force_n": [20.1, 19.9],
                                   "hold_tracking_error_rad": 2e-3, "impact_transient_error_rad": 8e-3,
                                   "carried_tracking_error_rad": 6e-3}),
        StepMeasurement(2, TRACK, {**TOSS_MEASURED, "landing_position": np.array([0.005, 0.86, 0.05]),
                                   "landing_error_m": toss_error}),
    ], simulated_time_s=3.0)


TASK = SimpleNamespace(source="/tmp/task.yaml")


def test_run_report_has_exactly_the_documented_keys():
    rep = run_report(TASK, _plan(), _sim(), 3, planning_time_s=0.5, wall_time_s=4.0)
    d = json.loads(rep.to_json())
    assert set(d) == RUN_KEYS
    assert d["task_file"] == "/tmp/task.yaml" and d["seed"] == 3 and d["success"] is True
    for s in d["steps"]:
        assert set(s) == STEP_KEYS and s["status"] == "ok" and s["message"] == ""
        assert set(s["tracking"]) == TRACK_KEYS
        assert all(set(v) == VIA_KEYS for v in s["via_points"])
    box, grab, toss = (s["outcome"] for s in d["steps"])
    assert {"desired_tilt_rad", "final_tilt_rad", "tilted"} <= set(box) and box["tilted"] is True
    assert {"arrival_time_difference_s", "impact_velocities_m_s", "held"} <= set(grab) and grab["held"] is True
    assert set(toss) == set(TOSS_PREDICTION) | set(TOSS_MEASURED) | {"landing_position", "landing_error_m"}
    assert toss["landing_position"] == [0.005, 0.86, 0.05]
    # a prediction is never replaced by a measurement: both are there, under their own names
    assert toss["predicted_release_position"] == [0.0, 0.5, 0.3] and toss["release_position"] == [0.0, 0.5, 0.3]
    assert toss["predicted_flight_time_s"] == 0.35 and toss["flight_time_s"] == 0.36
    assert [s["warnings"] for s in d["steps"]] == [[], [], ["v unreachable"]]


def test_plan_report_has_predicted_fields_only():
    rep = plan_report(TASK, _plan(), 3, 0.5)
    d = json.loads(rep.to_json())
    assert set(d) == {"task_file", "seed", "success", "planning_time_s", "steps"}
    for s in d["steps"]:
        assert set(s) == STEP_KEYS - {"tracking"}
    box, grab, toss = (s["outcome"] for s in d["steps"])
    assert set(box) == {"desired_tilt_rad", "impact_speed_m_s", "predicted_post_impact_angular_velocity_rad_s"}
    assert set(toss) == set(TOSS_PREDICTION)
    assert "held" not in grab and set(grab) == {"predicted_arrival_time_difference_s",
                                                     "predicted_impact_velocities_m_s"}
    assert d["steps"][2]["warnings"] == ["v unreachable"]
    assert d["steps"][0]["via_points"][0]["q"] == Q


def test_nan_becomes_null_with_a_message_and_never_a_nan_token():
    sim = _sim(toss_error=float("nan"))
    sim.steps[0].tracking["max_position_error_rad"] = math.inf  # shared dict: restored below
    try:
        rep = run_report(TASK, _plan(), sim, 3, planning_time_s=0.5, wall_time_s=4.0)
    finally:
        sim.steps[0].tracking["max_position_error_rad"] = 2e-3
    text = rep.to_json()
    assert "NaN" not in text and "Infinity" not in text
    d = json.loads(text)
    assert d["steps"][2]["outcome"]["landing_error_m"] is None
    assert "landing_error_m is nan" in d["steps"][2]["message"]
    assert d["steps"][0]["tracking"]["max_position_error_rad"] is None
    assert "max_position_error_rad is inf" in d["steps"][0]["message"]


def test_models_reject_non_finite_numbers():
    with pytest.raises(ValidationError):
        TrackingReport(max_position_error_rad=float("nan"), max_velocity_error_rad_s=0.0,
                       via_point_position_error_m=0.0, via_point_velocity_error_m_s=0.0)
    with pytest.raises(ValidationError, match="not finite"):
        StepReport(index=0, skill="toss", robots=["a"], status="ok", message="", via_points=[],
                   trajectory_duration_s=1.0, lower_bound_s=1.0, tracking=None,
                   outcome={"landing_position": [0.0, float("inf"), 0.0]})
    with pytest.raises(ValidationError):
        RunReport(task_file="t", seed=0, success=True, planning_time_s=float("nan"), simulated_time_s=0.0,
                  wall_time_s=0.0, steps=[])
    with pytest.raises(ValidationError):  # no undocumented keys
        PlanReport(task_file="t", seed=0, success=True, planning_time_s=0.0, steps=[], extra=1)


def test_failed_measurement_and_missing_step_fail_the_run():
    sim = _sim()
    sim = Sim([sim.steps[0], StepMeasurement(1, TRACK, {"held": False}, "failed", "the parcel slipped")], 2.0)
    rep = run_report(TASK, _plan(), sim, None, planning_time_s=0.5, wall_time_s=3.0)
    assert not rep.success
    assert [s.status for s in rep.steps] == ["ok", "failed", "failed"]
    assert "the parcel slipped" in rep.steps[1].message
    assert "arrival_time_difference_s was not measured" in rep.steps[1].message
    assert rep.steps[1].outcome["held"] is False and rep.steps[1].outcome["arrival_time_difference_s"] is None
    assert "not executed" in rep.steps[2].message and rep.steps[2].tracking is None


def test_planned_failure_stays_failed():
    plan = _plan()
    plan.steps[0] = _step(0, "box", ["right"], {"desired_tilt_rad": 1.0}, status="failed", message="no plan found")
    rep = run_report(TASK, plan, _sim(), 1, planning_time_s=0.5, wall_time_s=1.0)
    assert rep.steps[0].status == "failed" and rep.steps[0].message.startswith("no plan found")
    assert not plan_report(TASK, plan, 1, 0.5).success


def test_render_table_shows_every_step():
    buf = io.StringIO()
    console = Console(file=buf, width=200, force_terminal=False)
    render_table(run_report(TASK, _plan(), _sim(), 3, planning_time_s=0.5, wall_time_s=4.0), console)
    out = buf.getvalue()
    for text in ("box", "grab", "toss", "left, right", "1.550", "0.012", "success", "simulated 3.00 s",
                 "warning: v unreachable"):
        assert text in out, text
    buf = io.StringIO()
    render_table(plan_report(TASK, _plan(), 3, 0.5), Console(file=buf, width=200))
    assert "tracking" not in buf.getvalue() and "toss" in buf.getvalue()


def test_declared_fields_missing_from_a_plan_are_null_with_a_note():
    plan = _plan()
    plan.steps[2] = _step(2, "toss", ["left"], {"target_position": [0.0, 0.85, 0.05]})
    d = json.loads(plan_report(TASK, plan, 3, 0.5).to_json())
    toss = d["steps"][2]
    assert toss["outcome"]["predicted_landing_velocity"] is None
    assert "outcome.predicted_landing_velocity was not predicted (null)" in toss["message"]
