"""No stage outside ``impactctl/skills/`` switches on a skill's name: a plugin skill gets the same
treatment as a built-in one (issue: skills own their lifecycle)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "impactctl"
#: Known exceptions, each with its reason (none left).
ALLOWED: dict[str, str] = {}


def _on_skill(node: ast.AST) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "skill") or (isinstance(node, ast.Name)
                                                                          and node.id == "skill")


def _skill_comparisons(path: Path) -> list[str]:
    """``x.skill == "..."`` / ``skill in ("...", ...)`` comparisons against string constants."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.Compare):
            continue
        names = [node.left, *node.comparators]
        on_skill = any(_on_skill(n) for n in names)
        constants = [c for n in names for c in ast.walk(n) if isinstance(c, ast.Constant) and isinstance(c.value, str)]
        if on_skill and constants:
            found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_only_skills_know_skill_names():
    files = [p for p in PACKAGE.rglob("*.py") if "skills" not in p.relative_to(PACKAGE).parts
             and p.relative_to(PACKAGE).as_posix() not in ALLOWED]
    assert len(files) > 30
    assert [hit for p in sorted(files) for hit in _skill_comparisons(p)] == []


def test_the_check_sees_a_switch(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text('def f(step, skill):\n'
                     '    return step.skill == "toss" or step.kind == "box" or skill in ("a", "b")\n')
    assert _skill_comparisons(probe) == ["probe.py:2: step.skill == 'toss'", "probe.py:2: skill in ('a', 'b')"]
