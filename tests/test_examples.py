"""CI smoke runs: every ``tasks/*.yaml`` planned and simulated end to end through the real CLI.

One test per task file (``make demo`` runs ``tasks/box_grab_toss.yaml``). Each run must exit 0 with every
step ``ok``, and its measured outcomes must stay within about 2-3x of what they measure now (the
numbers in docs/benchmarks.md, "Simulation"): far tighter than the steps' own tolerances, so a
regression shows long before a step fails. The measured values (seed from the file) are in the comments.
A new task file fails here until its expectations are added to :data:`EXPECTED`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from impactctl.cli.app import main

TASKS = Path(__file__).resolve().parents[1] / "tasks"


@dataclass(frozen=True)
class Expected:
    """What a task file's run must show: its steps' skills in order and bounds on their outcomes.

    Attributes:
        skills: The skill of every step, in order.
        landing_error_m: Largest landing error of its tosses [m].
        landing_speed_error: Largest relative landing-speed error of its tosses.
        tilt_error_rad: Largest |final tilt - desired tilt| of its box steps [rad].
        box_omega_error: Largest relative |measured - predicted| post-impact angular velocity of its box steps
            (every box step's pad also presses for one 1 ms physics step only).
        grab_arrival_s: Largest first-contact time difference of its grabs [s] (1 ms = one tick).
        pad_speed_error: Largest relative difference of a pad's speed at contact to ``impact_velocity``.
        pad_force_error: Largest relative difference of a pad's mean force while held to ``squeeze_force``.
        hold_error_rad: Largest joint tracking error of its grabs while held in the grab step [rad].
        carried_error_rad: Largest joint tracking error after its grab steps end while the parcel is still
            held: a later step moving it, or the settle after the plan [rad].
        move_error_rad: Largest joint tracking error of its move steps [rad].
        via_point_error_m: Largest tool error at a move or pick via-point [m].
        free_motion: Largest (|e_q| [rad], |e_q̇| [rad/s]) of any step over its free-motion ticks.
    """

    skills: tuple[str, ...]
    landing_error_m: float | None = None
    landing_speed_error: float | None = None
    tilt_error_rad: float | None = None
    box_omega_error: float | None = None
    grab_arrival_s: float | None = None
    pad_speed_error: float | None = None
    pad_force_error: float | None = None
    hold_error_rad: float | None = None
    carried_error_rad: float | None = None
    move_error_rad: float | None = None
    via_point_error_m: float | None = None
    free_motion: tuple[float, float] | None = None


ONE_TICK_S = 1e-3 + 1e-9  # contacts are detected per 1 ms physics step

EXPECTED: dict[str, Expected] = {
    # tilt 3.4e-5 rad off; post-impact w 4.600 rad/s for 4.547 predicted (1.2 %; 3.5 % with the jerk-limited
    # execution reference), pad pressing 1 ms
    "box.yaml": Expected(skills=("box",), tilt_error_rad=1e-4, box_omega_error=0.07,
                         free_motion=(1.5e-3, 1.5e-2)),  # free motion 6.3e-4 rad, 6.5e-3 rad/s
    # tilt 2.3e-5 rad off, w 5.383 rad/s for 5.222 (3.1 %), 1 ms; grab 1.0 ms apart, pads at 0.20004 /
    # 0.19997 m/s (2.0e-4), 20.004 / 20.007 N for 20 (3.6e-4; 1.4e-3 with the leader-arm run-up), held within
    # 2.3e-3 rad (1.7e-3 in the grab step, 6.8e-3 carried by the two-arm run-up); two-arm toss lands 1.28 mm
    # off, speed 0.39 % off the predicted; home move |e_q| 3.4e-4 rad, via-point 1.3e-4 m
    "box_grab_toss.yaml": Expected(skills=("box", "grab", "toss", "move"), tilt_error_rad=1e-4,
                                   box_omega_error=0.06, grab_arrival_s=ONE_TICK_S, pad_speed_error=6e-4,
                                   pad_force_error=3e-3, hold_error_rad=1e-2, carried_error_rad=1e-2,
                                   landing_error_m=4e-3,
                                   landing_speed_error=1e-2, move_error_rad=1e-3, via_point_error_m=4e-4,
                                   free_motion=(1.5e-3, 1.5e-2)),  # free motion 6.3e-4 rad, 6.1e-3 rad/s
    # 1.0 ms apart, pads at 0.15008 / 0.15001 m/s (5.2e-4), 25.003 / 25.009 N for 25 (3.4e-4), held within
    # 1.8e-3 rad (1.2e-3 in the settle after the plan)
    "grab.yaml": Expected(skills=("grab",), grab_arrival_s=ONE_TICK_S, pad_speed_error=1.5e-3, pad_force_error=1e-3,
                          hold_error_rad=4e-3, carried_error_rad=4e-3,
                          free_motion=(1e-3, 1e-2)),  # free motion (the approach) 3.4e-4 rad, 3.3e-3 rad/s
    # |e_q| <= 7.3e-4 rad, via-points <= 3.4e-4 m
    # free motion 7.9e-4 rad, 7.4e-3 rad/s
    "move.yaml": Expected(skills=("move",) * 4, move_error_rad=2e-3, via_point_error_m=1e-3,
                          free_motion=(2e-3, 2e-2)),
    # landings 1.07 / 1.15 / 0.86 mm off with the non-stop pick, every release on a control tick (the leg from
    # the moving lift lengthened to it: 2.46 / 1.87 / 1.49 mm without), speeds <= 0.23 % off the predicted;
    # picks' via-points <= 3.7e-4 m (1.6e-4 m at rest); free motion 8.8e-4 rad, 8.6e-3 rad/s
    "toss.yaml": Expected(skills=("pick", "toss") * 3, landing_error_m=2.5e-3, landing_speed_error=5e-3,
                          via_point_error_m=5e-4, free_motion=(2e-3, 2e-2)),
}


def _norm(v: list[float]) -> float:
    return math.sqrt(sum(x * x for x in v))


def _bound(value: float | None, name: str, file: str) -> float:
    assert value is not None, f"{file}: a step needs Expected.{name} (measure it and add it to EXPECTED)"
    return value


def check_toss(step: dict, spec: dict, exp: Expected, file: str) -> None:
    o = step["outcome"]
    assert o["landing_error_m"] <= _bound(exp.landing_error_m, "landing_error_m", file), o
    want = _norm(o["predicted_landing_velocity"])  # what the plan promised (the run judges against it too)
    assert abs(_norm(o["landing_velocity"]) - want) / want <= _bound(exp.landing_speed_error,
                                                                     "landing_speed_error", file), o


def check_box(step: dict, spec: dict, exp: Expected, file: str) -> None:
    o = step["outcome"]
    assert o["tilted"] is True
    assert o["desired_tilt_rad"] == pytest.approx(spec.get("tilt", math.pi / 2))
    assert abs(o["final_tilt_rad"] - o["desired_tilt_rad"]) <= _bound(exp.tilt_error_rad, "tilt_error_rad", file)
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    error = abs(o["post_impact_angular_velocity_rad_s"] - want) / want
    assert error <= _bound(exp.box_omega_error, "box_omega_error", file), o
    assert o["contact_duration_s"] <= ONE_TICK_S, o


def check_grab(step: dict, spec: dict, exp: Expected, file: str) -> None:
    o = step["outcome"]
    assert o["held"] is True
    assert 0.0 <= o["arrival_time_difference_s"] <= _bound(exp.grab_arrival_s, "grab_arrival_s", file)
    request = spec.get("impact_velocity", 0.2)  # the documented default [m/s]
    assert len(o["impact_velocities_m_s"]) == 2
    for v in o["impact_velocities_m_s"]:
        assert abs(v - request) / request <= _bound(exp.pad_speed_error, "pad_speed_error", file), o
    force = spec.get("squeeze_force", 20.0)  # the documented default [N]
    assert o["squeeze_force_n"] == force and len(o["pad_normal_force_n"]) == 2
    for f in o["pad_normal_force_n"]:
        assert abs(f - force) / force <= _bound(exp.pad_force_error, "pad_force_error", file), o
    assert o["hold_tracking_error_rad"] <= _bound(exp.hold_error_rad, "hold_error_rad", file), o
    assert o["carried_tracking_error_rad"] <= _bound(exp.carried_error_rad, "carried_error_rad", file), o


def check_move(step: dict, spec: dict, exp: Expected, file: str) -> None:
    t = step["tracking"]
    assert t["max_position_error_rad"] <= _bound(exp.move_error_rad, "move_error_rad", file), t
    check_pick(step, spec, exp, file)


def check_pick(step: dict, spec: dict, exp: Expected, file: str) -> None:
    t = step["tracking"]
    assert t["via_point_position_error_m"] <= _bound(exp.via_point_error_m, "via_point_error_m", file), t


def check_free_motion(step: dict, exp: Expected, file: str) -> None:
    """Free-motion tracking of the jerk-limited execution reference (impactctl.sim.reference)."""
    t = step["tracking"]
    e_q, e_qd = _bound(exp.free_motion, "free_motion", file)
    assert t["free_motion_position_error_rad"] <= e_q and t["free_motion_velocity_error_rad_s"] <= e_qd, t


CHECKS = {"toss": check_toss, "box": check_box, "grab": check_grab, "move": check_move, "pick": check_pick}


def test_every_task_file_has_expectations() -> None:
    assert sorted(p.name for p in TASKS.glob("*.yaml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(p.name for p in TASKS.glob("*.yaml")))
def test_task_file_runs_with_its_documented_outcomes(name: str, tmp_path: Path, capsys) -> None:
    path = TASKS / name
    doc: dict[str, Any] = yaml.safe_load(path.read_text(encoding="utf-8"))
    seed = (doc.get("planner") or {}).get("seed", 0)
    report = tmp_path / "r.json"
    code = main(["run", str(path), "--report", str(report), "--seed", str(seed)])
    err = capsys.readouterr().err
    assert code == 0, err
    rep = json.loads(report.read_text(encoding="utf-8"))
    assert rep["success"] is True and rep["seed"] == seed
    exp = EXPECTED[name]
    assert tuple(s["skill"] for s in rep["steps"]) == exp.skills
    for step, spec in zip(rep["steps"], doc["steps"], strict=True):
        assert step["status"] == "ok", step["message"]
        CHECKS[step["skill"]](step, spec, exp, name)
        check_free_motion(step, exp, name)
