"""The task-file checker behind :func:`impactctl.taskfile.check_taskfile` (YAML marks, pydantic error
mapping, cross-checks against the cell, skill checks). Public API lives in :mod:`impactctl.taskfile`."""

from __future__ import annotations

import difflib
import json
import math
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, TypeAdapter, ValidationError

from impactctl.errors import ErrorLocation
from impactctl.skills import registry
from impactctl.skills.base import StepModel
from impactctl.taskfile import ENTRY_MODELS, SECTION_MODELS, TOP_LEVEL_KEYS, CheckedStep, TaskCheck, TaskFile

Loc = tuple  # a YAML path: str keys and int indices

_FLOAT_TAG = "tag:yaml.org,2002:float"


def path_str(loc: Loc) -> str:
    """``('steps', 2, 'target')`` → ``steps[2].target``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_path(text: str) -> Loc:
    """``target.position[2]`` → ``('target', 'position', 2)`` (inverse of :func:`path_str`)."""
    return tuple(int(t[1:-1]) if t.startswith("[") else t for t in re.findall(r"\[\d+\]|[^.\[\]]+", text))


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def _suggest(word: Any, choices: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _choices(kind: str, names: typing.Iterable[str]) -> str:
    names = list(names)
    return f"{kind}: {', '.join(names)}" if names else f"no {kind} defined"


# ----------------------------------------------------------------------------------------- YAML document
class _Document:
    """YAML text → plain data (JSON-compatible keys) plus the node of every path."""

    def __init__(self, file: str, errors: list[ErrorLocation]):
        self.file = file
        self.errors = errors
        self.nodes: dict[Loc, yaml.Node] = {}
        self.key_nodes: dict[Loc, yaml.Node] = {}
        self.nonfinite: set[Loc] = set()

    # -- positions
    def error_at(self, mark: Any, loc: Loc, message: str) -> None:
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        self.errors.append(ErrorLocation(self.file, line, col, path_str(loc), message))

    def nearest(self, loc: Loc) -> yaml.Node | None:
        probe = tuple(loc)
        while probe and probe not in self.nodes:
            probe = probe[:-1]
        return self.nodes.get(probe)

    def value_error(self, loc: Loc, message: str) -> None:
        """At the value of ``loc`` (or its nearest existing ancestor)."""
        node = self.nearest(loc)
        self.error_at(None if node is None else node.start_mark, loc, message)

    def key_error(self, loc: Loc, message: str) -> None:
        """At the key of the mapping entry ``loc``."""
        node = self.key_nodes.get(tuple(loc)) or self.nearest(loc)
        self.error_at(None if node is None else node.start_mark, loc, message)

    # -- parsing
    def parse(self, text: str) -> tuple[bool, Any]:
        """(ok, data); problems are appended to ``errors``."""
        loader = yaml.SafeLoader(text)
        try:
            root = loader.get_single_node()
            if root is None:
                self.errors.append(ErrorLocation(self.file, 1, 1, "", "the task file is empty (expected a "
                                                 "mapping with at least `cell` and `steps`)"))
                return False, None
            return True, self._build(loader, root, ())
        except yaml.MarkedYAMLError as exc:
            what = exc.problem or "invalid YAML"
            at = f" at line {exc.context_mark.line + 1}" if exc.context_mark is not None else ""
            if exc.context and what.startswith("but "):  # "expected a single document", "but found ..."
                what = f"{exc.context}{at}, {what}"
            elif exc.context:
                what = f"{what} ({exc.context}{at})"
            if "block" in what:
                what += "; check the indentation"
            self.error_at(exc.problem_mark or exc.context_mark, (), f"YAML syntax error: {what}")
        except yaml.YAMLError as exc:  # ReaderError: a character YAML does not allow
            pos = getattr(exc, "position", 0) or 0
            before = text[:pos]
            self.errors.append(ErrorLocation(self.file, before.count("\n") + 1, pos - (before.rfind("\n") + 1) + 1,
                                             "", f"YAML error: {exc}"))
        finally:
            loader.dispose()
        return False, None

    def _build(self, loader: yaml.SafeLoader, node: yaml.Node, loc: Loc) -> Any:
        self.nodes.setdefault(loc, node)
        if isinstance(node, yaml.MappingNode):
            explicit = {id(k) for k, _ in node.value if k.tag != "tag:yaml.org,2002:merge"}
            loader.flatten_mapping(node)  # YAML merge keys (<<): merged entries first, explicit ones override
            out: dict[str, Any] = {}
            for key_node, value_node in node.value:
                key = loader.construct_object(key_node, deep=True)
                if isinstance(key, (dict, list)):
                    self.error_at(key_node.start_mark, loc, "a mapping key must be a plain scalar")
                    continue
                key = key if isinstance(key, str) else json.dumps(key, default=str)
                if key in out and id(self.key_nodes[loc + (key,)]) not in explicit:
                    del out[key]  # a merged entry overridden by an explicit one
                elif key in out:
                    first = self.key_nodes[loc + (key,)].start_mark
                    self.error_at(key_node.start_mark, loc + (key,),
                                  f"duplicate key {key!r} (first given at line {first.line + 1})")
                    continue
                self.key_nodes[loc + (key,)] = key_node
                out[key] = self._build(loader, value_node, loc + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self._build(loader, item, loc + (i,)) for i, item in enumerate(node.value)]
        value = loader.construct_object(node, deep=True)
        if node.tag == _FLOAT_TAG and isinstance(value, float) and not math.isfinite(value):
            self.nonfinite.add(loc)
            self.error_at(node.start_mark, loc, f"{node.value} is not a finite number (NaN and infinity are "
                                                "not allowed anywhere in a task file)")
        return value


# ----------------------------------------------------------------------------------------- pydantic errors
def _unwrap(tp: Any) -> Any:
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def _type_at(tp: Any, loc: Loc) -> Any:
    """The annotation at ``loc`` inside type ``tp`` (models, list, tuple, dict), or None if unknown."""
    for part in loc:
        tp = _unwrap(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            if field is None:
                return None
            tp = field.annotation
            continue
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin is list and args:
            tp = args[0]
        elif origin is tuple and args:
            if len(args) == 2 and args[1] is Ellipsis:
                tp = args[0]
            elif isinstance(part, int) and part < len(args):
                tp = args[part]
            else:
                return None
        elif origin is dict and len(args) == 2:
            tp = args[1]
        else:
            return None
    return _unwrap(tp)


def _report_pydantic(doc: _Document, exc: ValidationError, prefix: Loc, model: Any, data: Any) -> None:
    seen: set[tuple[Loc, str]] = set()
    for err in exc.errors(include_url=False):
        kind, raw = err["type"], tuple(err["loc"])
        # Keep the parts of the location that exist in the YAML (drops union-member tags).
        loc: Loc = ()
        for i, part in enumerate(raw):
            last = i == len(raw) - 1
            if prefix + loc + (part,) in doc.nodes or (last and kind == "missing"):
                loc += (part,)
        full = prefix + loc
        if any(full[:n] in doc.nonfinite for n in range(len(full) + 1)):
            continue  # already reported as a non-finite number
        got = err.get("input")
        msg = err["msg"].removeprefix("Value error, ")
        if kind == "missing" and loc and isinstance(loc[-1], int):
            tp = _type_at(model, loc[:-1])
            n = len(typing.get_args(tp)) if typing.get_origin(tp) is tuple else None
            count = len(_doc_value(data, loc[:-1]) or [])
            where, msg = full[:-1], (f"expected {n} values, got {count}" if n else
                                     f"item [{loc[-1]}] is missing (got {count} values)")
            entry = (where, msg)
            if entry not in seen:
                seen.add(entry)
                doc.value_error(where, msg)
            continue
        if kind == "missing":
            msg = f"missing required field `{loc[-1]}`"
            node = doc.nodes.get(full[:-1])
            entry = (full, msg)
            if entry not in seen:
                seen.add(entry)
                doc.error_at(None if node is None else node.start_mark, full, msg)
            continue
        if kind == "extra_forbidden":
            parent = _type_at(model, loc[:-1])
            valid = list(parent.model_fields) if isinstance(parent, type) and issubclass(parent, BaseModel) else []
            msg = f"unknown key {loc[-1]!r}" + (f" (valid keys: {', '.join(valid)}{_suggest(loc[-1], valid)})"
                                                if valid else "")
            if (full, msg) not in seen:
                seen.add((full, msg))
                doc.key_error(full, msg)
            continue
        if kind in ("model_type", "model_attributes_type", "dict_type"):
            msg = f"expected a mapping, got {_describe(got)}"
        elif kind in ("list_type", "tuple_type"):
            msg = f"expected a list, got {_describe(got)}"
        elif kind not in ("value_error", "assertion_error") and not isinstance(got, (dict, list)):
            msg = f"{msg}, got {_describe(got)}"
        if (full, msg) not in seen:
            seen.add((full, msg))
            doc.value_error(full, msg)


def _doc_value(data: Any, loc: Loc) -> Any:
    for part in loc:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


_ADAPTERS: dict[Any, TypeAdapter] = {}


def _validate(doc: _Document, tp: Any, value: Any, prefix: Loc) -> Any | None:
    """Validate ``value`` as ``tp`` in strict JSON mode (YAML lists become tuples, no str→float coercion)."""
    adapter = _ADAPTERS.get(tp)
    if adapter is None:
        adapter = _ADAPTERS[tp] = TypeAdapter(tp)
    try:
        return adapter.validate_json(json.dumps(value, default=str), strict=True)
    except ValidationError as exc:
        _report_pydantic(doc, exc, prefix, tp, value)
        return None


# ----------------------------------------------------------------------------------------- entry points
def check_file(path: str | Path) -> TaskCheck:
    file = str(path)
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        return _failed(file, "no such file")
    except IsADirectoryError:
        return _failed(file, "is a directory, not a task file")
    except OSError as exc:
        return _failed(file, f"cannot read the file: {exc.strerror or exc}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = raw[:exc.start]
        line, col = before.count(b"\n") + 1, exc.start - (before.rfind(b"\n") + 1) + 1
        err = ErrorLocation(file, line, col, "", f"the file is not UTF-8 text (byte 0x{raw[exc.start]:02x})")
        return TaskCheck(file, (err,), None, None, ())
    return check_text(text, file, source=p, base_dir=p.resolve().parent)


def _failed(file: str, message: str) -> TaskCheck:
    return TaskCheck(file, (ErrorLocation(file, 1, 1, "", message),), None, None, ())


def check_text(text: str, file: str, source: str | Path | None = None,
               base_dir: str | Path | None = None) -> TaskCheck:
    from impactctl import _crosscheck

    errors: list[ErrorLocation] = []
    doc = _Document(file, errors)
    ok, data = doc.parse(text)
    if not ok:
        return _result(file, errors, None, None, ())
    if not isinstance(data, dict):
        doc.value_error((), f"the top level of a task file must be a mapping (with `cell`, `steps`, ...), "
                            f"got {_describe(data)}")
        return _result(file, errors, None, None, ())
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            doc.key_error((key,), f"unknown key {key!r} (valid keys: {', '.join(TOP_LEVEL_KEYS)}"
                                  f"{_suggest(key, TOP_LEVEL_KEYS)})")
    cell = data.get("cell")
    if "cell" not in data:
        doc.value_error((), "missing required field `cell` (a built-in cell: panda, dual_panda, or a path)")
    elif not isinstance(cell, str):
        doc.value_error(("cell",), f"`cell` must be a cell name or a path, got {_describe(cell)}")
        cell = None
    description = data.get("description")
    if description is not None and not isinstance(description, str):
        doc.value_error(("description",), f"expected text, got {_describe(description)}")
    sections: dict[str, Any] = {}
    for name, tp in SECTION_MODELS.items():
        if data.get(name) is not None:
            sections[name] = _validate(doc, tp, data[name], (name,))
    entries: dict[str, dict[str, Any]] = {}
    names: dict[str, tuple[str, ...]] = {}
    complete = all(v is not None for v in sections.values())
    for name, tp in ENTRY_MODELS.items():
        raw = data.get(name)
        entries[name], names[name] = {}, ()
        if raw is None:
            continue
        if not isinstance(raw, dict):
            doc.value_error((name,), f"`{name}` must be a mapping of names to {name}, got {_describe(raw)}")
            complete = False
            continue
        names[name] = tuple(raw)
        for key, value in raw.items():
            spec = _validate(doc, tp, value, (name, key))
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
        scope = _crosscheck.Scope(cell=cell, base_dir=Path(base_dir) if base_dir is not None else Path.cwd(),
                                  objects=entries["objects"], object_names=names["objects"],
                                  fixture_names=names["fixtures"], raw_objects=data.get("objects"))
        _crosscheck.check(doc, scope, steps, task)
    return _result(file, errors, task, cell, steps)


class _Placeholder(StepModel):
    skill: str = "<none>"


_PLACEHOLDER = _Placeholder()


def _result(file, errors, task, cell, steps) -> TaskCheck:
    ordered = sorted(errors, key=lambda e: (e.line, e.column))
    return TaskCheck(file, tuple(ordered), task if not ordered else None, cell, tuple(steps))


def _check_steps(doc: _Document, data: dict) -> list[CheckedStep]:
    if "steps" not in data:
        doc.value_error((), "missing required field `steps` (a list of skill steps)")
        return []
    items = data["steps"]
    if not isinstance(items, list) or not items:
        doc.value_error(("steps",), f"`steps` must be a non-empty list of steps, got {_describe(items)}")
        return []
    skills = registry.available()
    out: list[CheckedStep] = []
    for i, item in enumerate(items):
        loc = ("steps", i)
        if not isinstance(item, dict):
            doc.value_error(loc, f"a step must be a mapping with a `skill` key, got {_describe(item)}")
            continue
        name = item.get("skill")
        if "skill" not in item:
            doc.value_error(loc, f"missing required field `skill` ({_choices('available skills', skills)})")
            continue
        if not isinstance(name, str) or name not in skills:
            doc.value_error(loc + ("skill",), f"unknown skill {_describe(name)} "
                                              f"({_choices('available', skills)}{_suggest(name, skills)})")
            continue
        model = skills[name].Step
        step = _validate(doc, model, item, loc)
        if step is not None:
            out.append(CheckedStep(i, step))
    return out


def locate(path: str | Path, yaml_path: str, message: str) -> ErrorLocation:
    """``FILE:LINE:COL`` of ``yaml_path`` (e.g. ``steps[2].target``) in the task file ``path``.

    Used for problems found after validation (a skill's unreachable target): the value's position, or
    its nearest existing ancestor's; line 1, column 1 when the file cannot be read again.
    """
    errors: list[ErrorLocation] = []
    doc = _Document(str(path), errors)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError:
        return ErrorLocation(str(path), 1, 1, yaml_path, message)
    ok, _ = doc.parse(text)
    node = doc.nearest(parse_path(yaml_path)) if ok else None
    mark = None if node is None else node.start_mark
    line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
    return ErrorLocation(str(path), line, col, yaml_path, message)
