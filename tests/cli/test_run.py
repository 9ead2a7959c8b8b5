"""`impactctl run` / `plan` end to end: the real CLI, the real planner and the real simulation on small files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from impactctl.cli.app import main

DATA = Path(__file__).parent / "data"


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "impactctl", *args], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "IMPACTCTL_DEBUG": ""}, timeout=600)


@pytest.fixture(scope="module")
def toss_run(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path, Path]:
    out = tmp_path_factory.mktemp("run")
    report, log = out / "report.json", out / "run.mcap"
    proc = _cli("run", str(DATA / "small_toss.yaml"), "--report", str(report), "--log", str(log), "--seed", "1")
    return proc, report, log


def test_run_exits_0_and_the_toss_lands_within_tolerance(toss_run):
    proc, report, _ = toss_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    doc = json.loads(report.read_text())
    assert set(doc) == {"task_file", "seed", "success", "planning_time_s", "simulated_time_s", "wall_time_s",
                        "steps"}
    assert doc["success"] is True and doc["seed"] == 1
    pick, toss = doc["steps"]
    assert (pick["skill"], toss["skill"]) == ("pick", "toss")
    out = toss["outcome"]
    assert out["landing_error_m"] <= 1e-3  # measured 0.27 mm (the step's tolerance_m: 0.02 m, the default)
    speed = sum(v * v for v in out["landing_velocity"]) ** 0.5
    want = sum(v * v for v in out["desired_landing_velocity"]) ** 0.5
    assert abs(speed - want) / want <= 0.005  # measured 0.18 % (the step's speed_tolerance: 5 %)
    assert toss["tracking"]["max_position_error_rad"] < 2e-3  # measured 8.0e-4 rad
    assert [v["event"] for v in toss["via_points"]] == ["release"]
    assert doc["simulated_time_s"] >= toss["via_points"][0]["time_s"]


def test_run_log_reads_back_with_expected_topics_and_counts(toss_run):
    proc, report, log = toss_run
    assert proc.returncode == 0, proc.stderr
    sim_s = json.loads(report.read_text())["simulated_time_s"]
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert topics["/tf"] == "foxglove.FrameTransforms" and topics["/scene"] == "foxglove.SceneUpdate"
    assert topics["/events"] == "foxglove.Log"
    assert topics["/panda/joint_states"] == topics["/panda/joint_reference"] == "impactctl.JointStates"
    # /tf at 100 Hz, joints at 250 Hz over the simulated time
    assert abs(counts["/tf"] - 100 * sim_s) <= 2
    assert abs(counts["/panda/joint_states"] - 250 * sim_s) <= 2
    assert counts["/events"] == 2  # attach, release
    assert meta["impactctl"]["seed"] == "1"
    assert not list(log.parent.glob(".*partial*"))


def test_plan_json_has_predictions_only_and_out_has_1khz_samples(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json", "--out", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"task_file", "seed", "success", "planning_time_s", "steps"}
    toss = doc["steps"][1]
    assert "tracking" not in toss and "landing_position" not in toss["outcome"]
    assert toss["outcome"]["predicted_landing_error_m"] < 1e-3
    traj = json.loads(out.read_text())
    samples = traj["arms"]["panda"]["samples"]
    assert samples["dt_s"] == 1e-3 and len(samples["t"]) == len(samples["q"]) == len(samples["qdd"])
    assert abs(samples["t"][-1] - traj["duration_s"]) < 1e-3


def test_same_seed_same_plan(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["plan", str(DATA / "small_toss.yaml"), "--out", str(a), "--seed", "4"]) == 0
    assert main(["plan", str(DATA / "small_toss.yaml"), "--out", str(b), "--seed", "4"]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_untrackable_plan_fails_with_exit_1_and_a_message(tmp_path, capsys):
    report = tmp_path / "r.json"
    assert main(["run", str(DATA / "heavy_pick.yaml"), "--report", str(report)]) == 1
    doc = json.loads(report.read_text())
    assert doc["success"] is False
    assert "could not track the plan" in doc["steps"][0]["message"]
    assert "Traceback" not in capsys.readouterr().err


def test_interrupt_mid_run_leaves_no_report_and_no_log(tmp_path, monkeypatch, capsys):
    import impactctl.sim.runner as runner

    calls = {"n": 0}
    real = runner._Run._record

    def interrupted(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 500:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(runner._Run, "_record", interrupted)
    report, log = tmp_path / "r.json", tmp_path / "run.mcap"
    code = main(["run", str(DATA / "small_toss.yaml"), "--report", str(report), "--log", str(log)])
    assert code == 130
    assert calls["n"] == 500
    assert not report.exists() and not log.exists()
    assert list(tmp_path.iterdir()) == []  # no partial files either
    assert "Traceback" not in capsys.readouterr().err


def test_toss_outside_the_workspace_is_bad_input_with_the_closest_point(capsys):
    assert main(["plan", str(DATA / "far_toss.yaml")]) == 2
    err = capsys.readouterr().err
    assert f"{DATA / 'far_toss.yaml'}:12:13: steps[0].target: landing target" in err
    assert "closest reachable: [" in err and "Traceback" not in err
