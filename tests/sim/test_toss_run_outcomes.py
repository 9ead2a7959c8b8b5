"""A toss end to end in process: the run report keeps every prediction of ``plan --json`` (same seed)
unchanged and puts the measured release, flight and landing next to it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impactctl.judge import judge_run
from impactctl.report import plan_report, run_report
from impactctl.robot import load_robot
from impactctl.sequencer import Sequencer
from impactctl.sim.runner import run_sequence
from impactctl.taskfile import load_taskfile

SMALL_TOSS = Path(__file__).parents[1] / "cli" / "data" / "small_toss.yaml"


@pytest.fixture(scope="module")
def reports():
    task = load_taskfile(SMALL_TOSS)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan = Sequencer(task, cell, seed=1).plan()
    planned = json.loads(plan_report(task, plan, 1, 0.0).to_json())
    again = json.loads(plan_report(task, Sequencer(task, cell, seed=1).plan(), 1, 0.0).to_json())
    result = run_sequence(task, cell, plan)
    ran = json.loads(run_report(task, plan, judge_run(task, plan, result), 1, planning_time_s=0.0,
                                wall_time_s=0.0).to_json())
    return planned, again, ran


def test_every_prediction_is_reported_unchanged_next_to_the_measurement(reports):
    planned, again, ran = reports
    assert [s["outcome"] for s in planned["steps"]] == [s["outcome"] for s in again["steps"]]  # same seed
    for p, r in zip(planned["steps"], ran["steps"], strict=True):
        assert {k: r["outcome"][k] for k in p["outcome"]} == p["outcome"]
        assert r["warnings"] == p["warnings"]
    toss = ran["steps"][1]["outcome"]
    for name in ("release_position", "release_velocity", "flight_time_s", "landing_position", "landing_velocity"):
        assert toss[f"predicted_{name}"] is not None and toss[name] is not None, name


def test_measured_toss_is_close_to_its_prediction(reports):
    _, _, ran = reports
    step = ran["steps"][1]
    assert step["status"] == "ok", step["message"]
    o = step["outcome"]
    # measured (seed 1): 0.7 mm, 10.8 mm/s (0.8 %: the execution reference's jerk-limited ramp from run-up
    # to braking is centred on the release, impactctl.sim.reference), 0.5 ms, landing error 0.3 mm
    assert np.linalg.norm(np.subtract(o["release_position"], o["predicted_release_position"])) < 2e-3
    v_pred = np.asarray(o["predicted_release_velocity"])
    assert np.linalg.norm(np.subtract(o["release_velocity"], v_pred)) < 0.01 * np.linalg.norm(v_pred)
    assert o["flight_time_s"] == pytest.approx(o["predicted_flight_time_s"], abs=2e-3)
    assert o["landing_time_s"] == pytest.approx(o["released_at_s"] + o["flight_time_s"], abs=1e-9)
    assert o["landing_position"][2] == pytest.approx(o["target_position"][2], abs=1e-9)
    assert o["landing_error_m"] <= 2e-3
    assert o["landing_orientation_error_rad"] is None  # no target.rpy
