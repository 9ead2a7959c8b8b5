"""Free flight of a released object (paper sec. IV): the CoM ballistics (eq. 9) and the torque-free
rigid-body rotation (eq. 10), in numpy.

Conventions: world z is up, gravity is ``-g`` along z; quaternions are Hamilton ``[w, x, y, z]`` and
rotate body vectors into the world (``R(Q) v_body = v_world``). Aerodynamics and post-impact effects are
neglected, as in the paper.

*Landing* (DESIGN.md §4) is the instant the CoM descends through the target height ``z_target``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from impactctl.errors import ImpactError, UnreachableTarget
from impactctl.spatial import GRAVITY

G = GRAVITY  # [m/s^2] (impactctl.spatial.GRAVITY, kept under its Eq. 9 name)


def _vec3(name: str, value: npt.ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,):
        raise ImpactError(f"{name} has shape {arr.shape}, expected (3,)")
    if not np.isfinite(arr).all():
        raise ImpactError(f"{name} = {arr.tolist()} is not finite")
    return arr


def _scalar(name: str, value: float, positive: bool = False) -> float:
    x = float(value)
    if not np.isfinite(x) or (positive and x <= 0):
        raise ImpactError(f"{name} = {x} must be a finite{' positive' if positive else ''} number")
    return x


# ---------------------------------------------------------------------------------------------- eq. 9
def landing_time(p0: npt.ArrayLike, v0: npt.ArrayLike, z_target: float, g: float = G) -> float | None:
    """Time [s] at which the CoM descends through ``z_target`` [m], or None if it never does.

    Eq. 9 (corrected): z(t) = -1/2 g t^2 + v_z t + z0 = z_target has the roots
    t = (v_z ± sqrt(D)) / g with D = v_z^2 + 2 g (z0 - z_target); the descending crossing is the larger
    root (there dz/dt = -sqrt(D) < 0). It is a landing only if D > 0 (a grazing apex, D = 0, is not a
    crossing) and the root lies in the future (t > 0).

    Args:
        p0: CoM position at release [m].
        v0: CoM velocity at release [m/s].
        z_target: Landing height [m].
        g: Gravitational acceleration [m/s^2].
    """
    p0, v0 = _vec3("p0", p0), _vec3("v0", v0)
    z_target, g = _scalar("z_target", z_target), _scalar("g", g, positive=True)
    disc = v0[2] ** 2 + 2.0 * g * (p0[2] - z_target)
    if disc <= 0.0:
        return None
    t = (v0[2] + np.sqrt(disc)) / g
    return float(t) if t > 0.0 else None


def landing_times(p0: np.ndarray, v0: np.ndarray, z_target: float, g: float = G) -> np.ndarray:
    """Vectorised :func:`landing_time` over launches ``p0, v0`` of shape (n, 3); NaN where none [s]."""
    p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
    v0 = np.asarray(v0, dtype=float).reshape(-1, 3)
    disc = v0[:, 2] ** 2 + 2.0 * g * (p0[:, 2] - z_target)
    with np.errstate(invalid="ignore"):
        t = (v0[:, 2] + np.sqrt(np.where(disc > 0.0, disc, np.nan))) / g
    return np.where(t > 0.0, t, np.nan)


def ballistic_state(p0: npt.ArrayLike, v0: npt.ArrayLike, t: npt.ArrayLike,
                    g: float = G) -> tuple[np.ndarray, np.ndarray]:
    """CoM position [m] and velocity [m/s] at time(s) ``t`` [s] after release (eq. 9).

    ``t`` may be a scalar (returns shapes (3,)) or an array of n times (returns shapes (n, 3)).
    """
    p0, v0 = _vec3("p0", p0), _vec3("v0", v0)
    g = _scalar("g", g, positive=True)
    ts = np.asarray(t, dtype=float)
    if not np.isfinite(ts).all():
        raise ImpactError("ballistic_state: t is not finite")
    tt = ts.reshape(-1, 1)
    gvec = np.array([0.0, 0.0, -g])
    p = p0 + v0 * tt + 0.5 * gvec * tt**2
    v = v0 + gvec * tt
    if ts.ndim == 0:
        return p[0], v[0]
    return p, v


@dataclass(frozen=True)
class Landing:
    """Predicted landing of the CoM: time after release [s], position [m], velocity [m/s]."""

    time_s: float
    position: np.ndarray
    velocity: np.ndarray


def landing(p0: npt.ArrayLike, v0: npt.ArrayLike, z_target: float, g: float = G) -> Landing:
    """The landing (CoM descending through ``z_target``) of a release at ``p0`` [m] with ``v0`` [m/s].

    Raises:
        UnreachableTarget: The CoM never descends through ``z_target`` (closest: the apex).
    """
    t = landing_time(p0, v0, z_target, g)
    if t is None:
        p0, v0 = _vec3("p0", p0), _vec3("v0", v0)
        t_apex = max(float(v0[2]) / g, 0.0)
        apex, _ = ballistic_state(p0, v0, t_apex, g)
        raise UnreachableTarget(f"the object never descends through z = {z_target:.3f} m "
                                f"(its highest point is z = {apex[2]:.3f} m)", closest=apex.tolist())
    p, v = ballistic_state(p0, v0, t, g)
    return Landing(t, p, v)


# --------------------------------------------------------------------------------------------- eq. 10
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊙ b of quaternions [w, x, y, z]."""
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse of a unit quaternion) [w, x, y, z]."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion [w, x, y, z]."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quats_to_matrices(Q: np.ndarray) -> np.ndarray:
    """Rotation matrices (k, 3, 3) of unit quaternions (k, 4) [w, x, y, z]: :func:`quat_to_matrix` of each
    row, to the bit (each row's norm as ``np.linalg.norm`` takes it), the products on all rows at once."""
    Q = np.asarray(Q, dtype=float).reshape(-1, 4)
    norms = np.array([math.sqrt(float(q.dot(q))) for q in Q])
    w, x, y, z = (Q / norms[:, None]).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w ≥ 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[m, m])
        q = np.empty(4)
        q[0] = (R[m, j] - R[j, m]) / s
        q[1 + i] = s / 4
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + m] = (R[m, i] + R[i, m]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def orientation_error(q_desired: np.ndarray, q_actual: np.ndarray) -> np.ndarray:
    """Eq. 11: e_o = Im[Q_d ⊙ Q^-1] (= sin(θ/2) · axis of the rotation from actual to desired)."""
    return quat_multiply(np.asarray(q_desired, float), quat_conjugate(np.asarray(q_actual, float)))[1:]


@dataclass(frozen=True)
class RigidBodyState:
    """Orientation and angular velocity of a free rigid body.

    Attributes:
        quaternion: World <- body orientation [w, x, y, z].
        rotation: The same as a 3x3 matrix.
        omega_body: Angular velocity in body axes [rad/s].
        omega_world: Angular velocity in world axes [rad/s].
    """

    quaternion: np.ndarray
    rotation: np.ndarray
    omega_body: np.ndarray
    omega_world: np.ndarray


def _free_body_rhs(state: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """d/dt [Q; ω_b]: Q̇ = 1/2 Q ⊙ [0; ω_b] and Euler's equations I ω̇ = -ω × I ω (τ = 0, eq. 10).

    Written out per component (np.cross is ~10x slower); :func:`free_body_path` inlines the same expressions.
    """
    qw, qx, qy, qz, wx, wy, wz = state
    ix, iy, iz = inertia
    return np.array([
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        (iy - iz) * wy * wz / ix,
        (iz - ix) * wz * wx / iy,
        (ix - iy) * wx * wy / iz,
    ])


def free_body_path(state: npt.ArrayLike, steps_s: Sequence[float], inertia: npt.ArrayLike) -> np.ndarray:
    """The states (k, 7) after each of the classical Runge–Kutta steps of lengths ``steps_s`` [s] of the
    torque-free rigid body (eq. 10) from ``state`` = [Q (w, x, y, z); ω_b], the quaternion renormalised after
    each step.

    The inner loop of eq. 10's integration, on Python floats: every operation is the one the array form
    (:func:`_free_body_rhs`, k = state + ½ h k_i, state + h/6 (k1 + 2 k2 + 2 k3 + k4)) applies per
    component, in the same order, so the result is the same to the bit; the quaternion's norm is numpy's
    (its dot product, as ``np.linalg.norm`` takes it). ~4x faster than the array form."""
    qw, qx, qy, qz, wx, wy, wz = (float(v) for v in np.asarray(state, dtype=float))
    ix, iy, iz = (float(v) for v in np.asarray(inertia, dtype=float))
    cx, cy, cz = iy - iz, iz - ix, ix - iy

    def rhs(qw: float, qx: float, qy: float, qz: float, wx: float, wy: float, wz: float
            ) -> tuple[float, float, float, float, float, float, float]:
        return (0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy + qz * wx - qx * wz), 0.5 * (qw * wz + qx * wy - qy * wx),
                cx * wy * wz / ix, cy * wz * wx / iy, cz * wx * wy / iz)

    out = np.empty((len(steps_s), 7))
    for k, h in enumerate(steps_s):
        h = float(h)
        half, sixth = 0.5 * h, h / 6.0
        a0, a1, a2, a3, a4, a5, a6 = rhs(qw, qx, qy, qz, wx, wy, wz)
        b0, b1, b2, b3, b4, b5, b6 = rhs(qw + half * a0, qx + half * a1, qy + half * a2, qz + half * a3,
                                         wx + half * a4, wy + half * a5, wz + half * a6)
        c0, c1, c2, c3, c4, c5, c6 = rhs(qw + half * b0, qx + half * b1, qy + half * b2, qz + half * b3,
                                         wx + half * b4, wy + half * b5, wz + half * b6)
        d0, d1, d2, d3, d4, d5, d6 = rhs(qw + h * c0, qx + h * c1, qy + h * c2, qz + h * c3,
                                         wx + h * c4, wy + h * c5, wz + h * c6)
        row = out[k]
        row[:] = (qw + sixth * (a0 + 2 * b0 + 2 * c0 + d0), qx + sixth * (a1 + 2 * b1 + 2 * c1 + d1),
                  qy + sixth * (a2 + 2 * b2 + 2 * c2 + d2), qz + sixth * (a3 + 2 * b3 + 2 * c3 + d3),
                  wx + sixth * (a4 + 2 * b4 + 2 * c4 + d4), wy + sixth * (a5 + 2 * b5 + 2 * c5 + d5),
                  wz + sixth * (a6 + 2 * b6 + 2 * c6 + d6))
        quat = row[:4]
        quat /= math.sqrt(float(quat.dot(quat)))
        qw, qx, qy, qz, wx, wy, wz = row.tolist()
    return out


def free_body_steps(state: npt.ArrayLike, h: float, inertia: npt.ArrayLike, steps: int = 1) -> np.ndarray:
    """The state after ``steps`` Runge–Kutta steps of length ``h`` [s] (:func:`free_body_path`)."""
    return free_body_path(state, [h] * steps, inertia)[-1].copy()


def free_body_step(state: np.ndarray, h: float, inertia: np.ndarray) -> np.ndarray:
    """One classical Runge–Kutta step of length ``h`` [s] of the torque-free rigid body (eq. 10) from
    ``state`` = [Q (w, x, y, z); ω_b], the quaternion renormalised after the step (:func:`free_body_steps`)."""
    return free_body_steps(state, h, inertia, 1)


def rigid_body_orientation(orientation0: npt.ArrayLike, omega0_world: npt.ArrayLike,
                           inertia_body_principal: npt.ArrayLike, t: float,
                           steps: int = 200) -> RigidBodyState:
    """Orientation of a torque-free rigid body after ``t`` [s] (eq. 10, RK4 with ``steps`` steps).

    Args:
        orientation0: Initial world <- body orientation: a quaternion [w, x, y, z] or a 3x3 rotation
            whose columns are the body's principal axes.
        omega0_world: Initial angular velocity in world axes [rad/s].
        inertia_body_principal: Principal moments of inertia about the CoM [kg m^2] (body axes).
        t: Flight time [s] (≥ 0).
        steps: Number of RK4 steps (the quaternion is renormalised after each).
    """
    o = np.asarray(orientation0, dtype=float)
    if o.shape == (3, 3):
        q = matrix_to_quat(o)
    elif o.shape == (4,):
        q = o / np.linalg.norm(o)
    else:
        raise ImpactError(f"orientation0 must be a quaternion (4,) or a rotation (3, 3), got {o.shape}")
    if not np.isfinite(q).all():
        raise ImpactError("orientation0 is not finite")
    inertia = _vec3("inertia_body_principal", inertia_body_principal)
    if np.any(inertia <= 0):
        raise ImpactError(f"principal inertia {inertia.tolist()} must be > 0")
    t = _scalar("t", t)
    if t < 0:
        raise ImpactError(f"t = {t} must be >= 0")
    steps = int(steps)
    if steps < 1:
        raise ImpactError(f"steps = {steps} must be >= 1")
    w_body = quat_to_matrix(q).T @ _vec3("omega0_world", omega0_world)
    x = np.concatenate([q, w_body])
    x = free_body_steps(x, t / steps, inertia, steps)
    q = x[:4] if x[0] >= 0 else -x[:4]
    R = quat_to_matrix(q)
    return RigidBodyState(q, R, x[4:].copy(), R @ x[4:])
