"""Every example in the README and docs/ goes through the pipeline (planning only).

- A fenced ``yaml`` block that is a task file (a mapping with ``steps``) must plan.
- A fenced ``python`` block must compile, and every task file it names (``"tasks/....yaml"``) must plan.

An example known not to plan is listed in :data:`KNOWN_NOT_PLANNING` (strict xfail: it fails the suite
once it does plan, so the list stays true).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from impactctl.pipeline import plan_file, plan_loaded
from impactctl.robot import load_robot
from impactctl.taskfile import parse_taskfile

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)

#: (document, index of the yaml block in it) -> why it does not plan.
KNOWN_NOT_PLANNING: dict[tuple[str, int], str] = {}


def _blocks(language: str) -> list[tuple[str, int, str]]:
    """(document relative to the repository, index among that document's blocks of ``language``, text)."""
    out = []
    for doc in DOCUMENTS:
        blocks = [body for lang, body in FENCE.findall(doc.read_text(encoding="utf-8")) if lang == language]
        out.extend((str(doc.relative_to(ROOT)), k, body) for k, body in enumerate(blocks))
    return out


def _task_examples() -> list[object]:
    params = []
    for doc, k, body in _blocks("yaml"):
        data = yaml.safe_load(body)
        if not (isinstance(data, dict) and "steps" in data):
            continue
        why = KNOWN_NOT_PLANNING.get((doc, k))
        marks = [pytest.mark.xfail(reason=why, strict=True)] if why else []
        params.append(pytest.param(doc, body, id=f"{doc}[{k}]", marks=marks))
    return params


def _python_examples() -> list[object]:
    return [pytest.param(doc, body, id=f"{doc}[{k}]") for doc, k, body in _blocks("python")]


def _named_task_files() -> list[str]:
    names = set()
    for _, _, body in _blocks("python"):
        names.update(re.findall(r"[\"'](tasks/[\w./-]+\.ya?ml)[\"']", body))
    return sorted(names)


def test_the_documents_have_examples():
    assert len(_task_examples()) >= 2  # README and docs/taskfile.md each show a task file
    assert len(_python_examples()) >= 5
    assert "tasks/toss.yaml" in _named_task_files()


@pytest.mark.parametrize(("doc", "text"), _task_examples())
def test_task_file_example_plans(doc, text):
    task = parse_taskfile(text, doc, base_dir=ROOT)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    planned = plan_loaded(task, cell)
    assert planned.failure is None, f"{doc}: {planned.failure}"
    assert planned.report.success and len(planned.report.steps) == len(task.steps)


@pytest.mark.parametrize(("doc", "text"), _python_examples())
def test_python_example_compiles(doc, text):
    compile(text, doc, "exec")


@pytest.mark.parametrize("name", _named_task_files())
def test_task_file_named_in_a_python_example_plans(name):
    planned = plan_file(ROOT / name)
    assert planned.failure is None, f"{name}: {planned.failure}"
    assert planned.success
