"""Tracking at the control rate: a constant-acceleration Kalman filter per aircraft.

The learned predictors work at their own step (1 s); measurements arrive at
Δt = 0.1 s. The tracker filters every measurement with the paper's filter
structure (state [p, v, a], H = [I, 0]) and a piecewise-constant jerk
process noise, and hands the filtered positions to the predictor (whose
EKF-LSTM filters them again at its own step) and the velocity estimate and
its covariance to the controller (W of Lemma 1).

The filter's predict/update steps are the kernels of :mod:`muas.prediction.ekf`
(one Kalman filter in muas); this module only sets its noise for the control
rate. The EKF–LSTM tracking filter (:class:`muas.prediction.fusion.EkfLstmTracker`)
runs at the predictor's step and is not used in the loop: its LSTM prior needs
a 1 s history, while measurements arrive every 0.1 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from muas.control.kinematics import KinematicIntruder
from muas.prediction.ekf import MEASUREMENT, STATE_SIZE, ca_transition, kf_predict, kf_update
from muas.types import FloatArray


def jerk_noise(dt_s: float, jerk_sigma: float) -> FloatArray:
    """Q (9, 9) of a piecewise-constant jerk of standard deviation ``jerk_sigma`` (m/s³)."""
    g = np.array([dt_s**3 / 6, dt_s**2 / 2, dt_s], dtype=np.float64) * jerk_sigma
    result: FloatArray = np.kron(np.outer(g, g), np.eye(3)).astype(np.float64)
    return result


class Tracker(Protocol):
    """Filters one aircraft's position measurements at the control step."""

    @property
    def state(self) -> FloatArray:
        """(9,) filtered [p, v, a]."""
        ...

    @property
    def velocity_covariance(self) -> FloatArray:
        """(3, 3) covariance of the velocity estimate, (m/s)²."""
        ...

    def start(self, position: FloatArray, velocity: FloatArray | None = None) -> None:
        """Initialise at a position (3,) m and, if known, a velocity (3,) m/s."""
        ...

    def update(self, measurement: FloatArray) -> FloatArray:
        """Fuse a position measurement (3,) m; returns the filtered [p, v] (6,)."""
        ...


TrackerFactory = Callable[[], Tracker]
"""Makes a fresh tracker (one per aircraft, anew at every encounter)."""


def kalman_trackers(dt_s: float, measurement_sigma_m: float, jerk_sigma: float) -> TrackerFactory:
    """The default factory: :class:`KalmanTracker` at ``dt_s`` with the given noise."""

    def make() -> Tracker:
        return KalmanTracker(dt_s, measurement_sigma_m, jerk_sigma)

    return make


@dataclass
class KalmanTracker:
    """Filters one aircraft's position measurements (3,) at a fixed step."""

    dt_s: float
    measurement_sigma_m: float
    jerk_sigma: float = 3.0
    """Process noise: σ of the jerk, m/s³ (a manoeuvring light aircraft)."""
    state: FloatArray = field(default_factory=lambda: np.zeros(STATE_SIZE))
    covariance: FloatArray = field(default_factory=lambda: np.eye(STATE_SIZE))
    started: bool = False

    def __post_init__(self) -> None:
        self._f = ca_transition(self.dt_s)
        self._q = jerk_noise(self.dt_s, self.jerk_sigma)
        self._r = (max(self.measurement_sigma_m, 1e-3) ** 2) * np.eye(3)

    def start(self, position: FloatArray, velocity: FloatArray | None = None) -> None:
        """Initialise at a measured position (and a known velocity, if any)."""
        self.state = np.zeros(STATE_SIZE)
        self.state[:3] = position
        velocity_var = 100.0**2
        if velocity is not None:
            self.state[3:6] = velocity
            velocity_var = 1.0
        self.covariance = np.diag(
            [self.measurement_sigma_m**2 + 1e-6] * 3 + [velocity_var] * 3 + [25.0] * 3
        )
        self.started = True

    def update(self, measurement: FloatArray) -> FloatArray:
        """Fuse a position measurement (3,); returns the filtered state [p, v] (6,)."""
        z = np.asarray(measurement, dtype=float)
        if not self.started:
            self.start(z)
            return self.position_velocity
        x, p = kf_predict(self.state[None], self.covariance, self._f, self._q)
        x, p = kf_update(x, p, z[None], MEASUREMENT, self._r)
        self.state, self.covariance = x[0], p
        return self.position_velocity

    @property
    def position_velocity(self) -> FloatArray:
        result: FloatArray = self.state[:6].copy()
        return result

    @property
    def velocity_covariance(self) -> FloatArray:
        result: FloatArray = self.covariance[3:6, 3:6].copy()
        return result


MAX_TURN_RATE_RPS = math.radians(30.0)


def turn_extrapolation(state: FloatArray, times: FloatArray) -> FloatArray:
    """Positions (K, 3) at ``times`` (s from now) from a tracked state [p, v, a] (9,).

    A coordinated turn: the horizontal turn rate ω = (v × a)_z / |v_h|² (clipped to
    ±30 °/s) from the tracker's acceleration, constant speed, constant climb rate.
    Over the controller's 2–4 s it follows a manoeuvring intruder where a
    straight line does not.
    """
    p, v, a = state[:3], state[3:6], state[6:9]
    speed_sq = float(v[0] ** 2 + v[1] ** 2)
    t = np.asarray(times, dtype=float)
    omega = 0.0 if speed_sq < 1.0 else float(v[0] * a[1] - v[1] * a[0]) / speed_sq
    omega = float(np.clip(omega, -MAX_TURN_RATE_RPS, MAX_TURN_RATE_RPS))
    return KinematicIntruder(p, v, math.degrees(omega)).positions(t)
