"""The two-arm run-up judges the follower's samples as they come (planning/run_up.py): a try stopped at its
first sample over a velocity limit is one the whole try's check refuses too, and the run-ups kept are the same."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from twoarm import OFF_PLANE_TOSS

from impactctl.pipeline import plan_loaded
from impactctl.planning import run_up as run_up_module
from impactctl.robot import load_robot
from impactctl.taskfile import parse_taskfile

#: The off-plane grab -> two-arm toss with a stated landing velocity: a steep throw whose run-up search meets
#: both kinds of try.
_TASK = yaml.safe_load(OFF_PLANE_TOSS)
_TASK["steps"][1]["landing_velocity"] = [0.6, -0.2, -1.6]
TOSS = yaml.safe_dump(_TASK, sort_keys=False)


def test_a_try_stopped_early_is_one_the_whole_check_refuses(monkeypatch: pytest.MonkeyPatch) -> None:
    real = run_up_module._follow
    tries: list[tuple] = []

    def recording(*args: object) -> object:
        rng = args[6]
        state = copy.deepcopy(rng.bit_generator.state)  # type: ignore[attr-defined]
        res = real(*args)
        tries.append((args, state, res))
        return res

    monkeypatch.setattr(run_up_module, "_follow", recording)
    plan = plan_loaded(parse_taskfile(TOSS), load_robot("dual_panda"), 0)
    assert plan.failure is None
    stopped = [t for t in tries if isinstance(t[2], run_up_module.OverLimit)]
    assert stopped and len(stopped) < len(tries)  # both kinds of try happen in this toss
    tol = 1.0 + run_up_module.RATIO_TOL
    for args, state, res in tries:
        rng = np.random.default_rng()
        rng.bit_generator.state = state
        whole = real(*args[:6], rng, *args[7:], stop_early=False)
        assert isinstance(whole, run_up_module.RunUp)
        if isinstance(res, run_up_module.OverLimit):
            assert whole.max_velocity_ratio >= res.ratio > tol  # refused by the whole check too
        else:
            assert res.max_velocity_ratio == whole.max_velocity_ratio
            assert np.array_equal(res.trajectory.segments[0].coeffs, whole.trajectory.segments[0].coeffs)
