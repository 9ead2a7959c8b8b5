"""The robust release does not depend on the nominal multi-start, and a release is commanded on a control tick."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impactctl.pipeline import plan_file
from impactctl.sequencer import CONTROL_PERIOD_S
from impactctl.skills import toss_robust
from impactctl.skills.toss_release import ReleaseSolution

TOSS = """\
cell: panda
objects:
  cube: {size: [0.05, 0.05, 0.05], mass: 0.2, held_by: panda}
fixtures:
  bin: {kind: container, size: [0.30, 0.30, 0.15], pose: {position: [0.65, 0.35, 0.0]}}
steps:
  - skill: toss
    robot: panda
    object: cube
    target: {position: [0.65, 0.35, 0.075]}
    landing_velocity: [0.8, 0.4, -2.5]
    robustness: {release_jitter_s: 0.01}
planner: {seed: 2}
"""


@pytest.fixture(scope="module")
def task(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("robust_starts") / "robust.yaml"
    path.write_text(TOSS)
    return path


def test_robust_release_is_the_same_from_one_nominal_candidate(task: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The robust stage's own starts find the same release whether it sees all nominal candidates or one."""
    full = plan_file(task).plan.steps[0]
    refine = toss_robust.RobustRelease.refine

    def one_candidate(self: toss_robust.RobustRelease, nominal: ReleaseSolution, *args: Any
                      ) -> tuple[toss_robust.RobustCandidate, ...]:
        return refine(self, replace(nominal, candidates=nominal.candidates[:1]), *args)

    monkeypatch.setattr(toss_robust.RobustRelease, "refine", one_candidate)
    single = plan_file(task).plan.steps[0]
    std_full = float(np.linalg.norm(full.prediction["predicted_landing_std_m"][:2]))
    std_single = float(np.linalg.norm(single.prediction["predicted_landing_std_m"][:2]))
    assert std_single == pytest.approx(std_full, rel=0.05)
    assert std_full <= 1e-3  # measured 0.29 mm (nominal release: 16 mm)


def test_release_is_commanded_on_a_control_tick(task: Path) -> None:
    plan = plan_file(task).plan
    releases = [e for e in plan.events if e.kind == "release"]
    assert releases
    for e in releases:
        ticks = e.time_s / CONTROL_PERIOD_S
        assert abs(ticks - round(ticks)) < 1e-6
