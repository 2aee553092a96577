"""The networks' input representations and the Min-Max scaler."""

from __future__ import annotations

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.prediction.representation import (
    MIN_SPEED_M_PER_STEP,
    MinMaxScaler,
    SpeedNormalised,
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


@pytest.mark.parametrize("name", ["absolute", "track", "speed", "ctr-residual"])
def test_targets_map_back_to_the_future(name: str) -> None:
    rng = np.random.default_rng(1)
    history = np.cumsum(rng.normal(0, 30, (8, 10, 3)), axis=1)
    future = history[:, -1:] + np.cumsum(rng.normal(0, 30, (8, 20, 3)), axis=1)
    representation = fit_representation(name, history, future)  # type: ignore[arg-type]
    outputs = representation.targets(history, future)
    np.testing.assert_allclose(representation.positions(history, outputs), future, atol=1e-9)
    restored = representation_from_dict(representation.to_dict())
    np.testing.assert_allclose(restored.positions(history, outputs), future, atol=1e-9)


@pytest.mark.parametrize("name", ["absolute", "track", "speed", "ctr-residual"])
def test_metres_turn_output_errors_into_position_errors(name: str) -> None:
    # The displacement loss measures output errors in metres: for every
    # representation, |(y1 - y2) * metres| is the distance between the positions.
    rng = np.random.default_rng(4)
    history = np.cumsum(rng.normal(0, 30, (6, 10, 3)), axis=1)
    future = history[:, -1:] + np.cumsum(rng.normal(0, 30, (6, 20, 3)), axis=1)
    other = future + rng.normal(0, 50, future.shape)
    representation = fit_representation(name, history, future)  # type: ignore[arg-type]
    gap = representation.targets(history, future) - representation.targets(history, other)
    distance = np.linalg.norm(gap * representation.metres(history), axis=-1)
    np.testing.assert_allclose(distance, np.linalg.norm(future - other, axis=-1), rtol=1e-9)


def test_a_ctr_residual_network_that_outputs_zero_is_ctr() -> None:
    from muas.prediction.kinematic import ConstantTurnRate

    history = np.stack([_turn(60.0, 3.0, 40.0, (0.0, 0.0, 300.0))[:10]])
    noisy = history + np.random.default_rng(2).normal(0, 5, history.shape)
    representation = fit_representation("ctr-residual", noisy, noisy)
    ctr = ConstantTurnRate().forecast(noisy).mean
    positions = representation.positions(noisy, np.zeros((1, 20, 3)))
    np.testing.assert_allclose(positions, ctr, atol=1e-9)
    # The inputs are the speed representation's (four channels).
    assert representation.inputs(noisy).shape == (1, 9, 4)


def test_track_outputs_are_relative_to_the_last_sample() -> None:
    # A history along east: the track frame is ENU itself, so outputs are the
    # future minus the last history sample, divided by the scales.
    history = np.zeros((1, 10, 3))
    history[0, :, 0] = np.arange(10) * 50.0
    future = history[:, -1:] + np.array([[[50.0, 10.0, 2.0]]]) * np.arange(1, 21)[None, :, None]
    representation = TrackAligned((2.0, 4.0, 8.0))
    expected = (future - history[:, -1:]) / np.array([2.0, 4.0, 8.0])
    np.testing.assert_allclose(representation.targets(history, future), expected, atol=1e-9)


def _turn(
    speed: float, rate_deg: float, heading_deg: float, start: tuple[float, ...]
) -> np.ndarray:
    """30 samples (1 s) of a coordinated turn at ``speed`` m/s, ``rate_deg`` °/s."""
    heading = np.radians(heading_deg + rate_deg * np.arange(30))
    steps = speed * np.stack([np.cos(heading), np.sin(heading), np.full(30, 0.05)], axis=-1)
    return np.asarray(start) + np.cumsum(steps, axis=0)


def test_speed_inputs_are_the_same_turn_at_any_speed_and_heading() -> None:
    # A 3 deg/s turn flown by a glider (25 m/s), GA (60 m/s) and an airliner (130 m/s),
    # each somewhere else and on another heading: the same first three channels.
    paths = np.stack(
        [
            _turn(25.0, 3.0, 10.0, (0.0, 0.0, 500.0)),
            _turn(60.0, 3.0, 200.0, (4e3, -2e3, 900.0)),
            _turn(130.0, 3.0, -75.0, (-9e3, 7e3, 3000.0)),
        ]
    )
    history, future = paths[:, :10], paths[:, 10:]
    representation = SpeedNormalised.fit(history, future)
    inputs = representation.inputs(history)
    assert inputs.shape == (3, 9, 4)
    np.testing.assert_allclose(inputs[1, :, :3], inputs[0, :, :3], atol=1e-6)
    np.testing.assert_allclose(inputs[2, :, :3], inputs[0, :, :3], atol=1e-6)
    # The speed channel tells them apart (standardised log speed, constant in a window).
    speed = inputs[:, :, 3]
    assert np.all(np.ptp(speed, axis=1) == 0)
    assert speed[0, 0] < speed[1, 0] < speed[2, 0]
    # The same outputs give each aircraft its own turn, scaled by its speed.
    outputs = representation.targets(history[:1], future[:1]).repeat(3, axis=0)
    np.testing.assert_allclose(representation.positions(history, outputs), future, atol=1e-6)


def test_speed_of_a_hovering_target_is_floored() -> None:
    history = np.zeros((1, 10, 3))
    representation = SpeedNormalised(0.0, 1.0)
    inputs = representation.inputs(history)
    assert np.all(np.isfinite(inputs))
    np.testing.assert_allclose(inputs[0, 0, 3], np.log(MIN_SPEED_M_PER_STEP))


def test_an_unknown_representation_is_refused() -> None:
    with pytest.raises(MuasInputError, match="unknown representation 'polar'"):
        fit_representation("polar", np.zeros((1, 10, 3)), np.zeros((1, 20, 3)))  # type: ignore[arg-type]
