"""Task-file models, defaults, cross-checks and the example task files."""

from __future__ import annotations

import math
import shutil
import textwrap
from pathlib import Path

import pytest

from impactctl.errors import TaskFileError
from impactctl.skills.steps import MoveStep, PickStep, TossStep
from impactctl.taskfile import (
    ControllerOptions,
    FixtureSpec,
    ObjectSpec,
    PlannerOptions,
    SimOptions,
    check_taskfile,
    load_taskfile,
    parse_taskfile,
)

REPO = Path(__file__).resolve().parents[2]
TASKS = sorted((REPO / "tasks").glob("*.yaml"))
HOME = "[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]"


def write(tmp_path: Path, text: str, name: str = "task.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def errors(tmp_path: Path, text: str) -> list[tuple[int, int, str, str]]:
    check = check_taskfile(write(tmp_path, text))
    return [(e.line, e.column, e.path, e.message) for e in check.errors]


def col(text: str, line: int, token: str) -> tuple[int, int]:
    """(line, column) of the first ``token`` on 1-based ``line`` of the dedented ``text`` (1-based column)."""
    return line, textwrap.dedent(text).splitlines()[line - 1].index(token) + 1


# ------------------------------------------------------------------------------------ example files
def test_examples_present():
    names = {p.name for p in TASKS}
    assert {"box_grab_toss.yaml", "toss.yaml", "box.yaml", "grab.yaml", "move.yaml"} <= names


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.name)
def test_every_example_validates(path):
    check = check_taskfile(path)
    assert check.valid, [str(e) for e in check.errors]
    assert len(check.steps) == len(check.task.steps)


def test_combined_scenario_contents():
    task = load_taskfile(REPO / "tasks" / "box_grab_toss.yaml")
    assert task.cell == "dual_panda"
    assert [s.skill for s in task.steps] == ["box", "grab", "toss", "move"]
    assert task.steps[1].robots == ["left", "right"] and task.steps[2].robots_used() == ("left", "right")
    assert task.steps[0].push_direction == (1.0, 0.0) and len(task.steps[3].q) == 14
    assert task.fixtures["bin"].kind == "container"
    assert task.source == (REPO / "tasks" / "box_grab_toss.yaml").resolve()
    assert task.base_dir == (REPO / "tasks").resolve()
    assert task.cell_path_or_name() == "dual_panda"
    assert list(task.cell_description().arms) == ["left", "right"]


def test_toss_example_sequence():
    task = load_taskfile(REPO / "tasks" / "toss.yaml")
    assert [s.skill for s in task.steps] == ["pick", "toss"] * 3
    assert len({s.target.position[2] for s in task.steps if isinstance(s, TossStep)}) == 3
    assert len({s.landing_velocity for s in task.steps if isinstance(s, TossStep)}) == 3
    assert len({s.object for s in task.steps if isinstance(s, PickStep)}) == 3


def test_move_example_has_velocity_and_pose():
    task = load_taskfile(REPO / "tasks" / "move.yaml")
    moves = [s for s in task.steps if isinstance(s, MoveStep)]
    assert any(s.qd is not None and any(v != 0 for v in s.qd) for s in moves)
    assert any(s.pose is not None for s in moves)


# ------------------------------------------------------------------------------------ models and defaults
def test_uniform_box_inertia_default():
    obj = ObjectSpec(size=(0.2, 0.15, 0.1), mass=0.5, pose={"position": (0, 0, 0.05)})
    ixx, iyy, izz = obj.principal_inertia()
    assert ixx == pytest.approx(0.5 / 12 * (0.15**2 + 0.1**2), rel=1e-12)
    assert iyy == pytest.approx(0.5 / 12 * (0.2**2 + 0.1**2), rel=1e-12)
    assert izz == pytest.approx(0.5 / 12 * (0.2**2 + 0.15**2), rel=1e-12)
    assert (obj.friction, obj.restitution) == (0.6, 0.1)
    given = ObjectSpec(size=(0.2, 0.15, 0.1), mass=0.5, inertia=(1e-3, 2e-3, 2.5e-3), held_by="right")
    assert given.principal_inertia() == (1e-3, 2e-3, 2.5e-3)


def test_thin_plate_meets_triangle_with_equality():
    # A thin square plate: Izz = Ixx + Iyy exactly; must be accepted.
    ObjectSpec(size=(0.2, 0.2, 1e-3), mass=1.0, inertia=(1.0 / 300, 1.0 / 300, 2.0 / 300), held_by="panda")
    with pytest.raises(ValueError, match="triangle inequality"):
        ObjectSpec(size=(0.2, 0.2, 0.01), mass=1.0, inertia=(1.0, 1.0, 2.1), held_by="panda")


def test_option_defaults():
    assert PlannerOptions().model_dump() == {"steering": "dimit", "seed": 0, "time_budget_s": 2.0,
                                             "max_iterations": 5000, "edge_resolution_rad": 0.02,
                                             "ik_solutions": 4, "shortcut_iterations": 200,
                                             "acceleration_fraction": 0.9, "stall_iterations": 5,
                                             "shortcut_time_s": 0.3, "shortcut_stall": 10, "k_nearest_exact": 8,
                                             "parent_attempts": 2, "sample_velocity_scale": 0.2,
                                             "stall_fraction": 0.1, "shortcut_effort": 2.0, "shortcut_tries": 4}
    assert ControllerOptions().model_dump() == {"kp": 400.0, "kd": 40.0, "rate_hz": 1000}
    assert SimOptions().model_dump() == {"settle_time_s": 1.5, "gui": False, "real_time": False}
    assert FixtureSpec(kind="container", size=(0.3, 0.3, 0.1), pose={"position": (0, 0, 0)}).wall == 0.01
    assert FixtureSpec(kind="box", size=(0.3, 0.3, 0.1), pose={"position": (0, 0, 0)}).wall is None


def test_minimal_file_gets_defaults(tmp_path):
    task = load_taskfile(write(tmp_path, f"""\
        cell: panda
        steps:
          - {{skill: move, robot: panda, q: {HOME}}}
        """))
    assert task.planner == PlannerOptions() and task.controller == ControllerOptions() and task.sim == SimOptions()
    assert task.objects == {} and task.fixtures == {}


def test_parse_taskfile_from_text():
    task = parse_taskfile(f"cell: panda\nsteps:\n  - {{skill: move, robot: panda, q: {HOME}}}\n")
    assert task.source is None and isinstance(task.steps[0], MoveStep)
    with pytest.raises(TaskFileError) as info:
        parse_taskfile("cell: panda\nsteps: []\n", file="inline")
    assert str(info.value.errors[0]).startswith("inline:2:8: steps: `steps` must be a non-empty list")


# ------------------------------------------------------------------------------------ cell resolution
def test_cell_path_relative_to_task_file(tmp_path, monkeypatch):
    cells = tmp_path / "cells"
    cells.mkdir()
    shutil.copy(REPO / "robots" / "panda.yaml", cells / "my_cell.yaml")
    sub = tmp_path / "jobs"
    sub.mkdir()
    path = write(sub, f"cell: ../cells/my_cell.yaml\nsteps:\n  - {{skill: move, robot: panda, q: {HOME}}}\n")
    monkeypatch.chdir(REPO)  # resolution must not depend on the working directory
    task = load_taskfile(path)
    assert task.cell_path_or_name() == (cells / "my_cell.yaml").resolve()
    assert list(task.cell_description().arms) == ["panda"]


def test_missing_cell_file_is_reported_at_cell(tmp_path):
    got = errors(tmp_path, f"cell: nowhere/cell.yaml\nsteps:\n  - {{skill: move, robot: panda, q: {HOME}}}\n")
    assert [(line, col, path) for line, col, path, _ in got] == [(1, 7, "cell")]
    assert "does not exist" in got[0][3]


# ------------------------------------------------------------------------------------ input problems
def test_missing_file_directory_and_encoding(tmp_path):
    check = check_taskfile(tmp_path / "absent.yaml")
    assert [(e.line, e.column, e.message) for e in check.errors] == [(1, 1, "no such file")]
    assert "directory" in check_taskfile(tmp_path).errors[0].message
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"cell: panda\n# caf\xe9\n")
    err = check_taskfile(bad).errors[0]
    assert (err.line, err.column) == (2, 6) and "not UTF-8" in err.message


def test_strict_types_no_coercion(tmp_path):
    src = f"""\
        cell: panda
        objects:
          p: {{size: [0.1, 0.1, 0.1], mass: "0.3", friction: true, held_by: panda}}
        steps:
          - {{skill: move, robot: panda, q: {HOME}}}
        planner: {{seed: 1.5, gui: false}}
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [
        (*col(src, 3, '"0.3"'), "objects.p.mass"), (*col(src, 3, "true"), "objects.p.friction"),
        (*col(src, 6, "1.5"), "planner.seed"), (*col(src, 6, "gui"), "planner.gui")]
    assert "got '0.3'" in got[0][3] and "got true" in got[1][3] and "unknown key 'gui'" in got[3][3]


def test_non_finite_anywhere(tmp_path):
    src = """\
        cell: panda
        objects:
          p: {size: [0.1, 0.1, 0.1], mass: 0.3, held_by: panda}
        steps:
          - {skill: toss, robot: panda, object: p, target: {position: [0.2, 0.7, -.Inf]}}
          - {skill: move, robot: panda, q: [0, 0, 0, -1, 0, 1, .NaN]}
        planner: {time_budget_s: .inf}
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [
        (*col(src, 5, "-.Inf"), "steps[0].target.position[2]"), (*col(src, 6, ".NaN"), "steps[1].q[6]"),
        (*col(src, 7, ".inf"), "planner.time_budget_s")]
    assert all("not a finite number" in m for *_, m in got)
    assert got[0][3].startswith("-.Inf ") and got[1][3].startswith(".NaN ")


def test_joint_limits_and_velocity_limits(tmp_path):
    src = """\
        cell: panda
        steps:
          - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785], qd: [0, 0, 0, 0, 3.0, 0, 0]}
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [(*col(src, 3, "0.5"), "steps[0].q[3]"),
                                                             (*col(src, 3, "3.0"), "steps[0].qd[4]")]
    assert "panda_joint4" in got[0][3] and "[-3.0718, -0.0698]" in got[0][3]
    assert "|qd| <= 2.61 rad/s" in got[1][3]


def test_dual_arm_lengths(tmp_path):
    src = f"""\
        cell: dual_panda
        objects:
          parcel: {{size: [0.2, 0.15, 0.1], mass: 0.5, pose: {{position: [0, 0, 0.05]}}}}
        steps:
          - {{skill: move, robots: [left, right], q: {HOME}}}
          - {{skill: box, robot: right, object: parcel, safe_q: [0, 0, 0]}}
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [(*col(src, 5, "[0.0"), "steps[0].q"),
                                                             (*col(src, 6, "[0, 0, 0]"), "steps[1].safe_q")]
    assert "expected 14" in got[0][3] and "expected 7" in got[1][3]


def test_grab_in_single_arm_cell(tmp_path):
    got = errors(tmp_path, """\
        cell: panda
        objects:
          p: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.5, 0, 0.05]}}
        steps:
          - {skill: grab, robots: [panda, other], object: p}
        """)
    paths = [path for _, _, path, _ in got]
    assert paths == ["steps[0].robots", "steps[0].robots[1]"]
    assert "this grab step uses 2 arms; cell 'panda' has 1" in got[0][3]


def test_hold_sequence(tmp_path):
    got = errors(tmp_path, """\
        cell: panda
        objects:
          a: {size: [0.1, 0.1, 0.1], mass: 0.3, pose: {position: [0.5, 0, 0.05]}}
          b: {size: [0.1, 0.1, 0.1], mass: 0.3, pose: {position: [0.5, 0.2, 0.05]}}
        steps:
          - {skill: pick, robot: panda, object: a}
          - {skill: pick, robot: panda, object: b}
        """)
    assert [(line, col, path) for line, col, path, _ in got] == [(7, 5, "steps[1]")]
    assert "arm 'panda' already holds 'a'" in got[0][3]


def test_object_and_fixture_names_must_differ(tmp_path):
    got = errors(tmp_path, f"""\
        cell: panda
        objects:
          table: {{size: [0.1, 0.1, 0.1], mass: 0.3, pose: {{position: [0.5, 0, 0.05]}}}}
        fixtures:
          table: {{kind: box, size: [0.5, 0.5, 0.02], pose: {{position: [0.5, 0, -0.01]}}}}
        steps:
          - {{skill: move, robot: panda, q: {HOME}}}
        """)
    assert [(line, col, path) for line, col, path, _ in got] == [(5, 3, "fixtures.table")]


def test_step_issues_from_skill_check_are_located(tmp_path, monkeypatch):
    from impactctl.skills import registry
    from impactctl.skills.base import StepIssue

    seen = []

    def fake_check(self, step, task):
        seen.append((step.skill, task.cell))
        return [StepIssue("target.position[1]", "too far"), StepIssue("", "whole step")]

    monkeypatch.setattr(registry.available()["toss"], "check", fake_check)
    src = """\
        cell: panda
        objects:
          p: {size: [0.1, 0.1, 0.1], mass: 0.3, held_by: panda}
        steps:
          - skill: toss
            robot: panda
            object: p
            target: {position: [0.2, 9.0, 0.0]}
        """
    got = errors(tmp_path, src)
    assert seen == [("toss", "panda")]
    assert [(line, c, path, m) for line, c, path, m in got] == [
        (*col(src, 5, "skill"), "steps[0]", "whole step"), (*col(src, 8, "9.0"), "steps[0].target.position[1]",
                                                            "too far")]


def test_merge_keys_and_anchors(tmp_path):
    task = load_taskfile(write(tmp_path, f"""\
        cell: panda
        objects:
          a: &parcel {{size: [0.1, 0.1, 0.1], mass: 0.3, pose: {{position: [0.5, 0, 0.05]}}}}
          b: {{<<: *parcel, pose: {{position: [0.5, 0.2, 0.05]}}}}
        steps:
          - {{skill: move, robot: panda, q: {HOME}}}
        """))
    assert task.objects["b"].mass == 0.3 and task.objects["b"].pose.position == (0.5, 0.2, 0.05)
    assert all(math.isfinite(v) for v in task.objects["a"].principal_inertia())


def test_step_missing_field_and_unknown_key(tmp_path):
    src = """\
        cell: dual_panda
        objects:
          parcel: {size: [0.2, 0.1, 0.16], mass: 0.5, pose: {position: [0, 0, 0.08]}}
        steps:
          - {skill: pick, robot: left}
          - skill: box
            robot: right
            object: parcel
            tilts: 1.0
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [
        (*col(src, 5, "{"), "steps[0].object"), (*col(src, 9, "tilts"), "steps[1].tilts")]
    assert got[0][3] == "missing required field `object`"
    assert "unknown key 'tilts'" in got[1][3] and "did you mean 'tilt'?" in got[1][3]


def test_one_bad_object_does_not_hide_the_others(tmp_path):
    src = """\
        cell: dual_panda
        objects:
          good: {size: [0.2, 0.1, 0.16], mass: 0.5, pose: {position: [0, 0, 0.08]}}
          bad: {size: [0.2, 0.1, 0.16], mass: -1, held_by: nobody}
        steps:
          - {skill: box, robot: lefty, object: gone}
        """
    got = errors(tmp_path, src)
    assert [(line, c, path) for line, c, path, _ in got] == [
        (*col(src, 4, "-1"), "objects.bad.mass"), (*col(src, 4, "nobody"), "objects.bad.held_by"),
        (*col(src, 6, "lefty"), "steps[0].robot"), (*col(src, 6, "gone"), "steps[0].object")]
    assert "objects: good, bad" in got[3][3]


# ------------------------------------------------------------------------------------ docs/taskfile.md
DOC = (REPO / "docs" / "taskfile.md").read_text(encoding="utf-8")


def test_doc_lead_example_is_the_combined_scenario():
    import yaml

    lead = DOC.split("```yaml\n", 1)[1].split("```", 1)[0]
    assert yaml.safe_load(lead) == yaml.safe_load((REPO / "tasks" / "box_grab_toss.yaml").read_text())
    parse_taskfile(lead, "docs/taskfile.md")


def test_doc_planner_table_lists_every_option():
    table = DOC.split("## `planner`", 1)[1].split("\n## ", 1)[0]
    rows = {line.split("`")[1] for line in table.splitlines() if line.startswith("| `")}
    assert rows == set(PlannerOptions.model_fields), "add a row per planner option to docs/taskfile.md"
    for name, field in PlannerOptions.model_fields.items():
        row = next(line for line in table.splitlines() if line.startswith(f"| `{name}`"))
        default = "null" if field.default is None else field.default
        assert f"| {default} |" in row or f"| `{default}` |" in row, (name, default, row)
