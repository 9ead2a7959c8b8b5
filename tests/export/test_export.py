"""`impactctl export`: FCI checks before writing, exact CSV files, a violation names the sample and writes nothing."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.realrobot import CHECKS, FciViolation, csv_header, events_csv, export_plan, gripper_commands

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parents[2]
HEADER = ("t,q1,q2,q3,q4,q5,q6,q7,dq1,dq2,dq3,dq4,dq5,dq6,dq7,ddq1,ddq2,ddq3,ddq4,ddq5,ddq6,ddq7")


@pytest.fixture(scope="module")
def slow_plan():
    from impactctl.pipeline import plan_file

    planned = plan_file(DATA / "slow_move.yaml")
    return planned.task, planned.cell, planned.plan


def test_export_writes_exact_files(tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(DATA / "slow_move.yaml"), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == ["events.csv", "manifest.json", "panda.csv"]
    lines = (out / "panda.csv").read_text().splitlines()
    assert lines[0] == HEADER == csv_header(7)
    rows = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    assert rows.shape == (doc["rows"], 22)
    assert np.allclose(rows[:, 0], np.arange(len(rows)) * 1e-3, atol=1e-12)  # every 1 ms from t = 0
    assert np.allclose(rows[0, 1:8], [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # starts at home
    assert np.allclose(rows[-1, 1:8], [0.3, -0.6, 0.1, -2.2, 0.0, 1.7, 0.8], atol=1e-9)  # ends at the target
    assert np.abs(rows[[0, -1], 8:]).max() <= 1e-12  # at rest at both ends
    # the velocity column integrates to the position column (1 ms trapezoids)
    assert np.allclose(np.diff(rows[:, 1:8], axis=0), 0.5e-3 * (rows[1:, 8:15] + rows[:-1, 8:15]), atol=1e-8)
    assert (out / "events.csv").read_text() == "t_s,arm,kind,object\n"  # a move commands no gripper
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest == doc
    assert manifest["task_sha256"] == hashlib.sha256((DATA / "slow_move.yaml").read_bytes()).hexdigest()
    assert manifest["seed"] == 1 and manifest["margin"] == 0.0 and manifest["cell"] == "slow_panda"
    assert {c["check"] for c in manifest["checks"]} == set(CHECKS)
    assert all(c["ok"] and c["worst_ratio"] <= 1.0 for c in manifest["checks"])
    assert manifest["limits"]["jerk_rad_s3"] == [7500, 3750, 5000, 6250, 7500, 10000, 10000]
    assert manifest["limits"]["torque_rate_n_m_s"] == 1000
    assert manifest["files"] == ["panda.csv", "events.csv", "manifest.json"]


def test_full_speed_plan_is_refused_naming_the_sample_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(ROOT / "tasks" / "move.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "violates an FCI limit: arm panda, joint " in err and " s: torque rate " in err
    assert "exceeds the limit 1000 N m/s" in err and "nothing was written" in err
    assert not out.exists()


class _TimeScaled:
    """A trajectory played ``s`` times faster: q(s t), s q̇(s t), s² q̈(s t)."""

    def __init__(self, traj, s: float):
        self.traj, self.s, self.duration = traj, s, traj.duration / s

    def at_time(self, t):
        q, qd, qdd = self.traj.at_time(t * self.s)
        return q, self.s * np.asarray(qd), self.s ** 2 * np.asarray(qdd)


def test_a_plan_scaled_past_a_limit_is_refused_with_the_naming_message(slow_plan):
    task, cell, plan = slow_plan
    assert export_plan(cell, task, plan).ok
    piece = plan.pieces["panda"][0]
    fast = dataclasses.replace(plan, duration_s=plan.duration_s / 5.0,
                               pieces={"panda": [dataclasses.replace(piece, trajectory=_TimeScaled(piece.trajectory,
                                                                                                   5.0))]})
    with pytest.raises(FciViolation) as info:
        export_plan(cell, task, fast)
    bad = {r.check for r in info.value.results if not r.ok}
    assert bad == {"velocity", "acceleration", "torque_rate"}  # jerk x 125 = 2500 rad/s^3 is still allowed
    msg = info.value.message
    assert msg.startswith("the plan violates an FCI limit: arm panda, joint ") and "exceeds the limit" in msg
    # a margin tightens every limit: 10x the measured worst velocity ratio fails the velocity check
    worst_v = next(r for r in export_plan(cell, task, plan).checks if r.check == "velocity").worst_ratio
    with pytest.raises(FciViolation, match="velocity"):
        export_plan(cell, task, plan, margin=1.0 - 0.9 * worst_v)


def test_release_commands_are_issued_early():
    sys.path.insert(0, str(ROOT / "tests" / "recording"))
    import fakes

    from impactctl.plan_types import TimedEvent

    plan = fakes.make_plan(("left", "right"))
    release = TimedEvent(0.3, "release", ("left",), "parcel", 0, {"release_delay_s": 0.2})
    plan = dataclasses.replace(plan, events=[plan.events[0], release, plan.events[2]])
    text = events_csv(gripper_commands(plan))
    assert text.splitlines() == ["t_s,arm,kind,object", "0.200000,left,attach,parcel", "0.200000,right,attach,parcel",
                                 "0.300000,left,release,parcel"]


@pytest.mark.parametrize("margin", ["-0.1", "1", "nan"])
def test_bad_margin_is_refused_before_planning(tmp_path, capsys, margin):
    assert main(["export", str(DATA / "slow_move.yaml"), "--out", str(tmp_path / "x"), "--margin", margin]) == 2
    assert "--margin" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_unwritable_out_is_refused_before_planning(tmp_path, capsys):
    afile = tmp_path / "file"
    afile.write_text("")
    assert main(["export", str(DATA / "slow_move.yaml"), "--out", str(afile)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["export", str(DATA / "slow_move.yaml"), "--out", str(tmp_path / "no" / "such")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_torque_carries_the_held_payload_between_attach_and_release(tmp_path):
    sys.path.insert(0, str(ROOT / "tests" / "recording"))
    import fakes

    from impactctl.plan_types import TimedEvent
    from impactctl.realrobot import inverse_dynamics, sample_plan
    from impactctl.robot import load_robot
    from impactctl.skills.payloads import ReleaseData

    cell, task = load_robot("dual_panda"), fakes.make_task(tmp_path)
    plan = fakes.make_plan(("left", "right"))
    release = TimedEvent(0.4, "release", ("left", "right"), "parcel", 0, ReleaseData(0.1))
    loaded = dataclasses.replace(plan, events=[plan.events[0], release])
    empty = dataclasses.replace(plan, events=[])
    s = sample_plan(plan)["left"]
    diff = np.abs(inverse_dynamics(cell, task, loaded, "left", s) - inverse_dynamics(cell, task, empty, "left", s))
    held = (s.t >= 0.2 - 1e-9) & (s.t < 0.5 - 1e-9)  # attach at 0.2 s; the cup lets go at 0.4 + 0.1 s
    assert diff[~held].max() == 0.0
    # half of the 0.5 kg parcel per arm: 0.25 kg x 9.81 m/s^2 x a lever arm of about 0.35 m on joint 2
    assert 0.8 < diff[held, 1].min() and diff[held, 1].max() < 1.0  # measured 0.85 to 0.94 N m
