"""The networks' input representations and the Min-Max scaler."""

from __future__ import annotations

import numpy as np
import pytest

from muas.prediction.representation import (
    MinMaxScaler,
    TrackAligned,
    fit_representation,
    representation_from_dict,
)


def test_scaler_round_trip_and_range() -> None:
    values = np.random.default_rng(0).normal(0, 100, (50, 10, 3))
    scaler = MinMaxScaler.fit(values)
    scaled = scaler.transform(values)
    assert scaled.min() == pytest.approx(0.0)
    assert scaled.max() == pytest.approx(1.0)
    np.testing.assert_allclose(scaler.inverse(scaled), values)
    assert MinMaxScaler.from_dict(scaler.to_dict()) == scaler


@pytest.mark.parametrize("name", ["absolute", "track"])
def test_targets_map_back_to_the_future(name: str) -> None:
    rng = np.random.default_rng(1)
    history = np.cumsum(rng.normal(0, 30, (8, 10, 3)), axis=1)
    future = history[:, -1:] + np.cumsum(rng.normal(0, 30, (8, 20, 3)), axis=1)
    representation = fit_representation(name, history, future)  # type: ignore[arg-type]
    outputs = representation.targets(history, future)
    np.testing.assert_allclose(representation.positions(history, outputs), future, atol=1e-9)
    restored = representation_from_dict(representation.to_dict())
    np.testing.assert_allclose(restored.positions(history, outputs), future, atol=1e-9)


def test_track_outputs_are_relative_to_the_last_sample() -> None:
    # A history along east: the track frame is ENU itself, so outputs are the
    # future minus the last history sample, divided by the scales.
    history = np.zeros((1, 10, 3))
    history[0, :, 0] = np.arange(10) * 50.0
    future = history[:, -1:] + np.array([[[50.0, 10.0, 2.0]]]) * np.arange(1, 21)[None, :, None]
    representation = TrackAligned((2.0, 4.0, 8.0))
    expected = (future - history[:, -1:]) / np.array([2.0, 4.0, 8.0])
    np.testing.assert_allclose(representation.targets(history, future), expected, atol=1e-9)
