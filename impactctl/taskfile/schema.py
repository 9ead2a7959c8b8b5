"""Pydantic validation of YAML data with every error reported at its YAML node.

Values are validated in strict JSON mode (YAML lists become tuples, no str → float coercion). A wrong
value is reported at the value, an unknown key at the key (with the valid keys and the closest match),
a missing field at the mapping that lacks it.
"""

from __future__ import annotations

import difflib
import json
import types
import typing
from collections.abc import Iterable
from typing import Any

from pydantic import BaseModel, TypeAdapter, ValidationError

from impactctl.taskfile.document import Document, Loc, describe

__all__ = ["choices", "suggest", "validate"]


def suggest(word: Any, names: Iterable[str]) -> str:  # noqa: ANN401 — any YAML value
    """``; did you mean 'x'?`` for the closest of ``names``, or ""."""
    close = difflib.get_close_matches(str(word)[:200], list(names), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def choices(kind: str, names: Iterable[str]) -> str:
    """``kind: a, b, c`` or ``no kind defined``."""
    listed = list(names)
    return f"{kind}: {', '.join(listed)}" if listed else f"no {kind} defined"


def _unwrap(tp: Any) -> Any:  # noqa: ANN401 — any annotation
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


def _type_at(tp: Any, loc: Loc) -> Any:  # noqa: ANN401 — any annotation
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


def _doc_value(data: Any, loc: Loc) -> Any:  # noqa: ANN401 — YAML data
    for part in loc:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _number_hint(kind: str, got: Any) -> str:  # noqa: ANN401 — any YAML value
    """A number given as quoted text: say so."""
    if kind not in ("float_type", "int_type", "float_parsing") or not isinstance(got, str):
        return ""
    try:
        float(got)
    except ValueError:
        return ""
    return " (quoted text, not a number: remove the quotes)"


class _Reporter:
    """Turns one ValidationError into located errors (each message once per path)."""

    def __init__(self, doc: Document, prefix: Loc, model: Any, data: Any) -> None:  # noqa: ANN401
        self.doc, self.prefix, self.model, self.data = doc, prefix, model, data
        self.seen: set[tuple[Loc, str]] = set()

    def _once(self, full: Loc, msg: str) -> bool:
        if (full, msg) in self.seen:
            return False
        self.seen.add((full, msg))
        return True

    def report(self, err: Any) -> None:  # noqa: ANN401 — a pydantic ErrorDetails
        kind, raw = err["type"], tuple(err["loc"])
        # Keep the parts of the location that exist in the YAML (drops union-member tags).
        loc: Loc = ()
        for i, part in enumerate(raw):
            last = i == len(raw) - 1
            if self.prefix + loc + (part,) in self.doc.nodes or (last and kind == "missing"):
                loc += (part,)
        full = self.prefix + loc
        if any(full[:n] in self.doc.nonfinite for n in range(len(full) + 1)):
            return  # already reported as a non-finite number
        got = err.get("input")
        msg = str(err["msg"]).removeprefix("Value error, ")
        if kind == "missing" and loc and isinstance(loc[-1], int):
            tp = _type_at(self.model, loc[:-1])
            n = len(typing.get_args(tp)) if typing.get_origin(tp) is tuple else None
            count = len(_doc_value(self.data, loc[:-1]) or [])
            msg = f"expected {n} values, got {count}" if n else f"item [{loc[-1]}] is missing (got {count} values)"
            if self._once(full[:-1], msg):
                self.doc.value_error(full[:-1], msg)
            return
        if kind == "missing":
            msg = f"missing required field `{loc[-1]}`"
            node = self.doc.nodes.get(full[:-1])
            if self._once(full, msg):
                self.doc.error_at(None if node is None else node.start_mark, full, msg)
            return
        if kind == "extra_forbidden":
            parent = _type_at(self.model, loc[:-1])
            valid = list(parent.model_fields) if isinstance(parent, type) and issubclass(parent, BaseModel) else []
            msg = f"unknown key {describe(loc[-1])}" + (
                f" (valid keys: {', '.join(valid)}{suggest(loc[-1], valid)})" if valid else "")
            if self._once(full, msg):
                self.doc.key_error(full, msg)
            return
        if kind in ("model_type", "model_attributes_type", "dict_type"):
            msg = f"expected a mapping, got {describe(got)}"
        elif kind in ("list_type", "tuple_type"):
            msg = f"expected a list, got {describe(got)}"
        elif kind not in ("value_error", "assertion_error") and not isinstance(got, (dict, list)):
            msg = f"{msg}, got {describe(got)}" + _number_hint(kind, got)
        if self._once(full, msg):
            self.doc.value_error(full, msg)


_ADAPTERS: dict[Any, TypeAdapter[Any]] = {}


def validate(doc: Document, tp: Any, value: Any, prefix: Loc) -> Any | None:  # noqa: ANN401 — any model
    """``value`` validated as ``tp`` in strict JSON mode, or None with every problem in ``doc.errors``."""
    adapter = _ADAPTERS.get(tp)
    if adapter is None:
        adapter = _ADAPTERS[tp] = TypeAdapter(tp)
    try:
        return adapter.validate_json(json.dumps(value, default=str), strict=True)
    except ValidationError as exc:
        reporter = _Reporter(doc, prefix, tp, value)
        for err in exc.errors(include_url=False):
            reporter.report(err)
        return None
