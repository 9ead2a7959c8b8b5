"""The executed motion at a one-arm release and the landing dispersion of a planned release.

While the object is held, its CoM moves with v_o(q, q̇) = v_tool + ω × (R r) (the grasp lever r in the tool
frame), so its acceleration on a leg with joint accelerations q̈ is

    a_o = ∂v_o/∂q q̇ + ∂v_o/∂q̇ q̈.

After a one-arm release the arm is on the braking leg (:mod:`impactctl.planning.braking`,
q̈_+ = -f a_max sgn(q̇)); before it, on the planner's leg into the via-point. :func:`executed_dispersion`
reads both legs of a plan: eq. D2 of :mod:`impactctl.skills.toss_dispersion` from their accelerations at the
via-point (``landing_dispersion_m_per_s``), and the landing along the planned motion over ±80 ms of release
offset (the step's ``release_landing_curve``), integrated against N(0, σ) for ``predicted_landing_std_m``
(:func:`predicted_std_m`, also the sweep's prediction). :func:`release_dispersion` is the sequencer's hook.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from impactctl.planning.braking import BRAKE_FRACTION
from impactctl.skills import toss_nlp
from impactctl.skills.ballistics import landing, landing_time
from impactctl.skills.toss_dispersion import LandingDispersion, curve_std, landing_dispersion
from impactctl.steering.dimit import steer
from impactctl.steering.trajectory import Trajectory
from impactctl.types import JointLimits, JointState

if TYPE_CHECKING:
    from impactctl.robot.model import Arm
    from impactctl.skills.base import ObjectState

__all__ = ["CURVE_OFFSETS_S", "TICK_TRIES", "DispersionReport", "braking_qdd", "executed_dispersion",
           "object_motion", "predicted_std_m", "register", "release_dispersion", "release_on_tick",
           "release_point_dispersion", "run_up_qdd"]


def object_motion(fk_fun: ca.Function, jac_fun: ca.Function, q: Any, qd: Any, qdd: Any, r: Any
                   ) -> tuple[Any, Any, Any, Any]:
    """Symbolic CoM position, velocity, acceleration (module doc) and the tool twist, lever r in the tool frame."""
    p, R = fk_fun(q)
    twist = ca.mtimes(jac_fun(q), qd)
    lever = ca.mtimes(R, r)
    v_o = twist[:3] + ca.cross(twist[3:], lever)
    a_o = ca.jtimes(v_o, q, qd) + ca.jtimes(v_o, qd, qdd)
    return p + lever, v_o, a_o, twist


#: The symbolic kinematics of every registered arm (by toss_nlp's arm key).
KINEMATICS: dict[tuple, toss_nlp.ArmKinematics] = {}


def register(arm: Arm) -> tuple:
    """The arm's key (shared with toss_nlp's NLP cache) and its symbolic kinematics, kept for the robust NLP."""
    key = toss_nlp.register_arms([arm])
    if key not in KINEMATICS:
        lim, fns = arm.limits, arm.symbolic().functions
        KINEMATICS[key] = toss_nlp.ArmKinematics(fns.fk_fun, fns.jac_fun, lim.q_min.copy(), lim.q_max.copy(),
                                                  lim.v_max.copy(), arm.ee_v_max, arm.ee_w_max, lim.a_max.copy())
    return key


@lru_cache(maxsize=16)
def _motion_function(key: tuple) -> ca.Function:
    """(q, q̇, q̈, r) -> the CoM position, velocity and acceleration of the arm registered as ``key``."""
    kin = KINEMATICS[key]
    q, qd, qdd, r = (ca.SX.sym(s, n) for s, n in (("q", kin.nq), ("qd", kin.nq), ("qdd", kin.nq), ("r", 3)))
    p_o, v_o, a_o, _ = object_motion(kin.fk_fun, kin.jac_fun, q, qd, qdd, r)
    return ca.Function("object_motion", [q, qd, qdd, r], [p_o, v_o, a_o])


def braking_qdd(qd: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """Joint accelerations at the start of the braking leg after a release [rad/s²]."""
    return np.where(np.abs(qd) > 1e-12, -BRAKE_FRACTION * np.asarray(a_max) * np.sign(qd), 0.0)


def run_up_qdd(start: JointState, release: JointState, limits: JointLimits) -> np.ndarray:
    """The modelled leg into the release (module doc): the end acceleration of the direct synchronised
    leg from ``start``; the mirror of the braking leg when no direct leg exists [rad/s²]."""
    seg = steer(start, release, limits, check_position_limits=False)
    if seg is None:
        return -braking_qdd(release.qd, limits.a_max)
    return np.asarray(seg.at_time(seg.duration)[2], dtype=float)


def release_point_dispersion(key: tuple, state: JointState, r_tool: np.ndarray, z_target: float,
                qdd_before: np.ndarray, qdd_after: np.ndarray) -> LandingDispersion:
    f = _motion_function(key)
    """Eqs. D1-D2 of a release ``state`` with the joint accelerations of the legs before and after it."""
    p_o, v_o, a_m = (np.asarray(v, dtype=float).reshape(3) for v in f(state.q, state.qd, qdd_before, r_tool))
    a_p = np.asarray(f(state.q, state.qd, qdd_after, r_tool)[2], dtype=float).reshape(3)
    return landing_dispersion(p_o, v_o, z_target, a_m, a_p)


#: Release offsets at which the plan samples the landing along the planned motion [s] (a curve for
#: :func:`impactctl.skills.toss_dispersion.curve_std`, up to σ = 20 ms at ±4 σ).
CURVE_OFFSETS_S = np.linspace(-0.08, 0.08, 81)


@dataclass(frozen=True)
class DispersionReport:
    """What the plan records of a planned release's dispersion: prediction fields and the landing curve.

    Attributes:
        prediction: ``landing_dispersion_m_per_s`` (eq. D2's landing std per second of σ, x, y, z) and, when
            the step asks for robustness, ``release_jitter_s`` and ``predicted_landing_std_m`` (from the curve).
        data: ``release_landing_curve``: the release offsets [s] and the landing points (x, y, z) [m] they give
            along the planned motion.
    """

    prediction: dict[str, Any]
    data: dict[str, Any]


def predicted_std_m(data: dict[str, Any], sigma_s: float) -> np.ndarray | None:
    """Per-axis landing std [m] under ``sigma_s`` [s] of a plan step's ``release_landing_curve``, or None."""
    curve = data.get("release_landing_curve")
    if curve is None or len(curve["offsets_s"]) < 2:
        return None
    return curve_std(curve["offsets_s"], curve["landings"], sigma_s)


def executed_dispersion(arm: Arm, tool_T_object: np.ndarray, into: Trajectory, after: Trajectory,
                        z_target: float, sigma_s: float | None) -> DispersionReport:
    """The dispersion of a planned release: the leg ``into`` it ends at the release state, the leg ``after`` it
    starts there (their joint accelerations there: eq. D2; their motion around it: the landing curve)."""
    q, qd, qdd_before = into.at_time(into.duration)
    qdd_after = after.at_time(0.0)[2]
    key = register(arm)
    state = JointState(np.asarray(q, float), np.asarray(qd, float))
    r_tool = np.asarray(tool_T_object, dtype=float)[:3, 3]
    linear = release_point_dispersion(key, state, r_tool, z_target, np.asarray(qdd_before, float),
                                      np.asarray(qdd_after, float))
    offsets = CURVE_OFFSETS_S[(CURVE_OFFSETS_S >= -into.duration) & (CURVE_OFFSETS_S <= after.duration)]
    f = _motion_function(key)
    points = []
    for eps in offsets:
        q_e, qd_e, _ = into.at_time(into.duration + eps) if eps < 0 else after.at_time(eps)
        p_o, v_o, _ = (np.asarray(v, dtype=float).reshape(3) for v in f(q_e, qd_e, np.zeros_like(q_e), r_tool))
        t_l = landing_time(p_o, v_o, z_target)
        points.append(landing(p_o, v_o, z_target).position if t_l is not None else np.full(3, np.nan))
    curve = np.array(points).reshape(-1, 3)
    valid = np.isfinite(curve).all(axis=1)
    prediction: dict[str, Any] = {"landing_dispersion_m_per_s": linear.std_per_s.tolist()}
    data = {"release_landing_curve": {"offsets_s": offsets[valid].tolist(), "landings": curve[valid].tolist()}}
    if sigma_s is not None:
        prediction["release_jitter_s"] = float(sigma_s)
        std = predicted_std_m(data, sigma_s)
        prediction["predicted_landing_std_m"] = None if std is None else std.tolist()
    return DispersionReport(prediction, data)


def release_dispersion(arm: Arm, held: Mapping[str, ObjectState], step: Any, into: Trajectory,
                       after: Trajectory) -> DispersionReport:
    """The sequencer's hook after a one-arm release: :func:`executed_dispersion` of the object the step
    releases (``held``: the objects just before the release); empty for a step without a landing target."""
    obj = held.get(getattr(step, "object", None) or "")
    target = getattr(getattr(step, "target", None), "position", None)
    if obj is None or target is None or arm.name not in obj.tool_T_object:
        return DispersionReport({}, {})
    robustness = getattr(step, "robustness", None)
    sigma = None if robustness is None else float(robustness.release_jitter_s)
    return executed_dispersion(arm, np.asarray(obj.tool_T_object[arm.name], dtype=float), into, after,
                               float(target[2]), sigma)


#: Control periods by which :func:`release_on_tick` may lengthen a leg beyond the next tick (a duration inside a
#: joint's infeasible interval has no profile: the one a period later may).
TICK_TRIES = 4


def release_on_tick(into: Trajectory, release: JointState, wait_s: float, period_s: float, limits: JointLimits,
                    accept: Callable[[Trajectory], bool]) -> Trajectory | None:
    """The leg ``into`` a release from a moving start, made ``wait_s`` [s] longer so that the release falls on a
    control tick (a leg from rest waits at its start instead), or None when no such leg exists.

    A release commanded between two ticks happens at the later one: up to a period late, at the leg's end
    acceleration (several m/s² at the parcel) that leaves the released velocity some mm/s off and the landing
    up to ~3 mm. The last segment is steered again between its start state and the ``release`` state (position
    and velocity unchanged) with its duration raised by ``wait_s`` — or by ``wait_s`` plus whole periods, up to
    ``TICK_TRIES`` — as the minimum-acceleration profile of :func:`impactctl.steering.dimit.steer` within
    ``limits``; ``accept`` (the planner's collision and torque checks) must let the new leg through.
    """
    last = into.segments[-1]
    for k in range(TICK_TRIES):
        seg = steer(JointState(last.start_state.q, last.start_state.qd), JointState(release.q, release.qd), limits,
                    duration=last.duration + wait_s + k * period_s)
        if seg is None:
            continue
        leg = Trajectory((*into.segments[:-1], seg))
        return leg if accept(leg) else None
    return None
