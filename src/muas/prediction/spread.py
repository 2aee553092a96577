"""Per-forecast uncertainty: a spread for each window, not one RMSE(t) for all.

One averaged RMSE(t) is too wide for an aircraft that has flown straight and
level for the whole history and too narrow for one that is turning hard (the
time-aligned TDC probabilities are under-confident below 0.4 and over-confident
above 0.7 with it, docs/risk.md). A :class:`SpreadModel` predicts each window's
per-axis error variance at every step from what the history shows:

    log var_i(t) = θ(t) · [1, log(φ_k(history_i) + floor_k)]

with the features φ of :data:`SPREAD_FEATURES` (the squared horizontal speed,
horizontal acceleration, vertical speed and the fit residual of the history),
θ fitted per step by maximising the Gaussian likelihood of the predictor's own
validation errors (convex in θ), and each regressor clipped to the range seen in
the fit. A last per-step factor sets the nominal 95 % interval to hold 95 % of
the validation errors (``target = "coverage"``, the default), since the errors
are heavier-tailed than a Gaussian even after conditioning. The model is
predictor-agnostic and costs one small matrix product per forecast.

Intervals. Because of those tails a Gaussian of the right variance puts far more
than 68 % of the errors inside ±1σ (77–91 % on real and encounter-model traffic).
The fit therefore also stores, per step, the quantiles of the standardised
validation errors |e|/σ at the levels of :data:`INTERVAL_LEVELS`
(``interval_z``): the published 68 % interval is ±interval_z[t, 0.68]·σ (0.3σ to
1σ, by predictor and step), the 95 % one ±1.96σ after the coverage rescale. The TDC cones and the
planner use σ itself (the variance), not these quantiles.

This is a post-hoc heteroscedastic model (a regression of the error variance on
features of the input), chosen over a Gaussian-NLL head of the networks because
it serves the physical predictors that fly in the loop without a model
directory as well as the networks, and needs no retraining.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from muas.prediction.base import Forecast, Predictor, Wrapper
from muas.types import FloatArray

SPREAD_FEATURES = ("bias", "speed", "acceleration", "climb", "residual")
"""Feature names, in order: 1; horizontal speed²; horizontal acceleration²;
vertical speed²; mean squared residual of a quadratic fit (noise and erratic
motion). Speeds per predictor step (m/step), accelerations per step²."""

SpreadTarget = Literal["rms", "coverage"]

INTERVAL_LEVELS = (0.68, 0.95)
"""The central-interval levels a fitted spread model carries its own multipliers for."""

_Z95 = 1.959963984540054


@lru_cache(maxsize=16)
def _quadratic_fit(length: int) -> tuple[FloatArray, FloatArray]:
    """Design (L, 3) and pseudo-inverse (3, L) of a least-squares quadratic per axis,
    position = c0 + c1·t + c2·t² with t = 0 at the last sample (read-only, cached)."""
    steps = np.arange(length, dtype=float) - (length - 1)
    design = np.column_stack([np.ones(length), steps, steps**2])
    pinv = np.linalg.pinv(design)
    design.flags.writeable = False
    pinv.flags.writeable = False
    return design, pinv


def spread_features(history: FloatArray) -> FloatArray:
    """Features of :data:`SPREAD_FEATURES` for each window, shape (n, 5).

    Args:
        history: (n, L, 3) positions, metres, one row per predictor step (L ≥ 3).
    """
    windows = np.asarray(history, dtype=float)
    if windows.ndim == 2:
        windows = windows[None]
    design, pinv = _quadratic_fit(windows.shape[1])
    coefficients = np.einsum("kl,nld->nkd", pinv, windows)  # (n, 3, 3)
    velocity = coefficients[:, 1]  # m/step at the last sample
    acceleration = 2.0 * coefficients[:, 2]  # m/step²
    fitted = np.einsum("lk,nkd->nld", design, coefficients)
    residual = np.mean((windows - fitted) ** 2, axis=(1, 2))
    return np.column_stack(
        [
            np.ones(len(windows)),
            np.sum(velocity[:, :2] ** 2, axis=1),
            np.sum(acceleration[:, :2] ** 2, axis=1),
            velocity[:, 2] ** 2,
            residual,
        ]
    )


_FLOORS = np.array([0.25, 0.01, 0.01, 1.0])
"""Added to the speed², acceleration², climb² and residual features before the
logarithm (0.5 m/step, 0.1 m/step², 0.1 m/step, 1 m): a hovering or parked
aircraft still has a finite log-feature."""


def log_features(history: FloatArray) -> FloatArray:
    """Regressors of the log-variance: 1 and the logarithm of each feature, (n, 5)."""
    features = spread_features(history)
    return np.column_stack([features[:, 0], np.log(features[:, 1:] + _FLOORS)])


@dataclass(frozen=True)
class SpreadModel:
    """Per-window, per-step error spread from features of the history.

    log var_i(t) = θ(t) · [1, log(φ_k(history_i) + floor_k)]: a power law in each
    feature, so the variance is positive and scales as the data say (CV's error
    grows with the acceleration, everyone's with the speed)."""

    coefficients: FloatArray
    """Shape (H, K): θ(t) per step and regressor (:func:`log_features`)."""
    scale: FloatArray
    """Shape (H,): a last per-step factor on the spread (1 for ``target = "rms"``)."""
    target: SpreadTarget = "rms"
    """What the fit matches on validation: the Gaussian likelihood alone (``rms``), or
    also the 95 % interval's coverage (``coverage``)."""
    low: FloatArray | None = None
    """Shape (K,): the smallest regressors seen in the fit; a window's are clipped to
    [low, high] so that the power law never extrapolates beyond its data (a model fitted
    on clean histories meets noisy ones, slow aircraft meet airliners)."""
    high: FloatArray | None = None
    """Shape (K,): the largest regressors seen in the fit."""
    interval_z: FloatArray | None = None
    """Shape (H, len(:data:`INTERVAL_LEVELS`)): per step, the multiplier of the spread
    whose ± interval held that share of the standardised validation errors (their
    empirical quantiles; a Gaussian's would be 0.994 and 1.960). None: Gaussian ones."""

    @property
    def horizon(self) -> int:
        return int(self.coefficients.shape[0])

    def spread(self, history: FloatArray, regressors: FloatArray | None = None) -> FloatArray:
        """Per-axis spread (standard deviation) of each window's forecast, (n, H), metres.

        ``regressors``: :func:`log_features` of ``history`` where the caller has them (two
        models of one history share them), else computed here."""
        if regressors is None:
            regressors = log_features(history)
        if self.low is not None and self.high is not None:
            regressors = np.clip(regressors, self.low, self.high)
        log_variance = regressors @ self.coefficients.T  # (n, H)
        result: FloatArray = np.exp(0.5 * log_variance) * self.scale[None, :]
        return result

    def to_dict(self) -> dict[str, Any]:
        return {
            "features": list(SPREAD_FEATURES),
            "form": "log-linear",
            "coefficients": self.coefficients.tolist(),
            "scale": self.scale.tolist(),
            "target": self.target,
            "low": None if self.low is None else self.low.tolist(),
            "high": None if self.high is None else self.high.tolist(),
            "interval_levels": list(INTERVAL_LEVELS),
            "interval_z": None if self.interval_z is None else self.interval_z.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SpreadModel:
        """Read :meth:`to_dict`'s output.

        Raises:
            ValueError: other features or form than this version's, or inconsistent shapes.
        """
        if list(data.get("features", [])) != list(SPREAD_FEATURES) or data.get("form") != (
            "log-linear"
        ):
            raise ValueError(
                f"spread model {data.get('form')!r} with features {data.get('features')} is "
                f"not this version's log-linear {list(SPREAD_FEATURES)}"
            )
        coefficients = np.asarray(data["coefficients"], dtype=float)
        scale = np.asarray(data["scale"], dtype=float)
        if coefficients.ndim != 2 or coefficients.shape[1] != len(SPREAD_FEATURES):
            raise ValueError(f"spread coefficients have shape {coefficients.shape}")
        if scale.shape != (coefficients.shape[0],):
            raise ValueError(f"spread scale has shape {scale.shape}, not ({len(coefficients)},)")
        target = data.get("target", "rms")
        if target not in ("rms", "coverage"):
            raise ValueError(f"unknown spread target {target!r}")
        bounds = [
            None if data.get(key) is None else np.asarray(data[key], dtype=float)
            for key in ("low", "high")
        ]
        for bound in bounds:
            if bound is not None and bound.shape != (coefficients.shape[1],):
                raise ValueError(f"spread bounds have shape {bound.shape}")
        interval_z = None
        if data.get("interval_z") is not None:  # older models have none: Gaussian intervals
            if [float(v) for v in data.get("interval_levels", [])] != list(INTERVAL_LEVELS):
                raise ValueError(
                    f"spread interval levels {data.get('interval_levels')} are not "
                    f"{list(INTERVAL_LEVELS)}"
                )
            interval_z = np.asarray(data["interval_z"], dtype=float)
            if interval_z.shape != (coefficients.shape[0], len(INTERVAL_LEVELS)):
                raise ValueError(f"spread interval multipliers have shape {interval_z.shape}")
        return cls(coefficients, scale, target, bounds[0], bounds[1], interval_z)


def _fit_log_linear(
    regressors: FloatArray, squared: FloatArray, iterations: int = 50
) -> FloatArray:
    """θ (H, K) maximising the Gaussian likelihood of per-axis errors with log var = X θ.

    The negative log-likelihood Σ_i x_i·θ + s_i exp(−x_i·θ) (s_i the window's mean
    squared per-axis error) is convex in θ: damped Newton, all steps at once.
    """
    n, k = regressors.shape
    horizon = squared.shape[1]
    theta = np.zeros((horizon, k))
    theta[:, 0] = np.log(np.maximum(squared.mean(axis=0), 1e-12))
    ridge = 1e-6 * n * np.eye(k)

    def loss(t: FloatArray) -> FloatArray:
        eta = regressors @ t.T  # (n, H)
        result: FloatArray = np.sum(eta + squared * np.exp(-np.minimum(eta, 700)), axis=0)
        return result

    current = loss(theta)
    for _ in range(iterations):
        eta = regressors @ theta.T
        weight = squared * np.exp(-np.clip(eta, -700, 700))  # (n, H)
        gradient = (regressors.T @ (1.0 - weight)).T  # (H, K)
        hessian = np.einsum("ni,nj,nh->hij", regressors, regressors, weight) + ridge
        step = np.linalg.solve(hessian, gradient[..., None])[..., 0]
        length = np.ones(horizon)
        for _ in range(30):  # backtracking per step of the horizon
            trial = theta - length[:, None] * step
            new = loss(trial)
            worse = new > current + 1e-12 * np.abs(current)
            if not worse.any():
                break
            length = np.where(worse, 0.5 * length, length)
        theta, current = trial, np.minimum(new, current)
        if np.max(np.abs(length[:, None] * step)) < 1e-8:
            break
    return theta


SpreadAxes = Literal["all", "horizontal", "vertical"]
"""Which error components a spread model is fitted to: every axis (one per-axis spread),
the two horizontal ones, or the vertical one."""

_AXES: dict[str, slice] = {"all": slice(0, 3), "horizontal": slice(0, 2), "vertical": slice(2, 3)}


def fit_spread(
    history: FloatArray,
    future: FloatArray,
    predicted: FloatArray,
    target: SpreadTarget = "coverage",
    axes: SpreadAxes = "all",
) -> SpreadModel:
    """Fit a :class:`SpreadModel` to a predictor's errors on validation windows.

    Args:
        history: (n, L, 3) the windows' histories, metres.
        future: (n, H, 3) what happened.
        predicted: (n, H, 3) the predictor's forecasts of ``future``.
        target: ``rms`` maximises the Gaussian likelihood; ``coverage`` then rescales
            each step so that ±1.96 spread holds 95 % of the per-axis errors.
        axes: the error components fitted (``all``; ``horizontal`` and ``vertical`` for
            a forecast that gives the two apart, :attr:`Forecast.vertical_rmse`).

    Raises:
        ValueError: fewer windows than 10 per regressor, or mismatched shapes.
    """
    regressors = log_features(history)
    error = np.asarray(predicted, dtype=float) - np.asarray(future, dtype=float)
    if error.ndim != 3 or error.shape[0] != regressors.shape[0]:
        raise ValueError(f"errors of shape {error.shape} do not match {len(regressors)} histories")
    if axes not in _AXES:
        raise ValueError(f"unknown spread axes {axes!r} ({', '.join(_AXES)})")
    error = error[..., _AXES[axes]]
    needed = 10 * regressors.shape[1]
    if len(regressors) < needed:
        raise ValueError(
            f"{len(regressors)} validation windows are too few to fit a spread model "
            f"(at least {needed})"
        )
    squared = np.mean(error**2, axis=2)  # (n, H): per-axis mean squared error
    horizon = squared.shape[1]
    low, high = regressors.min(axis=0), regressors.max(axis=0)
    theta = _fit_log_linear(regressors, squared)
    model = SpreadModel(theta, np.ones(horizon), "rms", low, high)
    scale = np.ones(horizon)
    if target == "coverage":
        quantile = _standardised_quantiles(model.spread(history), error, (0.95,))[:, 0]
        scale = quantile / _Z95
    model = SpreadModel(theta, scale, target, low, high)
    interval_z = _standardised_quantiles(model.spread(history), error, INTERVAL_LEVELS)
    return SpreadModel(theta, scale, target, low, high, interval_z)


def _standardised_quantiles(
    spread: FloatArray, error: FloatArray, levels: tuple[float, ...]
) -> FloatArray:
    """Per step, the quantiles (H, len(levels)) of |error| / spread over windows and axes:
    the multipliers whose ± intervals held those shares of the errors."""
    horizon = spread.shape[1]
    standardised = np.abs(error) / np.maximum(spread, 1e-9)[..., None]  # (n, H, 3)
    flat = standardised.transpose(1, 0, 2).reshape(horizon, -1)
    result: FloatArray = np.quantile(flat, levels, axis=1).T
    return result


@dataclass(frozen=True)
class WithSpread(Wrapper):
    """``inner``'s forecasts with the per-window spread of ``model`` as their ``rmse``, and
    of ``vertical`` (where given) as their ``vertical_rmse`` (``model`` is then the
    horizontal one)."""

    inner: Predictor
    model: SpreadModel
    vertical: SpreadModel | None = None

    def forecast(self, history: FloatArray) -> Forecast:
        raw = self.inner.forecast(history)  # checks the history, and raises on a bad one
        windows = np.asarray(history, dtype=float)
        windows = (windows[None] if windows.ndim == 2 else windows)[:, -self.inner.history :]
        steps = raw.rmse.shape[1]
        features = log_features(windows)
        rmse = self.model.spread(windows, features)[:, :steps]
        vertical = (
            None if self.vertical is None else self.vertical.spread(windows, features)[:, :steps]
        )
        if self.model.interval_z is None:
            return Forecast(
                mean=raw.mean, rmse=rmse, covariance=raw.covariance, vertical_rmse=vertical
            )
        return Forecast(
            mean=raw.mean,
            rmse=rmse,
            covariance=raw.covariance,
            interval_levels=INTERVAL_LEVELS,
            interval_z=self.model.interval_z[:steps],
            vertical_rmse=vertical,
        )
