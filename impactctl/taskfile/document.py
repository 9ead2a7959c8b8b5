"""YAML text → plain data plus the position of every value, and YAML paths (``steps[2].target``).

:class:`Document` reads a task file's YAML with the safe loader and keeps the node of every path, so
that a problem found later (by pydantic, a cross-check or a skill) is reported at its ``LINE:COL``.
Input of any shape is turned into located errors, never an exception: YAML syntax, characters YAML does
not allow, unknown tags (``!!python/object``), values a tag cannot read, numbers that are not finite or
beyond :data:`MAX_MAGNITUDE`, nesting deeper than :data:`MAX_DEPTH`, and aliases repeating more than
:data:`MAX_VALUES` values ("billion laughs"). Exponent numbers without a dot (``1e-3``) are numbers, as
in YAML 1.2.
:func:`locate` finds the position of a YAML path in a file after the fact.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import yaml

from impactctl.errors import ErrorLocation
from impactctl.taskfile.loader import MAX_DEPTH, SLOW_LIMIT, TooDeep, compose, reader_message, syntax_message

__all__ = ["MAX_DEPTH", "MAX_MAGNITUDE", "MAX_VALUES", "Document", "Loc", "describe", "locate", "parse_path",
           "path_str"]

#: A YAML path: str keys and int indices, e.g. ``("steps", 2, "target")``.
Loc = tuple[str | int, ...]

#: Largest magnitude of a decimal number (larger ones are typos, and overflow the physics).
MAX_MAGNITUDE = 1e9
#: Most values an alias may repeat in one file (each use of an anchor counts its values again).
MAX_VALUES = 100_000
#: Most parts of a YAML path shown in a message about nesting.
_PATH_LIMIT = 8
#: Longest text quoted back in a message [characters].
_QUOTE_LIMIT = 60

_FLOAT_TAG = "tag:yaml.org,2002:float"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"


def path_str(loc: Loc) -> str:
    """``('steps', 2, 'target')`` → ``steps[2].target``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_path(text: str) -> Loc:
    """``target.position[2]`` → ``('target', 'position', 2)`` (inverse of :func:`path_str`)."""
    return tuple(int(t[1:-1]) if t.startswith("[") else t for t in re.findall(r"\[\d+\]|[^.\[\]]+", text))


def describe(value: Any) -> str:  # noqa: ANN401 — any YAML value
    """A short description of a YAML value for messages (long text shortened)."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value)
    if len(text) <= _QUOTE_LIMIT:
        return text
    size = f"{len(value)} characters" if isinstance(value, str) else f"{len(text)} characters as text"
    return f"{text[:_QUOTE_LIMIT - 5]}...{text[-2:]} ({size})"


class Document:
    """YAML text → plain data (JSON-compatible str keys) plus the node of every path.

    Attributes:
        file: The file name used in error locations.
        errors: Every located problem found so far (appended to by the checks).
        nodes: The node of each YAML path (the first one when a merge repeats a path).
        key_nodes: The key node of each mapping entry.
        nonfinite: Paths of ``.nan``/``.inf`` values (reported once, skipped by later checks).
    """

    def __init__(self, file: str, errors: list[ErrorLocation]) -> None:
        self.file = file
        self.errors = errors
        self.nodes: dict[Loc, yaml.Node] = {}
        self.key_nodes: dict[Loc, yaml.Node] = {}
        self.nonfinite: set[Loc] = set()
        self._repeated = 0
        self._seen: set[int] = set()
        self._explicit: dict[int, set[int]] = {}

    # -- positions
    def error_at(self, mark: Any, loc: Loc, message: str) -> None:  # noqa: ANN401 — a yaml Mark or None
        """A problem at ``mark`` (line 1, column 1 when None), reported for the YAML path ``loc``."""
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        self.errors.append(ErrorLocation(self.file, line, col, path_str(loc), message))

    def nearest(self, loc: Loc) -> yaml.Node | None:
        """The node of ``loc`` or of its nearest existing ancestor."""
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

    def text_error(self, text: str, position: int, message: str) -> None:
        """At character ``position`` of ``text``."""
        before = text[:position]
        self.errors.append(ErrorLocation(self.file, before.count("\n") + 1, position - (before.rfind("\n") + 1) + 1,
                                         "", message))

    # -- parsing
    def parse(self, text: str) -> tuple[bool, Any]:
        """(ok, data); problems are appended to ``errors``."""
        loader = None
        try:
            loader, root = compose(text)
            if root is None:
                self.errors.append(ErrorLocation(self.file, 1, 1, "", "the task file is empty (expected a "
                                                 "mapping with at least `cell` and `steps`)"))
                return False, None
            return True, self._build(loader, root, ())
        except TooDeep as exc:
            self.error_at(exc.mark, (), f"the YAML is nested deeper than {MAX_DEPTH} levels (a task file needs 5)")
        except _Abort:
            pass  # located already
        except yaml.constructor.ConstructorError as exc:
            self.error_at(exc.problem_mark or exc.context_mark, (), f"YAML error: {syntax_message(exc)}; task "
                                                                    "files use plain YAML values (no tags)")
        except yaml.MarkedYAMLError as exc:
            self.error_at(exc.problem_mark or exc.context_mark, (), f"YAML syntax error: {syntax_message(exc)}")
        except yaml.reader.ReaderError as exc:  # a character YAML does not allow (NUL, other controls)
            position = exc.position if len(text) <= SLOW_LIMIT else \
                len(text.encode("utf-8")[:exc.position].decode("utf-8", errors="ignore"))  # libyaml: bytes
            self.text_error(text, position, f"{reader_message(exc)}; remove it (task files are YAML text)")
        except yaml.YAMLError as exc:
            self.errors.append(ErrorLocation(self.file, 1, 1, "", f"YAML error: {describe(str(exc))}"))
        finally:
            if loader is not None:
                loader.dispose()
        return False, None

    def _count(self, node: yaml.Node, loc: Loc) -> None:
        if id(node) in self._seen:
            self._repeated += 1
            if self._repeated > MAX_VALUES:
                self.error_at(node.start_mark, loc[:_PATH_LIMIT],
                              f"aliases repeat more than {MAX_VALUES} values (an anchor used within anchors used "
                              "many times?); write the values out")
                raise _Abort
        else:
            self._seen.add(id(node))
        if len(loc) > MAX_DEPTH:
            self.error_at(node.start_mark, loc[:_PATH_LIMIT],
                          f"the YAML is nested deeper than {MAX_DEPTH} levels (a recursive alias?)")
            raise _Abort

    def _build(self, loader: yaml.SafeLoader, node: yaml.Node, loc: Loc) -> Any:  # noqa: ANN401 — YAML data
        self._count(node, loc)
        self.nodes.setdefault(loc, node)
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)) and node.tag not in (_MAP_TAG, _SEQ_TAG):
            self.error_at(node.start_mark, loc, f"the tag {describe(node.tag)} is not allowed; task files use plain "
                                                "YAML mappings, lists and values")
            return None
        if isinstance(node, yaml.MappingNode):
            return self._build_mapping(loader, node, loc)
        if isinstance(node, yaml.SequenceNode):
            return [self._build(loader, item, loc + (i,)) for i, item in enumerate(node.value)]
        value = self._scalar(loader, node, loc)
        if isinstance(value, float) and node.tag == _FLOAT_TAG and not math.isfinite(value):
            self.nonfinite.add(loc)
            self.error_at(node.start_mark, loc, f"{node.value} is not a finite number (NaN and infinity "
                                                "are not allowed anywhere in a task file)")
        elif isinstance(value, float) and abs(value) > MAX_MAGNITUDE:
            self.nonfinite.add(loc)
            self.error_at(node.start_mark, loc, f"{node.value} is out of range: every number in a task file is "
                                                f"within ±{MAX_MAGNITUDE:.0e} (lengths in m, masses in kg, ...)")
        return value

    def _scalar(self, loader: yaml.SafeLoader, node: yaml.Node, loc: Loc) -> Any:  # noqa: ANN401 — YAML data
        try:
            return loader.construct_object(node, deep=True)
        except yaml.MarkedYAMLError:
            raise
        except Exception as exc:  # noqa: BLE001 — a tag's constructor failing on its text is bad input
            self.error_at(node.start_mark, loc, f"cannot read {describe(node.value)} as {node.tag} "
                                                f"({describe(str(exc))})")
            return None

    def _build_mapping(self, loader: yaml.SafeLoader, node: yaml.MappingNode, loc: Loc) -> dict[str, Any]:
        explicit = self._explicit.get(id(node))
        if explicit is None:  # the first visit (an alias visits the node again, already flattened)
            explicit = self._explicit[id(node)] = {id(k) for k, _ in node.value if k.tag != _MERGE_TAG}
            try:
                loader.flatten_mapping(node)  # YAML merge keys (<<): merged entries first, explicit ones override
            except RecursionError:
                self.error_at(node.start_mark, loc, "a merge key (<<) merges a mapping into itself")
                raise _Abort from None
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                self.error_at(key_node.start_mark, loc, "a mapping key must be a plain scalar (a name)")
                continue
            self._count(key_node, loc)
            raw = self._scalar(loader, key_node, loc)
            key = raw if isinstance(raw, str) else json.dumps(raw, default=str)
            if key in out and id(self.key_nodes[loc + (key,)]) not in explicit:
                del out[key]  # a merged entry overridden by an explicit one
            elif key in out:
                first = self.key_nodes[loc + (key,)].start_mark
                self.error_at(key_node.start_mark, loc + (key,),
                              f"duplicate key {describe(key)} (first given at line {first.line + 1})")
                continue
            self.key_nodes[loc + (key,)] = key_node
            out[key] = self._build(loader, value_node, loc + (key,))
        return out


class _Abort(Exception):
    """Stop building: the problem is located already."""


def locate(file: str | Path, yaml_path: str, message: str) -> ErrorLocation:
    """``FILE:LINE:COL`` of ``yaml_path`` (e.g. ``steps[2].target``) in the task file ``file``.

    For problems found after validation (a skill's unreachable target): the value's position, or its
    nearest existing ancestor's; line 1, column 1 when the file cannot be read again.
    """
    doc = Document(str(file), [])
    try:
        text = Path(file).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ErrorLocation(str(file), 1, 1, yaml_path, message)
    doc.parse(text)
    node = doc.nearest(parse_path(yaml_path))
    mark = None if node is None else node.start_mark
    line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
    return ErrorLocation(str(file), line, col, yaml_path, message)
