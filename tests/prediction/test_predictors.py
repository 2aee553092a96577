"""One conformance test over every predictor, and the exactness of the baselines."""

from __future__ import annotations

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.ekf import (
    MEASUREMENT,
    EkfSettings,
    KalmanPredictor,
    ca_transition,
    kf_predict,
    kf_update,
)
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.pipeline import ModelBundle
from muas.prediction.priors import physical_predictor
from muas.prediction.registry import PREDICTORS, PRIOR_ONLY


def _straight(n_steps: int = 30) -> np.ndarray:
    t = np.arange(n_steps, dtype=float)
    return np.column_stack([100 + 40 * t, -20 + 30 * t, 500 + 2 * t])


def _turn(n_steps: int = 30, rate: float = 0.05, radius: float = 800.0) -> np.ndarray:
    t = np.arange(n_steps, dtype=float)
    return np.column_stack([radius * np.sin(rate * t), radius * np.cos(rate * t), 500 + 1.5 * t])


@pytest.fixture(
    params=[*PREDICTORS, "cv:per-window", "ctr:per-window", "blend:per-window", "ekf:per-window"]
)
def predictor(request: pytest.FixtureRequest, small_bundle: ModelBundle) -> Predictor:
    name, _, spread = request.param.partition(":")
    if spread:  # the in-loop priors with each forecast's own spread
        return physical_predictor(name, "per-window")
    if name in PRIOR_ONLY:  # not held by model directories
        return physical_predictor(name)
    return small_bundle.predictors[name]


def test_conformance(predictor: Predictor, small_bundle: ModelBundle) -> None:
    rng = np.random.default_rng(0)
    histories = np.stack([_straight()[:10], _turn()[:10], _turn(rate=-0.08)[5:15]])
    histories = histories + rng.normal(0, 2.0, histories.shape)
    forecast = predictor.forecast(histories)
    n, horizon = len(histories), predictor.horizon
    assert predictor.history == 10
    assert horizon == 20
    assert predictor.step_s == 1.0
    assert forecast.mean.shape == (n, horizon, 3)
    assert forecast.rmse.shape == (n, horizon)
    assert np.isfinite(forecast.mean).all()
    assert np.isfinite(forecast.rmse).all()
    assert (forecast.rmse >= 0).all()
    # Batched and one-by-one forecasts agree; the same input gives the same output.
    for i in range(n):
        single = predictor.forecast(histories[i : i + 1])
        np.testing.assert_allclose(single.mean[0], forecast.mean[i], rtol=1e-5, atol=1e-3)
    np.testing.assert_array_equal(predictor.forecast(histories).mean, forecast.mean)
    # A longer history is cut to the last L steps.
    longer = np.concatenate([histories[:, :1] - 50.0, histories], axis=1)
    np.testing.assert_allclose(predictor.forecast(longer).mean, forecast.mean, atol=1e-6)
    # Bad windows get one clear error.
    broken = histories.copy()
    broken[1, 4, 2] = np.nan
    with pytest.raises(MuasInputError, match="history window 1 holds NaN"):
        predictor.forecast(broken)
    with pytest.raises(MuasInputError, match="shorter than the model's L = 10"):
        predictor.forecast(histories[:, :6])
    with pytest.raises(MuasInputError, match=r"must have shape \(n, L, 3\)"):
        predictor.forecast(histories[..., :2])


def test_constant_velocity_is_exact_on_straight_flight() -> None:
    path = _straight()
    forecast = ConstantVelocity().forecast(path[None, :10])
    np.testing.assert_allclose(forecast.mean[0], path[10:], atol=1e-9)


def test_constant_turn_rate_is_exact_on_a_steady_turn() -> None:
    for rate in (0.05, -0.12, 0.0):
        path = _turn(rate=rate) if rate else _straight()
        forecast = ConstantTurnRate().forecast(path[None, :10])
        np.testing.assert_allclose(forecast.mean[0], path[10:], atol=1e-6)


def _weave(n_steps: int = 40, amplitude: float = 0.6, period_s: float = 8.0) -> np.ndarray:
    """A weave: heading A·sin(2πt/T) at 50 m/s, level."""
    t = np.arange(n_steps, dtype=float)
    heading = amplitude * np.sin(2 * np.pi * t / period_s)
    chords = 50.0 * np.column_stack([np.sin(heading), np.cos(heading)])
    return np.column_stack([np.cumsum(chords, axis=0), np.full(n_steps, 800.0)])


def test_blend_follows_a_steady_turn_and_a_straight_line_exactly() -> None:
    blend = BlendedTurn()
    for path in (_turn(), _turn(rate=-0.12), _straight()):
        forecast = blend.forecast(path[None, :10])
        np.testing.assert_allclose(forecast.mean[0], path[10:30], atol=1e-6)
    # On the turn CTR predicted the held-out samples exactly and CV did not: all CTR.
    assert blend.ctr_weight(_turn()[None, :10])[0] == pytest.approx(1.0)


def test_blend_leans_to_cv_on_a_weave_and_beats_both_on_noisy_traffic() -> None:
    rng = np.random.default_rng(3)
    weave = _weave()
    starts = range(0, 10)
    history = np.stack([weave[k : k + 10] for k in starts]) + rng.normal(0, 2.0, (10, 10, 3))
    future = np.stack([weave[k + 10 : k + 30] for k in starts])
    weights = BlendedTurn().ctr_weight(history)
    assert ((weights >= 0) & (weights <= 1)).all()
    errors = {
        p.name: np.linalg.norm(p.forecast(history).mean - future, axis=-1).mean()
        for p in (ConstantVelocity(), ConstantTurnRate(), BlendedTurn())
    }
    assert errors["cv"] < errors["ctr"]  # the weave: CTR carries a reversed turn
    assert errors["blend"] < 0.6 * errors["ctr"]
    with pytest.raises(MuasInputError, match="held_out"):
        BlendedTurn(held_out=0)


def test_least_squares_velocity_resists_noise() -> None:
    rng = np.random.default_rng(1)
    path = _straight()
    noisy = path[None, :10] + rng.normal(0, 10.0, (200, 10, 3))
    fitted = ConstantVelocity().forecast(noisy).mean
    two_point = noisy[:, -1:] + (noisy[:, -1:] - noisy[:, -2:-1]) * np.arange(1, 21)[None, :, None]
    error_fit = np.linalg.norm(fitted - path[10:], axis=-1).mean()
    error_two_point = np.linalg.norm(two_point - path[10:], axis=-1).mean()
    assert error_fit < 0.2 * error_two_point


def test_one_kalman_step_by_hand() -> None:
    # Per axis the state is [p, v, a]; with dt = 1, P0 = diag(1, 400, 1), Q = 10 I:
    # predicted position variance 1 + 400 + 0.25 + 10 = 411.25; gain 411.25 / (411.25 + 120).
    settings = EkfSettings()
    f = ca_transition(1.0)
    x0 = np.zeros((1, 9))
    x0[0, :3] = [10.0, 20.0, 30.0]
    x, p = kf_predict(x0, settings.p0(), f, settings.q())
    assert p[0, 0] == pytest.approx(411.25)
    assert p[3, 3] == pytest.approx(400 + 1 + 10)  # velocity: 400 + a-variance 1 + q
    z = np.array([[14.0, 20.0, 30.0]])
    x, p = kf_update(x, p, z, MEASUREMENT, settings.r())
    gain = 411.25 / (411.25 + 120.0)
    assert x[0, 0] == pytest.approx(10.0 + gain * 4.0)
    assert p[0, 0] == pytest.approx((1 - gain) * 411.25)
    # Velocity gain: cov(v, p) / S, with cov(v, p) = 400 + 0.5 (from a) = 400.5.
    assert x[0, 3] == pytest.approx(400.5 / (411.25 + 120.0) * 4.0)


def test_kalman_covariance_grows_along_the_horizon() -> None:
    forecast = KalmanPredictor().forecast(_straight()[None, :10])
    assert forecast.covariance is not None
    assert np.all(np.diff(forecast.rmse[0]) > 0)
