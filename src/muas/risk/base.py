"""The risk-estimator contract and what every estimator shares.

An estimator (:class:`RiskEstimator`) turns two forecasts with uncertainty
into a :class:`RiskEstimate`; both muas estimators (the TDC of
:mod:`muas.risk.tdc` and the sampled reference of :mod:`muas.risk.reference`)
validate their input with :func:`check_pair` and build their estimate from
the per-start conflict probabilities with :meth:`RiskEstimate.from_probabilities`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from muas.errors import MuasInputError
from muas.types import FloatArray


def standard_error(p: FloatArray, n: int) -> FloatArray:
    """Binomial standard error √(p(1−p)/n)."""
    result: FloatArray = np.sqrt(np.clip(p * (1 - p), 0.0, None) / n)
    return result


def joint(p_by_start: FloatArray, se_by_start: FloatArray) -> tuple[FloatArray, FloatArray]:
    """P_total = 1 − Π(1 − p) over the last axis, with its delta-method standard error."""
    survive = 1.0 - p_by_start
    total = 1.0 - np.prod(survive, axis=-1)
    others = np.prod(survive, axis=-1, keepdims=True) / np.where(survive > 0, survive, 1.0)
    others = np.where(survive > 0, others, 0.0)
    se = np.sqrt(np.sum((others * se_by_start) ** 2, axis=-1))
    return total, se


@dataclass(frozen=True)
class RiskEstimate:
    """Collision probabilities of a batch of aircraft pairs."""

    p_step: FloatArray
    """(P,): P_c of the cones starting now."""
    p_total: FloatArray
    """(P,): joint probability over the next k steps."""
    se_step: FloatArray
    """(P,): Monte Carlo standard error of ``p_step``."""
    se_total: FloatArray
    """(P,): standard error of ``p_total`` (delta method for the product,
    binomial for a joint event)."""
    p_by_start: FloatArray
    """(P, k): P_c of the cones starting 0..k−1 steps ahead."""
    alert: NDArray[np.bool_]
    """(P,): ``p_total`` above the alert threshold."""

    @classmethod
    def from_probabilities(
        cls,
        p_by_start: FloatArray,
        trials: int,
        alert_threshold: float,
        p_total: FloatArray | None = None,
    ) -> RiskEstimate:
        """The estimate from Monte Carlo P_c (P, k) of cones starting 0..k−1 steps ahead.

        Args:
            p_by_start: conflict probabilities, each the share of ``trials`` trials.
            trials: Monte Carlo trials behind each probability (for the standard errors).
            alert_threshold: alert where P_total exceeds this.
            p_total: (P,) the joint probability measured as one event over the
                same ``trials`` (binomial standard error); ``None``: the
                product 1 − Π(1 − P_c) (:func:`joint`).
        """
        se = standard_error(p_by_start, trials)
        if p_total is None:
            total, se_total = joint(p_by_start, se)
        else:
            total = np.asarray(p_total, dtype=float)
            se_total = standard_error(total, trials)
        return cls(
            p_step=p_by_start[:, 0],
            p_total=total,
            se_step=se[:, 0],
            se_total=se_total,
            p_by_start=p_by_start,
            alert=total > alert_threshold,
        )


def check_path(path: FloatArray, rmse: FloatArray, name: str) -> tuple[FloatArray, FloatArray]:
    """Validate a forecast path (..., S, 3) and its RMSE: (..., S) per axis, or (..., S, 2)
    horizontal per axis and vertical (an anisotropic spread); one clear error otherwise."""
    path = np.asarray(path, dtype=float)
    rmse = np.asarray(rmse, dtype=float)
    if path.ndim < 2 or path.shape[-1] != 3 or path.shape[-2] < 2:
        raise MuasInputError(
            f"{name}: forecast path must have shape (..., steps >= 2, 3), got {path.shape}"
        )
    if rmse.shape not in (path.shape[:-1], (*path.shape[:-1], 2)):
        raise MuasInputError(
            f"{name}: RMSE shape {rmse.shape} does not match the path {path.shape[:-1]} "
            "(or the path with (horizontal, vertical) columns)"
        )
    if not np.isfinite(path).all():
        raise MuasInputError(f"{name}: forecast holds NaN or infinite positions")
    if not np.isfinite(rmse).all() or (rmse < 0).any():
        raise MuasInputError(f"{name}: RMSE must be finite and >= 0 (a radius cannot be negative)")
    return path, rmse


def check_pair(
    path_a: FloatArray, rmse_a: FloatArray, path_b: FloatArray, rmse_b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Validate own and intruder forecasts; returns them batched as (P, S, 3) and (P, S),
    or the RMSE as (P, S, 2) (horizontal, vertical) for both where either is anisotropic."""
    path_a, rmse_a = check_path(path_a, rmse_a, "own forecast")
    path_b, rmse_b = check_path(path_b, rmse_b, "intruder forecast")
    if path_a.ndim == 2:
        path_a, rmse_a = path_a[None], rmse_a[None]
    if path_b.ndim == 2:
        path_b, rmse_b = path_b[None], rmse_b[None]
    if rmse_a.ndim != rmse_b.ndim:  # one isotropic: the same spread in both columns
        rmse_a, rmse_b = (r if r.ndim == 3 else np.stack([r, r], axis=-1) for r in (rmse_a, rmse_b))
    if path_a.shape != path_b.shape:
        raise MuasInputError(
            f"own and intruder forecasts differ in shape: {path_a.shape} vs {path_b.shape}"
        )
    return path_a, rmse_a, path_b, rmse_b


@runtime_checkable
class RiskEstimator(Protocol):
    """Turns two forecasts with uncertainty into collision probabilities.

    Paths are (P, S, 3) metres: index 0 the position now, then the forecast
    steps; RMSE is (P, S) per-axis metres (0 now, or the tracking error), or
    (P, S, 2): the horizontal per-axis and the vertical RMSE.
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
