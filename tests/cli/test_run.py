"""`impactctl run` / `plan` end to end: the real CLI, the real planner and the real simulation on small files."""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rich.console import Console

import impactctl.cli.common as common
import impactctl.sequencer as sequencer
from impactctl.cli.app import main
from impactctl.planning import BiRRT, PlanResult, PlanStatus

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


def _stderr_is_warnings_only(stderr: str) -> bool:
    """Piped stderr holds warnings and nothing else: no progress display, no PyBullet banner."""
    return all(line.startswith("warning: ") for line in stderr.splitlines())


def _planner_times_out_from_step(monkeypatch: pytest.MonkeyPatch, failing_step: int) -> None:
    """Every planner query from step ``failing_step`` on returns TIMEOUT (the sequencer reports the step)."""
    current = {"step": 0}
    real = sequencer.Sequencer.plan

    def plan(self):  # noqa: ANN001, ANN202 — wraps Sequencer.plan
        outer = self.progress

        def progress(i: int, n: int, label: str) -> None:
            current["step"] = i
            if outer is not None:
                outer(i, n, label)

        self.progress = progress
        return real(self)

    class FailingBiRRT(BiRRT):
        def plan(self, start, goals, rng) -> PlanResult:  # noqa: ANN001
            if current["step"] < failing_step:
                return super().plan(start, goals, rng)
            return PlanResult(PlanStatus.TIMEOUT, None, math.inf, math.inf, 0.0, 1, 1, 0, None, None)

    monkeypatch.setattr(sequencer.Sequencer, "plan", plan)
    monkeypatch.setattr(sequencer, "BiRRT", FailingBiRRT)


def test_run_exits_0_and_the_toss_lands_within_tolerance(toss_run):
    proc, report, _ = toss_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert _stderr_is_warnings_only(proc.stderr), proc.stderr  # piped: no progress, no "pybullet build time"
    doc = json.loads(report.read_text())
    assert set(doc) == {"task_file", "seed", "success", "planning_time_s", "simulated_time_s", "wall_time_s",
                        "steps"}
    assert doc["success"] is True and doc["seed"] == 1
    pick, toss = doc["steps"]
    assert (pick["skill"], toss["skill"]) == ("pick", "toss")
    out = toss["outcome"]
    # measured 1.8 mm (the step's tolerance_m: 0.02 m, the default); 0.27 mm when the tracker followed the
    # bang-bang plan itself, whose lag at the release happened to cancel (docs/benchmarks.md, "Tracking")
    assert out["landing_error_m"] <= 4e-3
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


def test_leg_over_the_torque_limits_is_refused_by_the_planner_with_exit_1(tmp_path, capsys):
    # one world: the planner's inverse dynamics refuse what the torque-limited tracker could not follow,
    # before anything is simulated (the 15 kg brick's lift needs 1.7 x joint 6's limit)
    report = tmp_path / "r.json"
    assert main(["run", str(DATA / "heavy_pick.yaml"), "--report", str(report)]) == 1
    doc = json.loads(report.read_text())
    assert doc["success"] is False
    message = doc["steps"][0]["message"]
    assert "the leg to lift needs" in message and "x the torque limit of panda/panda_joint" in message
    assert "holding 15 kg" in message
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


def test_plan_piped_prints_json_only_and_no_progress():
    proc = _cli("plan", str(DATA / "small_toss.yaml"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["success"] is True
    assert _stderr_is_warnings_only(proc.stderr), proc.stderr


def _terminal(monkeypatch: pytest.MonkeyPatch) -> io.StringIO:
    """Make the CLI's stderr console a terminal writing into the returned buffer."""
    buf = io.StringIO()
    monkeypatch.setattr(common, "console", Console(file=buf, force_terminal=True, width=100))
    return buf


def test_progress_is_shown_on_a_terminal_and_quiet_silences_it(monkeypatch, capsys):
    buf = _terminal(monkeypatch)
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json"]) == 0
    assert "planning" in buf.getvalue()  # the progress display was drawn
    capsys.readouterr()
    buf = _terminal(monkeypatch)
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json", "--quiet"]) == 0
    assert buf.getvalue() == ""
    captured = capsys.readouterr()
    assert captured.err == "" and json.loads(captured.out)["success"] is True


def test_unwritable_report_path_is_exit_2_before_planning(tmp_path, monkeypatch, capsys):
    def never(self):  # noqa: ANN001, ANN202
        raise AssertionError("planning started before the output path was checked")

    monkeypatch.setattr(sequencer.Sequencer, "plan", never)
    missing = tmp_path / "no such dir" / "r.json"
    assert main(["run", str(DATA / "small_toss.yaml"), "--report", str(missing)]) == 2
    err = capsys.readouterr().err
    assert f"error: --report: {missing}: directory" in err and "does not exist" in err
    assert main(["plan", str(DATA / "small_toss.yaml"), "--out", str(tmp_path)]) == 2  # a directory
    assert "error: --out" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing written, no partial files


def test_failed_plan_with_report_writes_the_report_and_exits_1(tmp_path, monkeypatch, capsys):
    _planner_times_out_from_step(monkeypatch, failing_step=1)
    report, log = tmp_path / "r.json", tmp_path / "run.mcap"
    assert main(["run", str(DATA / "small_toss.yaml"), "--report", str(report), "--log", str(log)]) == 1
    err = capsys.readouterr().err
    assert "error: steps[1]: no trajectory" in err and "TIMEOUT" in err
    assert "hint: raise planner.time_budget_s" in err
    doc = json.loads(report.read_text())
    assert doc["success"] is False and doc["simulated_time_s"] == 0.0
    assert [(s["index"], s["status"]) for s in doc["steps"]] == [(0, "ok"), (1, "failed")]
    assert "TIMEOUT" in doc["steps"][1]["message"]
    assert not log.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_failed_plan_json_and_out_hold_the_failure_report(tmp_path, monkeypatch, capsys):
    _planner_times_out_from_step(monkeypatch, failing_step=1)
    out = tmp_path / "plan.json"
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json", "--out", str(out)]) == 1
    printed = json.loads(capsys.readouterr().out)
    assert printed["success"] is False and printed["steps"][1]["status"] == "failed"
    assert json.loads(out.read_text()) == printed


def test_run_json_prints_the_run_report(monkeypatch, capsys):
    _planner_times_out_from_step(monkeypatch, failing_step=0)  # the report's shape, without simulating
    assert main(["run", str(DATA / "small_toss.yaml"), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"task_file", "seed", "success", "planning_time_s", "simulated_time_s", "wall_time_s",
                        "steps"}
    assert doc["success"] is False and [s["status"] for s in doc["steps"]] == ["failed"]


def test_step_warnings_go_to_stderr_unless_quiet(monkeypatch, capsys):
    import dataclasses

    real = sequencer.Sequencer.plan

    def plan(self):  # noqa: ANN001, ANN202 — the steps' records with a warning on the toss
        seq = real(self)
        steps = [dataclasses.replace(r, warnings=("landing velocity out of reach",) if r.skill == "toss" else ())
                 for r in seq.steps]
        return dataclasses.replace(seq, steps=steps)

    monkeypatch.setattr(sequencer.Sequencer, "plan", plan)
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json"]) == 0
    assert capsys.readouterr().err == "warning: steps[1] (toss): landing velocity out of reach\n"
    assert main(["plan", str(DATA / "small_toss.yaml"), "--json", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_a_plan_cut_by_a_wall_clock_cap_says_so_in_its_step_warnings(tmp_path, capsys):
    # tasks/move.yaml with no time for shortcutting: every leg's shortcut is ended by the cap, not by its
    # iteration criteria, so the plan depends on the machine's load; the report must say so
    text = (Path(__file__).parents[2] / "tasks" / "move.yaml").read_text()
    capped = tmp_path / "capped.yaml"
    capped.write_text(text.replace("planner: {steering: ruckig, seed: 3}",
                                   "planner: {steering: ruckig, seed: 3, shortcut_time_s: 0.0}"))
    capsys.readouterr()
    assert main(["plan", str(capped), "--json"]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    assert steps and all(any("ended by a wall-clock cap" in w and "shortcut_time_s 0 s" in w
                             for w in s["warnings"]) for s in steps)
