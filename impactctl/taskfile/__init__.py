"""Task files: YAML → validated pydantic models, every problem reported as ``FILE:LINE:COL: path: message``.

The contract is documented field by field in ``docs/taskfile.md``. Layout (imports flow downwards only):

- :mod:`~impactctl.taskfile.step` — the step contract skills import (``StepModel``, ``PoseSpec``,
  ``StepIssue``);
- :mod:`~impactctl.taskfile.planner` — the ``planner:`` section, generated from the library's options;
- :mod:`~impactctl.taskfile.models` — objects, fixtures, option sections, the whole :class:`TaskFile`;
- :mod:`~impactctl.taskfile.loader` — the safe, depth-limited YAML loaders (libyaml when possible);
- :mod:`~impactctl.taskfile.document` — YAML text → data and node positions, YAML paths, :func:`locate`;
- :mod:`~impactctl.taskfile.schema` — pydantic validation with located errors;
- :mod:`~impactctl.taskfile.catalogue` — the registered skills' step models and checks;
- :mod:`~impactctl.taskfile.crosscheck` — checks against the cell and along the step sequence;
- :mod:`~impactctl.taskfile.check` — the phases, :func:`check_taskfile`, :func:`load_taskfile`.
"""

from impactctl.taskfile.check import (
           HINT,
           MAX_BYTES,
           TaskCheck,
           check_taskfile,
           check_text,
           load_taskfile,
           parse_taskfile,
)
from impactctl.taskfile.crosscheck import CheckedStep
from impactctl.taskfile.document import locate, parse_path, path_str
from impactctl.taskfile.models import ControllerOptions, FixtureSpec, ObjectSpec, SimOptions, TaskFile, resolve_cell
from impactctl.taskfile.planner import PlannerOptions
from impactctl.taskfile.step import PoseSpec, StepIssue, StepModel

__all__ = ["HINT", "MAX_BYTES", "CheckedStep", "ControllerOptions", "FixtureSpec", "ObjectSpec", "PlannerOptions",
           "PoseSpec", "SimOptions", "StepIssue", "StepModel", "TaskCheck", "TaskFile", "check_taskfile",
           "check_text", "load_taskfile", "locate", "parse_path", "parse_taskfile", "path_str", "resolve_cell"]
