"""ADE, FDE and RMSE on a case small enough to compute by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from muas.prediction.base import error_metrics, rmse_per_step


def _case() -> tuple[np.ndarray, np.ndarray]:
    """Two windows of two steps; truth at the origin, errors (3, 4, 0) and (6, 8, 0)."""
    truth = np.zeros((2, 2, 3))
    predicted = np.zeros((2, 2, 3))
    predicted[0, 0] = (3.0, 4.0, 0.0)  # window 0, step 1: 5 m off
    predicted[1, 1] = (6.0, 8.0, 0.0)  # window 1, step 2: 10 m off
    return predicted + 100.0, truth + 100.0  # the same errors anywhere


def test_error_metrics_by_hand() -> None:
    metrics = error_metrics(*_case())
    # Distances [[5, 0], [0, 10]]: ADE over all four, FDE over the last step.
    assert metrics.ade == pytest.approx((5 + 0 + 0 + 10) / 4)  # 3.75
    assert metrics.fde == pytest.approx((0 + 10) / 2)  # 5
    # Per-axis squares 9 + 16 + 36 + 64 = 125 over 2 windows x 2 steps x 3 axes.
    assert metrics.rmse == pytest.approx(math.sqrt(125 / 12))  # 3.23: below ADE
    assert metrics.n == 2


def test_rmse_per_step_by_hand() -> None:
    # Step 1: 9 + 16 = 25 over 2 windows x 3 axes; step 2: 36 + 64 = 100.
    np.testing.assert_allclose(rmse_per_step(*_case()), [math.sqrt(25 / 6), math.sqrt(100 / 6)])


def test_perfect_forecast_has_no_error() -> None:
    truth = np.random.default_rng(0).normal(0, 100, (4, 20, 3))
    metrics = error_metrics(truth, truth)
    assert (metrics.ade, metrics.fde, metrics.rmse) == (0.0, 0.0, 0.0)
