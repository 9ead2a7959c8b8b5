"""PNG plots of a run, from its MCAP log alone (``impactctl plot LOG.mcap --out DIR``).

Per arm: ``<arm>_joints.png`` (q, q̇, q̈ of every joint, planned dashed against simulated, the limits as
grey lines), ``<arm>_tool_speed.png`` (tool point speed against its limit, 1.7 m/s for the Panda) and
``<arm>_tracking.png`` (|q - q_ref| and |q̇ - q̇_ref| per joint), the arm's events (attach, contact, lift,
release, ...) as dashed lines on the last two. For the cell: ``top_view.png``, the
fixtures and containers seen from above with every object's track, and per toss the target, the
predicted landing and the measured landing (the CoM descending through the target height).

matplotlib comes with the ``plot`` extra (``pip install 'impactctl[plot]'``); it is imported here only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from impactctl.recording.reading import ArmLog, LoggedEvent, RunLog, landing_point

_MEASURED, _PLANNED, _LIMIT = "#1f77b4", "#ff7f0e", "#7f7f7f"


def matplotlib_available() -> bool:
    """Whether matplotlib can be imported (the ``plot`` extra)."""
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _limit_lines(ax: Any, lo: float | None, hi: float | None) -> None:
    for v in (lo, hi):
        if v is not None and math.isfinite(v):
            ax.axhline(v, color=_LIMIT, lw=0.8, ls=":")


def _event_lines(ax: Any, events: Sequence[LoggedEvent], arm: str, label: bool = False) -> None:
    """Vertical lines at the events of ``arm`` (their kinds written at the top when ``label``)."""
    for ev in events:
        if arm in ev.robots:
            ax.axvline(ev.t, color="#2ca02c", lw=0.7, ls="--", alpha=0.6)
            if label:
                ax.annotate(ev.kind, (ev.t, 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize=7,
                            va="top", ha="right", color="#2ca02c")


def plot_joints(arm: ArmLog, path: Path) -> Path:
    """q, q̇, q̈ per joint (rows) against the limits, planned vs simulated."""
    plt = _pyplot()
    lim, meas, ref = arm.limits, arm.measured, arm.reference
    dof = meas.q.shape[1] if meas.q.ndim == 2 else 0
    fig, axes = plt.subplots(dof, 3, figsize=(13, 2.0 * dof + 1), sharex=True, squeeze=False)
    columns = (("q", "position [rad]", lambda j: (lim["q_min"][j], lim["q_max"][j])),
               ("qd", "velocity [rad/s]", lambda j: (-lim["v_max"][j], lim["v_max"][j])),
               ("qdd", "acceleration [rad/s²]", lambda j: (-lim["a_max"][j], lim["a_max"][j])))
    for c, (attr, label, bounds) in enumerate(columns):
        for j in range(dof):
            ax = axes[j, c]
            ax.plot(meas.t, getattr(meas, attr)[:, j], color=_MEASURED, lw=1.0, label="simulated")
            ax.plot(ref.t, getattr(ref, attr)[:, j], color=_PLANNED, lw=1.0, ls="--", label="planned")
            _limit_lines(ax, *bounds(j))
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"joint {j + 1}")
            if j == 0:
                ax.set_title(label)
        axes[-1, c].set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{arm.name}: joints, planned (dashed) vs simulated, limits dotted")
    return _save(fig, path)


def plot_tool_speed(arm: ArmLog, path: Path, events: Sequence[LoggedEvent] = ()) -> Path:
    """Tool point speed, planned vs simulated, against the tool speed limit; the arm's events as lines."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.5))
    _event_lines(ax, events, arm.name, label=True)
    ax.plot(arm.tool.t, arm.tool.speed, color=_MEASURED, label="simulated")
    ax.plot(arm.tool.t, arm.tool.reference_speed, color=_PLANNED, ls="--", label="planned")
    limit = float(arm.limits.get("ee_v_max", math.nan))
    _limit_lines(ax, None, limit)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tool speed [m/s]")
    ax.set_title(f"{arm.name}: tool point speed (limit {limit:g} m/s dotted)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, path)


def plot_tracking(arm: ArmLog, path: Path, events: Sequence[LoggedEvent] = ()) -> Path:
    """|q - q_ref| [rad] and |q̇ - q̇_ref| [rad/s] per joint (samples of the same ticks); events as lines."""
    plt = _pyplot()
    meas, ref = arm.measured, arm.reference
    n = min(len(meas.t), len(ref.t))
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for ax, attr, label in ((axes[0], "q", "|q - q_ref| [rad]"), (axes[1], "qd", "|q̇ - q̇_ref| [rad/s]")):
        err = np.abs(getattr(meas, attr)[:n] - getattr(ref, attr)[:n])
        for j in range(err.shape[1] if err.ndim == 2 else 0):
            ax.plot(meas.t[:n], err[:, j], lw=0.9, label=f"joint {j + 1}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        _event_lines(ax, events, arm.name, label=ax is axes[0])
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"{arm.name}: tracking error")
    return _save(fig, path)


def _rectangle(ax: Any, center: list[float], size: list[float], yaw: float, **style: Any) -> None:
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    pts = corners @ np.array([[c, s], [-s, c]]) + np.asarray(center[:2])
    ax.plot(pts[:, 0], pts[:, 1], **style)


def plot_top_view(log: RunLog, path: Path) -> Path:
    """Fixtures, containers, object tracks and toss landings seen from above (x-y plane)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    for fx in log.scene.get("fixtures", []):
        yaw = float(fx["rpy"][2])
        if fx["kind"] == "container":
            _rectangle(ax, fx["position"], fx["size"], yaw, color="#2ca02c", lw=2.0)
            inner = [fx["size"][0] - 2 * fx["wall"], fx["size"][1] - 2 * fx["wall"]]
            _rectangle(ax, fx["position"], inner, yaw, color="#2ca02c", lw=0.8)
            ax.annotate(fx["name"], (fx["position"][0], fx["position"][1] + 0.5 * fx["size"][1] + 0.01), ha="center",
                        va="bottom", fontsize=8, color="#2ca02c")
        else:
            _rectangle(ax, fx["position"], fx["size"], yaw, color=_LIMIT, lw=1.0)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"][4:]
    for i, (name, track) in enumerate(log.objects.items()):
        ax.plot(track.position[:, 0], track.position[:, 1], lw=0.9, color=colors[i % len(colors)], alpha=0.8,
                label=f"{name} track")
    releases = {e.step: e.t for e in log.events if e.kind == "release"}
    for toss in log.scene.get("tosses", []):
        target = toss.get("target_position")
        if target is None:
            continue
        ax.plot(*target[:2], marker="x", ms=12, mew=2.5, color="#d62728", ls="none",
                label=f"step {toss['step']} target")
        if toss.get("predicted_landing_position"):
            ax.plot(*toss["predicted_landing_position"][:2], marker="o", mfc="none", ms=10, color=_PLANNED,
                    ls="none", label=f"step {toss['step']} predicted landing")
        if toss.get("arc"):
            arc = np.asarray(toss["arc"])
            ax.plot(arc[:, 0], arc[:, 1], ls="--", lw=0.8, color=_PLANNED)
        tossed = log.objects.get(toss.get("object") or "")
        t_rel = releases.get(toss["step"])
        landed = None if tossed is None or t_rel is None else landing_point(tossed, t_rel, float(target[2]))
        if landed is not None:
            err = float(np.linalg.norm(landed[1] - np.asarray(target)))
            ax.plot(*landed[1][:2], marker="*", ms=14, color=_MEASURED, ls="none",
                    label=f"step {toss['step']} landed ({100 * err:.1f} cm from target)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("top view: fixtures, object tracks, toss landings")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, path)


def plot_run(log: RunLog, out_dir: Path) -> list[Path]:
    """Every plot of the module docstring into ``out_dir`` (which must exist); returns the paths written."""
    written = []
    for name, arm in log.arms.items():
        written.append(plot_joints(arm, out_dir / f"{name}_joints.png"))
        written.append(plot_tool_speed(arm, out_dir / f"{name}_tool_speed.png", log.events))
        written.append(plot_tracking(arm, out_dir / f"{name}_tracking.png", log.events))
    written.append(plot_top_view(log, out_dir / "top_view.png"))
    return written


def _save(fig: Any, path: Path) -> Path:
    from impactctl.atomic import atomic_path

    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    _pyplot().close(fig)
    return path
