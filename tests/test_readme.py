"""The README's promises: two quick-start commands, and a task-file example that is valid."""

from __future__ import annotations

import re
from pathlib import Path

from impactctl.taskfile import parse_taskfile

README = Path(__file__).resolve().parents[1] / "README.md"


def test_quick_start_is_make_demo_and_make_test():
    text = README.read_text()
    block = re.search(r"## Quick start.*?```sh\n(.*?)```", text, re.S).group(1)
    assert [line.split("#")[0].strip() for line in block.strip().splitlines()] == ["make demo", "make test"]


def test_readme_task_example_is_valid():
    text = README.read_text()
    example = re.search(r"## A task file\s+```yaml\n(.*?)```", text, re.S).group(1)
    task = parse_taskfile(example, "README.md", base_dir=README.parent)
    assert [s.skill for s in task.steps] == ["box", "grab", "toss", "move"]
