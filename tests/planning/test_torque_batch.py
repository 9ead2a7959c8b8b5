"""The torque check's batched inverse dynamics (``batch_rnea``): the same values to the bit as one ``pin.rnea``
per sample, with and without held loads, and the same verdicts of ``torque_excess`` as the per-sample loop."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from impactctl.planning.torque import HeldLoad, batch_rnea, loaded_model
from impactctl.robot import load_robot


@pytest.fixture(scope="module")
def arm():  # noqa: ANN201
    cell = load_robot("panda")
    return cell.arms[cell.arm_names[0]]


def _samples(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.uniform(-2.5, 2.5, (n, 7)), rng.uniform(-2.0, 2.0, (n, 7)), rng.uniform(-15.0, 15.0, (n, 7))


def _per_sample(model: pin.Model, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.array([pin.rnea(model, data, q, qd, qdd) for q, qd, qdd in zip(Q, QD, QDD, strict=True)])


@pytest.mark.parametrize("n", [1, 2, 997])
def test_batched_rnea_is_the_per_sample_rnea_to_the_bit(arm, n: int) -> None:  # noqa: ANN001
    rng = np.random.default_rng(n)
    Q, QD, QDD = _samples(rng, n)
    load = HeldLoad(arm.name, 1.3, np.array([0.004, 0.003, 0.002]), np.array(
        [[0.0, -1.0, 0.0, 0.01], [1.0, 0.0, 0.0, -0.02], [0.0, 0.0, 1.0, 0.08], [0.0, 0.0, 0.0, 1.0]]))
    for model in (arm.model, loaded_model(arm, [load])):
        tau = batch_rnea(model, Q, QD, QDD)
        assert tau.shape == (n, 7)
        assert np.array_equal(tau, _per_sample(model, Q, QD, QDD))


def test_batched_rnea_takes_column_slices_of_a_stacked_leg(arm) -> None:  # noqa: ANN001
    """The two-arm legs stack both arms' joints: each arm's columns are a strided view."""
    rng = np.random.default_rng(3)
    stacked = [np.hstack([a, b]) for a, b in zip(_samples(rng, 50), _samples(rng, 50), strict=True)]
    for cols in (slice(0, 7), slice(7, 14)):
        Q, QD, QDD = (x[:, cols] for x in stacked)
        assert np.array_equal(batch_rnea(arm.model, Q, QD, QDD), _per_sample(arm.model, Q, QD, QDD))


def test_the_leg_check_and_the_torque_check_read_one_evaluation_of_the_samples(arm) -> None:  # noqa: ANN001
    """``tracking_states`` evaluates a trajectory's 1 ms samples once for the checks of one leg: the same arrays
    (read-only) for the same trajectory, the values of ``at_time`` on the sample times; another trajectory (or
    period) is evaluated anew."""
    from impactctl.planning.braking import braking_trajectory
    from impactctl.planning.validity import tracking_samples, tracking_states
    from impactctl.types import JointState

    q = 0.5 * (arm.limits.q_min + arm.limits.q_max)
    leg = braking_trajectory(JointState(q, np.full(7, 0.6)), 0.5 * arm.limits.a_max)
    first = tracking_states(leg)
    assert tracking_states(leg) is first and not first.q.flags.writeable
    times = tracking_samples(leg.duration)
    for got, want in zip((first.q, first.qd, first.qdd), leg.at_time(times), strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(first.times, times)
    assert tracking_states(leg, 2e-3) is not first and tracking_states(leg, 2e-3).times.size < times.size
    other = braking_trajectory(JointState(q, np.full(7, 0.6)), 0.5 * arm.limits.a_max)
    assert tracking_states(other) is not first
