"""EKF–LSTM fusion (paper §2.1.2, eqs. 1–2), in both uses of SPEC §4.

Reading of the paper's equations. Eq. 1 makes the LSTM's one-step output the
prior mean, x̂_t|t−1 = LSTM(X_1..X_t), while the covariance is propagated
kinematically, P_t|t−1 = F P Fᵀ + Q; eq. 2 corrects with an observation z_t
through the Kalman gain. The paper does not say what z_t is when forecasting
(there are no future measurements), so muas implements both readings:

1. **Tracking** (:class:`EkfLstmTracker`): z_t is the noisy measurement. The
   prior position is the LSTM's one-step prediction from the last L filtered
   positions; velocity and acceleration come from the kinematic transition.
   The closed loop does not use it: its tracker is the constant-acceleration
   :class:`muas.safety.KalmanTracker`, built on the same kernels
   (:mod:`muas.prediction.ekf`).
2. **Forecasting** (:class:`EkfLstmPredictor`): the history is filtered
   (Table 1's filter, measurement R0), then rolled forward: at each future
   step the constant-acceleration prior F x is corrected with the LSTM's
   rolled-out prediction as a pseudo-observation whose noise R_k is the
   LSTM's per-axis residual variance at horizon step k on the validation
   split. Q is chosen on the validation split from a grid (Table 1's 10·I
   among them), so the fusion is never worse than the LSTM there; where the
   LSTM is much better than the kinematic prior, the chosen Q is large and
   the fused forecast follows the LSTM. The fused covariance is the
   forecast's covariance.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from muas.data.windows import DEFAULT_WINDOW
from muas.prediction.base import Forecast, check_history, error_metrics
from muas.prediction.ekf import (
    MEASUREMENT,
    STATE_SIZE,
    EkfSettings,
    apply_gains,
    ca_transition,
    filter_gains,
    filtered_positions,
    kf_gain,
    kf_predict,
    kf_update,
)
from muas.prediction.neural import NeuralPredictor
from muas.types import FloatArray

Q_GRID = (1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4)
"""Process-noise levels tried on validation data (10 is Table 1's)."""


@dataclass(frozen=True)
class EkfLstmPredictor:
    """Rolling EKF–LSTM forecast: kinematic prior fused with LSTM pseudo-observations."""

    network: NeuralPredictor
    pseudo_noise: FloatArray
    """R_k diagonals, shape (H, 3), m²: the LSTM's validation residual variance per step."""
    ekf: EkfSettings = field(default_factory=EkfSettings)
    step_rmse: FloatArray | None = None
    """Validation RMSE(t) of the fused forecast; ``None`` uses the fused covariance."""
    name: str = "ekf-lstm"
    measurement_noise_m: float = 0.0
    """Known σ of measured histories, m. When > 0 the history is first filtered
    (Table 1's Q, R = σ²·I) and the LSTM forecasts from the filtered positions:
    the tracking use of the fusion in front of the forecasting use."""
    _f: FloatArray = field(init=False, repr=False, compare=False)
    _history_gains: FloatArray = field(init=False, repr=False, compare=False)
    _tracking_gains: FloatArray = field(init=False, repr=False, compare=False)
    _covariances: FloatArray = field(init=False, repr=False, compare=False)
    _from_state: FloatArray = field(init=False, repr=False, compare=False)
    _from_observations: FloatArray = field(init=False, repr=False, compare=False)

    @property
    def history(self) -> int:
        return self.network.history

    @property
    def horizon(self) -> int:
        return self.network.horizon

    @property
    def step_s(self) -> float:
        return self.network.step_s

    def __post_init__(self) -> None:
        # The covariance recursion does not depend on the data: run it once.
        f = ca_transition(self.step_s)
        q = self.ekf.q()
        history_gains, p = filter_gains(self.history, f, self.ekf)
        x_dummy = np.zeros((1, STATE_SIZE))
        gains = np.empty((self.horizon, STATE_SIZE, 3))
        covariances = np.empty((self.horizon, 3, 3))
        for k in range(self.horizon):
            _, p = kf_predict(x_dummy, p, f, q)
            r = np.diag(self.pseudo_noise[k])
            gains[k] = kf_gain(p, MEASUREMENT, r)
            _, p = kf_update(x_dummy, p, np.zeros((1, 3)), MEASUREMENT, r)
            covariances[k] = p[:3, :3]
        tracking = EkfSettings(measurement_noise=max(self.measurement_noise_m, 1e-3) ** 2)
        object.__setattr__(self, "_tracking_gains", filter_gains(self.history, f, tracking)[0])
        object.__setattr__(self, "_f", f)
        object.__setattr__(self, "_history_gains", history_gains)
        object.__setattr__(self, "_covariances", covariances)
        # The fused rollout x_k = (I − K_k H) F x_{k−1} + K_k z_k is linear in the
        # start state and the LSTM positions: unroll it once into matrices.
        from_state = np.empty((self.horizon, 3, STATE_SIZE))
        from_observations = np.zeros((self.horizon, self.horizon, 3, 3))
        phi = np.eye(STATE_SIZE)
        psi = np.zeros((self.horizon, STATE_SIZE, 3))
        for k in range(self.horizon):
            step = (np.eye(STATE_SIZE) - gains[k] @ MEASUREMENT) @ f
            phi = step @ phi
            psi = np.einsum("ab,jbc->jac", step, psi)
            psi[k] = gains[k]
            from_state[k] = phi[:3]
            from_observations[k] = psi[:, :3]
        # As two plain matrix products: state (9, 3H) and observations (3H, 3H).
        state_matrix = from_state.transpose(2, 0, 1).reshape(STATE_SIZE, -1)
        observation_matrix = from_observations.transpose(1, 3, 0, 2).reshape(
            3 * self.horizon, 3 * self.horizon
        )
        object.__setattr__(self, "_from_state", state_matrix)
        object.__setattr__(self, "_from_observations", observation_matrix)

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        if self.measurement_noise_m > 0:
            windows, x = filtered_positions(windows, self._f, self._tracking_gains)
        else:
            x = apply_gains(windows, self._f, self._history_gains)
        return self._fuse(x, self.network.predict_positions(windows))

    def _fuse(self, x: FloatArray, observations: FloatArray) -> Forecast:
        """Roll the filtered states ``x`` (n, 9) forward, fused with LSTM positions (n, H, 3)."""
        covariances = self._covariances
        n = len(observations)
        flat = x @ self._from_state + observations.reshape(n, -1) @ self._from_observations
        means = flat.reshape(n, self.horizon, 3)
        if self.step_rmse is not None:
            rmse = np.broadcast_to(self.step_rmse, (n, self.horizon)).copy()
        else:
            rmse = np.broadcast_to(
                np.sqrt(np.trace(covariances, axis1=1, axis2=2) / 3), (n, self.horizon)
            ).copy()
        return Forecast(
            mean=means,
            rmse=rmse,
            covariance=np.broadcast_to(covariances, (n, *covariances.shape)).copy(),
        )


def fit_fusion(
    network: NeuralPredictor,
    val_history: FloatArray,
    val_future: FloatArray,
    base: EkfSettings | None = None,
    grid: tuple[float, ...] = Q_GRID,
) -> tuple[EkfLstmPredictor, dict[float, float]]:
    """Fit R_k from the network's validation residuals and choose Q on validation ADE.

    Returns the fused predictor (with its validation RMSE(t)) and the
    validation ADE of every Q tried.
    """
    base = base or EkfSettings()
    observations = network.predict_positions(val_history)  # the same for every Q: once
    residual = observations - val_future
    pseudo_noise = np.maximum(np.mean(residual**2, axis=0), 1e-4)  # (H, 3)
    scores: dict[float, float] = {}
    best: EkfLstmPredictor | None = None
    best_fused = observations
    for q in grid:
        candidate = EkfLstmPredictor(network, pseudo_noise, replace(base, process_noise=q))
        state = apply_gains(val_history, candidate._f, candidate._history_gains)
        fused_mean = candidate._fuse(state, observations).mean
        ade = error_metrics(fused_mean, val_future).ade
        scores[q] = ade
        if best is None or ade < scores[best.ekf.process_noise]:
            best, best_fused = candidate, fused_mean
    assert best is not None  # the grid is not empty
    step_rmse = np.sqrt(np.mean((best_fused - val_future) ** 2, axis=(0, 2)))
    return replace(best, step_rmse=step_rmse), scores


@dataclass
class EkfLstmTracker:
    """Tracking filter for a batch of aircraft: LSTM prior, Kalman correction.

    Call :meth:`step` with each new measurement batch (n, 3). Until L
    filtered positions exist, the prior is the kinematic one (F x).
    """

    network: NeuralPredictor
    measurement_noise_m: float
    """Standard deviation of the measured positions, metres."""
    ekf: EkfSettings = field(default_factory=EkfSettings)
    dt_s: float = DEFAULT_WINDOW.step_s
    state: FloatArray = field(default_factory=lambda: np.zeros((0, STATE_SIZE)))
    covariance: FloatArray = field(default_factory=lambda: np.eye(STATE_SIZE))
    _filtered: list[FloatArray] = field(default_factory=list)

    def step(self, measurement: FloatArray) -> FloatArray:
        """Fuse one measurement per aircraft; returns filtered positions (n, 3)."""
        z = np.atleast_2d(np.asarray(measurement, dtype=float))
        r = (self.measurement_noise_m**2 + 1e-6) * np.eye(3)
        if self.state.shape[0] != z.shape[0]:
            self.state = np.zeros((z.shape[0], STATE_SIZE))
            self.state[:, :3] = z
            self.covariance = self.ekf.p0()
            self._filtered = [z.copy()]
            return z.copy()
        f = ca_transition(self.dt_s)
        x, p = kf_predict(self.state, self.covariance, f, self.ekf.q())
        if len(self._filtered) >= self.network.history:
            window = np.stack(self._filtered[-self.network.history :], axis=1)
            prior = self.network.predict_positions(window)[:, 0]
            x[:, :3] = prior
        x, p = kf_update(x, p, z, MEASUREMENT, r)
        self.state, self.covariance = x, p
        self._filtered.append(x[:, :3].copy())
        del self._filtered[: -self.network.history]
        return x[:, :3].copy()
