"""Constant-acceleration Kalman filter (the paper's EKF, Table 1) and its kernels.

State ``[x, y, z, vx, vy, vz, ax, ay, az]``, measurement ``H = [I3, 0]``. With
a linear transition the EKF is the Kalman filter; the kernels below
(:func:`kf_predict`, :func:`kf_gain`, :func:`kf_update`) are the pure
(x, P, F, Q) functions of the filter, batched over aircraft on the state, and
the one Kalman filter of muas: the EKF predictor here, the EKF–LSTM fusion
(:mod:`muas.prediction.fusion`) and the closed loop's tracker
(:class:`muas.safety.KalmanTracker`) are all built on them. Because F, Q, R
and P0 are shared, every aircraft with the same measurement schedule has the
same covariance and gain sequence: the covariance is propagated once, the
states as a batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from muas.data.windows import DEFAULT_WINDOW
from muas.prediction.base import Forecast, check_history
from muas.types import FloatArray

STATE_SIZE = 9
MEASUREMENT = np.hstack([np.eye(3), np.zeros((3, 6))])
"""H = [I3, 0]: positions are measured."""


@lru_cache(maxsize=256)
def ca_transition(dt_s: float) -> FloatArray:
    """Constant-acceleration transition F (9, 9) for a step of ``dt_s`` seconds (read-only:
    cached per step, since the tracker asks for the same few steps every control period)."""
    block = np.array([[1.0, dt_s, 0.5 * dt_s**2], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    result: FloatArray = np.kron(block, np.eye(3))
    result.flags.writeable = False
    return result


def kf_predict(
    x: FloatArray, p: FloatArray, f: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Time update: ``x`` (n, 9) -> F x, ``p`` (9, 9) -> F P Fᵀ + Q."""
    return x @ f.T, f @ p @ f.T + q


def kf_gain(p: FloatArray, h: FloatArray, r: FloatArray) -> FloatArray:
    """Kalman gain K = P Hᵀ (H P Hᵀ + R)⁻¹, shape (9, 3)."""
    innovation = h @ p @ h.T + r
    gain = np.linalg.solve(innovation, h @ p).T
    return np.asarray(gain, dtype=np.float64)


def kf_update(
    x: FloatArray, p: FloatArray, z: FloatArray, h: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Measurement update with ``z`` (n, 3): x + K (z − H x), (I − K H) P (Joseph form)."""
    gain = kf_gain(p, h, r)
    x = x + (z - x @ h.T) @ gain.T
    identity = np.eye(p.shape[0])
    joseph = identity - gain @ h
    return x, joseph @ p @ joseph.T + gain @ r @ gain.T


@dataclass(frozen=True)
class EkfSettings:
    """Noise settings of the filter (Table 1 by default)."""

    process_noise: float = 10.0
    """Q = process_noise · I9 per step (Table 1: 10)."""
    measurement_noise: float = 120.0
    """R0 = measurement_noise · I3, m² (Table 1: 120)."""
    initial_covariance: tuple[float, ...] = field(
        default=(1.0, 1.0, 1.0, 400.0, 400.0, 400.0, 1.0, 1.0, 1.0)
    )
    """Diagonal of P0 (Table 1)."""

    def q(self) -> FloatArray:
        return self.process_noise * np.eye(STATE_SIZE)

    def r(self) -> FloatArray:
        return self.measurement_noise * np.eye(3)

    def p0(self) -> FloatArray:
        return np.diag(np.asarray(self.initial_covariance, dtype=float))


def filter_gains(
    length: int, f: FloatArray, settings: EkfSettings
) -> tuple[FloatArray, FloatArray]:
    """Gains of the filter over ``length`` measurements, and the covariance after them.

    The covariance recursion depends only on F, Q, R and P0, not on the data,
    so it is run once and the gains are applied to every window (and cached by
    the predictors).

    Returns:
        gains (length - 1, 9, 3) for measurements 2..length, and P (9, 9).
    """
    p = settings.p0()
    q, r = settings.q(), settings.r()
    gains = np.empty((max(length - 1, 0), STATE_SIZE, 3))
    no_state = np.zeros((1, STATE_SIZE))  # the recursion needs P only; x is a placeholder
    no_measurement = np.zeros((1, 3))
    for k in range(length - 1):
        _, p = kf_predict(no_state, p, f, q)
        gains[k] = kf_gain(p, MEASUREMENT, r)
        _, p = kf_update(no_state, p, no_measurement, MEASUREMENT, r)
    return gains, p


def apply_gains(windows: FloatArray, f: FloatArray, gains: FloatArray) -> FloatArray:
    """Filtered states (n, 9) after the windows' measurements, with precomputed gains.

    Initialised at the first measurement with zero velocity and acceleration.
    """
    return filtered_positions(windows, f, gains)[1]


def filtered_positions(
    windows: FloatArray, f: FloatArray, gains: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Filtered positions at every step (n, L, 3) and the final state (n, 9)."""
    x = np.zeros((windows.shape[0], STATE_SIZE))
    x[:, :3] = windows[:, 0]
    positions = np.empty_like(windows)
    positions[:, 0] = windows[:, 0]
    for k in range(gains.shape[0]):
        x = x @ f.T
        x = x + (windows[:, k + 1] - x[:, :3]) @ gains[k].T
        positions[:, k + 1] = x[:, :3]
    return positions, x


@dataclass(frozen=True)
class KalmanPredictor:
    """The paper's EKF baseline: filter the history, then predict open loop.

    The forecast covariance is the filter's, P_k = F P Fᵀ + Q per step; with
    Table 1's Q = 10·I it grows fast, which is why ``rmse`` is usually
    replaced by the validation RMSE(t) before use.
    """

    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    settings: EkfSettings = field(default_factory=EkfSettings)
    name: str = "ekf"
    _f: FloatArray = field(init=False, repr=False, compare=False)
    _gains: FloatArray = field(init=False, repr=False, compare=False)
    _covariances: FloatArray = field(init=False, repr=False, compare=False)
    _powers: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Data-independent parts, computed once: filter gains and forecast covariances.
        f = ca_transition(self.step_s)
        gains, p = filter_gains(self.history, f, self.settings)
        covariances = np.empty((self.horizon, STATE_SIZE, STATE_SIZE))
        q, no_state = self.settings.q(), np.zeros((1, STATE_SIZE))
        for k in range(self.horizon):
            _, p = kf_predict(no_state, p, f, q)
            covariances[k] = p
        object.__setattr__(self, "_f", f)
        object.__setattr__(self, "_gains", gains)
        object.__setattr__(self, "_covariances", covariances)
        object.__setattr__(
            self,
            "_powers",
            np.stack([np.linalg.matrix_power(f, k + 1) for k in range(self.horizon)]),
        )

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        x = apply_gains(windows, self._f, self._gains)
        states = np.einsum("kij,nj->nki", self._powers, x)
        position_cov = self._covariances[:, :3, :3]
        rmse = np.sqrt(np.trace(position_cov, axis1=1, axis2=2) / 3.0)
        n = windows.shape[0]
        return Forecast(
            mean=states[..., :3],
            rmse=np.broadcast_to(rmse, (n, self.horizon)).copy(),
            covariance=np.broadcast_to(position_cov, (n, *position_cov.shape)).copy(),
        )
