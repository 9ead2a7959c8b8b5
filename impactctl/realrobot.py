"""A plan as files a real Panda can play, after the checks the Franka Control Interface (FCI) makes.

:func:`export_plan` samples every arm's reference every 1 ms from t = 0 to the first tick at or after the
end of the plan (the arms hold the end state there), and runs :func:`fci_checks` on it:

* ``rest_start`` / ``rest_end``: q̇ and q̈ zero (|·| ≤ 1e-6 rad/s, rad/s²) at the first and last row —
  libfranka starts and ends a motion at rest, so a toss must brake after its release;
* ``position``: q within the URDF limits;
* ``velocity``, ``acceleration``, ``jerk``: 1 ms finite differences of the *position* column (what
  libfranka differentiates), the robot at rest at q(0) before and at q(T) after the motion, against the
  Franka FER limits :data:`FER`;
* ``torque``, ``torque_rate``: τ = RNEA(q, q̇, q̈) (Pinocchio, gravity included, the held payload added
  between its attach and release) and its 1 ms differences, against 87/12 N m and 1000 N m/s.

Every limit is scaled by ``1 - margin``. Each check reports its worst ratio |value| / limit with the arm,
joint, time and value; a ratio above 1 is a violation (:class:`FciViolation`, exit code 2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import ImpactError
from impactctl.skills.payloads import AttachData, release_delay_s

if TYPE_CHECKING:
    from impactctl.plan_types import SequencePlan
    from impactctl.robot.cell import Cell
    from impactctl.taskfile import TaskFile

DT = 1e-3  # [s] FCI control period
REST_TOL = 1e-6  # [rad/s], [rad/s^2]
RATIO_TOL = 1e-6  # a minimum-time plan reaches its limits: round-off above them is not a violation


@dataclass(frozen=True)
class FciLimits:
    """Joint limits of the FCI (per joint) and the torque rate limit (all joints)."""

    velocity: tuple[float, ...]  # [rad/s]
    acceleration: tuple[float, ...]  # [rad/s^2]
    jerk: tuple[float, ...]  # [rad/s^3]
    torque: tuple[float, ...]  # [N m]
    torque_rate: float  # [N m/s]


#: Franka Emika Robot (FER, the Panda) limits of the FCI documentation.
FER = FciLimits(velocity=(2.175,) * 4 + (2.61,) * 3, acceleration=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
                jerk=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0), torque=(87.0,) * 4 + (12.0,) * 3,
                torque_rate=1000.0)

#: Check name -> (unit, quantity named in messages).
CHECKS = {"rest_start": ("rad/s", "speed at rest"), "rest_end": ("rad/s", "speed at rest"),
          "position": ("rad", "position"), "velocity": ("rad/s", "velocity"),
          "acceleration": ("rad/s^2", "acceleration"), "jerk": ("rad/s^3", "jerk"),
          "torque": ("N m", "torque"), "torque_rate": ("N m/s", "torque rate")}


@dataclass(frozen=True)
class CheckResult:
    """The worst sample of one check on one arm: ratio |value| / limit (≤ 1 passes)."""

    check: str
    arm: str
    worst_ratio: float
    joint: int  # 1-based
    time_s: float
    value: float
    limit: float

    @property
    def ok(self) -> bool:
        return self.worst_ratio <= 1.0 + RATIO_TOL

    def describe(self) -> str:
        unit, quantity = CHECKS[self.check]
        return (f"arm {self.arm}, joint {self.joint}, t = {self.time_s:.3f} s: {quantity} {self.value:+.6g} {unit} "
                f"exceeds the limit {self.limit:.6g} {unit} (ratio {self.worst_ratio:.3f}, check {self.check})")


class FciViolation(ImpactError):
    """The plan breaks an FCI limit: nothing is exported (exit code 2)."""

    exit_code = 2

    def __init__(self, results: Sequence[CheckResult]) -> None:
        bad = [r for r in results if not r.ok]
        first = max(bad, key=lambda r: r.worst_ratio)
        more = f" (and {len(bad) - 1} more check(s))" if len(bad) > 1 else ""
        super().__init__(f"the plan violates an FCI limit: {first.describe()}{more}; nothing was written",
                         hint="plan jerk-limited (`planner: {steering: ruckig}`) with velocity, acceleration and "
                              "jerk limits in the cell description low enough for the FCI limits (torque rate "
                              "≈ inertia x jerk), or a smaller --margin")
        self.results = tuple(results)


@dataclass(frozen=True)
class ArmSamples:
    """One arm every 1 ms: ``t`` (n,) [s], ``q``, ``qd``, ``qdd`` (n, 7) [rad, rad/s, rad/s²]."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class GripperCommand:
    """A gripper/suction command: ``t_s`` is when to send it (a release already ``release_delay_s`` early)."""

    t_s: float
    arm: str
    kind: str  # attach | release
    object: str


@dataclass(frozen=True)
class Export:
    """What ``impactctl export`` writes: samples per arm, commands, and every check's result."""

    arms: dict[str, ArmSamples]
    commands: tuple[GripperCommand, ...]
    checks: tuple[CheckResult, ...]
    margin: float

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


def sample_plan(plan: SequencePlan, dt: float = DT) -> dict[str, ArmSamples]:
    """Every arm's reference on t = 0, dt, ..., ceil(T / dt) dt; past the end it holds the end state at rest."""
    n = int(math.ceil(plan.duration_s / dt - 1e-9)) + 1
    out = {}
    for arm in plan.arm_names:
        rows = [plan.reference(arm, k * dt) for k in range(n)]
        q, qd, qdd = (np.array([r[i] for r in rows]) for i in range(3))
        out[arm] = ArmSamples(np.arange(n) * dt, q, qd, qdd)
    return out


def _worst(check: str, arm: str, values: np.ndarray, limits: np.ndarray, times: np.ndarray) -> CheckResult:
    """The sample with the largest |value| / limit (values (n, dof), limits (dof,))."""
    ratio = np.abs(values) / limits
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return CheckResult(check, arm, float(ratio[k, j]), int(j) + 1, float(times[k]), float(values[k, j]),
                       float(limits[j]))


def _payload_windows(task: TaskFile, plan: SequencePlan, arm: str) -> list[tuple[float, float, float, np.ndarray,
                                                                                   np.ndarray]]:
    """(t_from, t_to, mass [kg], inertia (3,) [kg m²], tool_T_object 4x4) while ``arm`` holds an object."""
    out = []
    held: dict[str, tuple[float, float, np.ndarray, np.ndarray]] = {}
    for name, obj in plan.initial.objects.items():
        if arm in obj.held_by:
            spec = task.objects[name]
            held[name] = (0.0, spec.mass / len(obj.held_by), np.asarray(spec.principal_inertia()),
                          np.asarray(obj.tool_T_object[arm], dtype=float))
    for ev in plan.events:
        if arm not in ev.robots or ev.object is None:
            continue
        spec = task.objects[ev.object]
        if ev.kind in ("attach", "lift"):
            given = ev.data.tool_T_object.get(arm) if isinstance(ev.data, AttachData) else None
            T = np.eye(4) if given is None else np.asarray(given, dtype=float)
            held[ev.object] = (ev.time_s, spec.mass / len(ev.robots), np.asarray(spec.principal_inertia()), T)
        elif ev.kind == "release" and ev.object in held:
            t0, m, inertia, T = held.pop(ev.object)
            out.append((t0, ev.time_s + release_delay_s(ev.data), m, inertia, T))
    out += [(t0, math.inf, m, inertia, T) for t0, m, inertia, T in held.values()]
    return out


def inverse_dynamics(cell: Cell, task: TaskFile, plan: SequencePlan, arm: str, s: ArmSamples) -> np.ndarray:
    """τ (n, 7) [N m] = RNEA(q, q̇, q̈) of ``arm``'s model, the held payload on its tool while held."""
    import pinocchio as pin

    model_arm = cell.arms[arm]
    model = model_arm.model.copy()
    data = model.createData()
    tool = model.frames[model_arm.tool_frame_id]
    nominal = model.inertias[tool.parentJoint].copy()
    windows = _payload_windows(task, plan, arm)
    tau = np.empty_like(s.q)
    current = None
    for k in range(len(s.t)):
        active = next((w for w in windows if w[0] <= s.t[k] < w[1]), None)
        if active is not current:
            model.inertias[tool.parentJoint] = nominal.copy()
            if active is not None:
                _, _, mass, inertia, T = active
                body = tool.placement * pin.SE3(T[:3, :3], T[:3, 3])
                model.inertias[tool.parentJoint] = nominal + body.act(pin.Inertia(mass, np.zeros(3), np.diag(inertia)))
            current = active
        tau[k] = pin.rnea(model, data, s.q[k], s.qd[k], s.qdd[k])
    return tau


def fci_checks(cell: Cell, task: TaskFile, plan: SequencePlan, samples: dict[str, ArmSamples],
               margin: float = 0.0, limits: FciLimits = FER, dt: float = DT) -> list[CheckResult]:
    """Every check of the module docstring on every arm (limits scaled by ``1 - margin``)."""
    scale = 1.0 - margin
    out = []
    for arm, s in samples.items():
        lim = cell.arms[arm].limits
        ends = np.array([s.t[0], s.t[-1]])
        for name, row in (("rest_start", 0), ("rest_end", -1)):
            both = np.concatenate([s.qd[[row]], s.qdd[[row]]])
            out.append(_worst(name, arm, both, np.full(s.q.shape[1], REST_TOL), ends[[row, row]]))
        mid = 0.5 * (lim.q_min + lim.q_max)
        half = 0.5 * (lim.q_max - lim.q_min) * scale
        out.append(_worst("position", arm, s.q - mid, half, s.t))
        # the robot rests at q(0) before and at q(T) after: 3 extra rows each side feed the differences
        q = np.concatenate([np.repeat(s.q[:1], 3, axis=0), s.q, np.repeat(s.q[-1:], 3, axis=0)])
        t = np.concatenate([s.t[0] - dt * np.arange(3, 0, -1), s.t, s.t[-1] + dt * np.arange(1, 4)])
        v = np.diff(q, axis=0) / dt
        a = np.diff(v, axis=0) / dt
        j = np.diff(a, axis=0) / dt
        for name, values, limit in (("velocity", v, limits.velocity), ("acceleration", a, limits.acceleration),
                                    ("jerk", j, limits.jerk)):
            out.append(_worst(name, arm, values, np.asarray(limit) * scale, t[1:1 + len(values)]))
        tau = inverse_dynamics(cell, task, plan, arm, s)
        out.append(_worst("torque", arm, tau, np.asarray(limits.torque) * scale, s.t))
        rate = np.diff(tau, axis=0) / dt
        out.append(_worst("torque_rate", arm, rate, np.full(tau.shape[1], limits.torque_rate * scale), s.t[1:]))
    return out


def gripper_commands(plan: SequencePlan) -> tuple[GripperCommand, ...]:
    """The attach and release commands per arm, at their command times (releases already early)."""
    return tuple(GripperCommand(float(ev.time_s), arm, ev.kind, ev.object) for ev in plan.events
                 if ev.kind in ("attach", "release") and ev.object is not None for arm in ev.robots)


def csv_header(dof: int) -> str:
    """``t,q1..q7,dq1..dq7,ddq1..ddq7`` for 7 joints."""
    return ",".join(["t"] + [f"{p}{i}" for p in ("q", "dq", "ddq") for i in range(1, dof + 1)])


def arm_csv(s: ArmSamples) -> str:
    """One row per sample: t [s] (3 decimals, the 1 ms grid), then q, q̇, q̈ (shortest exact decimals)."""
    lines = [csv_header(s.q.shape[1])]
    for k in range(len(s.t)):
        values = np.concatenate([s.q[k], s.qd[k], s.qdd[k]])
        lines.append(f"{s.t[k]:.3f}," + ",".join(repr(float(v)) for v in values))
    return "\n".join(lines) + "\n"


def events_csv(commands: Sequence[GripperCommand]) -> str:
    """``t_s,arm,kind,object``, one row per command and arm, in time order."""
    rows = ["t_s,arm,kind,object"] + [f"{c.t_s:.6f},{c.arm},{c.kind},{c.object}" for c in commands]
    return "\n".join(rows) + "\n"


def export_plan(cell: Cell, task: TaskFile, plan: SequencePlan, margin: float = 0.0) -> Export:
    """Sample, check and collect the commands; raises :class:`FciViolation` if a check fails."""
    if not (0.0 <= margin < 1.0 and math.isfinite(margin)):
        raise ImpactError(f"--margin {margin} must be in [0, 1)", hint="e.g. --margin 0.1 keeps 10 % of every limit")
    samples = sample_plan(plan)
    checks = fci_checks(cell, task, plan, samples, margin)
    result = Export(samples, gripper_commands(plan), tuple(checks), margin)
    if not result.ok:
        raise FciViolation(checks)
    return result
