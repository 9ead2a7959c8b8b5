"""The YAML loaders behind :mod:`impactctl.taskfile.document`: safe, depth-limited, fast when possible.

A text is composed with libyaml's parser (about 10x faster than PyYAML's); only when libyaml finds a
problem is the text read again by the pure-Python loader, whose messages and positions are the ones
reported. Both refuse nesting deeper than :data:`MAX_DEPTH` while composing (PyYAML composes
recursively), and both read the exponent forms of YAML 1.2 (``1e-3``) as numbers.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

__all__ = ["MAX_DEPTH", "SLOW_LIMIT", "TooDeep", "compose", "reader_message", "syntax_message"]

#: Deepest nesting of mappings and lists accepted (a task file needs 5).
MAX_DEPTH = 64
#: Longest text PyYAML re-reads for its messages after libyaml found a problem [characters].
SLOW_LIMIT = 512 * 1024
#: libyaml's parser, or None when PyYAML was built without it (the pure-Python loader does everything).
CParser: Any = getattr(getattr(yaml, "cyaml", None), "CParser", None)

_FLOAT_TAG = "tag:yaml.org,2002:float"
#: ``1e-3``, ``-2E+6``, ``1.5e3``: numbers in YAML 1.2, text for PyYAML's YAML 1.1 resolver.
_EXPONENT_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(\.[0-9_]*)?[eE][-+]?[0-9]+$")


class TooDeep(Exception):
    """Nesting beyond MAX_DEPTH while composing (carries the mark of the offending node)."""

    def __init__(self, mark: Any) -> None:  # noqa: ANN401 — a yaml Mark
        super().__init__("too deep")
        self.mark = mark


class _DepthLimit:
    """A nesting limit while composing (PyYAML's composer is recursive)."""

    depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: ANN401 — PyYAML's untyped API
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                raise TooDeep(self.peek_event().start_mark)  # type: ignore[attr-defined]
            return super().compose_node(parent, index)  # type: ignore[misc]
        finally:
            self.depth -= 1


class _Loader(_DepthLimit, yaml.SafeLoader):
    """The pure-Python safe loader: PyYAML's own messages and positions for every problem."""


class _Resolver(yaml.resolver.Resolver):
    """YAML 1.1 plus the exponent forms of YAML 1.2 (``1e-3``, ``2.5E6``): numbers, not text."""


for _cls in (_Loader, _Resolver):
    _cls.add_implicit_resolver(_FLOAT_TAG, _EXPONENT_FLOAT, list("-+0123456789"))


_FastLoader: Any = None
if CParser is not None:
    class _FastLoader(_DepthLimit, yaml.composer.Composer, CParser,  # type: ignore[no-redef]
                      yaml.constructor.SafeConstructor, _Resolver):
        """The safe loader with libyaml's scanner and parser (about 10x faster; used when it finds no problem)."""

        def __init__(self, text: str) -> None:
            CParser.__init__(self, text)
            yaml.constructor.SafeConstructor.__init__(self)
            _Resolver.__init__(self)
            yaml.composer.Composer.__init__(self)


def compose(text: str) -> tuple[Any, Any]:  # noqa: ANN401 — a loader and its root node (or None)
    """(loader, root node): libyaml when it parses the text; PyYAML to report a problem (it raises)."""
    if _FastLoader is not None:
        fast = _FastLoader(text)
        try:
            return fast, fast.get_single_node()
        except yaml.YAMLError:
            fast.dispose()
            if len(text) > SLOW_LIMIT:
                raise  # libyaml's message: PyYAML would take minutes to reach the problem
        except BaseException:
            fast.dispose()
            raise
    slow = _Loader(text)  # checks every character first (ReaderError)
    try:
        return slow, slow.get_single_node()
    except BaseException:
        slow.dispose()
        raise


def syntax_message(exc: yaml.MarkedYAMLError) -> str:
    what = exc.problem or "invalid YAML"
    at = f" at line {exc.context_mark.line + 1}" if exc.context_mark is not None else ""
    if exc.context and what.startswith("but "):  # "expected a single document", "but found ..."
        what = f"{exc.context}{at}, {what}"
    elif exc.context:
        what = f"{what} ({exc.context}{at})"
    if "block" in what:
        what += "; check the indentation"
    return what


def reader_message(exc: yaml.reader.ReaderError) -> str:
    char = exc.character
    code = ord(char) if isinstance(char, str) else int(char)
    name = {0: "NUL"}.get(code, "control" if code < 0x20 or 0x7F <= code < 0xA0 else "special")
    return f"{name} character U+{code:04X} is not allowed in YAML"
