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


# -- missing, delayed and gated measurements ------------------------------------------------

from muas.safety.tracking import CHI2_GATE_3DOF  # noqa: E402

VELOCITY = np.array([50.0, -10.0, 0.0])
START = np.array([0.0, 0.0, 300.0])


def _truth(t: float) -> np.ndarray:
    return START + VELOCITY * t


def test_the_tracker_coasts_through_a_5_s_gap_and_its_covariance_grows_then_shrinks() -> None:
    rng = np.random.default_rng(11)
    tracker = KalmanTracker(0.1, 2.0)
    for k in range(200):  # 20 s of 10 Hz measurements
        tracker.update(_truth(0.1 * k) + rng.normal(0.0, 2.0, 3))
    settled = np.trace(tracker.covariance[:3, :3])
    spreads = []
    for _ in range(50):  # a 5 s gap: predict only
        estimate = tracker.coast()
        spreads.append(np.trace(tracker.covariance[:3, :3]))
    assert np.all(np.diff(spreads) > 0)
    assert spreads[-1] > 20 * settled
    # The track is extrapolated through the gap, its error inside the filter's own 3σ.
    assert np.linalg.norm(estimate[:3] - _truth(24.9)) < 3 * np.sqrt(spreads[-1])
    assert tracker.counts.coasted == 50
    after = []
    for k in range(250, 280):
        tracker.update(_truth(0.1 * k) + rng.normal(0.0, 2.0, 3))
        after.append(np.trace(tracker.covariance[:3, :3]))
    assert after[0] < spreads[-1] / 4
    assert after[-1] < 2 * settled


def test_a_nan_measurement_is_a_missing_one() -> None:
    a, b = KalmanTracker(0.1, 1.0), KalmanTracker(0.1, 1.0)
    for k in range(30):
        a.update(_truth(0.1 * k))
        b.update(_truth(0.1 * k))
    np.testing.assert_array_equal(a.update(np.array([np.nan, 0.0, 0.0])), b.coast())
    assert a.counts.nonfinite == 1
    assert np.all(np.isfinite(a.state))


def test_the_gate_rejects_a_300_m_outlier_and_accepts_normal_reports() -> None:
    rng = np.random.default_rng(12)
    tracker = KalmanTracker(0.1, 2.0, gate=CHI2_GATE_3DOF)
    for k in range(300):
        tracker.update(_truth(0.1 * k) + rng.normal(0.0, 2.0, 3))
    assert tracker.counts.rejected == 0
    assert tracker.counts.fused == 300
    coasted = KalmanTracker(0.1, 2.0)
    coasted.state, coasted.covariance, coasted.started = tracker.state, tracker.covariance, True
    expected = coasted.coast()
    estimate = tracker.update(_truth(30.0) + np.array([300.0, 0.0, 0.0]))
    assert tracker.counts.rejected == 1
    np.testing.assert_allclose(estimate, expected)
    # Normal reports after it are fused again.
    for k in range(301, 320):
        tracker.update(_truth(0.1 * k) + rng.normal(0.0, 2.0, 3))
    assert tracker.counts.rejected == 1
    assert np.linalg.norm(tracker.state[:3] - _truth(31.9)) < 3.0


def test_the_gate_with_adsb_noise_and_latency() -> None:
    rng = np.random.default_rng(13)
    sigmas = (37.8, 37.8, 23.0)
    tracker = KalmanTracker(0.1, 2.0, measurement_sigmas_m=sigmas, gate=CHI2_GATE_3DOF)
    for k in range(601):  # 60 s; a report every 1 s valid 0.8 s before it arrives
        t = 0.1 * k
        if k % 10 == 8:
            tracker.update(_truth(t - 0.8) + rng.normal(0.0, sigmas), age_s=0.8)
        else:
            tracker.coast()
    assert tracker.counts.rejected == 0
    assert tracker.counts.fused == 60
    # With σ_h = 37.8 m the innovation's σ is about 50 m: the gate (√21.1 σ ≈ 230 m) takes
    # a 500 m outlier out, not a 300 m one whatever the track's own error.
    tracker.update(_truth(60.1 - 0.8) + np.array([0.0, 500.0, 0.0]), age_s=0.8)
    assert tracker.counts.rejected == 1


def test_a_delayed_report_is_fused_at_its_time_of_validity() -> None:
    # Noise-free reports at 1 Hz, each valid 1 s before it arrives: fused as current they
    # would lag 50 m; fused at their time of validity the estimate now is the truth now.
    tracker = KalmanTracker(0.1, 1.0)
    for k in range(400):
        t = 0.1 * k
        if k % 10 == 0 and k >= 10:
            estimate = tracker.update(_truth(t - 1.0), age_s=1.0)
        else:
            estimate = tracker.coast()
    assert np.linalg.norm(estimate[:3] - _truth(39.9)) < 1.0
    np.testing.assert_allclose(estimate[3:], VELOCITY, atol=0.5)
    # A report older than the last fused one is not fused.
    before = tracker.state.copy()
    tracker.update(_truth(30.0), age_s=10.0)
    assert tracker.counts.stale == 1
    assert np.linalg.norm(tracker.state[:3] - before[:3]) < 10.0


def test_a_persistent_jump_restarts_the_track_after_four_rejections() -> None:
    tracker = KalmanTracker(0.1, 2.0, gate=CHI2_GATE_3DOF)
    for k in range(100):
        tracker.update(_truth(0.1 * k))
    jump = np.array([0.0, 500.0, 0.0])
    for k in range(100, 104):
        tracker.update(_truth(0.1 * k) + jump)
    assert tracker.counts.rejected == 3
    assert tracker.counts.restarts == 1
    # Restarted from a straight line through the four rejected measurements.
    assert np.linalg.norm(tracker.state[:3] - (_truth(10.3) + jump)) < 1e-6
    np.testing.assert_allclose(tracker.state[3:6], VELOCITY, atol=1e-6)


def test_an_outlier_the_gate_let_through_does_not_spoil_the_track_for_good() -> None:
    # ADS-B at 1 Hz: after two rejected outliers the coasted track's gate is wide enough to
    # let the third in; the honest reports after it are then rejected, and the restart
    # from them (not from the spoiled velocity) brings the track back.
    rng = np.random.default_rng(14)
    sigmas = (37.8, 37.8, 23.0)
    tracker = KalmanTracker(0.1, 2.0, measurement_sigmas_m=sigmas, gate=CHI2_GATE_3DOF)
    offset = np.array([-105.0, -461.0, 0.0])
    for k in range(901):
        t = 0.1 * k
        if k % 10 == 0:
            outlier = offset if 300 <= k <= 320 else 0.0
            tracker.update(_truth(t) + outlier + rng.normal(0.0, sigmas))
        else:
            tracker.coast()
    assert tracker.counts.rejected >= 2
    assert np.linalg.norm(tracker.state[:3] - _truth(90.0)) < 60.0
    np.testing.assert_allclose(tracker.state[3:6], VELOCITY, atol=15.0)


def _frozen_flight(tracker: KalmanTracker, every: int) -> list[float]:
    """Reports every ``every`` steps for 30 s, frozen (the last one repeated) from 10 to
    15 s; the velocity error (m/s) at the end of the freeze, and the position error at
    15 and 30 s (m)."""
    rng = np.random.default_rng(3)
    frozen = None
    errors = []
    for k in range(301):
        t = 0.1 * k
        if k % every:
            tracker.coast()
        else:
            report = _truth(t) + rng.normal(0.0, 2.0, 3)
            if 100 <= k <= 150:
                frozen = report if frozen is None else frozen
                report = frozen
            tracker.update(report)
        if k == 150:
            errors.append(float(np.linalg.norm(tracker.state[3:6] - VELOCITY)))
        if k in (150, 300):
            errors.append(float(np.linalg.norm(tracker.state[:3] - _truth(t))))
    return errors


@pytest.mark.parametrize("sensor", ["white", "adsb"])
def test_frozen_reports_are_set_aside_and_the_track_keeps_its_velocity(sensor: str) -> None:
    # A stuck transponder re-sends its last position for 5 s. Fused, the repeats pull the
    # velocity towards zero and the gate's restart fits a parked aircraft through them;
    # set aside, the track coasts on its velocity (drifting with its acceleration estimate).
    every = 1 if sensor == "white" else 10
    checked = KalmanTracker(0.1, 2.0, gate=CHI2_GATE_3DOF)
    velocity_error, freeze_error, final_error = _frozen_flight(checked, every)
    assert checked.counts.repeated == (50 if sensor == "white" else 5)
    assert checked.counts.restarts == 0
    assert velocity_error < 10.0
    assert freeze_error < 40.0
    assert final_error < 5.0
    fused = KalmanTracker(0.1, 2.0, gate=CHI2_GATE_3DOF, repeat_motion_m=None)
    velocity_fused, freeze_fused, _ = _frozen_flight(fused, every)
    assert fused.counts.repeated == 0
    assert velocity_fused > 3 * velocity_error
    assert freeze_fused > 3 * freeze_error


def test_a_hovering_aircraft_measured_without_noise_is_not_a_frozen_one() -> None:
    tracker = KalmanTracker(0.1, 0.0)
    hover = np.array([10.0, 20.0, 100.0])
    for _ in range(50):
        tracker.update(hover)
    assert tracker.counts.repeated == 0
    assert tracker.counts.fused == 50
    np.testing.assert_allclose(tracker.state[:3], hover, atol=1e-9)


def test_the_repeat_check_can_be_switched_off() -> None:
    tracker = KalmanTracker(0.1, 2.0, repeat_motion_m=None)
    for k in range(50):
        tracker.update(_truth(0.1 * min(k, 20)))
    assert tracker.counts.repeated == 0
    assert tracker.counts.fused == 50
