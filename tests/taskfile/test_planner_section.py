"""The task file's ``planner:`` section is generated from the library's PlannerOptions (one source)."""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path

import pytest
from pydantic import ValidationError

from impactctl.errors import PlanningError
from impactctl.planning.options import PlannerOptions as LibraryPlannerOptions
from impactctl.taskfile import PlannerOptions, check_taskfile, load_taskfile
from impactctl.taskfile.planner import TASK_FIELDS, library_section

HOME = "[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]"


def _file(tmp_path: Path, planner: str) -> Path:
    path = tmp_path / "t.yaml"
    path.write_text(textwrap.dedent(f"""\
        cell: panda
        planner: {planner}
        steps:
          - {{skill: move, robot: panda, q: {HOME}}}
        """), encoding="utf-8")
    return path


def test_every_library_option_is_a_section_field_with_its_default():
    section = PlannerOptions()
    for f in dataclasses.fields(LibraryPlannerOptions):
        if f.name not in TASK_FIELDS:
            assert getattr(section, f.name) == f.default, f.name
    assert set(PlannerOptions.model_fields) == {f.name for f in dataclasses.fields(LibraryPlannerOptions)} | {
        "ik_solutions", "acceleration_fraction"}


def test_defaults_are_what_task_runs_use():
    # one set of defaults: the section's library options are the library defaults (seed: the task's 0)
    assert PlannerOptions().library_options() == LibraryPlannerOptions(seed=0)
    lib = LibraryPlannerOptions()
    assert (lib.max_iterations, lib.edge_resolution_rad, lib.shortcut_iterations, lib.time_budget_s) == (
        5000, 0.02, 200, 2.0)


def test_options_the_old_section_lacked_are_settable(tmp_path):
    task = load_taskfile(_file(tmp_path, "{shortcut_stall: 3, stall_iterations: null, sample_velocity_scale: 0.5, "
                                         "k_nearest_exact: 4, seed: 9}"))
    opts = task.planner.library_options()
    assert (opts.shortcut_stall, opts.stall_iterations, opts.sample_velocity_scale, opts.k_nearest_exact,
            opts.seed) == (3, None, 0.5, 4, 9)


def test_library_checks_are_located(tmp_path):
    check = check_taskfile(_file(tmp_path, "{sample_velocity_scale: 1.5, parent_attempts: 0, steering: rrt}"))
    got = {(e.path, e.line) for e in check.errors}
    assert got == {("planner.sample_velocity_scale", 2), ("planner.parent_attempts", 2), ("planner.steering", 2)}
    msgs = {e.path: e.message for e in check.errors}
    assert "sample_velocity_scale = 1.5 must be in [0, 1]" in msgs["planner.sample_velocity_scale"]
    assert "'dimit' or 'ruckig'" in msgs["planner.steering"]


def test_an_option_added_to_the_library_appears_in_the_section():
    @dataclasses.dataclass(frozen=True)
    class Options:
        """Options.

        Attributes:
            reach: How far [m]; a new option.
            seed: Recorded only.
        """

        reach: float = 1.5
        seed: int | None = None

        def __post_init__(self) -> None:
            if not self.reach > 0:
                raise PlanningError(f"reach = {self.reach} must be > 0", hint="a positive distance")

    Section = library_section(Options)
    assert list(Section.model_fields) == ["reach"]  # seed is task-only
    assert Section().reach == 1.5 and Section(reach=2.0).reach == 2.0
    assert Section.model_json_schema()["properties"]["reach"]["description"] == "How far [m]; a new option."
    with pytest.raises(ValidationError, match=r"reach = -1.0 must be > 0; a positive distance"):
        Section(reach=-1.0)
    with pytest.raises(ValidationError, match="Extra inputs"):
        Section(range=1.0)
