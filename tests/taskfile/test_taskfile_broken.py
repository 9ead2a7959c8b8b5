"""Broken task files: every problem reported at its exact FILE:LINE:COL with its YAML path."""

from __future__ import annotations

from pathlib import Path

import pytest

from impactctl.cli.app import main
from impactctl.errors import TaskFileError
from impactctl.taskfile import check_taskfile, load_taskfile

BROKEN = Path(__file__).parent / "broken"

# file -> every expected problem: (line, column, yaml path, a substring of the message). 1-based positions.
CASES: dict[str, list[tuple[int, int, str, str]]] = {
    "syntax_error.yaml": [(4, 6, "", "YAML syntax error: expected ',' or '}', but got ':'")],
    "empty.yaml": [(1, 1, "", "the task file is empty")],
    "comment_only.yaml": [(1, 1, "", "the task file is empty")],
    "top_level_list.yaml": [(1, 1, "", "top level of a task file must be a mapping")],
    "unknown_key.yaml": [(6, 5, "objects.parcel.colour", "unknown key 'colour' (valid keys: size, mass,")],
    "wrong_type.yaml": [(5, 11, "objects.parcel.mass", "valid number, got 'heavy'")],
    "unknown_skill.yaml": [(5, 13, "steps[0].skill", "unknown skill 'tos' (available: box, grab, move, pick, place, "
                                                     "toss; did you mean 'toss'?)")],
    "unknown_robot.yaml": [(6, 12, "steps[0].robot", "unknown arm 'lefty' in cell 'dual_panda' (arms: left, right)")],
    "unknown_object.yaml": [(5, 41, "steps[0].object", "unknown object 'box1' (objects: parcel")],
    "non_finite.yaml": [(4, 17, "objects.parcel.size[1]", ".inf is not a finite number"),
                        (5, 11, "objects.parcel.mass", ".nan is not a finite number")],
    "negative_size.yaml": [(4, 17, "objects.parcel.size[1]", "greater than or equal to 0.001, got -0.1"),
                           (5, 11, "objects.parcel.mass", "greater than or equal to 0.001, got 0.0")],
    "inertia_triangle.yaml": [(6, 14, "objects.rod.inertia", "Ixx + Iyy = 0.002 < Izz = 0.005")],
    "missing_field.yaml": [(4, 5, "objects.parcel.mass", "missing required field `mass`")],
    "move_q_length.yaml": [(5, 8, "steps[0].q", "`q` has 6 values, expected 7")],
    "held_by_unknown.yaml": [(3, 56, "objects.parcel.held_by", "unknown arm 'middle' in cell 'dual_panda'")],
    "grab_same_arm.yaml": [(5, 34, "steps[0].robots[1]", "arm 'left' is listed twice")],
    "landing_upward.yaml": [(9, 34, "steps[0].landing_velocity[2]", "landing velocity z = 0.5 m/s must be < 0")],
    "controller_rate.yaml": [(6, 12, "controller.rate_hz", "only rate_hz: 1000 is allowed, got 500"),
                             (7, 21, "planner.steering", "'dimit' or 'ruckig', got 'rrt'"),
                             (7, 32, "planner.seed", "greater than or equal to 0, got -1")],
    "container_wall.yaml": [(3, 55, "fixtures.bin.wall", "must be < half the smaller horizontal size (0.05 m)"),
                            (4, 52, "fixtures.table.wall", "`wall` applies to `kind: container` only")],
    "duplicate_key.yaml": [(6, 5, "objects.parcel.mass", "duplicate key 'mass' (first given at line 5)")],
    "toss_not_held.yaml": [(5, 41, "steps[0].object", "'parcel' is held by nobody at this step")],
    "unknown_cell.yaml": [(1, 7, "cell", "unknown robot cell 'triple_panda' (built-in cells: dual_panda, panda")],
    "many_errors.yaml": [(4, 11, "objects.parcel.size", "expected 3 values, got 2"),
                         (8, 1, "stepz", "unknown key 'stepz'"),
                         (10, 66, "steps[0].approach_height", "greater than 0, got -0.1"),
                         (11, 5, "steps[1]", "give exactly one of `q` (joint target) or `pose`"),
                         (12, 5, "steps[2]", "a step must be a mapping with a `skill` key, got 42")],
}


def test_every_fixture_has_a_case():
    assert sorted(p.name for p in BROKEN.glob("*.yaml")) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_exact_positions(name):
    check = check_taskfile(BROKEN / name)
    assert not check.valid and check.task is None
    got = [(e.line, e.column, e.path) for e in check.errors]
    assert got == [(line, col, path) for line, col, path, _ in CASES[name]], [str(e) for e in check.errors]
    for err, (_, _, _, text) in zip(check.errors, CASES[name], strict=True):
        assert text in err.message, str(err)
        assert err.file == str(BROKEN / name)


@pytest.mark.parametrize("name", sorted(CASES))
def test_load_raises_with_all_errors(name):
    with pytest.raises(TaskFileError) as info:
        load_taskfile(BROKEN / name)
    assert len(info.value.errors) == len(CASES[name])
    line, col, path, _ = CASES[name][0]
    prefix = f"{BROKEN / name}:{line}:{col}: " + (f"{path}: " if path else "")
    assert str(info.value).startswith(prefix)
    assert info.value.exit_code == 2


@pytest.mark.parametrize("name", sorted(CASES))
def test_cli_exit_code_2_and_no_traceback(name, capsys):
    path = BROKEN / name
    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    line, col, ypath, _ = CASES[name][0]
    assert f"{path}:{line}:{col}: " + (f"{ypath}: " if ypath else "") in captured.err
    assert "error: invalid task file" in captured.err
