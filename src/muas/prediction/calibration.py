"""Validation-calibrated uncertainty for any predictor."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muas.prediction.base import Forecast, Predictor, Wrapper, rmse_per_step
from muas.types import FloatArray


@dataclass(frozen=True)
class Calibrated(Wrapper):
    """``inner``'s forecasts with the RMSE(t) measured on validation windows."""

    inner: Predictor
    step_rmse: FloatArray
    """Shape (H,): per-axis validation RMSE at each step, metres."""

    def forecast(self, history: FloatArray) -> Forecast:
        raw = self.inner.forecast(history)
        rmse = np.broadcast_to(self.step_rmse, raw.rmse.shape).copy()
        return Forecast(mean=raw.mean, rmse=rmse, covariance=raw.covariance)


def calibrate(predictor: Predictor, history: FloatArray, future: FloatArray) -> Calibrated:
    """Measure ``predictor``'s RMSE(t) on validation windows and attach it."""
    return Calibrated(predictor, rmse_per_step(predictor.forecast(history).mean, future))
