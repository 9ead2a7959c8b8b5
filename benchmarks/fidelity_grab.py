"""Fidelity families of two-arm grabs of parcels 10-30 cm, up to 2 kg, resting on a table in front of the cell.

A user writes: a box parcel (each edge 10-30 cm, 0.1-2 kg, pad friction 0.4-0.9) somewhere on the table
between the two arms, turned a little about z, the grab with an impact speed of 0.1-0.4 m/s, a squeeze
force that holds it with some margin (or none: the grab then chooses the force that holds the parcel,
at least 20 N) and a lift of 5-20 cm. Metric: each pad's relative force error |F - F_d| / F_d.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from fidelity_common import Context, TaskCase

#: The grab skill's hold check: 2 μ F >= 1.5 m (g + 3 m/s²) (impactctl.skills.grab.HOLD_SAFETY, CarryLimits).
_HOLD = 1.5 * (9.81 + 3.0)


def family_grab(rng: np.random.Generator, ctx: Context) -> TaskCase:
    """Both arms grab a parcel off the table and lift it (tasks/grab.yaml, varied)."""
    size = rng.uniform(0.10, 0.30, size=3).round(3)
    mass = float(round(rng.uniform(0.1, 2.0), 3))
    friction = float(round(rng.uniform(0.4, 0.9), 2))
    yaw = float(round(rng.uniform(-0.3, 0.3), 2))
    xy = [float(round(rng.uniform(0.45, 0.62), 3)), float(round(rng.uniform(-0.06, 0.06), 3))]
    parcel = {"size": size.tolist(), "mass": mass, "friction": friction,
              "pose": {"position": [*xy, float(round(0.5 * size[2], 4))], "rpy": [0.0, 0.0, yaw]}}
    step: dict = {"skill": "grab", "robots": ["left", "right"], "object": "parcel",
                  "impact_velocity": float(round(rng.uniform(0.1, 0.4), 3)),
                  "lift_height": float(round(rng.uniform(0.05, 0.20), 3))}
    if rng.uniform() < 0.5:
        step["axis"] = "y"
    if rng.uniform() < 0.85:  # a force that holds it, with the user's own margin (else the skill's choice)
        need = _HOLD * mass / (2.0 * friction)
        step["squeeze_force"] = float(round(min(80.0, max(10.0, need * rng.uniform(1.05, 1.6))), 1))
    table = {"kind": "box", "size": [0.50, 0.80, 0.02], "pose": {"position": [0.50, 0.0, -0.01]}}
    task = {"cell": "dual_panda", "objects": {"parcel": parcel}, "fixtures": {"table": table}, "steps": [step]}
    return TaskCase("grab", f"{size.tolist()} {mass} kg mu {friction} at {xy} yaw {yaw}, "
                            f"v {step['impact_velocity']}, F {step.get('squeeze_force', 'default')}", task)


def pad_force_errors(report: dict) -> list[float]:
    """|F - F_d| / F_d of every pad of every grab step that measured its force."""
    out = []
    for s in report.get("steps", []):
        o = s.get("outcome") or {}
        want, got = o.get("squeeze_force_n"), o.get("pad_normal_force_n")
        if s.get("skill") == "grab" and want and got:
            out += [abs(f - want) / want for f in got]
    return out


#: Registered families: name -> generator ``(rng, ctx) -> TaskCase``.
FAMILIES: dict[str, Callable[[np.random.Generator, Context], TaskCase]] = {"grab": family_grab}
#: Per family, a metric read from the run report (name, function): the benchmark prints its median and p90.
METRICS: dict[str, tuple[str, Callable[[dict], list[float]]]] = {"grab": ("pad force err %", pad_force_errors)}
