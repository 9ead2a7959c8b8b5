"""target.rpy with orientation_tolerance_rad: the planner may only pick a release that lands within the
tolerance (eq. 10's predicted orientation); when no candidate does, the step is refused before simulation.

Regression: a generated user task (benchmarks/fidelity.py, toss_free case 0, seed 0) planned a candidate
landing 0.72 rad from target.rpy — the skill checked only its first candidate — and failed in the run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.spatial import rpy_to_matrix

TASK = """\
cell: panda
objects:
  p: {{size: [0.049, 0.084, 0.106], mass: 0.26, held_by: panda}}
steps:
  - skill: toss
    robot: panda
    object: p
    target: {{position: [0.028, -0.555, 0.252], rpy: [0.0, 0.0, -0.77]}}
    tolerance_m: 0.03
    landing_velocity: [-0.24, -0.32, -3.96]
    {extra}
"""


def _angle(rpy_a: list[float], rpy_b: list[float]) -> float:
    R = rpy_to_matrix(rpy_a).T @ rpy_to_matrix(rpy_b)
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def test_the_planned_release_lands_within_the_orientation_tolerance(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "toss.yaml"
    path.write_text(TASK.format(extra=""))
    assert main(["plan", str(path), "--json", "--seed", "0"]) == 0
    outcome = json.loads(capsys.readouterr().out)["steps"][0]["outcome"]
    assert _angle(outcome["predicted_landing_rpy"], [0.0, 0.0, -0.77]) <= 0.26  # the default tolerance


def test_an_orientation_no_release_can_meet_is_refused_naming_the_best(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "toss.yaml"
    path.write_text(TASK.format(extra="orientation_tolerance_rad: 0.0001"))
    assert main(["plan", str(path), "--seed", "0"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:" in err and "steps[0].target.rpy" in err
    assert "no release lands p within orientation_tolerance_rad = 0.000 rad of target.rpy" in err
