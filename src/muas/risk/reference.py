"""Reference collision probability: brute-force sampling of the forecast distribution.

Each aircraft's position at a future time is taken as Gaussian about its
forecast mean, N(mean(t), RMSE(t)² I), independently per sampled time (as the
cones sample their levels independently). A trial is a conflict when the two
aircraft are within D_s of each other at the same time, at any of the cone's
level times. With many samples this is the probability the TDC estimates are
judged against: it has the along-track spread and the curved path that a
straight cone with flat disks leaves out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from muas.risk.tdc import (
    FloatArray,
    RiskEstimate,
    TdcSettings,
    check_path,
    joint,
    standard_error,
)


def _at_levels(values: FloatArray, start: int, settings: TdcSettings) -> FloatArray:
    """Values (P, S, ...) linearly interpolated at the cone's level times after ``start``."""
    steps = values.shape[1]
    at = start + np.arange(1, settings.levels + 1) / settings.levels * settings.cone_steps
    lower = np.floor(at).astype(int)
    upper = np.minimum(lower + 1, steps - 1)
    weight = (at - lower).reshape(1, -1, *([1] * (values.ndim - 2)))
    result: FloatArray = (1 - weight) * values[:, lower] + weight * values[:, upper]
    return result


@dataclass(frozen=True)
class GaussianReference:
    """Time-aligned conflict probability under Gaussian forecast errors; many samples."""

    settings: TdcSettings = field(default_factory=lambda: TdcSettings(trials=20_000))

    @property
    def name(self) -> str:
        return "reference"

    def estimate(
        self,
        path_a: FloatArray,
        rmse_a: FloatArray,
        path_b: FloatArray,
        rmse_b: FloatArray,
        rng: np.random.Generator,
    ) -> RiskEstimate:
        s = self.settings
        path_a, rmse_a = check_path(path_a, rmse_a, "own forecast")
        path_b, rmse_b = check_path(path_b, rmse_b, "intruder forecast")
        if path_a.ndim == 2:
            path_a, rmse_a, path_b, rmse_b = path_a[None], rmse_a[None], path_b[None], rmse_b[None]
        p = np.empty((path_a.shape[0], s.joint_steps))
        for start in range(s.joint_steps):
            mean_a, mean_b = _at_levels(path_a, start, s), _at_levels(path_b, start, s)
            sigma_a, sigma_b = _at_levels(rmse_a, start, s), _at_levels(rmse_b, start, s)
            # The difference of two independent Gaussians is Gaussian.
            sigma = np.sqrt(sigma_a**2 + sigma_b**2)  # (P, N)
            offset = mean_a - mean_b  # (P, N, 3)
            draws = rng.standard_normal((path_a.shape[0], s.trials, s.levels, 3))
            separation = offset[:, None] + sigma[:, None, :, None] * draws
            closest = np.sum(separation**2, axis=-1).min(axis=-1)
            p[:, start] = np.mean(closest < s.separation_m**2, axis=-1)
        se = standard_error(p, s.trials)
        total, se_total = joint(p, se)
        return RiskEstimate(p[:, 0], total, se[:, 0], se_total, p, total > s.alert_threshold)
