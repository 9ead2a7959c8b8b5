"""Determinism: the same seed gives the same plan and run report, byte for byte apart from wall-clock fields.

Through the real CLI (``impactctl plan --json`` and ``impactctl run --report``) on a small pick + toss.
The runs repeat in one process (no state may leak from one run into the next: caches, warm starts,
generators) and the plan once more in a fresh interpreter with another hash seed (no dependence on
set or dict iteration order of hashed strings).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from impactctl.cli.app import main

TASK = Path(__file__).parent / "cli" / "data" / "small_toss.yaml"
SEED = "5"
#: The report fields that hold wall-clock durations (top level, and per step where a report has them).
WALL_CLOCK_FIELDS = ("planning_time_s", "wall_time_s")
_WALL_CLOCK = re.compile(r'("(?:' + '|'.join(WALL_CLOCK_FIELDS) + r')":\s*)(-?[0-9][0-9.eE+-]*)')


def without_wall_clock(text: str) -> tuple[str, int]:
    """``text`` with every wall-clock field's number replaced by ``null``, and how many there were."""
    return _WALL_CLOCK.subn(r"\1null", text)


def _plan_json(capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["plan", str(TASK), "--json", "--seed", SEED]) == 0, capsys.readouterr().err
    return capsys.readouterr().out


def test_masking_replaces_only_wall_clock_numbers() -> None:
    text = '{"planning_time_s": 1.5e-3, "wall_time_s": 12, "simulated_time_s": 3.2, "x": {"planning_time_s": 0.1}}'
    masked, n = without_wall_clock(text)
    assert n == 3
    assert masked == '{"planning_time_s": null, "wall_time_s": null, "simulated_time_s": 3.2, ' \
                     '"x": {"planning_time_s": null}}'


def test_plan_json_is_identical_for_the_same_seed(capsys: pytest.CaptureFixture[str]) -> None:
    first, n = without_wall_clock(_plan_json(capsys))
    second, _ = without_wall_clock(_plan_json(capsys))
    assert n >= 1 and '"steps"' in first and '"via_points"' in first
    assert first == second
    env = {**os.environ, "PYTHONHASHSEED": "12345", "IMPACTCTL_DEBUG": ""}
    proc = subprocess.run([sys.executable, "-m", "impactctl", "plan", str(TASK), "--json", "--seed", SEED],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert without_wall_clock(proc.stdout)[0] == first


def test_run_report_is_identical_for_the_same_seed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    texts = []
    for k in range(2):
        report = tmp_path / f"r{k}.json"
        assert main(["run", str(TASK), "--report", str(report), "--seed", SEED]) == 0, capsys.readouterr().err
        texts.append(report.read_text(encoding="utf-8"))
    (first, n), (second, _) = without_wall_clock(texts[0]), without_wall_clock(texts[1])
    assert n >= 2 and '"landing_position"' in first and '"tracking"' in first
    assert first == second
