"""Landing dispersion of a toss under a release-time error: the equation kernel (paper eq. 9 linearised).

The gripper lets go ``ε ~ N(0, σ)`` [s] after the planned release instant t_r. Until it lets go, the object
moves with the tool on the *executed* motion: for ε < 0 it left the leg into the via-point early, for ε > 0
it rides the leg after it (one arm: the braking leg, :mod:`impactctl.planning.braking`). So it flies from

    p(ε) = p_0 + v_0 ε + O(ε²),        v(ε) = v_0 + a_± ε + O(ε²),

with a_- the CoM acceleration at the end of the leg into the release and a_+ the one at the start of the
leg after it (they differ: the planner chains legs through the via-point without stopping, and each leg
has its own acceleration there). Landing is the descending crossing of the target plane z_d (eq. 9):
p_l = p_xy + v_xy t_l, t_l = (v_z + √D) / g, D = v_z² + 2 g (z - z_d). Its derivatives are

    ∂p_l/∂p = [I_2 | v_xy / √D],       ∂p_l/∂v = [t_l I_2 | v_xy τ / g],      τ = 1 + v_z / √D.

A free flight is invariant along itself: releasing a little later *on the ballistic arc* (ṗ = v,
v̇ = g⃗ = (0, 0, -g)) lands at the same point, so ∂p_l/∂p v_0 = -∂p_l/∂v g⃗ and

    s_± = dp_l/dε = ∂p_l/∂v (a_± - g⃗) = t_l a_±,xy + v_xy τ (1 + a_±,z / g).                  (D1)

Only the tool's acceleration *relative to free fall* moves the landing point. The error is piecewise
linear in ε (δ = s_- ε for ε < 0, s_+ ε for ε > 0); with E[ε | ε>0] P(ε>0) = σ/√(2π) and
E[ε² | ε>0] P(ε>0) = σ²/2:

    E[δ] = (s_+ - s_-) σ / √(2π),     E[δ δᵀ] = σ² (s_- s_-ᵀ + s_+ s_+ᵀ) / 2,
    Cov[δ] = σ² [ (s_- s_-ᵀ + s_+ s_+ᵀ) / 2 - (s_+ - s_-)(s_+ - s_-)ᵀ / (2π) ] = σ² C.             (D2)

The predicted landing std is σ √diag(C) per axis (z is 0: landing is on the plane z = z_d) and the
horizontal std σ √tr(C). The landing *speed* follows from energy, |v_l|² = |v|² + 2 g (z - z_d), so

    k_± = d|v_l|/dε / |v_l| = v_0 · (a_± - g⃗) / |v_l|²                                          (D3)

is its relative change per second of delay, and σ² [(k_-² + k_+²)/2 - (k_+ - k_-)²/(2π)] its variance (D2
for one coordinate).

A release chosen for robustness makes s_± small, and then the curvature of the motion matters (a joint
of the braking leg that stops within ε, the change of the Jacobian): the plan's reported std integrates the
landing offset along the planned motion itself, p_l(ε) sampled over the legs, against N(0, σ) by
quadrature (:func:`curve_std`); eq. D2 is its first-order limit (tested).
:func:`sensitivity` is written in plain arithmetic so that the same kernel serves
the numpy prediction and the CasADi robust release (:mod:`impactctl.skills.toss_robust`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from impactctl.skills.ballistics import G, landing_time

__all__ = ["LandingDispersion", "curve_std", "horizontal_variance", "landing_dispersion", "scalar_variance",
           "sensitivity", "speed_sensitivity"]

_INV_2PI = 1.0 / (2.0 * math.pi)


def sensitivity(v0: Any, t_l: Any, sqrt_d: Any, a: Any, g: float = G) -> Any:
    """Eq. D1: the horizontal landing shift per second of release delay, s = t_l a_xy + v_xy τ (1 + a_z/g)
    [m/s], for a release with CoM velocity ``v0`` [m/s], landing time ``t_l`` [s], √D of eq. 9 [m/s] and
    CoM acceleration ``a`` [m/s²] while the object is still held (numpy arrays or CasADi expressions)."""
    tau = 1.0 + v0[2] / sqrt_d
    return t_l * a[:2] + v0[:2] * (tau * (1.0 + a[2] / g))


def speed_sensitivity(v0: Any, sqrt_d: Any, a: Any, g: float = G) -> Any:
    """Eq. D3: the relative landing-speed change per second of release delay, v_0 · (a - g⃗) / |v_l|² [1/s]
    (numpy arrays or CasADi expressions)."""
    speed2 = v0[0] * v0[0] + v0[1] * v0[1] + sqrt_d * sqrt_d
    return (v0[0] * a[0] + v0[1] * a[1] + v0[2] * (a[2] + g)) / speed2


def scalar_variance(k_before: Any, k_after: Any) -> Any:
    """Eq. D2 for one coordinate: its variance per σ² of the two one-sided slopes."""
    d = k_after - k_before
    return 0.5 * (k_before * k_before + k_after * k_after) - _INV_2PI * d * d


def horizontal_variance(s_before: Any, s_after: Any) -> Any:
    """Eq. D2: tr(C), the horizontal landing variance per σ² [m²/s²], of the two one-sided sensitivities
    (numpy arrays or CasADi expressions)."""
    d = s_after - s_before
    return 0.5 * (_sumsqr(s_before) + _sumsqr(s_after)) - _INV_2PI * _sumsqr(d)


def _sumsqr(v: Any) -> Any:
    return v[0] * v[0] + v[1] * v[1]


#: Quadrature of :func:`curve_std` over ε/σ in [-5, 5]: a dense rule (the curve has a kink at ε = 0, where
#: the legs meet, which a Gauss-Hermite rule would integrate poorly).
_NODES = np.linspace(-5.0, 5.0, 1001)
_WEIGHTS = np.exp(-0.5 * _NODES**2) / np.exp(-0.5 * _NODES**2).sum()


def curve_std(offsets_s: npt.ArrayLike, landings: npt.ArrayLike, sigma_s: float) -> np.ndarray:
    """Per-axis landing std [m] under ε ~ N(0, σ) of a landing curve: ``landings`` (n, k) [m] at the release
    offsets ``offsets_s`` (n, increasing) [s], linearly interpolated (held constant beyond its ends)."""
    t = np.asarray(offsets_s, dtype=float)
    y = np.asarray(landings, dtype=float).reshape(t.size, -1)
    eps = float(sigma_s) * _NODES
    values = np.stack([np.interp(eps, t, y[:, k]) for k in range(y.shape[1])], axis=1)
    mean = _WEIGHTS @ values
    return np.sqrt(np.clip(_WEIGHTS @ (values - mean) ** 2, 0.0, None))


@dataclass(frozen=True)
class LandingDispersion:
    """The landing's response to a release-time error ε ~ N(0, σ) (module doc, eqs. D1-D2).

    Attributes:
        sensitivity_before: s_- [m/s] (x, y, z = 0): landing shift per second of an early release.
        sensitivity_after: s_+ [m/s]: of a late release.
        std_per_s: √diag(C) [m/s] (x, y, z = 0): the landing std per second of σ.
        mean_per_s: (s_+ - s_-) / √(2π) [m/s]: the mean landing offset per second of σ.
        speed_std_rel_per_s: The relative landing-speed std per second of σ [1/s] (eq. D3).
    """

    sensitivity_before: np.ndarray
    sensitivity_after: np.ndarray
    std_per_s: np.ndarray
    mean_per_s: np.ndarray
    speed_std_rel_per_s: float

    def std_m(self, sigma_s: float) -> np.ndarray:
        """Per-axis landing std [m] under a release-time std ``sigma_s`` [s]."""
        return self.std_per_s * float(sigma_s)

    def horizontal_std_m(self, sigma_s: float) -> float:
        """Horizontal landing std √(σ_x² + σ_y²) [m] under ``sigma_s`` [s]."""
        return float(np.linalg.norm(self.std_per_s[:2])) * float(sigma_s)


def landing_dispersion(p0: npt.ArrayLike, v0: npt.ArrayLike, z_target: float, a_before: npt.ArrayLike,
                       a_after: npt.ArrayLike, g: float = G) -> LandingDispersion:
    """Eqs. D1-D2 for a release at ``p0`` [m] with ``v0`` [m/s] landing on ``z_target`` [m], the object's CoM
    accelerating with ``a_before`` [m/s²] on the leg into the release and ``a_after`` on the leg after it.

    Raises:
        ValueError: The release never lands on ``z_target``, or an input is not finite.
    """
    p, v = np.asarray(p0, dtype=float).reshape(3), np.asarray(v0, dtype=float).reshape(3)
    a_m, a_p = np.asarray(a_before, dtype=float).reshape(3), np.asarray(a_after, dtype=float).reshape(3)
    if not all(np.isfinite(x).all() for x in (p, v, a_m, a_p)):
        raise ValueError("landing_dispersion: the release state and accelerations must be finite")
    t_l = landing_time(p, v, z_target, g)
    if t_l is None:
        raise ValueError(f"landing_dispersion: the release never descends through z = {z_target:.3f} m")
    sqrt_d = g * t_l - v[2]
    s_m = np.append(sensitivity(v, t_l, sqrt_d, a_m, g), 0.0)
    s_p = np.append(sensitivity(v, t_l, sqrt_d, a_p, g), 0.0)
    mean = (s_p - s_m) * math.sqrt(_INV_2PI)
    cov = 0.5 * (np.outer(s_m, s_m) + np.outer(s_p, s_p)) - np.outer(mean, mean)
    k_var = scalar_variance(speed_sensitivity(v, sqrt_d, a_m, g), speed_sensitivity(v, sqrt_d, a_p, g))
    return LandingDispersion(s_m, s_p, np.sqrt(np.clip(np.diag(cov), 0.0, None)), mean,
                             float(np.sqrt(max(k_var, 0.0))))
