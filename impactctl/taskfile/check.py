"""The task-file checker: bytes → every located problem, or a validated :class:`TaskFile`.

Checking runs in phases and collects *all* problems (``FILE:LINE:COL: yaml.path: message``):

1. Bytes: readable, at most :data:`MAX_BYTES`, UTF-8 (a BOM is allowed).
2. YAML (:mod:`impactctl.taskfile.document`): syntax, characters, tags, nesting, alias expansion,
   duplicate keys, non-finite numbers.
3. Schema (:mod:`impactctl.taskfile.schema`): each section and entry with its pydantic model, each step
   with the ``Step`` model of its skill (:mod:`impactctl.taskfile.catalogue`).
4. Cross-checks (:mod:`impactctl.taskfile.crosscheck`): names, joint vectors, who holds what, payloads,
   and each clean step's ``Skill.check``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impactctl.errors import ErrorLocation, TaskFileError
from impactctl.taskfile.catalogue import skill_checks
from impactctl.taskfile.crosscheck import CheckedStep, Scope
from impactctl.taskfile.crosscheck import check as cross_check
from impactctl.taskfile.document import Document, describe
from impactctl.taskfile.models import ENTRY_MODELS, SECTION_MODELS, TOP_LEVEL_KEYS, TaskFile
from impactctl.taskfile.schema import choices, suggest, validate
from impactctl.taskfile.step import StepModel

__all__ = ["HINT", "MAX_BYTES", "TaskCheck", "check_taskfile", "check_text", "load_taskfile", "parse_taskfile"]

#: Largest task file read [bytes] (a file with 10^4 steps is about 1 MB).
MAX_BYTES = 8 * 1024 * 1024
#: The hint of every task-file error.
HINT = "the task file format is described in docs/taskfile.md"


@dataclass(frozen=True)
class TaskCheck:
    """Everything ``impactctl validate`` reports about one file.

    Attributes:
        file: The file as named by the caller.
        errors: Every located problem, sorted by position (empty when valid).
        task: The task file when valid, else None.
        cell: The ``cell`` value when it is a string, else None.
        steps: The steps that passed schema validation (all steps when valid).
    """

    file: str
    errors: tuple[ErrorLocation, ...]
    task: TaskFile | None
    cell: str | None
    steps: tuple[CheckedStep, ...]

    @property
    def valid(self) -> bool:
        return not self.errors and self.task is not None

    def raise_for_errors(self) -> TaskFile:
        """The task file, or raise TaskFileError with every problem."""
        if self.task is None or self.errors:
            raise TaskFileError(self.errors, hint=HINT)
        return self.task


def check_taskfile(path: str | Path) -> TaskCheck:
    """Read and check a task file without raising for its problems (``impactctl validate``)."""
    file = str(path)
    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        return _failed(file, "no such file")
    except IsADirectoryError:
        return _failed(file, "is a directory, not a task file")
    except OSError as exc:
        return _failed(file, f"cannot read the file: {exc.strerror or exc}")
    if len(raw) > MAX_BYTES:
        return _failed(file, f"the file is larger than {MAX_BYTES // 2**20} MB; task files are far smaller "
                             "(is this the right file?)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        body = raw[3:] if raw.startswith(b"\xef\xbb\xbf") else raw  # the offset is after a BOM
        before = body[:exc.start].decode("utf-8", errors="replace")  # columns count characters
        line, col = before.count("\n") + 1, len(before) - (before.rfind("\n") + 1) + 1
        err = ErrorLocation(file, line, col, "", f"the file is not UTF-8 text (byte 0x{body[exc.start]:02x}); save "
                                                 "it as UTF-8")
        return TaskCheck(file, (err,), None, None, ())
    return check_text(text, file, source=p, base_dir=p.resolve().parent)


def load_taskfile(path: str | Path) -> TaskFile:
    """Read and validate a task file. Raises TaskFileError listing every problem (``FILE:LINE:COL: ...``)."""
    return check_taskfile(path).raise_for_errors()


def parse_taskfile(text: str, file: str = "<string>", base_dir: str | Path | None = None) -> TaskFile:
    """Validate task-file YAML text (relative ``cell:`` paths resolve against ``base_dir``, default cwd)."""
    return check_text(text, file, source=None, base_dir=base_dir).raise_for_errors()


def _failed(file: str, message: str) -> TaskCheck:
    return TaskCheck(file, (ErrorLocation(file, 1, 1, "", message),), None, None, ())


def check_text(text: str, file: str, source: str | Path | None = None,
               base_dir: str | Path | None = None) -> TaskCheck:
    """Check task-file YAML text; ``source``/``base_dir``: where it came from and relative paths resolve."""
    errors: list[ErrorLocation] = []
    doc = Document(file, errors)
    ok, data = doc.parse(text)
    if not ok:
        return _result(errors, None, None, (), file)
    if not isinstance(data, dict):
        doc.value_error((), f"the top level of a task file must be a mapping (with `cell`, `steps`, ...), "
                            f"got {describe(data)}")
        return _result(errors, None, None, (), file)
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            doc.key_error((key,), f"unknown key {describe(key)} (valid keys: {', '.join(TOP_LEVEL_KEYS)}"
                                  f"{suggest(key, TOP_LEVEL_KEYS)})")
    cell = _cell(doc, data)
    description = data.get("description")
    if description is not None and not isinstance(description, str):
        doc.value_error(("description",), f"expected text, got {describe(description)}")
    sections: dict[str, Any] = {name: validate(doc, tp, data[name], (name,)) for name, tp in SECTION_MODELS.items()
                if data.get(name) is not None}
    complete = all(v is not None for v in sections.values())
    entries: dict[str, Any] = {}
    names: dict[str, tuple[str, ...]] = {}
    for name, tp in ENTRY_MODELS.items():
        raw = data.get(name)
        entries[name], names[name] = {}, ()
        if raw is None:
            continue
        if not isinstance(raw, dict):
            doc.value_error((name,), f"`{name}` must be a mapping of names to {name}, got {describe(raw)}")
            complete = False
            continue
        names[name] = tuple(raw)
        for key, value in raw.items():
            spec = validate(doc, tp, value, (name, key))
            if spec is None:
                complete = False
            else:
                entries[name][key] = spec
    steps = _check_steps(doc, data)

    task = None
    if cell is not None and complete:
        task = TaskFile(cell=cell, description=description if isinstance(description, str) else None,
                        steps=[s.step for s in steps] or [_PLACEHOLDER], **sections, **entries)
        task.with_source(source, base_dir)
    if cell is not None:
        scope = Scope(cell=cell, base_dir=Path(base_dir) if base_dir is not None else Path.cwd(),
                      objects=entries["objects"], object_names=names["objects"], fixture_names=names["fixtures"],
                      raw_objects=data.get("objects"))
        cross_check(doc, scope, steps, task)
    return _result(errors, task, cell, tuple(steps), file)


def _cell(doc: Document, data: dict[str, Any]) -> str | None:
    if "cell" not in data:
        doc.value_error((), "missing required field `cell` (a built-in cell: panda, dual_panda, or a path)")
        return None
    cell = data["cell"]
    if not isinstance(cell, str):
        doc.value_error(("cell",), f"`cell` must be a cell name or a path, got {describe(cell)}")
        return None
    if not cell or "\x00" in cell or len(cell) > 4096:
        doc.value_error(("cell",), f"`cell` must be a cell name or a path, got {describe(cell)}")
        return None
    return cell


class _Placeholder(StepModel):
    skill: str = "<none>"


_PLACEHOLDER = _Placeholder()


def _result(errors: list[ErrorLocation], task: TaskFile | None, cell: str | None,
            steps: Sequence[CheckedStep], file: str) -> TaskCheck:
    ordered = sorted(errors, key=lambda e: (e.line, e.column))
    return TaskCheck(file, tuple(ordered), task if not ordered else None, cell, tuple(steps))


def _check_steps(doc: Document, data: dict[str, Any]) -> list[CheckedStep]:
    if "steps" not in data:
        doc.value_error((), "missing required field `steps` (a list of skill steps)")
        return []
    items = data["steps"]
    if not isinstance(items, list) or not items:
        doc.value_error(("steps",), f"`steps` must be a non-empty list of steps, got {describe(items)}")
        return []
    skills = skill_checks()
    out: list[CheckedStep] = []
    for i, item in enumerate(items):
        loc = ("steps", i)
        if not isinstance(item, dict):
            doc.value_error(loc, f"a step must be a mapping with a `skill` key, got {describe(item)}")
            continue
        name = item.get("skill")
        if "skill" not in item:
            doc.value_error(loc, f"missing required field `skill` ({choices('available skills', skills)})")
            continue
        if not isinstance(name, str) or name not in skills:
            doc.value_error(loc + ("skill",), f"unknown skill {describe(name)} "
                                              f"({choices('available', skills)}{suggest(name, skills)})")
            continue
        step = validate(doc, skills[name].Step, item, loc)
        if step is not None:
            out.append(CheckedStep(i, step))
    return out
