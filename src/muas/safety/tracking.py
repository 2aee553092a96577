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

Sensors other than the paper's (docs/evaluation.md, "Sensors and faults"): a
step without a measurement (``coast``, or a NaN measurement) is a prediction
only; a report that carries its own age (ADS-B latency) is fused at its time of
validity and the state extrapolated to now with the motion model; an optional
chi-square gate rejects a measurement whose normalised innovation squared is
above a threshold, and after ``restart_after`` rejections in a row the track is
restarted from them (re-initiation from a straight-line fit through the rejected
measurements: a gate must not lock a manoeuvring aircraft out for ever, and the
old velocity is not trusted: an outlier the gate let through may have spoiled it).
A report that repeats the previous one exactly while the track moves (a frozen
transponder or decoder) is treated as missing (``repeat_motion_m``): fusing such
repeats made frozen reports the costliest fault of 5 000 faulted encounter-model
encounters (NMAC 3.4 % with ``risk-mpc`` against 0.6 % without a fault); set aside,
4.2 % → 0.6 % on 500 encounters with a frozen fault (docs/evaluation.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Protocol

import numpy as np

from muas.control.kinematics import KinematicIntruder
from muas.prediction.ekf import (
    MEASUREMENT,
    STATE_SIZE,
    ca_transition,
    kf_gain,
    kf_predict,
    kf_update,
)
from muas.types import FloatArray

CHI2_GATE_3DOF = 21.108
"""The chi-square quantile 1 − 10⁻⁴ with 3 degrees of freedom
(``scipy.stats.chi2.ppf(0.9999, 3)`` = 21.1075): a consistent filter rejects one
honest measurement in 10 000."""

RESTART_AFTER = 4
"""Consecutive gate rejections after which the track is restarted at the measurement."""

REPEAT_MOTION_M = 1.0
"""Track motion since a report above which an exact repeat of it is a frozen report, m."""


@lru_cache(maxsize=256)
def jerk_noise(dt_s: float, jerk_sigma: float) -> FloatArray:
    """Q (9, 9) of a piecewise-constant jerk of standard deviation ``jerk_sigma`` (m/s³);
    read-only, cached per step (``np.kron`` was 38 % of a gated tracker update)."""
    g = np.array([dt_s**3 / 6, dt_s**2 / 2, dt_s], dtype=np.float64) * jerk_sigma
    result: FloatArray = np.kron(np.outer(g, g), np.eye(3)).astype(np.float64)
    result.flags.writeable = False
    return result


@lru_cache(maxsize=4096)
def _fused_covariance(
    covariance: bytes, dt_s: float, jerk_sigma: float, noise: bytes
) -> tuple[FloatArray, FloatArray]:
    """One predict + update of the covariance alone: (gain K (9, 3), updated P (9, 9)), read-only.

    ``covariance`` and ``noise`` are the bytes of P (9, 9) and R (3, 3). Without a gate the
    covariance sequence does not depend on the measurements, only on the start and the
    schedule, so every track started alike runs through the same sequence: this cache (of
    a pure function, keyed by the exact bytes) computes each step once per process
    instead of once per track and run — the same arithmetic, so bitwise the same numbers.
    """
    p = np.frombuffer(covariance, dtype=np.float64).reshape(STATE_SIZE, STATE_SIZE)
    r = np.frombuffer(noise, dtype=np.float64).reshape(3, 3)
    no_state = np.zeros((1, STATE_SIZE))
    _, predicted = kf_predict(no_state, p, ca_transition(dt_s), jerk_noise(dt_s, jerk_sigma))
    gain = kf_gain(predicted, MEASUREMENT, r)
    _, updated = kf_update(no_state, predicted, np.zeros((1, 3)), MEASUREMENT, r)
    gain.flags.writeable = False
    updated.flags.writeable = False
    return gain, updated


@dataclass
class TrackCounts:
    """What a tracker did with its measurements (counted since its creation)."""

    fused: int = 0
    """Measurements fused."""
    coasted: int = 0
    """Steps predicted only (no measurement, a non-finite one, a rejected or stale one)."""
    nonfinite: int = 0
    """Measurements with a NaN or infinite coordinate, treated as missing."""
    rejected: int = 0
    """Measurements the innovation gate rejected."""
    stale: int = 0
    """Reports older than the last fused one (out of order), not fused."""
    repeated: int = 0
    """Reports repeating the previous one exactly while the track moves (frozen), not fused."""
    restarts: int = 0
    """Track restarts after ``restart_after`` rejections in a row."""


class Tracker(Protocol):
    """Filters one aircraft's position measurements at the control step."""

    @property
    def state(self) -> FloatArray:
        """(9,) filtered [p, v, a] now."""
        ...

    @property
    def started(self) -> bool:
        """A measurement (or a known state) has started the track."""
        ...

    @property
    def velocity_covariance(self) -> FloatArray:
        """(3, 3) covariance of the velocity estimate, (m/s)²."""
        ...

    @property
    def counts(self) -> TrackCounts:
        """What the tracker did with its measurements."""
        ...

    def start(self, position: FloatArray, velocity: FloatArray | None = None) -> None:
        """Initialise at a position (3,) m and, if known, a velocity (3,) m/s."""
        ...

    def update(self, measurement: FloatArray, age_s: float = 0.0) -> FloatArray:
        """One control step with a position measurement (3,) m valid ``age_s`` seconds
        ago; returns the filtered [p, v] (6,) now."""
        ...

    def coast(self) -> FloatArray:
        """One control step without a measurement; returns the predicted [p, v] (6,)."""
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
    measurement_sigmas_m: tuple[float, float, float] | None = None
    """Per-axis σ (x, y, z) of the measurements, metres, where the axes differ (ADS-B: the
    NACp's horizontal σ, the geometric-altitude σ); None: ``measurement_sigma_m`` on each."""
    gate: float | None = None
    """Chi-square threshold (3 degrees of freedom) on the normalised innovation squared
    νᵀ S⁻¹ ν; a measurement above it is rejected and the track coasts. None: no gate (the
    paper's filter)."""
    restart_after: int = RESTART_AFTER
    """After this many gate rejections in a row the track restarts from them."""
    repeat_motion_m: float | None = REPEAT_MOTION_M
    """A report equal to the previous one in every coordinate, while the track has the
    aircraft moving more than this since that report, is a frozen repeat (a stuck
    transponder or decoder re-sending its last position) and is treated as missing:
    fused, such repeats pull the velocity towards zero, and after ``restart_after`` gate
    rejections the restart would fit a stationary aircraft through them. An honest
    measurement with noise never repeats to the last bit; a hovering aircraft measured
    without noise may, and is kept (its track barely moves). None: every report is used."""
    counts: TrackCounts = field(default_factory=TrackCounts)

    def __post_init__(self) -> None:
        self._f = ca_transition(self.dt_s)
        self._q = jerk_noise(self.dt_s, self.jerk_sigma)
        if self.measurement_sigmas_m is None:
            self._r = (max(self.measurement_sigma_m, 1e-3) ** 2) * np.eye(3)
        else:
            self._r = np.diag([max(s, 1e-3) ** 2 for s in self.measurement_sigmas_m])
        # The filter just after its latest fused measurement, at that measurement's time
        # of validity, and the time since then (a delayed report is fused there).
        self._fused: tuple[FloatArray, FloatArray] = (self.state, self.covariance)
        self._since_fused_s = 0.0
        # The rejected measurements since the last fused one: (time of validity after
        # the last fused one's, s; position).
        self._streak: list[tuple[float, FloatArray]] = []
        # The repeat check: the steps seen (each update or coast is one), and the latest
        # distinct finite report with the clock when it first arrived.
        self._clock_s = 0.0
        self._last_report: FloatArray | None = None
        self._last_report_s = 0.0

    def start(self, position: FloatArray, velocity: FloatArray | None = None) -> None:
        """Initialise at a measured position (and a known velocity, if any)."""
        self.state = np.zeros(STATE_SIZE)
        self.state[:3] = position
        velocity_var = 100.0**2
        if velocity is not None:
            self.state[3:6] = velocity
            velocity_var = 1.0
        if self.measurement_sigmas_m is None:
            position_var = [self.measurement_sigma_m**2 + 1e-6] * 3
        else:
            position_var = [s**2 + 1e-6 for s in self.measurement_sigmas_m]
        self.covariance = np.diag(position_var + [velocity_var] * 3 + [25.0] * 3)
        self.started = True
        self._fused = (self.state, self.covariance)
        self._since_fused_s = 0.0
        self._streak = []

    def _predict(
        self, x: FloatArray, p: FloatArray, step_s: float
    ) -> tuple[FloatArray, FloatArray]:
        if step_s <= 0.0:
            return x, p
        xs, ps = kf_predict(x[None], p, ca_transition(step_s), jerk_noise(step_s, self.jerk_sigma))
        return xs[0], ps

    def coast(self) -> FloatArray:
        """No measurement this step: predict one step (the covariance grows)."""
        self._clock_s += self.dt_s
        return self._coast()

    def _coast(self) -> FloatArray:
        self.counts.coasted += 1
        if self.started:
            x, p = kf_predict(self.state[None], self.covariance, self._f, self._q)
            self.state, self.covariance = x[0], p
            self._since_fused_s += self.dt_s
        return self.position_velocity

    def _repeated(self, z: FloatArray) -> bool:
        """Whether ``z`` (finite) is a frozen repeat of an earlier report: equal to the
        latest distinct one, with the track moving more than ``repeat_motion_m`` since that
        first arrived. A new value becomes the latest distinct report."""
        # Elementwise equality of two (3,) arrays, as np.array_equal (a third of its cost).
        if self._last_report is None or not (self._last_report == z).all():
            self._last_report, self._last_report_s = z.copy(), self._clock_s
            return False
        if self.repeat_motion_m is None or not self.started:
            return False
        speed = float(np.linalg.norm(self.state[3:6]))
        return speed * (self._clock_s - self._last_report_s) > self.repeat_motion_m

    def update(self, measurement: FloatArray, age_s: float = 0.0) -> FloatArray:
        """Fuse a position measurement (3,) valid ``age_s`` s ago; returns [p, v] (6,) now.

        A non-finite measurement is a missing one (the track coasts). Without a gate and
        with no age this is exactly the paper's filter step (predict Δt, update)."""
        self._clock_s += self.dt_s
        z = np.asarray(measurement, dtype=float)
        if z.shape != (3,) or not np.isfinite(z).all():
            self.counts.nonfinite += 1
            return self._coast()
        if self._repeated(z):
            self.counts.repeated += 1
            return self._coast()
        if not self.started:
            self.start(z)
            self.counts.fused += 1
            self._extrapolate(age_s)
            return self.position_velocity
        if age_s == 0.0 and self.gate is None:
            # kf_predict then kf_update, the covariance half from the shared cache.
            gain, p = _fused_covariance(
                np.ascontiguousarray(self.covariance).tobytes(),
                self.dt_s,
                self.jerk_sigma,
                self._r.tobytes(),
            )
            x = self.state[None] @ self._f.T
            x = x + (z[None] - x @ MEASUREMENT.T) @ gain.T
            self.state, self.covariance = x[0], p
            self._fused, self._since_fused_s = (self.state, self.covariance), 0.0
            self.counts.fused += 1
            return self.position_velocity
        # From the last fused measurement's time of validity to this one's.
        gap_s = self._since_fused_s + self.dt_s - age_s
        if gap_s < -1e-9:
            self.counts.stale += 1
            return self._coast()
        x, p = self._predict(*self._fused, max(gap_s, 0.0))
        innovation = z - x[:3]
        spread = p[:3, :3] + self._r
        nis = float(innovation @ np.linalg.solve(spread, innovation))
        if self.gate is not None and nis > self.gate:
            self._streak.append((max(gap_s, 0.0), z))
            if len(self._streak) < self.restart_after:
                self.counts.rejected += 1
                return self._coast()
            self._restart(age_s)
            return self.position_velocity
        self._streak = []
        xs, p = kf_update(x[None], p, z[None], MEASUREMENT, self._r)
        self._fused, self._since_fused_s = (xs[0], p), 0.0
        self.counts.fused += 1
        self.state, self.covariance = xs[0], p
        self._extrapolate(age_s)
        return self.position_velocity

    def _extrapolate(self, age_s: float) -> None:
        """From the fused state at the report's time of validity to now, ``age_s`` later."""
        self.state, self.covariance = self._predict(self.state, self.covariance, age_s)
        self._since_fused_s = age_s

    def _restart(self, age_s: float) -> None:
        """Re-initiate from the streak of rejected measurements (the latest ``age_s`` old):
        a least-squares straight line through them gives the position at the latest one's
        time of validity and the velocity, with their variances; no acceleration."""
        times = np.array([time for time, _ in self._streak])
        points = np.stack([point for _, point in self._streak])
        variance = np.diag(self._r)
        centre = times.mean()
        spread = float(np.sum((times - centre) ** 2))
        if spread > 1e-12:
            velocity = ((times - centre) @ (points - points.mean(axis=0))) / spread
            lever = times[-1] - centre
            position = points.mean(axis=0) + velocity * lever
            position_var = variance * (1.0 / len(times) + lever**2 / spread)
            velocity_var = variance / spread
        else:
            velocity, position = np.zeros(3), points[-1]
            position_var, velocity_var = variance, np.full(3, 100.0**2)
        self.start(position)
        self.state[3:6] = velocity
        self.covariance = np.diag(np.concatenate([position_var, velocity_var, np.full(3, 25.0)]))
        self._fused = (self.state, self.covariance)
        self.counts.restarts += 1
        self.counts.fused += 1
        self._extrapolate(age_s)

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
