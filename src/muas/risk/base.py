"""The risk-estimator contract."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from muas.risk.tdc import FloatArray, RiskEstimate


@runtime_checkable
class RiskEstimator(Protocol):
    """Turns two forecasts with uncertainty into collision probabilities.

    Paths are (P, S, 3) metres: index 0 the position now, then the forecast
    steps; RMSE is (P, S) per-axis metres (0 now, or the tracking error).
    """

    @property
    def name(self) -> str: ...

    def estimate(
        self,
        path_a: FloatArray,
        rmse_a: FloatArray,
        path_b: FloatArray,
        rmse_b: FloatArray,
        rng: np.random.Generator,
    ) -> RiskEstimate: ...
