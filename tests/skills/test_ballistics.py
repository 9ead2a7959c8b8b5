"""Ballistics of the toss skill: eq. 9 against its closed form, eq. 10 against conservation laws."""

import numpy as np
import pytest

from impactctl.errors import ImpactError, UnreachableTarget
from impactctl.skills.ballistics import (
    G,
    ballistic_state,
    landing,
    landing_time,
    landing_times,
    matrix_to_quat,
    orientation_error,
    quat_multiply,
    quat_to_matrix,
    rigid_body_orientation,
)


def test_ballistic_state_is_the_closed_form():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p0, v0, t = rng.normal(size=3), rng.normal(size=3) * 2, rng.uniform(0, 2)
        p, v = ballistic_state(p0, v0, t)
        expect = np.array([v0[0] * t + p0[0], v0[1] * t + p0[1], -0.5 * G * t**2 + v0[2] * t + p0[2]])  # eq. 9
        np.testing.assert_allclose(p, expect, atol=1e-14)
        np.testing.assert_allclose(v, v0 + np.array([0, 0, -G * t]), atol=1e-14)
    ps, vs = ballistic_state([0, 0, 1], [1, 0, 0], np.array([0.0, 0.5]))
    assert ps.shape == (2, 3) and vs.shape == (2, 3)


def test_landing_is_the_descending_crossing():
    # Thrown up from below the target: crosses it twice, landing is the second (descending) crossing.
    p0, v0, zt = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.5, 4.0]), 0.5
    t = landing_time(p0, v0, zt)
    disc = v0[2] ** 2 + 2 * G * (p0[2] - zt)
    assert t == pytest.approx((v0[2] + np.sqrt(disc)) / G, abs=1e-15)
    L = landing(p0, v0, zt)
    assert L.position[2] == pytest.approx(zt, abs=1e-12)
    assert L.velocity[2] == pytest.approx(-np.sqrt(disc), abs=1e-12) and L.velocity[2] < 0
    np.testing.assert_allclose(L.position[:2], v0[:2] * t, atol=1e-14)


def test_no_landing_when_the_height_is_never_reached():
    assert landing_time([0, 0, 0], [1, 0, 1.0], 1.0) is None  # apex 0.051 m
    assert landing_time([0, 0, 0], [1, 0, -1.0], 0.1) is None  # below it, going down
    assert landing_time([0, 0, 0], [0, 0, 0.0], 0.0) is None  # grazing: not a crossing
    with pytest.raises(UnreachableTarget) as exc:
        landing([0, 0, 0], [1, 0, 1.0], 1.0)
    assert exc.value.closest[2] == pytest.approx(1.0 / (2 * G))
    with pytest.raises(ImpactError):
        landing_time([0, 0, np.nan], [0, 0, 0], 0.0)


def test_vectorised_landing_times_match_the_scalar_one():
    rng = np.random.default_rng(1)
    p0, v0 = rng.normal(size=(200, 3)), rng.normal(size=(200, 3)) * 3
    ts = landing_times(p0, v0, 0.2)
    for p, v, t in zip(p0, v0, ts, strict=True):
        ref = landing_time(p, v, 0.2)
        assert (ref is None and np.isnan(t)) or t == pytest.approx(ref, abs=1e-14)


def test_torque_free_body_conserves_energy_and_angular_momentum():
    rng = np.random.default_rng(2)
    inertia = np.array([0.0013, 0.0021, 0.0026])
    R0 = quat_to_matrix(rng.normal(size=4))
    w0 = rng.normal(size=3) * 3
    L0 = R0 @ (inertia * (R0.T @ w0))
    E0 = 0.5 * (R0.T @ w0) @ (inertia * (R0.T @ w0))
    for t in (0.1, 0.4, 1.0):
        s = rigid_body_orientation(R0, w0, inertia, t, steps=400)
        L = s.rotation @ (inertia * s.omega_body)
        E = 0.5 * s.omega_body @ (inertia * s.omega_body)
        np.testing.assert_allclose(L, L0, atol=1e-9)
        assert E == pytest.approx(E0, rel=1e-9)
        np.testing.assert_allclose(s.rotation.T @ s.rotation, np.eye(3), atol=1e-12)
    # Converged in the step count (RK4: error ~ h^4).
    a = rigid_body_orientation(R0, w0, inertia, 1.0, steps=200).rotation
    b = rigid_body_orientation(R0, w0, inertia, 1.0, steps=800).rotation
    assert np.abs(a - b).max() < 1e-8


def test_symmetric_body_spins_about_a_fixed_axis():
    axis = np.array([0.0, 0.6, 0.8])
    s = rigid_body_orientation(np.eye(3), 2.0 * axis, [1e-3, 1e-3, 1e-3], 0.7, steps=100)
    theta = 1.4
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K
    np.testing.assert_allclose(s.rotation, R, atol=1e-10)


def test_quaternion_helpers_round_trip_and_eq_11():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-12)
        np.testing.assert_allclose(orientation_error(q, q), 0.0, atol=1e-15)
        r = rng.normal(size=4)
        r /= np.linalg.norm(r)
        e = orientation_error(q, r)  # |e_o|^2 = sin^2(theta/2) = (3 - tr(R_d R^T)) / 4
        Rd, Ra = quat_to_matrix(q), quat_to_matrix(r)
        assert e @ e == pytest.approx((3 - np.trace(Rd @ Ra.T)) / 4, abs=1e-12)
        np.testing.assert_allclose(quat_to_matrix(quat_multiply(q, r)), Rd @ Ra, atol=1e-12)


# ------------------------------------------------------------------ landing dispersion (toss_dispersion)
def _held_then_free(p0: np.ndarray, v0: np.ndarray, a: np.ndarray, eps: float, z: float) -> np.ndarray:
    """Landing of an object held on a motion of constant acceleration ``a`` for ``eps`` s, then free (eq. 9)."""
    return landing(p0 + v0 * eps + 0.5 * a * eps**2, v0 + a * eps, z).position


def test_dispersion_kernel_is_the_finite_difference_of_the_ballistics():
    from impactctl.skills.toss_dispersion import landing_dispersion, speed_sensitivity

    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(30):
        p0 = np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 0.6)])
        v0 = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 1.5)])
        a_m, a_p = rng.normal(0.0, 8.0, 3), rng.normal(0.0, 8.0, 3)
        z = rng.uniform(-0.2, 0.2)
        d = landing_dispersion(p0, v0, z, a_m, a_p)
        fd_after = (_held_then_free(p0, v0, a_p, h, z) - _held_then_free(p0, v0, a_p, 0.0, z)) / h
        fd_before = (_held_then_free(p0, v0, a_m, 0.0, z) - _held_then_free(p0, v0, a_m, -h, z)) / h
        np.testing.assert_allclose(d.sensitivity_after[:2], fd_after[:2], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(d.sensitivity_before[:2], fd_before[:2], rtol=1e-4, atol=1e-5)
        assert d.sensitivity_after[2] == 0.0 and abs(fd_after[2]) < 1e-9  # landing is on the plane z
        speed = float(np.linalg.norm(landing(p0, v0, z).velocity))
        fd_speed = (np.linalg.norm(landing(p0 + v0 * h + 0.5 * a_p * h**2, v0 + a_p * h, z).velocity)
                    - np.linalg.norm(landing(p0 - v0 * h + 0.5 * a_p * h**2, v0 - a_p * h, z).velocity)) / (2 * h)
        t_l = landing_time(p0, v0, z)
        assert speed_sensitivity(v0, G * t_l - v0[2], a_p) == pytest.approx(fd_speed / speed, rel=1e-4, abs=1e-5)


def test_a_release_along_free_fall_does_not_move_the_landing():
    from impactctl.skills.toss_dispersion import landing_dispersion

    gravity = np.array([0.0, 0.0, -G])
    d = landing_dispersion([0.5, 0.0, 0.5], [1.0, 0.4, 0.8], 0.1, gravity, gravity)
    np.testing.assert_allclose(d.std_per_s, 0.0, atol=1e-12)
    held = landing_dispersion([0.5, 0.0, 0.5], [1.0, 0.4, 0.8], 0.1, np.zeros(3), np.zeros(3))
    assert held.horizontal_std_m(0.01) > 0.005  # a tool moving uniformly is not free fall


def test_dispersion_std_matches_monte_carlo_of_the_two_sided_release():
    from impactctl.skills.toss_dispersion import landing_dispersion

    p0, v0, z = np.array([0.4, 0.1, 0.45]), np.array([1.1, -0.6, 0.9]), 0.05
    a_m, a_p = np.array([6.0, -2.0, 3.0]), np.array([-9.0, 7.0, -4.0])
    sigma = 0.004
    d = landing_dispersion(p0, v0, z, a_m, a_p)
    eps = np.random.default_rng(2).normal(0.0, sigma, 20000)
    points = np.array([_held_then_free(p0, v0, a_p if e > 0 else a_m, e, z) for e in eps])
    np.testing.assert_allclose(points.std(axis=0)[:2], d.std_m(sigma)[:2], rtol=0.03)
    np.testing.assert_allclose(points.mean(axis=0)[:2] - _held_then_free(p0, v0, a_p, 0.0, z)[:2],
                               d.mean_per_s[:2] * sigma, atol=3e-4)
    assert d.horizontal_std_m(sigma) == pytest.approx(float(np.linalg.norm(points.std(axis=0)[:2])), rel=0.03)


def test_curve_quadrature_has_the_two_sided_kernel_as_its_first_order_limit():
    from impactctl.skills.toss_dispersion import curve_std, landing_dispersion

    p0, v0, z = np.array([0.4, 0.1, 0.45]), np.array([1.1, -0.6, 0.9]), 0.05
    a_m, a_p = np.array([6.0, -2.0, 3.0]), np.array([-9.0, 7.0, -4.0])
    d = landing_dispersion(p0, v0, z, a_m, a_p)
    offsets = np.linspace(-0.08, 0.08, 81)
    curve = np.array([_held_then_free(p0, v0, a_p if e > 0 else a_m, e, z) for e in offsets])
    for sigma in (0.001, 0.003):
        np.testing.assert_allclose(curve_std(offsets, curve, sigma)[:2], d.std_m(sigma)[:2], rtol=0.03)


def _free_body_step_arrays(state: np.ndarray, h: float, inertia: np.ndarray) -> np.ndarray:
    """The reference: one RK4 step of eq. 10 in array form (k = state + h/2 k_i, ...), renormalised."""
    from impactctl.skills.ballistics import _free_body_rhs

    k1 = _free_body_rhs(state, inertia)
    k2 = _free_body_rhs(state + 0.5 * h * k1, inertia)
    k3 = _free_body_rhs(state + 0.5 * h * k2, inertia)
    k4 = _free_body_rhs(state + h * k3, inertia)
    x = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    x[:4] /= np.linalg.norm(x[:4])
    return x


def test_free_body_path_is_the_array_form_step_by_step_to_the_bit():
    from impactctl.skills.ballistics import free_body_path, free_body_steps

    rng = np.random.default_rng(4)
    for _ in range(40):
        q = rng.normal(size=4)
        state = np.concatenate([q / np.linalg.norm(q), rng.normal(size=3) * 6])
        inertia = rng.uniform(1e-4, 3e-3, 3)
        hs = rng.uniform(1e-3, 1e-2, 12)
        path = free_body_path(state, hs.tolist(), inertia)
        x = state.copy()
        for k, h in enumerate(hs):
            x = _free_body_step_arrays(x, float(h), inertia)
            assert np.array_equal(path[k], x)
        assert np.array_equal(free_body_steps(state, float(hs[0]), inertia, 5),
                              free_body_path(state, [float(hs[0])] * 5, inertia)[-1])


def test_quats_to_matrices_is_quat_to_matrix_per_row_to_the_bit():
    from impactctl.skills.ballistics import quats_to_matrices

    Q = np.random.default_rng(5).normal(size=(50, 4))
    R = quats_to_matrices(Q)
    assert R.shape == (50, 3, 3)
    for q, r in zip(Q, R, strict=True):
        assert np.array_equal(r, quat_to_matrix(q))
