"""Statistics of a sweep: success rates with Wilson intervals, landing dispersion, the 95 % ellipse.

Success of a step in a sample is the judged status of that step in the sample's run (the same verdict as
``impactctl run``), so ``success_probability`` is the probability that ``run`` would pass that step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["CHI2_2DOF_95", "DISPERSION_BAND", "DispersionCheck", "LandingStats", "dispersion_check", "landing_stats",
           "wilson_interval"]

#: 95 % quantile of the χ² distribution with 2 degrees of freedom: the squared Mahalanobis radius of the
#: 95 % ellipse of a 2-D normal distribution (−2 ln 0.05).
CHI2_2DOF_95 = -2.0 * math.log(0.05)
#: Standard normal quantile of a two-sided 95 % interval.
Z_95 = 1.959963984540054
#: The measured landing std passes the check when it is within this fraction of the predicted one.
DISPERSION_BAND = 0.30


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (Wilson 1927): centre
    (p̂ + z²/2n)/(1 + z²/n), half-width z/(1 + z²/n) · sqrt(p̂(1−p̂)/n + z²/4n²). [0, 1] for n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class LandingStats:
    """Dispersion of the measured landings of one toss step about its target.

    Attributes:
        count: Samples with a landing (the parcel descended through the target plane).
        offset_mean_m: Mean of landing − target [m] (x, y, z).
        std_m: Standard deviation of the landing position per axis [m] (sample std, ddof = 1).
        p95_radius_m: 95th percentile of the horizontal distance landing–target [m]: a round container
            opening of this radius catches 95 % of the landings.
        ellipse_axes_m: Semi-axes of the horizontal 95 % ellipse [m] (major first).
        ellipse_angle_rad: Angle of the major axis from +x [rad].
    """

    count: int
    offset_mean_m: tuple[float, float, float] | None
    std_m: tuple[float, float, float] | None
    p95_radius_m: float | None
    ellipse_axes_m: tuple[float, float] | None
    ellipse_angle_rad: float | None


def landing_stats(landings: Sequence[Sequence[float]], target: Sequence[float]) -> LandingStats:
    """Landing statistics of the samples that landed (``landings``: one (x, y, z) per sample)."""
    points = np.asarray(landings, dtype=float).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return LandingStats(0, None, None, None, None, None)
    offsets = points - np.asarray(target, dtype=float)
    mean = offsets.mean(axis=0)
    std = offsets.std(axis=0, ddof=1) if n > 1 else np.zeros(3)
    radius = float(np.percentile(np.linalg.norm(offsets[:, :2], axis=1), 95))
    axes: tuple[float, float] | None = None
    angle: float | None = None
    if n > 2:
        cov = np.cov(offsets[:, :2].T)
        eigenvalues, eigenvectors = np.linalg.eigh(cov)
        order = np.argsort(eigenvalues)[::-1]
        eigenvalues, eigenvectors = np.clip(eigenvalues[order], 0.0, None), eigenvectors[:, order]
        axes = (float(math.sqrt(CHI2_2DOF_95 * eigenvalues[0])), float(math.sqrt(CHI2_2DOF_95 * eigenvalues[1])))
        angle = float(math.atan2(eigenvectors[1, 0], eigenvectors[0, 0]))
    return LandingStats(n, tuple(float(v) for v in mean), tuple(float(v) for v in std), radius,  # type: ignore[arg-type]
                        axes, angle)


@dataclass(frozen=True)
class DispersionCheck:
    """The measured horizontal landing std against the plan's prediction under the sweep's release jitter.

    Attributes:
        predicted_std_m: Predicted horizontal std √(σ_x² + σ_y²) [m] (``predicted_landing_std_m`` of the plan).
        measured_std_m: Measured horizontal std of the landings [m].
        ratio: measured / predicted (inf when the prediction is 0 and the measurement is not).
        passed: |ratio - 1| <= ``DISPERSION_BAND``.
    """

    predicted_std_m: float
    measured_std_m: float
    ratio: float
    passed: bool

    def to_dict(self) -> dict[str, float | bool]:
        return {"predicted_horizontal_std_m": self.predicted_std_m, "measured_horizontal_std_m": self.measured_std_m,
                "ratio": self.ratio, "band": DISPERSION_BAND, "pass": self.passed}


def dispersion_check(predicted_std_m: Sequence[float], measured_std_m: Sequence[float]) -> DispersionCheck:
    """Compare the horizontal (x, y) parts of a predicted and a measured per-axis landing std [m]."""
    predicted = float(np.linalg.norm(np.asarray(predicted_std_m, dtype=float)[:2]))
    measured = float(np.linalg.norm(np.asarray(measured_std_m, dtype=float)[:2]))
    if predicted > 0:
        ratio = measured / predicted
    else:
        ratio = 1.0 if measured == 0 else math.inf
    return DispersionCheck(predicted, measured, ratio, abs(ratio - 1.0) <= DISPERSION_BAND)
