"""Many tracks at once: the same filter as one KalmanTracker per track."""

from __future__ import annotations

import numpy as np

from muas.safety import KalmanTracker
from muas.safety.fleet import AgeGains, BatchTracks, blend_near_term, turn_extrapolations
from muas.safety.tracking import turn_extrapolation


def test_batch_tracks_equal_one_kalman_tracker_per_track() -> None:
    # Tracks start, continue and drop at different steps; every state equals the state of
    # a KalmanTracker fed the same measurements of the same aircraft.
    rng = np.random.default_rng(3)
    steps, sigma = 120, 2.0
    tracks = BatchTracks(AgeGains(0.1, sigma, 3.0))
    singles: dict[tuple[int, int], KalmanTracker] = {}
    start = {(0, 1): 0, (0, 2): 10, (1, 2): 30, (2, 0): 0}
    stop = {(0, 1): 120, (0, 2): 80, (1, 2): 120, (2, 0): 50}
    for i in range(steps):
        keys = [key for key in start if start[key] <= i < stop[key]]
        truth = np.array([[50.0 * i * 0.1 + 100 * key[1], 3.0 * key[0], 300.0] for key in keys])
        z = truth + rng.normal(0, sigma, truth.shape)
        states = tracks.step(keys, z)
        for key in [k for k in singles if k not in keys]:
            del singles[key]
        for n, key in enumerate(keys):
            single = singles.setdefault(key, KalmanTracker(0.1, sigma, 3.0))
            single.update(z[n])
            np.testing.assert_allclose(states[n], single.state, atol=1e-9, rtol=0)
    assert len(tracks) == 2
    assert tracks.ages.tolist() == [120, 90]


def test_vectorised_turn_extrapolation_is_the_trackers() -> None:
    rng = np.random.default_rng(4)
    states = rng.normal(0, 1, (6, 9)) * np.array([100] * 3 + [40] * 3 + [3] * 3)
    states[0, 3:5] = 0.1  # too slow to turn: straight
    times = np.arange(0, 21, dtype=float)
    many = turn_extrapolations(states, times)
    for n in range(len(states)):
        np.testing.assert_allclose(many[n], turn_extrapolation(states[n], times), atol=1e-9)


def test_the_near_term_blend_fades_linearly() -> None:
    forecast = np.zeros((1, 11, 3))
    tracked = np.ones((1, 11, 3))
    blended = blend_near_term(forecast, tracked, 1.0, 5.0)
    np.testing.assert_allclose(blended[0, :, 0], [1, 0.8, 0.6, 0.4, 0.2, 0, 0, 0, 0, 0, 0])
    assert blend_near_term(forecast, tracked, 1.0, 0.0) is forecast
