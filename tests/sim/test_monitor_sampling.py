"""The runner samples only the monitors that use the samples (``Monitor.ignores_samples``): a monitor that says
it ignores them reads nothing and changes nothing when sampled, and a run is the same as one that samples every
monitor after every physics step."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.sequencer import Sequencer
from impactctl.sim.runner import run_sequence
from impactctl.skills.box_outcome import BoxMonitor
from impactctl.skills.lifecycle import SimEvent
from impactctl.skills.place_outcome import PlaceMonitor
from impactctl.skills.toss_outcome import TossMonitor
from impactctl.taskfile import load_taskfile

SMALL_TOSS = Path(__file__).parents[1] / "cli" / "data" / "small_toss.yaml"
QUAT = np.array([0.0, 0.0, 0.0, 1.0])


class _Untouchable:
    """A view that fails on any use: sampling a monitor that ignores its samples must not read the world."""

    def __getattr__(self, name: str) -> Any:
        raise AssertionError(f"a monitor that ignores its samples read view.{name}")


def _ignored(monitor: Any, t: float) -> None:
    """``monitor`` says it ignores samples, and a sample at ``t`` [s] reads nothing and changes no field."""
    assert monitor.ignores_samples
    before = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(monitor).items()}
    monitor.sample(t, _Untouchable())
    after = vars(monitor)
    assert before.keys() == after.keys()
    for k, v in before.items():
        assert (np.array_equal(v, after[k]) if isinstance(v, np.ndarray) else v == after[k]), k


def test_a_toss_monitor_ignores_samples_before_the_release_and_after_the_rest():
    mon = TossMonitor("box", [0.3, 0.0, 0.05])
    _ignored(mon, 0.5)
    mon.on_release(1.0, [0.0, 0.0, 0.5], [0.5, 0.0, 1.0])
    assert not mon.ignores_samples
    for k in range(1, 3000):
        t = 1.0 + k * 1e-3
        if mon.done:
            break
        s = k * 1e-3
        z = 0.5 + s - 4.905 * s * s
        landed = z < 0.05
        pos = np.array([0.3, 0.0, 0.05]) if landed else np.array([0.5 * s, 0.0, z])
        vel = np.zeros(3) if landed else np.array([0.5, 0.0, 1.0 - 9.81 * s])
        mon.update(t, pos, vel, QUAT, np.zeros(3))
        assert mon.ignores_samples == mon.done  # sampled from the release until the rest
    assert mon.done and mon.result().rest_time_s is not None
    _ignored(mon, 5.0)


def test_a_box_monitor_ignores_samples_once_judged():
    mon = BoxMonitor("parcel", [1.0, 0.0, 0.0], desired_tilt=math.pi / 2, tolerance=0.1, settle_time_s=0.5, dt=1e-3)
    mon.update(0.0, QUAT, np.zeros(3), np.zeros(3))
    mon.on_impact(0.1)
    k = 1
    while not mon.done:
        assert not mon.ignores_samples
        mon.update(k * 1e-3, QUAT, np.zeros(3), np.zeros(3))
        k += 1
    _ignored(mon, k * 1e-3)


def test_a_place_monitor_ignores_samples_before_its_release_and_after_the_rest():
    mon = PlaceMonitor("parcel", [0.45, 0.10, 0.03], step_index=0)
    _ignored(mon, 0.5)

    class View:
        def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
            return np.array([0.45, 0.10, 0.03]), QUAT

    mon.on_event(SimEvent("release", 1.0, "parcel", ("left",), 0), View())
    assert not mon.ignores_samples
    k = 0
    while not mon.done:
        mon.update(1.0 + k * 1e-3, [0.45, 0.10, 0.03], QUAT, np.zeros(3), np.zeros(3))
        k += 1
    _ignored(mon, 2.0)


def test_a_run_is_the_same_as_one_that_samples_every_monitor_every_tick(monkeypatch):
    task = load_taskfile(SMALL_TOSS)
    cell = load_robot(task.cell_path_or_name(), base_dir=task.base_dir)
    plan = Sequencer(task, cell, seed=1).plan()
    samples = {"skipping": 0, "all": 0}
    sample = TossMonitor.sample

    def counted(self: TossMonitor, t: float, view: Any) -> None:
        samples[mode] += 1
        sample(self, t, view)

    monkeypatch.setattr(TossMonitor, "sample", counted)
    mode = "skipping"
    skipping = run_sequence(task, cell, plan)
    mode = "all"
    for cls in (TossMonitor, BoxMonitor, PlaceMonitor):
        monkeypatch.setattr(cls, "ignores_samples", property(lambda self: False))
    every = run_sequence(task, cell, plan)
    assert skipping.ticks == every.ticks
    for a, b in zip(skipping.steps, every.steps, strict=True):
        assert a.tracking == b.tracking
        assert a.outcome.keys() == b.outcome.keys()
        for k, v in a.outcome.items():
            assert np.array_equal(v, b.outcome[k]) if v is not None else b.outcome[k] is None, k
    # measured (seed 1): the toss monitor sampled on 716 of 2784 ticks (from its release to the rest)
    assert samples["all"] == every.ticks
    assert 0 < samples["skipping"] < 0.5 * samples["all"]


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
