"""The control-rate Kalman tracker: convergence on a known track, a proper covariance."""

from __future__ import annotations

import numpy as np
import pytest

from muas.safety import KalmanTracker, kalman_trackers


def _fly(tracker: KalmanTracker, velocity: np.ndarray, sigma: float, steps: int, seed: int):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    start = np.array([100.0, -50.0, 300.0])
    estimates = []
    for k in range(steps):
        truth = start + velocity * (0.1 * k)
        estimates.append(tracker.update(truth + rng.normal(0.0, sigma, 3)))
    return np.array(estimates), start + velocity * (0.1 * (steps - 1))


def test_a_noise_free_straight_track_is_followed_exactly() -> None:
    velocity = np.array([40.0, -10.0, 2.0])
    tracker = KalmanTracker(0.1, 0.0)
    estimates, last = _fly(tracker, velocity, 0.0, 300, seed=0)
    np.testing.assert_allclose(estimates[-1, :3], last, atol=1e-6)
    np.testing.assert_allclose(estimates[-1, 3:], velocity, atol=1e-4)


def test_steady_state_on_a_noisy_straight_track() -> None:
    velocity = np.array([50.0, 0.0, 0.0])
    sigma = 2.0
    errors = []
    for seed in range(20):
        tracker = KalmanTracker(0.1, sigma)
        estimates, last = _fly(tracker, velocity, sigma, 400, seed)
        errors.append(np.concatenate([estimates[-1, :3] - last, estimates[-1, 3:] - velocity]))
    errors_arr = np.array(errors)
    # Filtering beats the raw measurement (σ = 2 m per axis) and the velocity settles.
    assert np.sqrt(np.mean(errors_arr[:, :3] ** 2)) < sigma
    assert np.sqrt(np.mean(errors_arr[:, 3:] ** 2)) < 3.0
    # The filter's own velocity variance is consistent with the errors (within 3×).
    predicted = np.trace(tracker.velocity_covariance) / 3
    measured = np.mean(errors_arr[:, 3:] ** 2)
    assert predicted / 3 < measured < predicted * 3


def test_the_covariance_is_symmetric_positive_definite_and_settles() -> None:
    tracker = KalmanTracker(0.1, 1.0, jerk_sigma=3.0)
    previous = None
    for k in range(600):
        tracker.update(np.array([20.0 * 0.1 * k, 0.0, 300.0]))
        p = tracker.covariance
        np.testing.assert_allclose(p, p.T, atol=1e-12)
        assert np.linalg.eigvalsh(p).min() > 0
        if k == 598:
            previous = p.copy()
    assert previous is not None
    np.testing.assert_allclose(tracker.covariance, previous, rtol=1e-6)
    w = tracker.velocity_covariance
    assert w.shape == (3, 3)
    assert np.linalg.eigvalsh(w).min() > 0


def test_the_factory_makes_independent_trackers() -> None:
    make = kalman_trackers(0.1, 1.0, 3.0)
    a, b = make(), make()
    a.update(np.zeros(3))
    a.update(np.ones(3))
    assert not b.started
    assert a is not b


@pytest.mark.parametrize("known_velocity", [True, False])
def test_start_with_a_known_state(known_velocity: bool) -> None:
    tracker = KalmanTracker(0.1, 1.0)
    velocity = np.array([20.0, 0.0, 0.0]) if known_velocity else None
    tracker.start(np.array([0.0, 0.0, 300.0]), velocity)
    assert tracker.started
    expected_var = 1.0 if known_velocity else 100.0**2
    assert tracker.velocity_covariance[0, 0] == pytest.approx(expected_var)
