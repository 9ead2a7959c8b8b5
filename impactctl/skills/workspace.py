"""Reachable and tossing workspaces (paper sec. IV, Algorithm 3, Fig. 5).

1. Reachable workspace with task velocity bounds (Algorithm 3, line 1): joint configurations sampled
   uniformly within the limits give tool positions; for each, launch velocities are sampled from the
   tool velocities the arm can produce there: a random direction d, the minimum-norm joint velocity
   q̇ = J_v^+ d, scaled up to the largest factor that keeps |q̇| <= 0.9 q̇_max, ||v|| <= v_max,
   ||J_w q̇|| <= ω_max and the release NLP's braking room (q ± q̇|q̇| / (2 a_r) inside the limits), then a
   random fraction of it (uniform in the ball of speeds). The minimum-norm
   choice makes this an inner approximation of the achievable velocity set.
2. Tossing workspace per height layer z (lines 2-6): every launch sample's landing point (x, y) at z
   (eq. 9, the CoM descending through z) is marked in a 2-D occupancy grid (``resolution``, 5 cm).

The tool point stands for the object's CoM (the grasp offset is ignored here: the release-state NLP
accounts for it exactly). ``contains`` and ``closest`` answer "is this target tossable?".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from impactctl.errors import ImpactError
from impactctl.skills.ballistics import G, landing_times
from impactctl.skills.toss_nlp import Q_MARGIN, QD_FRACTION, ROOM_FRACTION


@dataclass(frozen=True)
class ReachableWorkspace:
    """Launch samples: tool positions [m] (n, 3) and, per position, m tool velocities [m/s] (n, m, 3)."""

    positions: np.ndarray
    velocities: np.ndarray

    @property
    def launches(self) -> tuple[np.ndarray, np.ndarray]:
        """All (position, velocity) launch pairs flattened to shapes (n*m, 3)."""
        m = self.velocities.shape[1]
        return np.repeat(self.positions, m, axis=0), self.velocities.reshape(-1, 3)


def reachable_workspace(arms: Sequence, rng: np.random.Generator, samples: int = 2000,
                        velocities_per_sample: int = 16) -> ReachableWorkspace:
    """Sample ``samples`` configurations per arm and ``velocities_per_sample`` launch velocities each."""
    if samples < 1 or velocities_per_sample < 1:
        raise ImpactError(f"samples = {samples} and velocities_per_sample = {velocities_per_sample} must be >= 1")
    pos_all, vel_all = [], []
    for arm in arms:
        lim = arm.limits
        Q = rng.uniform(lim.q_min, lim.q_max, size=(samples, arm.nq))
        P = np.empty((samples, 3))
        J = np.empty((samples, 6, arm.nq))
        for i, q in enumerate(Q):
            P[i] = arm.fk(q).translation
            J[i] = arm.jacobian(q)
        Jv_pinv = np.linalg.pinv(J[:, :3, :])  # (n, nq, 3)
        d = rng.normal(size=(samples, velocities_per_sample, 3))
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        qd_unit = np.einsum("njk,nmk->nmj", Jv_pinv, d)  # joint velocity per unit tool speed
        w_unit = np.linalg.norm(np.einsum("njk,nmk->nmj", J[:, 3:, :], qd_unit), axis=2)
        with np.errstate(divide="ignore"):
            s_joint = np.min(QD_FRACTION * lim.v_max / np.maximum(np.abs(qd_unit), 1e-12), axis=2)
            s_w = arm.ee_w_max / np.maximum(w_unit, 1e-12)
            room = np.minimum(Q - lim.q_min - Q_MARGIN, lim.q_max - Q_MARGIN - Q)  # (n, nq) [rad]
            qd_room = np.sqrt(2.0 * ROOM_FRACTION * lim.a_max * np.maximum(room, 0.0))  # can still stop
            s_room = np.min(qd_room[:, None, :] / np.maximum(np.abs(qd_unit), 1e-12), axis=2)
        s_max = np.minimum(np.minimum(np.minimum(s_joint, s_w), s_room), arm.ee_v_max)  # [m/s] along d
        speed = s_max * rng.uniform(size=s_max.shape) ** (1.0 / 3.0)
        pos_all.append(P)
        vel_all.append(d * speed[..., None])
    return ReachableWorkspace(np.concatenate(pos_all), np.concatenate(vel_all))


@dataclass(frozen=True)
class LayerCoverage:
    """Coverage of one height layer: area [m^2] of the occupied cells, landing radius range [m]."""

    z: float
    area_m2: float
    r_min: float
    r_max: float
    cells: int


@dataclass(frozen=True)
class TossWorkspace:
    """Tossing workspace: per height layer, a 2-D occupancy grid of the reachable landing points.

    Attributes:
        z_layers: Layer heights [m] (L,).
        origin: World (x, y) of the lower corner of cell (0, 0) [m].
        resolution: Grid cell edge [m].
        occupancy: (L, nx, ny) bool, True where some launch sample lands.
        center: World (x, y) the landing radius is measured from (mean of the arm bases) [m].
        r_min, r_max: Per layer, the smallest and largest landing radius [m] (NaN for an empty layer).
        reach_points: A subsample of the reachable tool positions (for plots) [m] (k, 3).
        n_launches: Number of launch samples.
    """

    z_layers: np.ndarray
    origin: np.ndarray
    resolution: float
    occupancy: np.ndarray
    center: np.ndarray
    r_min: np.ndarray
    r_max: np.ndarray
    reach_points: np.ndarray
    n_launches: int

    @property
    def step(self) -> float:
        return float(self.z_layers[1] - self.z_layers[0]) if self.z_layers.size > 1 else self.resolution

    def layer_index(self, z: float) -> int | None:
        """Index of the layer containing height ``z`` (within half a step), or None."""
        i = int(np.argmin(np.abs(self.z_layers - z)))
        return i if abs(self.z_layers[i] - z) <= 0.5 * self.step + 1e-9 else None

    def _cell(self, xy: Sequence[float] | np.ndarray) -> tuple[int, int] | None:
        ij = np.floor((np.asarray(xy, float) - self.origin) / self.resolution).astype(int)
        nx, ny = self.occupancy.shape[1:]
        if 0 <= ij[0] < nx and 0 <= ij[1] < ny:
            return int(ij[0]), int(ij[1])
        return None

    def contains(self, target_xyz: Sequence[float] | np.ndarray) -> bool:
        """Whether ``target_xyz`` [m] lies in an occupied cell of its height layer."""
        t = _finite3(target_xyz)
        k = self.layer_index(t[2])
        cell = None if k is None else self._cell(t[:2])
        return bool(cell is not None and self.occupancy[k, cell[0], cell[1]])

    def closest(self, target_xyz: Sequence[float] | np.ndarray) -> np.ndarray:
        """Centre (x, y, z_layer) of the occupied cell nearest to ``target_xyz`` [m] (3-D distance)."""
        t = _finite3(target_xyz)
        k, i, j = np.nonzero(self.occupancy)
        if k.size == 0:
            raise ImpactError("the tossing workspace is empty")
        pts = np.stack([self.origin[0] + (i + 0.5) * self.resolution, self.origin[1] + (j + 0.5) * self.resolution,
                        self.z_layers[k]], axis=1)
        return pts[int(np.argmin(np.linalg.norm(pts - t, axis=1)))]

    def coverage(self) -> list[LayerCoverage]:
        """Per layer: occupied area, landing radius range, number of occupied cells."""
        cells = self.occupancy.sum(axis=(1, 2))
        return [LayerCoverage(float(z), float(c) * self.resolution**2, float(a), float(b), int(c))
                for z, c, a, b in zip(self.z_layers, cells, self.r_min, self.r_max, strict=True)]

    def save_npz(self, path: str | Path) -> None:
        """Write to a compressed ``.npz`` file."""
        np.savez_compressed(path, z_layers=self.z_layers, origin=self.origin, resolution=self.resolution,
                            occupancy=self.occupancy, center=self.center, r_min=self.r_min, r_max=self.r_max,
                            reach_points=self.reach_points, n_launches=self.n_launches)

    @staticmethod
    def load_npz(path: str | Path) -> TossWorkspace:
        """Read a file written by :meth:`save_npz`."""
        try:
            with np.load(path) as f:
                return TossWorkspace(f["z_layers"], f["origin"], float(f["resolution"]), f["occupancy"].astype(bool),
                                     f["center"], f["r_min"], f["r_max"], f["reach_points"], int(f["n_launches"]))
        except (OSError, KeyError, ValueError) as exc:
            raise ImpactError(f"cannot read a tossing workspace from {path}: {exc}") from exc


def _finite3(v: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ImpactError(f"target {v} must be 3 finite numbers [m]")
    return a


def layer_heights(z_min: float, z_max: float, step: float) -> np.ndarray:
    """Heights z_min, z_min + step, ... <= z_max (Algorithm 3, lines 2-6) [m]."""
    vals = [z_min, z_max, step]
    if not all(np.isfinite(vals)) or step <= 0 or z_min >= z_max:
        raise ImpactError(f"layers need finite z_min < z_max and step > 0 (got {z_min}, {z_max}, {step})")
    n = int(np.floor((z_max - z_min) / step + 1e-9)) + 1
    return z_min + step * np.arange(n)


def tossing_workspace(arms: Sequence, rng: np.random.Generator, z_min: float = -0.7, z_max: float = 0.5,
                      step: float = 0.1, samples: int = 2000, velocities_per_sample: int = 16,
                      resolution: float = 0.05, g: float = G,
                      progress: Callable[[int, int], None] | None = None) -> TossWorkspace:
    """Algorithm 3: the tossing workspace of ``arms`` between ``z_min`` and ``z_max`` [m].

    Args:
        arms: Arms of the cell (each contributes ``samples`` configurations).
        rng: Random generator of the Monte Carlo samples.
        step: Layer spacing [m]; resolution: grid cell edge [m].
        progress: Optional callback ``progress(done, total)`` (called once per layer).
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise ImpactError(f"resolution = {resolution} must be > 0")
    zs = layer_heights(z_min, z_max, step)
    reach = reachable_workspace(arms, rng, samples, velocities_per_sample)  # line 1
    p0, v0 = reach.launches
    center = np.mean([arm.base.translation[:2] for arm in arms], axis=0)
    return landing_grid(zs, p0, v0, reach.positions, center, resolution, rng, progress, g)


def landing_grid(zs: np.ndarray, p0: np.ndarray, v0: np.ndarray, positions: np.ndarray, center: np.ndarray,
                 resolution: float, rng: np.random.Generator, progress: Callable[[int, int], None] | None = None,
                 g: float = G) -> TossWorkspace:
    """Algorithm 3, lines 2-6: the landing points of the launches (``p0``, ``v0``: (n, 3) [m], [m/s]) per
    height layer ``zs`` on a grid of cell edge ``resolution`` [m]; ``positions``: the reachable points (plots)."""
    landings = []
    for k, z in enumerate(zs):  # lines 3-6
        t = landing_times(p0, v0, z, g)
        ok = np.isfinite(t)
        landings.append(p0[ok, :2] + v0[ok, :2] * t[ok, None])
        if progress:
            progress(k + 1, zs.size)
    allxy = np.concatenate(landings + [positions[:, :2]])
    origin = np.floor(allxy.min(axis=0) / resolution) * resolution - resolution
    shape = np.ceil((allxy.max(axis=0) - origin) / resolution).astype(int) + 2
    occ = np.zeros((zs.size, int(shape[0]), int(shape[1])), dtype=bool)
    r_min = np.full(zs.size, np.nan)
    r_max = np.full(zs.size, np.nan)
    for k, xy in enumerate(landings):
        if xy.size == 0:
            continue
        ij = np.floor((xy - origin) / resolution).astype(int)
        occ[k, ij[:, 0], ij[:, 1]] = True
        r = np.linalg.norm(xy - center, axis=1)
        r_min[k], r_max[k] = float(r.min()), float(r.max())
    idx = rng.choice(positions.shape[0], size=min(3000, positions.shape[0]), replace=False)
    return TossWorkspace(zs, origin, float(resolution), occ, center, r_min, r_max, positions[idx],
                         int(p0.shape[0]))


def plot_workspace(ws: TossWorkspace, path: str | Path) -> None:
    """A PNG like Fig. 5: reachable tool positions and the per-layer tossing regions (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    rp = ws.reach_points
    ax.scatter(rp[:, 0], rp[:, 1], rp[:, 2], s=1, c="k", alpha=0.15, label="reachable (tool)")
    cmap = plt.get_cmap("viridis")
    ax2 = fig.add_subplot(1, 2, 2)
    for k, z in enumerate(ws.z_layers):
        i, j = np.nonzero(ws.occupancy[k])
        if i.size == 0:
            continue
        x = ws.origin[0] + (i + 0.5) * ws.resolution
        y = ws.origin[1] + (j + 0.5) * ws.resolution
        col = cmap(k / max(len(ws.z_layers) - 1, 1))
        sub = slice(None, None, max(1, i.size // 800))
        ax.scatter(x[sub], y[sub], np.full(x[sub].shape, z), s=2, color=col, alpha=0.4)
        ax2.scatter(x, y, s=3, color=col, alpha=0.25, label=f"z = {z:+.2f} m")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("reachable workspace and tossing layers")
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title(f"landing regions per layer ({ws.resolution * 100:.0f} cm grid)")
    ax2.legend(fontsize=6, markerscale=3, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
