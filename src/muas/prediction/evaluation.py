"""Table 2: ADE, FDE and RMSE of every predictor per maneuver class, on held-out windows."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from muas.data.table import TrajectoryTable
from muas.data.windows import Split, Windows, make_windows
from muas.errors import MuasInputError
from muas.prediction.base import Predictor, error_metrics
from muas.prediction.registry import PREDICTORS
from muas.types import FloatArray


def held_out_ids(table: TrajectoryTable, split: Split) -> list[str]:
    """Trajectories to evaluate on, with no leakage from training.

    The model's test split where the table holds it (the same dataset), else
    every trajectory of the table that the model did not train or select on.
    """
    ids = table.traj_ids
    test = [i for i in ids if i in set(split.test)]
    if test:
        return test
    seen = set(split.train) | set(split.val)
    unseen = [i for i in ids if i not in seen]
    if not unseen:
        raise MuasInputError("every trajectory of the data was used to train this model")
    return unseen


def noisy(history: FloatArray, sigma_m: float, seed: int) -> FloatArray:
    """Histories with N(0, sigma²) position noise on every sample (seeded)."""
    if sigma_m <= 0:
        return history
    rng = np.random.default_rng(seed)
    noise: FloatArray = history + rng.normal(0.0, sigma_m, history.shape)
    return noise


def forecast_all(predictors: Mapping[str, Predictor], history: FloatArray) -> dict[str, FloatArray]:
    """Mean forecasts (n, H, 3) of every predictor, in Table 2 order."""
    ordered = [n for n in PREDICTORS if n in predictors] + [
        n for n in predictors if n not in PREDICTORS
    ]
    return {name: predictors[name].forecast(history).mean for name in ordered}


def table2(forecasts: Mapping[str, FloatArray], windows: Windows) -> pd.DataFrame:
    """Rows ``maneuver, metric, model, value, n``.

    ``average`` is the mean of the class values, as in the paper's Table 2.
    """
    labels = windows.maneuvers.astype(str)
    classes = sorted(set(labels)) if any(labels) else [""]
    rows = []
    for model, predicted in forecasts.items():
        per_class = {}
        for label in classes:
            mask = labels == label
            per_class[label] = error_metrics(predicted[mask], windows.future[mask])
        for label, metrics in per_class.items():
            name = label or "all"
            for metric in ("ADE", "FDE", "RMSE"):
                rows.append((name, metric, model, getattr(metrics, metric.lower()), metrics.n))
        for metric in ("ADE", "FDE", "RMSE"):
            values = [getattr(m, metric.lower()) for m in per_class.values()]
            total = sum(m.n for m in per_class.values())
            rows.append(("average", metric, model, float(np.mean(values)), total))
    return pd.DataFrame(rows, columns=["maneuver", "metric", "model", "value", "n"])


Z68 = 0.9944578832097535
"""Half-width of the central 68 % interval of a unit Gaussian."""
Z95 = 1.959963984540054
"""Half-width of the central 95 % interval of a unit Gaussian."""


def interval_coverage(
    predictors: Mapping[str, Predictor],
    history: FloatArray,
    future: FloatArray,
    spread: str = "averaged",
) -> pd.DataFrame:
    """Share of per-axis errors inside the forecasts' nominal 68 % and 95 % intervals.

    The intervals are :meth:`Forecast.half_width`: ±z·rmse(t) with the Gaussian z, or
    with a per-window spread model's own multipliers (its standardised validation
    errors' quantiles). 0.68 and 0.95 when calibrated. ``nll`` is the mean Gaussian
    negative log-likelihood of the per-axis errors with σ = rmse (lower is better: it
    rewards a spread that is right for each window, not only on average). ``spread``
    labels the rows.
    """
    rows = []
    for name, predictor in predictors.items():
        forecast = predictor.forecast(history)
        error = np.abs(forecast.mean - future)
        sigma = np.maximum(forecast.rmse, 1e-9)[..., None]
        nll = 0.5 * np.log(2 * np.pi) + np.log(sigma) + 0.5 * (error / sigma) ** 2
        inside = {level: error <= forecast.half_width(level)[..., None] for level in (0.68, 0.95)}
        rows.append(
            (
                name,
                spread,
                float(inside[0.68].mean()),
                float(inside[0.95].mean()),
                float(inside[0.95][:, -1].mean()),
                float(nll.mean()),
            )
        )
    return pd.DataFrame(
        rows,
        columns=["model", "spread", "coverage_68", "coverage", "coverage_last_step", "nll"],
    )


def evaluation_windows(
    table: TrajectoryTable, split: Split, history: int, horizon: int, step_s: float
) -> Windows:
    """Held-out windows of ``table`` at the model's step."""
    return make_windows(table, history, horizon, step_s, ids=held_out_ids(table, split))
