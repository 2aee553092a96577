"""The predictor contract: L past positions in, H future positions out, with uncertainty.

Every predictor works at its own step (default 1 s, see
:data:`muas.data.windows.DEFAULT_WINDOW`) and is batched over
aircraft: ``forecast(history)`` takes an array of shape (n, L, 3) in metres
ENU and returns a :class:`Forecast` whose ``mean`` has shape (n, H, 3) and
whose ``rmse`` has shape (n, H): the expected per-axis error at each future
step. A predictor calibrated on validation data reports the measured RMSE(t)
there; before calibration it reports its own model-based spread.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist
from typing import Protocol, runtime_checkable

import numpy as np

from muas.errors import MuasInputError
from muas.types import FloatArray


@dataclass(frozen=True)
class Forecast:
    """Predicted positions and their per-step uncertainty."""

    mean: FloatArray
    """Shape (n, H, 3): predicted positions, metres ENU."""
    rmse: FloatArray
    """Shape (n, H): expected per-axis RMS error at each step, metres."""
    covariance: FloatArray | None = None
    """Shape (n, H, 3, 3) where the predictor has one (EKF, EKF-LSTM), else ``None``."""
    interval_levels: tuple[float, ...] = ()
    """Central-interval levels (e.g. 0.68, 0.95) with their own multipliers of ``rmse`` in
    ``interval_z``; other levels use the Gaussian's."""
    interval_z: FloatArray | None = None
    """Shape (H, len(interval_levels)): the per-axis interval at level p and step t is
    ±interval_z[t, p]·rmse (a spread model's quantiles of its standardised validation
    errors, which are heavier-tailed than a Gaussian's); None: Gaussian multipliers."""
    vertical_rmse: FloatArray | None = None
    """Shape (n, H): expected vertical RMS error at each step, metres, where the predictor
    gives one apart (``rmse`` is then the horizontal per-axis one); None: ``rmse`` for
    every axis."""

    def half_width(self, level: float) -> FloatArray:
        """Half-width (n, H) of the per-axis central interval at ``level`` (in (0, 1)), m."""
        if not 0.0 < level < 1.0:
            raise MuasInputError(f"interval level must be in (0, 1), got {level}")
        for index, known in enumerate(self.interval_levels):
            if self.interval_z is not None and abs(known - level) < 1e-9:
                result: FloatArray = self.rmse * self.interval_z[None, : self.rmse.shape[1], index]
                return result
        z = float(NormalDist().inv_cdf(0.5 + level / 2.0))
        gaussian: FloatArray = self.rmse * z
        return gaussian


@runtime_checkable
class Predictor(Protocol):
    """Forecasts H positions from L past ones (SPEC §4)."""

    @property
    def name(self) -> str:
        """Model name (``cv``, ``lstm``, ...)."""
        ...

    @property
    def history(self) -> int:
        """L: history length in steps."""
        ...

    @property
    def horizon(self) -> int:
        """H: forecast length in steps."""
        ...

    @property
    def step_s(self) -> float:
        """The predictor's own time step, seconds."""
        ...

    def forecast(self, history: FloatArray) -> Forecast:
        """Forecast from ``history`` of shape (n, L, 3); see :class:`Forecast`."""
        ...


class Wrapper:
    """Base of predictors that wrap another (``inner``): name, history, horizon and step
    are the inner predictor's; a subclass changes only what ``forecast`` returns."""

    inner: Predictor

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def history(self) -> int:
        return self.inner.history

    @property
    def horizon(self) -> int:
        return self.inner.horizon

    @property
    def step_s(self) -> float:
        return self.inner.step_s


def check_history(history: FloatArray, length: int, name: str) -> FloatArray:
    """Validate a batch of history windows; returns it as float64 (n, L, 3).

    Raises:
        MuasInputError: wrong shape, too short, or not finite (naming the window).
    """
    array = np.asarray(history, dtype=float)
    if array.ndim == 2:
        array = array[None]
    if array.ndim != 3 or array.shape[2] != 3:
        raise MuasInputError(f"{name}: history must have shape (n, L, 3), got {array.shape}")
    if array.shape[1] < length:
        raise MuasInputError(
            f"{name}: history of {array.shape[1]} steps is shorter than the model's L = {length}"
        )
    bad = ~np.isfinite(array).all(axis=(1, 2))
    if bad.any():
        raise MuasInputError(
            f"{name}: history window {int(np.flatnonzero(bad)[0])} holds NaN or infinite positions"
        )
    return array[:, -length:]


@dataclass(frozen=True)
class ErrorMetrics:
    """Displacement errors of forecasts against truth, metres (paper §3.1.2)."""

    ade: float
    """Mean Euclidean error over all steps and windows."""
    fde: float
    """Mean Euclidean error at the last step."""
    rmse: float
    """Root of the mean squared per-axis error (as the paper's RMSE, which can be below ADE)."""
    n: int


def error_metrics(predicted: FloatArray, truth: FloatArray) -> ErrorMetrics:
    """ADE, FDE and RMSE of ``predicted`` vs ``truth``, both (n, H, 3)."""
    error = np.asarray(predicted) - np.asarray(truth)
    distance = np.linalg.norm(error, axis=-1)
    return ErrorMetrics(
        ade=float(distance.mean()),
        fde=float(distance[:, -1].mean()),
        rmse=float(np.sqrt(np.mean(error**2))),
        n=int(error.shape[0]),
    )


def rmse_per_step(predicted: FloatArray, truth: FloatArray) -> FloatArray:
    """Per-axis RMS error at each step, shape (H,): the TDC's radius function."""
    error = np.asarray(predicted) - np.asarray(truth)
    result: FloatArray = np.sqrt(np.mean(error**2, axis=(0, 2)))
    return result
