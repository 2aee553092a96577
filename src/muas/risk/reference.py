"""Reference collision probability: brute-force sampling of the forecast distribution.

Each aircraft's position at a future time is taken as Gaussian about its
forecast mean, N(mean(t), RMSE(t)² I), independently per sampled time (as the
cones sample their levels independently), at the cone's vertex and level
times. A trial is a conflict when the two aircraft come within D_s of each
other at the same time, the relative motion between sampled times taken as
straight. With many samples this is the probability the TDC estimates are
judged against: it has the along-track spread and the curved path that a
straight cone with flat disks leaves out.

P_total follows ``settings.joint`` as in :mod:`muas.risk.tdc`: ``product``
combines the per-window P_c as independent; ``event`` draws each trial once
per pair, one draw per future time shared by every window reaching that time,
and counts the trials with a conflict in any window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from muas.risk.base import RiskEstimate, check_pair
from muas.risk.tdc import (
    TdcSettings,
    orthonormal_basis,
    segment_distance_sq,
    segment_in_cylinder,
)
from muas.types import FloatArray


def _at_levels(values: FloatArray, start: int, settings: TdcSettings) -> FloatArray:
    """Values (P, S, ...) interpolated at the cone's vertex and level times (N + 1)."""
    steps = values.shape[1]
    at = start + np.arange(0, settings.levels + 1) / settings.levels * settings.cone_steps
    lower = np.floor(at).astype(int)
    upper = np.minimum(lower + 1, steps - 1)
    weight = (at - lower).reshape(1, -1, *([1] * (values.ndim - 2)))
    result: FloatArray = (1 - weight) * values[:, lower] + weight * values[:, upper]
    return result


def _time_columns(start: int, settings: TdcSettings) -> NDArray[np.int64]:
    """(N+1,): future-time column of the vertex and levels of the window starting ``start``.

    Times start + j·Tc/N on the grid of gcd(N, Tc)/N steps, so that windows
    reaching the same time share a column.
    """
    n, tc = settings.levels, settings.cone_steps
    g = math.gcd(n, tc)
    result: NDArray[np.int64] = (start * n + np.arange(n + 1) * tc) // g
    return result


def _two_columns(sigma: FloatArray, scale: float) -> FloatArray:
    """σ (P, N+1) or (P, N+1, 2) as (P, N+1, 2): horizontal, and the second one times ``scale``."""
    both = sigma if sigma.ndim == 3 else np.stack([sigma, sigma], axis=-1)
    result: FloatArray = both * np.array([1.0, scale])
    return result


def _disk_errors(
    path: FloatArray,
    sigma: FloatArray,
    trials: int,
    scale: float,
    rng: np.random.Generator,
    uniforms: FloatArray | None = None,
) -> FloatArray:
    """Uniform-disk position errors (P, T, N+1, 3) of radius scale·σ across the local path.

    ``sigma`` (P, N+1) per axis, or (P, N+1, 2): the semi-axes' σ along the disc's
    horizontal and its second direction (an elliptical disc). ``uniforms`` (2, P, T,
    N+1): the draws to use (ρ, φ); ``None``: draw them from ``rng``.
    """
    tangent = np.gradient(path, axis=1)
    norm = np.linalg.norm(tangent, axis=-1, keepdims=True)
    tangent = np.where(norm > 1e-9, tangent / np.maximum(norm, 1e-12), [1.0, 0.0, 0.0])
    basis = orthonormal_basis(tangent)  # (P, N+1, 2, 3)
    shape = (path.shape[0], trials, path.shape[1])
    if uniforms is None:
        rho = np.sqrt(rng.random(shape))
        phi = 2 * np.pi * rng.random(shape)
    else:
        rho = np.sqrt(uniforms[0])
        phi = 2 * np.pi * uniforms[1]
    first, second = (sigma[..., 0], sigma[..., 1]) if sigma.ndim == 3 else (sigma, sigma)
    errors: FloatArray = (scale * first[:, None] * rho * np.cos(phi))[..., None] * basis[
        :, None, :, 0
    ] + (scale * second[:, None] * rho * np.sin(phi))[..., None] * basis[:, None, :, 1]
    return errors


@dataclass(frozen=True)
class GaussianReference:
    """Time-aligned conflict probability by brute-force sampling; many samples.

    ``distribution="gaussian"``: N(mean, RMSE² I) per aircraft (full 3-D,
    along-track included). ``"disk"``: the cones' own model, uniform in a
    disk of radius ``radius_scale``·RMSE across the *curved* forecast path,
    which isolates what the straight cone axis and the level discretisation
    cost.
    """

    settings: TdcSettings = field(default_factory=lambda: TdcSettings(trials=20_000))
    distribution: Literal["gaussian", "disk"] = "gaussian"

    @property
    def name(self) -> str:
        return f"reference-{self.distribution}"

    def estimate(
        self,
        path_a: FloatArray,
        rmse_a: FloatArray,
        path_b: FloatArray,
        rmse_b: FloatArray,
        rng: np.random.Generator,
    ) -> RiskEstimate:
        s = self.settings
        path_a, rmse_a, path_b, rmse_b = check_pair(path_a, rmse_a, path_b, rmse_b)
        n_pairs = path_a.shape[0]
        event = s.joint == "event"
        if event:
            # One realisation per trial: a draw per future time, shared by the windows.
            n_columns = int(_time_columns(s.joint_steps - 1, s)[-1]) + 1
            if self.distribution == "gaussian":
                shared = rng.standard_normal((n_pairs, s.trials, n_columns, 3))
            else:
                shared = rng.random((4, n_pairs, s.trials, n_columns))
            any_window = np.zeros((n_pairs, s.trials), dtype=bool)
        p = np.empty((n_pairs, s.joint_steps))
        for start in range(s.joint_steps):
            mean_a, mean_b = _at_levels(path_a, start, s), _at_levels(path_b, start, s)
            sigma_a, sigma_b = _at_levels(rmse_a, start, s), _at_levels(rmse_b, start, s)
            # (horizontal, vertical) per level, the second scaled as the cones' discs are.
            sigma_a, sigma_b = (
                _two_columns(v, s.vertical_spread_scale) for v in (sigma_a, sigma_b)
            )
            offset = mean_a - mean_b  # (P, N+1, 3)
            columns = _time_columns(start, s)
            if self.distribution == "gaussian":
                # The difference of two independent Gaussians is Gaussian.
                sigma = np.sqrt(sigma_a**2 + sigma_b**2)  # (P, N+1, 2)
                per_axis = sigma[..., [0, 0, 1]]  # x, y horizontal; z vertical
                if event:
                    draws = shared[:, :, columns]
                else:
                    draws = rng.standard_normal((n_pairs, s.trials, s.levels + 1, 3))
                noise = per_axis[:, None] * draws
            else:
                own = shared[:2, ..., columns] if event else None
                other = shared[2:, ..., columns] if event else None
                noise = _disk_errors(
                    mean_a, sigma_a, s.trials, s.radius_scale, rng, own
                ) - _disk_errors(mean_b, sigma_b, s.trials, s.radius_scale, rng, other)
            separation = offset[:, None] + noise
            if s.vertical_stretch is not None:
                separation = separation * np.array([1.0, 1.0, s.vertical_stretch])
            # Closest approach along the straight segments between sampled times (or, for a
            # cylindrical volume, whether a segment passes through it).
            if s.cylinder:
                hit = segment_in_cylinder(
                    separation[:, :, :-1], separation[:, :, 1:], s.separation_m
                ).any(axis=-1)
            else:
                closest = segment_distance_sq(separation[:, :, :-1], separation[:, :, 1:])
                hit = closest.min(axis=-1) < s.separation_m**2
            p[:, start] = np.mean(hit, axis=-1)
            if event:
                any_window |= hit
        if event:
            total = any_window.mean(axis=-1)
            return RiskEstimate.from_probabilities(p, s.trials, s.alert_threshold, p_total=total)
        return RiskEstimate.from_probabilities(p, s.trials, s.alert_threshold)
