"""Per-window spread: fitted on one set, right on another; the priors; bad input."""

from __future__ import annotations

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.prediction.base import Forecast
from muas.prediction.kinematic import ConstantVelocity
from muas.prediction.priors import PRIOR_RMSE_M, physical_predictor
from muas.prediction.spread import (
    INTERVAL_LEVELS,
    SPREAD_FEATURES,
    SpreadModel,
    WithSpread,
    fit_spread,
)

Z95 = 1.959963984540054


def _world(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Straight histories at 5–80 m/step whose futures deviate from the CV forecast by
    Gaussian errors with a standard deviation proportional to speed × step."""
    speed = rng.uniform(5, 80, n)
    heading = rng.uniform(0, 2 * np.pi, n)
    t = np.arange(-9, 21, dtype=float)
    direction = np.stack([np.sin(heading), np.cos(heading), np.zeros(n)], axis=-1)
    paths = speed[:, None, None] * t[None, :, None] * direction[:, None, :]
    sigma = 0.02 * speed[:, None] * np.arange(1, 21)[None, :]  # (n, H)
    future = paths[:, 10:] + rng.normal(size=(n, 20, 3)) * sigma[..., None]
    return paths[:, :10], future, sigma


def test_spread_fitted_on_validation_holds_on_test_and_follows_each_window() -> None:
    rng = np.random.default_rng(0)
    val_history, val_future, _ = _world(4000, rng)
    test_history, test_future, test_sigma = _world(4000, rng)
    cv = ConstantVelocity()
    model = fit_spread(val_history, val_future, cv.forecast(val_history).mean)
    forecast = WithSpread(cv, model).forecast(test_history)
    error = np.abs(forecast.mean - test_future)
    coverage = float((error <= Z95 * forecast.rmse[..., None]).mean())
    assert 0.94 <= coverage <= 0.96
    # Each window's own spread, not an average: within 10 % of the truth on the median,
    # where one averaged RMSE(t) is off by a factor 2 for the slowest and fastest.
    ratio = forecast.rmse / test_sigma
    assert abs(float(np.median(ratio)) - 1.0) < 0.1
    speed = np.linalg.norm(test_history[:, -1] - test_history[:, -2], axis=1)
    slow, fast = np.argmin(speed), np.argmax(speed)
    assert forecast.rmse[fast, -1] > 0.5 * speed[fast] / speed[slow] * forecast.rmse[slow, -1]


def test_intervals_of_heavy_tailed_errors_hold_68_and_95_percent() -> None:
    # Errors as real forecasts make them: most windows predicted well, one in ten (a turn
    # that starts after the history) five times worse. A Gaussian of the right variance
    # holds far more than 68 % inside ±1σ; the model's own multipliers hold the nominal.
    rng = np.random.default_rng(5)
    sets = []
    for _ in range(2):
        history, future, _ = _world(4000, rng)
        wild = rng.random(len(history)) < 0.1
        cv_mean = ConstantVelocity().forecast(history).mean
        future = cv_mean + (future - cv_mean) * np.where(wild, 5.0, 1.0)[:, None, None]
        sets.append((history, future, cv_mean))
    (val_history, val_future, val_mean), (test_history, test_future, _) = sets
    model = fit_spread(val_history, val_future, val_mean)
    assert model.interval_z is not None
    assert model.interval_z.shape == (20, len(INTERVAL_LEVELS))
    forecast = WithSpread(ConstantVelocity(), model).forecast(test_history)
    error = np.abs(forecast.mean - test_future)
    inside = {
        level: float((error <= forecast.half_width(level)[..., None]).mean())
        for level in INTERVAL_LEVELS
    }
    assert 0.66 <= inside[0.68] <= 0.70
    assert 0.94 <= inside[0.95] <= 0.96
    gaussian = Forecast(forecast.mean, forecast.rmse)  # the same spread, Gaussian multipliers
    assert float((error <= gaussian.half_width(0.68)[..., None]).mean()) > 0.75
    # The 95 % multiplier is the Gaussian's where the fit rescaled the spread to 95 %.
    np.testing.assert_allclose(model.interval_z[:, 1], Z95, rtol=1e-6)
    assert np.all(model.interval_z[:, 0] < 0.9)
    with pytest.raises(MuasInputError, match="interval level"):
        forecast.half_width(1.0)


def test_spread_is_positive_for_a_parked_aircraft_and_round_trips() -> None:
    rng = np.random.default_rng(1)
    history, future, _ = _world(500, rng)
    model = fit_spread(history, future, ConstantVelocity().forecast(history).mean, target="rms")
    parked = np.zeros((1, 10, 3))
    spread = model.spread(parked)
    assert spread.shape == (1, 20)
    assert np.all(np.isfinite(spread))
    assert np.all(spread > 0)
    again = SpreadModel.from_dict(model.to_dict())
    np.testing.assert_array_equal(again.spread(history), model.spread(history))
    assert again.target == "rms"
    assert model.interval_z is not None
    np.testing.assert_array_equal(again.interval_z, model.interval_z)  # type: ignore[arg-type]
    # A model stored before the interval multipliers existed: Gaussian intervals.
    older = {k: v for k, v in model.to_dict().items() if not k.startswith("interval")}
    forecast = WithSpread(ConstantVelocity(), SpreadModel.from_dict(older)).forecast(history)
    assert forecast.interval_z is None
    np.testing.assert_allclose(forecast.half_width(0.95), Z95 * forecast.rmse)


def test_spread_refuses_bad_input() -> None:
    rng = np.random.default_rng(2)
    history, future, _ = _world(20, rng)
    with pytest.raises(ValueError, match="20 validation windows are too few"):
        fit_spread(history, future, future)
    with pytest.raises(ValueError, match="do not match"):
        fit_spread(history, future[:5], future[:5])
    stored = SpreadModel(np.zeros((20, len(SPREAD_FEATURES))), np.ones(20)).to_dict()
    with pytest.raises(ValueError, match="not this version's"):
        SpreadModel.from_dict({**stored, "features": ["bias", "speed"]})
    with pytest.raises(ValueError, match="scale has shape"):
        SpreadModel.from_dict({**stored, "scale": [1.0]})
    with pytest.raises(ValueError, match="interval multipliers have shape"):
        SpreadModel.from_dict({**stored, "interval_z": [[1.0, 2.0]]})
    with pytest.raises(ValueError, match="interval levels"):
        SpreadModel.from_dict({**stored, "interval_levels": [0.5], "interval_z": [[1.0]] * 20})


def test_per_window_prior_is_narrow_on_straight_flight_and_wide_in_a_turn() -> None:
    t = np.arange(10, dtype=float)
    straight = np.column_stack([50 * t, 0 * t, 300 + 0 * t])
    rate = np.radians(6.0)  # a 6 °/s turn at 50 m/s
    turn = np.column_stack(
        [50 / rate * np.sin(rate * t), 50 / rate * (1 - np.cos(rate * t)), 300 + 0 * t]
    )
    per_window = physical_predictor("ctr", "per-window")
    spread = per_window.forecast(np.stack([straight, turn])).rmse
    assert spread[0, -1] < spread[1, -1]
    # Straight and level, the prior averaged over maneuvering GA traffic is far too wide.
    assert spread[0, -1] < 0.5 * PRIOR_RMSE_M["ctr"][-1]
    averaged = physical_predictor("ctr").forecast(straight[None]).rmse
    np.testing.assert_allclose(averaged[0], PRIOR_RMSE_M["ctr"])
    with pytest.raises(MuasInputError, match="unknown spread 'wide'"):
        physical_predictor("ctr", "wide")  # type: ignore[arg-type]


def test_horizontal_and_vertical_spreads_fitted_apart_follow_each_axis() -> None:
    # Futures whose vertical error is a quarter of the horizontal one: the two fits give
    # each its own 95 % interval, where one per-axis spread is too wide vertically.
    rng = np.random.default_rng(3)
    val_history, val_future, _ = _world(4000, rng)
    test_history, test_future, _ = _world(4000, rng)
    cv = ConstantVelocity()
    flat = np.array([1.0, 1.0, 0.25])
    base_val, base_test = cv.forecast(val_history).mean, cv.forecast(test_history).mean
    val_future = base_val + (val_future - base_val) * flat
    test_future = base_test + (test_future - base_test) * flat
    horizontal = fit_spread(val_history, val_future, base_val, axes="horizontal")
    vertical = fit_spread(val_history, val_future, base_val, axes="vertical")
    forecast = WithSpread(cv, horizontal, vertical).forecast(test_history)
    assert forecast.vertical_rmse is not None
    error = np.abs(forecast.mean - test_future)
    inside_h = float((error[..., :2] <= Z95 * forecast.rmse[..., None]).mean())
    inside_v = float((error[..., 2] <= Z95 * forecast.vertical_rmse).mean())
    assert 0.94 <= inside_h <= 0.96
    assert 0.94 <= inside_v <= 0.96
    ratio = float(np.median(forecast.vertical_rmse / forecast.rmse))
    assert 0.2 < ratio < 0.3
    with pytest.raises(ValueError, match="unknown spread axes"):
        fit_spread(val_history, val_future, base_val, axes="up")  # type: ignore[arg-type]


def test_the_hv_prior_gives_a_vertical_spread_below_the_horizontal_one() -> None:
    t = np.arange(10, dtype=float)
    straight = np.column_stack([50 * t, 0 * t, 300 + 0 * t])
    forecast = physical_predictor("blend", "per-window-hv").forecast(straight[None])
    assert forecast.vertical_rmse is not None
    assert forecast.vertical_rmse.shape == forecast.rmse.shape == (1, 20)
    assert np.all(forecast.vertical_rmse[0, 5:] < forecast.rmse[0, 5:])
    # The horizontal spread is the horizontal one: at least the all-axes one at 20 s.
    all_axes = physical_predictor("blend", "per-window").forecast(straight[None]).rmse
    assert forecast.rmse[0, -1] > all_axes[0, -1]
    assert physical_predictor("blend", "per-window").forecast(straight[None]).vertical_rmse is None
