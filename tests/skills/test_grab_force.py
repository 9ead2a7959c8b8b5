"""The force-regulated grab in simulation: each pad presses the requested force while held, a heavy parcel hit
fast is lifted within the stated tracking tolerance, a low parcel is grabbed higher up its faces (or refused
with exit 2 naming the collision); and the pieces on their own (the impact transient model, the force loop's
contact-consistent reference)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from twoarm import squeeze_pair

from impactctl.cli.app import main
from impactctl.sim.squeeze import pad_share_pose
from impactctl.skills.grab_impact import settle_time

TASK = """
cell: dual_panda
objects:
  parcel: {{size: [0.25, 0.20, {h}], mass: {m}, friction: 0.7, pose: {{position: [0.55, 0.0, {z}]}}}}
fixtures:
  table: {{kind: box, size: [0.50, 0.80, 0.02], pose: {{position: [0.50, 0.0, -0.01]}}}}
steps:
  - {{skill: grab, robots: [left, right], object: parcel, axis: y, impact_velocity: {v}, squeeze_force: {f},
     lift_height: 0.15}}
"""


def _run(tmp_path: Path, capsys: pytest.CaptureFixture[str], *, h: float = 0.12, m: float = 0.5,
         v: float = 0.15, f: float | None = 25.0) -> tuple[int, dict | None, str]:
    path = tmp_path / "grab.yaml"
    text = TASK.format(h=h, m=m, z=h / 2, v=v, f=f)
    path.write_text(text.replace(" squeeze_force: None,", "") if f is None else text)
    report = tmp_path / "r.json"
    code = main(["run", str(path), "--report", str(report), "--seed", "0"])
    err = capsys.readouterr().err
    return code, json.loads(report.read_text()) if report.exists() else None, err


@pytest.mark.parametrize("force", [15.0, 40.0])
def test_each_pad_presses_the_requested_force_while_held(tmp_path, capsys, force):
    # open loop these pressed 12 N for 15 and 54 N for 40; regulated: within 0.2 % (judged: 15 %)
    code, rep, err = _run(tmp_path, capsys, f=force)
    assert code == 0, err
    o = rep["steps"][0]["outcome"]
    assert o["squeeze_force_n"] == force
    assert len(o["pad_normal_force_n"]) == 2
    for measured in o["pad_normal_force_n"]:
        assert abs(measured - force) <= 0.01 * force, o


def test_heavy_parcel_hit_fast_is_lifted_within_the_stated_tolerance(tmp_path, capsys):
    """2 kg at 0.667 m/s (above the momentum bound): the speed is clamped under the bound, the measured impact
    speeds stay under it, the hold is tracked within 1e-2 rad (it was 0.47 rad, reported ok)."""
    code, rep, err = _run(tmp_path, capsys, m=2.0, v=0.667, f=40.0)
    assert code == 0, err
    step = rep["steps"][0]
    o = step["outcome"]
    assert step["status"] == "ok" and o["held"] is True
    cap = o["impact_velocity_cap_m_s"]
    assert cap < 0.667 and max(o["impact_velocities_m_s"]) <= cap
    assert o["hold_tracking_error_rad"] <= 1e-2
    assert o["impact_transient_error_rad"] > o["hold_tracking_error_rad"]  # the impact's jump, then absorbed
    for measured in o["pad_normal_force_n"]:
        assert abs(measured - 40.0) <= 0.4, o


def test_low_parcel_is_grabbed_higher_up_its_faces(tmp_path, capsys):
    """9 cm tall: at the face centres the arms' links hit the table (GOAL_INVALID before); the pads go higher."""
    code, rep, err = _run(tmp_path, capsys, h=0.09)
    assert code == 0, err
    o = rep["steps"][0]["outcome"]
    assert 0.0 < o["contact_height_above_centre_m"] <= 0.045 - 0.02
    assert o["held"] is True


def test_flat_parcel_is_refused_naming_the_collision(tmp_path, capsys):
    code, rep, err = _run(tmp_path, capsys, h=0.04)
    assert code == 2
    assert "every contact state of left and right on parcel collides" in err
    assert "panda_link" in err and "<->" in err
    assert rep is None or not any(s.get("tracking") for s in rep.get("steps", []))


def test_settle_time_of_a_critically_damped_velocity_step():
    # e(t) = J t exp(-w t) with w = 20: peak J / (w e); settles where it falls back under 0.1 * tol
    jump, w, tol = 0.5, 20.0, 1e-2
    t = settle_time(jump, w * w, 2 * w, tol)
    grid = np.arange(t, 3.0, 1e-3)
    assert np.all(jump * grid * np.exp(-w * grid) <= 0.1 * tol * 1.02)
    assert jump * (t - 0.01) * math.exp(-w * (t - 0.01)) > 0.1 * tol
    assert settle_time(1e-6, w * w, 2 * w, tol) == 0.0  # never leaves the bound


def test_settle_time_is_the_last_step_of_the_sampled_response_above_the_bound():
    """The scaled unit response gives the settle time of stepping e'' + k_d e' + k_p e = 0 from e'(0) = jump
    with the exact 1 ms transition matrix, critically damped and oscillating alike."""
    from scipy.linalg import expm

    rng = np.random.default_rng(3)
    for kp, kd in ((400.0, 40.0), (400.0, 10.0), (900.0, 90.0)):
        (a, b), (c, d) = expm(np.array([[0.0, 1.0], [-kp, -kd]]) * 1e-3).tolist()
        for jump, tol in zip(10 ** rng.uniform(-3, 0.5, 20), 10 ** rng.uniform(-3, -1, 20), strict=True):
            e, ed, last = 0.0, float(jump), 0.0
            for k in range(1, 3001):
                e, ed = a * e + b * ed, c * e + d * ed
                if abs(e) > 0.1 * tol:
                    last = k * 1e-3
            expected = min(last + 1e-3, 3.0) if last > 0 else 0.0
            assert settle_time(jump, kp, kd, tol) == pytest.approx(expected, abs=1e-12)


def test_pad_share_sits_at_the_pad():
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.1]
    share = pad_share_pose(T)
    np.testing.assert_allclose(share[:3, 3], 0.0)
    np.testing.assert_allclose(share[:3, :3], T[:3, :3])


def test_reference_squeeze_depth_is_removed_symmetrically():
    """The pair's references keep the relative pose of the contact: two references driven 2 mm deeper each
    (the planned squeeze) are put back, each by its own 2 mm; with no force error the loop adds nothing
    else, and the feed-forward is J^T F n."""
    reg, sl, q, n = squeeze_pair(20.0)  # left's inward normal n points to the right pad
    L, R = reg.arms["left"], reg.arms["right"]
    qL, qR = q[sl["left"]], q[sl["right"]]
    pL, pR = L.fk(qL).translation, R.fk(qR).translation
    forces, turns = {"left": 20.0, "right": 20.0}, {"parcel": np.eye(3)}
    reg.apply(q, q.copy(), np.zeros(14), np.zeros(14), forces, turns)  # the contact: its relative pose
    deeper = q.copy()
    for arm, A, d in (("left", L, n), ("right", R, -n)):
        deeper[sl[arm]] += np.linalg.pinv(A.jacobian(deeper[sl[arm]])) @ np.concatenate([0.002 * d, np.zeros(3)])
    q_ref = deeper.copy()
    tau = reg.apply(q, q_ref, np.zeros(14), np.zeros(14), forces, turns)
    np.testing.assert_allclose(L.fk(q_ref[sl["left"]]).translation, pL, atol=3e-5)
    np.testing.assert_allclose(R.fk(q_ref[sl["right"]]).translation, pR, atol=3e-5)
    np.testing.assert_allclose(tau[sl["left"]], L.jacobian(qL)[:3].T @ (20.0 * n), atol=1e-9)
    assert reg.stop("left") and not reg.stop("left")


def test_left_out_squeeze_force_is_chosen_to_hold_a_heavy_parcel(tmp_path, capsys):
    """1.7 kg on friction 0.7 without squeeze_force: the default 20 N cannot hold it (2 μ F = 28 N < 1.5 m
    (g + 3) = 32.7 N); the grab chooses 23.5 N (the hold's need rounded up to 0.5 N), and the pads press it."""
    code, rep, err = _run(tmp_path, capsys, m=1.7, f=None)
    assert code == 0, err
    step = rep["steps"][0]
    o = step["outcome"]
    assert step["status"] == "ok" and o["held"] is True
    assert o["squeeze_force_n"] == 23.5
    for measured in o["pad_normal_force_n"]:
        assert abs(measured - 23.5) <= 0.02 * 23.5, o


def test_pair_loop_regulates_the_internal_force_not_each_pad():
    """Pads pressing 26 and 14 N (the parcel accelerated along the normals: 12 N of m a between them) squeeze
    it with 20 N: the shared loop leaves both references where they are (a per-pad loop moved both the same
    way, 12 mm landing errors of a two-arm toss); 15 and 15 N move both pads inwards by the same offset."""
    reg, sl, q, n = squeeze_pair()
    turns = {"parcel": np.eye(3)}
    for _ in range(200):
        q_ref = q.copy()
        tau = reg.apply(q, q_ref, np.zeros(14), np.zeros(14), {"left": 26.0, "right": 14.0}, turns)
    np.testing.assert_allclose(q_ref, q, atol=1e-12)
    assert reg.squeezing_force("left") == pytest.approx(20.0) and reg.squeezing_force("right") == pytest.approx(20.0)
    L = reg.arms["left"]
    np.testing.assert_allclose(tau[sl["left"]], L.jacobian(q[sl["left"]])[:3].T @ (20.0 * n), atol=1e-9)
    for _ in range(20):
        q_ref = q.copy()
        reg.apply(q, q_ref, np.zeros(14), np.zeros(14), {"left": 15.0, "right": 15.0}, turns)
    offsets = [reg.pads[a].offset_m for a in ("left", "right")]
    assert offsets[0] > 1e-4 and offsets[0] == pytest.approx(offsets[1], rel=1e-12)
    moved = [reg.arms[a].fk(q_ref[sl[a]]).translation - reg.arms[a].fk(q[sl[a]]).translation for a in sl]
    assert float(moved[0] @ n) > 0.0 and float(moved[1] @ n) < 0.0  # both inwards: a squeeze, no common shift
    # the same depth each, to first order (J⁺ of a pose 1 mm away): the common mode stays within 1 %
    assert float(np.linalg.norm(moved[0] + moved[1])) <= 0.01 * float(np.linalg.norm(moved[0]))
