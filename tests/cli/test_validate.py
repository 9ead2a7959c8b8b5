"""The CLI skeleton: validate (human and --json), robots, skills, --version, and the exit-code mapping."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from impactctl.cli.app import COMMANDS, main
from impactctl.errors import TaskFileError

REPO = Path(__file__).resolve().parents[2]
BROKEN = REPO / "tests" / "taskfile" / "broken"
SCRIPT = Path(sys.executable).parent / "impactctl"


def run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """The real console script (falls back to ``python -m impactctl`` when it is not installed)."""
    cmd = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "impactctl"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=REPO, timeout=120,
                          env={**os.environ, **(env or {})})


# ------------------------------------------------------------------------------------ real process
def test_console_script_validates_combined_scenario():
    proc = run("validate", "tasks/box_grab_toss.yaml")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("tasks/box_grab_toss.yaml: valid") and "dual_panda" in lines[0]
    assert [line.split()[1] for line in lines[1:]] == ["box", "grab", "toss", "move"]
    assert "Traceback" not in proc.stderr


def test_console_script_broken_file_exit_2():
    proc = run("validate", "tests/taskfile/broken/unknown_robot.yaml")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.splitlines()[0] == ("tests/taskfile/broken/unknown_robot.yaml:6:12: steps[0].robot: "
                                           "unknown arm 'lefty' in cell 'dual_panda' (arms: left, right)")
    assert "Traceback" not in proc.stderr


def test_python_m_and_json_for_syntax_error():
    proc = subprocess.run([sys.executable, "-m", "impactctl", "validate", "--json",
                           "tests/taskfile/broken/syntax_error.yaml"], capture_output=True, text=True, cwd=REPO,
                          timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["valid"] is False and doc["cell"] is None and doc["steps"] == []
    assert [(e["line"], e["column"], e["path"]) for e in doc["errors"]] == [(4, 6, "")]


def test_console_script_robots():
    proc = run("robots")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("dual_panda: ")
    assert "\npanda: " in proc.stdout
    for arm in ("left", "right", "panda"):
        assert f"  {arm} " in proc.stdout


def test_console_script_usage_error_exit_2():
    proc = run("validate", "--no-such-option", "x.yaml")
    assert proc.returncode == 2
    assert "No such option" in proc.stderr and "Traceback" not in proc.stderr


# ------------------------------------------------------------------------------------ in process
def test_validate_json_valid(capsys):
    assert main(["validate", "--json", str(REPO / "tasks" / "box_grab_toss.yaml")]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert set(doc) == {"file", "valid", "errors", "cell", "steps"}
    assert doc["valid"] is True and doc["errors"] == [] and doc["cell"] == "dual_panda"
    assert doc["steps"] == [
        {"index": 0, "skill": "box", "robots": ["right"], "object": "parcel"},
        {"index": 1, "skill": "grab", "robots": ["left", "right"], "object": "parcel"},
        {"index": 2, "skill": "toss", "robots": ["left", "right"], "object": "parcel"},
        {"index": 3, "skill": "move", "robots": ["left", "right"], "object": None}]
    assert captured.err == ""


def test_validate_json_invalid_lists_every_error(capsys):
    path = BROKEN / "many_errors.yaml"
    assert main(["validate", "--json", str(path)]) == 2
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["valid"] is False and doc["cell"] == "panda"
    assert [(e["line"], e["column"], e["path"]) for e in doc["errors"]] == [
        (4, 11, "objects.parcel.size"), (8, 1, "stepz"), (10, 66, "steps[0].approach_height"), (11, 5, "steps[1]"),
        (12, 5, "steps[2]")]
    assert all(e["file"] == str(path) for e in doc["errors"])
    assert doc["steps"] == []  # no step passed the schema
    assert captured.err.count(f"{path}:") == 5


def test_validate_missing_file(capsys):
    assert main(["validate", "no/such/task.yaml"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("no/such/task.yaml:1:1: no such file\n") and "Traceback" not in err


def test_skills_lists_every_registered_skill(capsys):
    assert main(["skills"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == ["box", "grab", "move", "pick", "place", "toss"]
    assert main(["skills", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert all(s["summary"] for s in doc["skills"])


def test_robots_json(capsys):
    assert main(["robots", "--json"]) == 0
    cells = {c["name"]: c for c in json.loads(capsys.readouterr().out)["cells"]}
    assert {"panda", "dual_panda"} <= set(cells)
    assert [a["name"] for a in cells["dual_panda"]["arms"]] == ["left", "right"]
    assert cells["panda"]["arms"][0]["dof"] == 7


def test_version(capsys):
    from impactctl import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"impactctl {__version__}\n"


def test_help_exit_0(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name, _, _ in COMMANDS)


def test_missing_argument_exit_2(capsys):
    assert main(["validate"]) == 2
    assert "Missing argument" in capsys.readouterr().err


def test_internal_error_one_line_without_traceback(capsys, monkeypatch):
    import impactctl.taskfile

    def boom(path):
        raise RuntimeError("something broke\nsecond line")

    monkeypatch.setattr(impactctl.taskfile, "check_taskfile", boom)
    monkeypatch.delenv("IMPACTCTL_DEBUG", raising=False)
    assert main(["validate", "x.yaml"]) == 1
    err = capsys.readouterr().err
    assert err.splitlines()[0] == "internal error: RuntimeError: something broke"
    assert "Traceback" not in err
    monkeypatch.setenv("IMPACTCTL_DEBUG", "1")
    assert main(["validate", "x.yaml"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_impact_error_and_fail_and_interrupt(capsys, monkeypatch):
    import impactctl.taskfile
    from impactctl.cli.common import fail
    from impactctl.errors import PlanningError

    def planning(path):
        raise PlanningError("no plan found", hint="raise time_budget_s")

    monkeypatch.setattr(impactctl.taskfile, "check_taskfile", planning)
    assert main(["validate", "x.yaml"]) == 1
    assert capsys.readouterr().err == "error: no plan found\nhint: raise time_budget_s\n"

    monkeypatch.setattr(impactctl.taskfile, "check_taskfile", lambda path: fail(2, "bad request", "do X"))
    assert main(["validate", "x.yaml"]) == 2
    assert capsys.readouterr().err == "error: bad request\nhint: do X\n"

    def interrupt(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(impactctl.taskfile, "check_taskfile", interrupt)
    assert main(["validate", "x.yaml"]) == 130


@pytest.mark.parametrize("path", sorted((REPO / "tasks").glob("*.yaml")), ids=lambda p: p.name)
def test_every_task_file_validates_via_cli(path, capsys):
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err


def test_nul_byte_is_a_located_exit_2(tmp_path, capsys):
    path = tmp_path / "nul.yaml"
    path.write_bytes(b"cell: panda\nsteps:\n  - {skill: move, robot: panda,\x00 q: [0, 0, 0, 0, 0, 0, 0]}\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[0] == (f"{path}:3:32: NUL character U+0000 is not allowed in YAML; remove it (task "
                                   "files are YAML text)")
    assert "internal error" not in err


def test_parcel_beyond_the_panda_payload_is_refused_by_validate():
    # the 15 kg brick of tests/cli/data/heavy_pick.yaml, on the real Panda (payload 3 kg)
    text = (REPO / "tests" / "cli" / "data" / "heavy_pick.yaml").read_text().replace(
        "cell: overrated_panda.yaml", "cell: panda")
    path = REPO / "tests" / "cli" / "data" / "heavy_pick.yaml"
    from impactctl.taskfile import parse_taskfile

    with pytest.raises(TaskFileError) as info:
        parse_taskfile(text, str(path))
    (err,) = info.value.errors
    assert err.path == "steps[0].object"
    assert "'brick' weighs 15 kg, more than the step's arms can carry: payload 3 kg (panda) = 3 kg" in err.message
