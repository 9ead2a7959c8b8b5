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


def test_exit_codes_are_the_ones_the_cli_uses():
    text = README.read_text()
    table = re.search(r"Exit codes:\s*\n\n((?:\|.*\n)+)", text).group(1)
    codes = re.findall(r"^\| `(\d+)` \|", table, re.M)
    assert codes == ["0", "1", "2", "130"]
    assert "planning failed" in table and "output path" in table


def test_every_command_option_of_plan_and_run_is_listed():
    import typer

    from impactctl.cli.app import build_app

    text = README.read_text()
    command = typer.main.get_command(build_app())
    for name in ("plan", "run"):
        row = re.search(rf"^\| `impactctl {name} FILE(.*?)` \|", text, re.M).group(1)
        for param in command.commands[name].params:
            longest = max((o for o in param.opts if o.startswith("--")), default=None)
            if longest is not None:
                assert longest in row, f"README: `impactctl {name}` lacks {longest}"
