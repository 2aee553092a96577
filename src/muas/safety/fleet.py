"""Tracking and extrapolation for many aircraft at once (the airspace simulation's monitors).

In shared airspace every UAV tracks every aircraft its sensor sees: with N UAVs
and M manned aircraft that is up to N·(N + M − 1) tracks, each the
constant-acceleration Kalman filter of :class:`~muas.safety.tracking.KalmanTracker`
(same F, Q, H, R, same start). Where every track is updated at every step
(each UAV measures each aircraft in its sensor range every control period) the
covariance of a track depends only on how many measurements it has fused: the
covariances and gains are computed once per age, and the states of all tracks are
updated together, one matrix product per step (:class:`BatchTracks`). The states
equal those of one :class:`KalmanTracker` per track fed the same measurements
(tested to 1e-9 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from muas.prediction.ekf import MEASUREMENT, STATE_SIZE, ca_transition, kf_gain
from muas.safety.tracking import MAX_TURN_RATE_RPS, jerk_noise
from muas.types import FloatArray

START_VELOCITY_VAR = 100.0**2
"""Velocity variance of a new track, m²/s² (as :meth:`KalmanTracker.start`)."""
START_ACCEL_VAR = 25.0
"""Acceleration variance of a new track, m²/s⁴."""


@dataclass
class AgeGains:
    """Kalman gains (A, 9, 3) by the number of measurements a track has fused.

    Age 1 is a track just started (its first measurement is its position); the
    gain of the measurement fused at age a → a + 1 is ``gains[a]``. Ages past
    the converged filter use its steady-state gain."""

    dt_s: float
    sigma_m: float
    jerk_sigma: float
    tolerance: float = 1e-12
    """Relative change of the gain below which the filter has converged."""
    max_age: int = 5000
    gains: FloatArray = field(init=False, repr=False)
    transition_t: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        f = ca_transition(self.dt_s)
        q = jerk_noise(self.dt_s, self.jerk_sigma)
        r = (max(self.sigma_m, 1e-3) ** 2) * np.eye(3)
        p = np.diag([self.sigma_m**2 + 1e-6] * 3 + [START_VELOCITY_VAR] * 3 + [START_ACCEL_VAR] * 3)
        gains = [np.zeros((STATE_SIZE, 3))]  # age 0: no track yet (never used)
        identity = np.eye(STATE_SIZE)
        while len(gains) < self.max_age:
            p = f @ p @ f.T + q
            gain = kf_gain(p, MEASUREMENT, r)
            joseph = identity - gain @ MEASUREMENT
            p = joseph @ p @ joseph.T + gain @ r @ gain.T
            done = np.max(np.abs(gain - gains[-1])) <= self.tolerance * np.max(np.abs(gain))
            gains.append(gain)
            if done and len(gains) > 2:
                break
        self.gains = np.stack(gains)
        self.transition_t = np.ascontiguousarray(f.T)
        """Fᵀ (9, 9): states (n, 9) @ Fᵀ is one time update of every track."""

    def gain(self, ages: NDArray[np.int64]) -> FloatArray:
        """Gains (n, 9, 3) for tracks of ``ages`` (n,) fused measurements."""
        index = np.minimum(np.asarray(ages, dtype=np.int64), len(self.gains) - 1)
        result: FloatArray = self.gains[index]
        return result


@dataclass
class BatchTracks:
    """Many tracks updated together, each measured at every step.

    ``keys`` names each track (the caller's pair of observer and aircraft);
    ``states`` (n, 9) [p, v, a] and ``ages`` (n,) the measurements fused."""

    filters: AgeGains
    keys: list[tuple[int, int]] = field(default_factory=list)
    states: FloatArray = field(default_factory=lambda: np.zeros((0, STATE_SIZE)))
    ages: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.keys)

    def step(self, keys: list[tuple[int, int]], measurements: FloatArray) -> FloatArray:
        """Fuse this step's measurements (n, 3) of the tracks ``keys``; returns states (n, 9).

        A key not tracked yet starts a track at its measurement; a tracked key missing
        from ``keys`` is dropped (its aircraft left the sensor's range)."""
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, 3)
        index = {key: i for i, key in enumerate(self.keys)}
        old = np.array([index.get(key, -1) for key in keys], dtype=np.int64)
        kept = old >= 0
        states = np.zeros((len(keys), STATE_SIZE))
        ages = np.ones(len(keys), dtype=np.int64)
        states[~kept, :3] = z[~kept]
        if kept.any():
            x = self.states[old[kept]] @ self.filters.transition_t
            age = self.ages[old[kept]]
            gain = self.filters.gain(age)
            innovation = z[kept] - x[:, :3]
            states[kept] = x + np.einsum("nij,nj->ni", gain, innovation)
            ages[kept] = age + 1
        self.keys, self.states, self.ages = list(keys), states, ages
        return states


def turn_extrapolations(states: FloatArray, times: FloatArray) -> FloatArray:
    """Positions (n, K, 3) at ``times`` (K,) s from tracked states [p, v, a] (n, 9).

    The vectorised :func:`~muas.safety.tracking.turn_extrapolation`: a coordinated
    turn at ω = (v × a)_z / |v_h|² (clipped to ±30 °/s), constant speed and climb rate."""
    states = np.asarray(states, dtype=np.float64)
    p, v, a = states[:, :3], states[:, 3:6], states[:, 6:9]
    t = np.asarray(times, dtype=np.float64)[None, :]
    speed_sq = v[:, 0] ** 2 + v[:, 1] ** 2
    omega = np.where(
        speed_sq < 1.0, 0.0, (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.maximum(speed_sq, 1e-12)
    )
    omega = np.clip(omega, -MAX_TURN_RATE_RPS, MAX_TURN_RATE_RPS)[:, None]
    straight = np.abs(omega) < 1e-6
    safe = np.where(straight, 1.0, omega)
    c, s = np.cos(omega * t), np.sin(omega * t)
    vx, vy = v[:, :1], v[:, 1:2]
    dx = np.where(straight, vx * t, (vx * s - vy * (1 - c)) / safe)
    dy = np.where(straight, vy * t, (vy * s + vx * (1 - c)) / safe)
    dz = v[:, 2:3] * t
    result: FloatArray = p[:, None, :] + np.stack([dx, dy, dz], axis=-1)
    return result


def blend_near_term(
    forecast: FloatArray, tracked: FloatArray, step_s: float, near_term_s: float
) -> FloatArray:
    """Forecast paths (n, H+1, 3) whose first ``near_term_s`` fade in from ``tracked``
    (n, H+1, 3) at the same times (see ``MonitorSettings.near_term_s``)."""
    if near_term_s <= 0:
        return forecast
    times = np.arange(forecast.shape[1], dtype=np.float64) * step_s
    weight = np.clip(1.0 - times / near_term_s, 0.0, 1.0)[None, :, None]
    result: FloatArray = weight * tracked + (1.0 - weight) * forecast
    return result


__all__ = [
    "AgeGains",
    "BatchTracks",
    "blend_near_term",
    "turn_extrapolations",
]
