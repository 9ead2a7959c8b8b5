"""Boxing as an impulse in the simulation: the pad separates at once, ω+ as predicted, eq. 20 as re-derived.

The monitor's arithmetic is checked on synthetic samples; two runs through the real CLI check the physics
(each ~5 s): a parcel deeper than its impact height (x_M > l, which the paper's eq. 20 refuses) tilts, and
the measured post-impact angular velocity agrees with the prediction within the judged 10 %.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from impactctl.cli.app import main
from impactctl.skills.box_outcome import (
    MAX_CONTACT_S,
    OMEGA_TOLERANCE,
    BoxMonitor,
    BoxOutcome,
    FreeRotation,
    impulse_problems,
)

TASK = """
cell: dual_panda
objects:
  parcel: {{size: [{x}, 0.20, {h}], mass: {m}, friction: {mu}, restitution: 0.1, pose: {{position: [0.45, 0.0, {z}]}}}}
fixtures:
  table: {{kind: box, size: [0.43, 0.80, 0.02], pose: {{position: [0.44, 0.0, -0.01]}}}}
steps:
  - {{skill: box, robot: right, object: parcel, push_direction: [1.0, 0.0]}}
"""


def run_box(tmp_path: Path, x: float, h: float = 0.16, m: float = 0.5, mu: float = 0.6) -> tuple[int, dict]:
    path = tmp_path / "box.yaml"
    path.write_text(TASK.format(x=x, h=h, m=m, mu=mu, z=h / 2))
    report = tmp_path / "r.json"
    code = main(["run", str(path), "--report", str(report), "--seed", "0"])
    return code, json.loads(report.read_text())["steps"][0]


def test_free_rotation_loses_gravitys_work():
    rot = FreeRotation(omega_plus=4.0, mass=0.5, d1=0.1118, alpha1=1.1071, inertia_pivot=8.333e-3)
    assert rot.omega_at(0.0) == pytest.approx(4.0)
    lift = 0.5 * 9.81 * 0.1118 * (math.sin(1.1071 + 0.05) - math.sin(1.1071))
    assert rot.omega_at(0.05) == pytest.approx(math.sqrt(16.0 - 2.0 * lift / 8.333e-3))
    assert rot.omega_at(0.05) < 4.0


def test_monitor_times_the_pads_press_and_takes_omega_right_after():
    rot = FreeRotation(omega_plus=4.0, mass=0.5, d1=0.1118, alpha1=1.1071, inertia_pivot=8.333e-3)
    mon = BoxMonitor("p", (1.0, 0.0, 0.0), math.pi / 2, 0.15, 1.0, 1e-3, arm="a", rotation=rot)
    q = (0.0, 0.0, 0.0, 1.0)
    for k, force in enumerate([0.0, 0.0, 80.0, 3.0, 0.01, 0.0]):  # pressed at ticks 2 and 3
        mon.update(k * 1e-3, q, (0.0, 0.0, 0.0), (3.9 if k >= 4 else 0.0, 0.0, 0.0), force)
    mon.finalize(0.01, q)
    out = mon.result()
    assert out.contact_duration_s == pytest.approx(2e-3)
    assert out.post_impact_angular_velocity_rad_s == pytest.approx(3.9)  # the first sample after the press
    assert out.predicted_at_separation_rad_s == pytest.approx(4.0)
    assert impulse_problems(out) == []  # 2.5 % off, 2 ms


@pytest.mark.parametrize("contact,omega,words", [(0.045, 4.0, "pressed on the parcel for 45 ms"),
                                                 (0.001, 1.1, "72 % off")])
def test_judge_names_a_shove_and_a_wrong_omega(contact, omega, words):
    out = BoxOutcome(1.57, True, True, 0.5, omega, contact, 0.0, 4.0)
    problems = impulse_problems(out)
    assert len(problems) == 1 and words in problems[0]


def test_deeper_than_high_tilts_as_one_impulse(tmp_path):
    """x_M = 0.13 m > l = 0.12 m: eq. 20 as in the paper (ψ > π/4) would refuse it; re-derived (x_M/l = 1.08
    <= μ_pad = 1.5 x 0.8) it is accepted, and the simulation tilts it with one impulse (measured: ω 6.34
    rad/s for 6.06 predicted, the pad pressing 1 ms)."""
    code, step = run_box(tmp_path, x=0.13, mu=0.8)
    o = step["outcome"]
    assert code == 0 and step["status"] == "ok", step["message"]
    assert math.atan2(0.12, 0.13) < math.pi / 4  # the paper's eq. 20 is violated
    assert o["tilted"] is True
    assert o["contact_duration_s"] <= MAX_CONTACT_S
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    assert abs(o["post_impact_angular_velocity_rad_s"] - want) / want <= OMEGA_TOLERANCE


def test_heavy_arm_eq20_is_over_strict_with_the_arms_inertia(tmp_path):
    """The same parcel, less rough (μ_pad = 1.5 x 0.6 = 0.9 < x_M/l = 1.08 at the stated impact height, which
    the heavy-arm eq. 20 refused): with the arm's inertia at the pad's edge the sticking impulse lies in the
    cone (J = Λ (v_tool − v_M+) is not along r), and in simulation it tilts as one impulse."""
    path = tmp_path / "box.yaml"
    text = TASK.format(x=0.13, h=0.16, m=0.5, mu=0.6, z=0.08)
    path.write_text(text.replace("push_direction: [1.0, 0.0]", "push_direction: [1.0, 0.0], impact_height_ratio: 0.75"))
    report = tmp_path / "r.json"
    assert main(["run", str(path), "--report", str(report), "--seed", "0"]) == 0
    o = json.loads(report.read_text())["steps"][0]["outcome"]
    assert o["tilted"] and o["contact_duration_s"] <= 0.002 + 1e-9
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    assert abs(o["post_impact_angular_velocity_rad_s"] - want) / want <= 0.05  # measured +3.7 %


CELL_TABLE = """
cell: panda
objects:
  p: {{size: {size}, mass: {m}, friction: {mu}, pose: {{position: {pos}, rpy: [0.0, 0.0, {yaw}]}}}}
fixtures:
  table: {{kind: box, size: [0.8, 1.4, 0.02], pose: {{position: [0.65, 0.0, -0.01]}}}}
steps:
  - {{skill: box, robot: panda, object: p{extra}}}
"""


def run_table_case(tmp_path: Path, **fields: object) -> tuple[int, dict]:
    path = tmp_path / "box.yaml"
    path.write_text(CELL_TABLE.format(**fields))
    report = tmp_path / "r.json"
    code = main(["run", str(path), "--report", str(report), "--seed", "3"])
    return code, json.loads(report.read_text())["steps"][0] if report.exists() else {}


def test_a_heavy_parcel_near_the_base_tilts_with_the_pad_yawing_on_its_way_in(tmp_path):
    """Fidelity box_table seed 3 #19 (1.51 kg, 14 x 19.8 x 26.5 cm, 0.49 m from the base): refused while the
    tool's yaw before the impact was bounded by 0.5 rad/s (the least joint speed of a sticking approach 1.00-1.6
    of the limits); the yaw before only spreads the approach speed along the pad's edge (YAW_SPREAD), and the
    parcel tilts as one impulse (measured ω+ +5.4 %, 1 ms)."""
    code, step = run_table_case(tmp_path, size=[0.14, 0.198, 0.265], m=1.514, mu=0.58, pos=[0.48, 0.097, 0.1325],
                                yaw=0.28, extra="")
    assert code == 0 and step["status"] == "ok", step.get("message")
    o = step["outcome"]
    assert o["tilted"] is True and o["contact_duration_s"] <= MAX_CONTACT_S
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    assert abs(o["post_impact_angular_velocity_rad_s"] - want) / want <= OMEGA_TOLERANCE


def test_the_pad_may_reach_above_the_parcels_top_edge(tmp_path):
    """Fidelity box_table seed 3 #16: impact_height_ratio 0.87 on a 15.5 cm parcel puts M 20 mm below its top,
    and the 17.5 mm pad's top 0.35 mm above the former rule's bound (the whole pad 3 mm below the top: refused);
    the face turns away from everything above M, so the stated height is honoured (measured ω+ +7.3 %, 1 ms)."""
    code, step = run_table_case(tmp_path, size=[0.075, 0.298, 0.155], m=0.223, mu=0.67, pos=[0.572, -0.45, 0.0775],
                                yaw=-0.4, extra=", impact_height_ratio: 0.87, energy_margin: 0.19")
    assert code == 0 and step["status"] == "ok", step.get("message")
    o = step["outcome"]
    assert o["impact_height_ratio"] == pytest.approx(0.87)
    assert o["impact_point"][2] + 0.0175 > 0.155 - 0.003  # the former rule: no pad orientation fits
    assert o["tilted"] is True and o["contact_duration_s"] <= MAX_CONTACT_S
    want = o["predicted_post_impact_angular_velocity_rad_s"]
    assert abs(o["post_impact_angular_velocity_rad_s"] - want) / want <= OMEGA_TOLERANCE
