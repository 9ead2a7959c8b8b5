"""No import cycle among impactctl modules, counting imports inside functions too.

Every module under ``impactctl/`` is parsed with ``ast``; each ``import``/``from ... import`` statement
(at module level, in classes and in functions; not under ``if TYPE_CHECKING:``, which never runs) is an
edge to the imported module: ``from x import y`` goes to the submodule ``x.y`` when ``y`` is a module,
else to ``x``. Importing ``a.b.c`` also runs the packages ``a`` and ``a.b`` (their ``__init__``), so the
edge goes to those too, unless the importer is inside them (then they are already being imported).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "impactctl"

#: Edges of cycles in modules that are being reworked elsewhere (issue 9 item 5: "robot/ imports nothing
#: above it", the carry planner moving to planning/). Only these exact edges are tolerated; remove an
#: entry when its edge is gone (test_known_exceptions_still_exist fails as a reminder).
KNOWN_EXCEPTIONS: frozenset[tuple[str, str]] = frozenset()


def module_names() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class _Imports(ast.NodeVisitor):
    def __init__(self) -> None:
        self.found: list[ast.Import | ast.ImportFrom] = []

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        self.found.append(node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        self.found.append(node)


def _nearest_module(name: str, modules: dict[str, Path]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imported(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The impactctl modules that running ``module`` imports (see the module docstring)."""
    visitor = _Imports()
    visitor.visit(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    is_package = path.name == "__init__.py"
    direct: set[str] = set()
    for node in visitor.found:
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            base = node.module or ""
            if node.level:
                anchor = module.split(".")
                anchor = anchor if is_package else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        for name in names:
            if name.split(".")[0] == "impactctl":
                target = _nearest_module(name, modules)
                if target is not None:
                    direct.add(target)
    out = set()
    for target in direct:
        parts = target.split(".")
        for n in range(1, len(parts) + 1):
            pkg = ".".join(parts[:n])
            inside = module == pkg or module.startswith(pkg + ".")
            if (n == len(parts) or not inside) and pkg != module:
                out.add(pkg)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = module_names()
    return {m: imported(m, p, modules) for m, p in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle ``[a, b, ..., a]`` of ``graph``, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        stack: list[tuple[str, list[str]]] = [(start, sorted(graph[start]))]
        path = [start]
        state[start] = 1
        while stack:
            node, todo = stack[-1]
            if not todo:
                stack.pop()
                path.pop()
                state[node] = 2
                continue
            nxt = todo.pop(0)
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append((nxt, sorted(graph.get(nxt, ()))))
    return None


def test_no_import_cycle():
    graph = import_graph()
    for a, b in KNOWN_EXCEPTIONS:
        graph[a].discard(b)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_known_exceptions_still_exist():
    graph = import_graph()
    assert [edge for edge in sorted(KNOWN_EXCEPTIONS) if edge[1] not in graph[edge[0]]] == []


def test_the_graph_sees_function_level_imports_and_package_inits(tmp_path):
    pkg = tmp_path / "impactctl"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from impactctl.sub import leaf\n")
    (pkg / "sub" / "leaf.py").write_text("from . import sibling\n")
    (pkg / "sub" / "sibling.py").write_text("")
    (pkg / "other.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import impactctl.x\n"
                                  "def f():\n    from impactctl.sub.leaf import thing\n")
    modules = {
        "impactctl": pkg / "__init__.py", "impactctl.sub": pkg / "sub" / "__init__.py",
        "impactctl.sub.leaf": pkg / "sub" / "leaf.py", "impactctl.sub.sibling": pkg / "sub" / "sibling.py",
        "impactctl.other": pkg / "other.py", "impactctl.x": pkg / "other.py"}
    # a function-level import, and the package __init__ it runs; nothing from under TYPE_CHECKING
    assert imported("impactctl.other", modules["impactctl.other"], modules) == {"impactctl.sub", "impactctl.sub.leaf"}
    # a relative import of a sibling; the importer's own package is not an edge
    assert imported("impactctl.sub.leaf", modules["impactctl.sub.leaf"], modules) == {"impactctl.sub.sibling"}
    assert imported("impactctl.sub", modules["impactctl.sub"], modules) == {"impactctl.sub.leaf"}
    # the package a skill imports the step contract from runs (impactctl/taskfile/__init__.py)
    graph = import_graph()
    assert {"impactctl.taskfile", "impactctl.taskfile.step"} <= graph["impactctl.skills.base"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
