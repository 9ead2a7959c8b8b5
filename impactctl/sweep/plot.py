"""The sweep's picture: per landing step, the landings seen from above over the container outlines, with
the target, the predicted landing and the horizontal 95 % ellipse. matplotlib is imported only here."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from impactctl.sweep.engine import SweepResult
from impactctl.taskfile import TaskFile

__all__ = ["plot_sweep"]


def _rectangle(center: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """The 5 corner points (closed) of a yawed rectangle seen from above [m]."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, s], [-s, c]]) + center[:2]


def plot_sweep(result: SweepResult, task: TaskFile, out: Path) -> None:
    """Write the landing scatter of every landing step of ``result`` to the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [s for s in result.steps if s.landing is not None and s.target_position is not None]
    count = max(1, len(steps))
    fig, axes = plt.subplots(1, count, figsize=(5.0 * count, 5.0), squeeze=False)
    for ax, summary in zip(axes[0], steps, strict=False):
        target = np.asarray(summary.target_position, dtype=float)
        for name, fixture in task.fixtures.items():
            yaw = float(fixture.pose.rpy[2]) if fixture.pose.rpy is not None else 0.0
            center = np.asarray(fixture.pose.position, dtype=float)
            outline = _rectangle(center, np.asarray(fixture.size, dtype=float), yaw)
            style = "-" if fixture.kind == "container" else ":"
            ax.plot(outline[:, 0], outline[:, 1], style, color="0.35", lw=1.2)
            if fixture.kind == "container" and fixture.wall is not None:
                inner = _rectangle(center, np.asarray(fixture.size, dtype=float) - 2 * fixture.wall, yaw)
                ax.plot(inner[:, 0], inner[:, 1], "-", color="0.6", lw=0.8)
            if np.linalg.norm(center[:2] - target[:2]) < 0.5:
                ax.annotate(name, center[:2], color="0.35", fontsize=8, ha="center")
        points = [s.landing_position for r in result.sample_results for s in r.steps
                  if s.index == summary.index and s.landing_position is not None]
        if points:
            xy = np.asarray(points)[:, :2]
            ax.scatter(xy[:, 0], xy[:, 1], s=8, alpha=0.6, label=f"landings ({len(points)})")
        landing = summary.landing
        if landing is not None and landing.ellipse_axes_m is not None and landing.offset_mean_m is not None:
            a, b = landing.ellipse_axes_m
            phi = float(landing.ellipse_angle_rad or 0.0)
            u = np.linspace(0.0, 2 * math.pi, 100)
            ellipse = np.stack([a * np.cos(u), b * np.sin(u)], axis=1) @ np.array(
                [[math.cos(phi), math.sin(phi)], [-math.sin(phi), math.cos(phi)]])
            centre = target[:2] + np.asarray(landing.offset_mean_m[:2])
            ax.plot(ellipse[:, 0] + centre[0], ellipse[:, 1] + centre[1], "r-", lw=1.2, label="95 % ellipse")
        ax.plot(target[0], target[1], "k+", ms=12, mew=2, label="target")
        ax.set_title(f"step {summary.index} ({summary.skill}): success {100 * summary.success_probability:.0f} % "
                     f"[{100 * summary.success_ci95[0]:.0f}, {100 * summary.success_ci95[1]:.0f}]", fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlim(target[0] - 0.3, target[0] + 0.3)
        ax.set_ylim(target[1] - 0.3, target[1] + 0.3)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    if not steps:
        axes[0][0].text(0.5, 0.5, "no landing steps in this task", ha="center", va="center")
        axes[0][0].set_axis_off()
    fig.suptitle(f"{Path(result.task_file).name}: {result.samples} samples, seed {result.seed}", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
