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
   split. The fused covariance is the forecast's covariance.

Choosing Q (:func:`fit_fusion`). The candidates are Q ∈ :data:`Q_GRID`·I
(Table 1's 10·I among them) and the limit Q → ∞, where the gain on the
position is the identity and the fused forecast *is* the LSTM's
(``network_only``; implemented exactly, not as a large Q). A finite Q is
taken only when the validation split can tell that it helps:

- at least :attr:`FusionSelection.min_trajectories` validation
  trajectories (10), and
- the best finite Q (lowest validation ADE) beats the LSTM alone in a
  one-sided paired t-test across validation *trajectories* (the windows of
  one trajectory overlap and are not independent) at level 5 %, Bonferroni
  corrected for the number of Q tried: mean per-trajectory ADE gain
  > t_{n−1, 1−0.05/|grid|} × its standard error.

Otherwise the fusion follows the LSTM. So on the test split the fusion is the
LSTM unless validation showed, beyond its own noise, that the kinematic prior
improves it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import t as student_t

from muas.data.windows import DEFAULT_WINDOW, Windows
from muas.errors import MuasInputError
from muas.prediction.base import Forecast, check_history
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
    network_only: bool = False
    """The limit Q → ∞: the forecast mean is the network's own forecast, exactly,
    and the covariance the posterior of that limit, diag(R_k). :func:`fit_fusion`
    chooses it when validation cannot show that a finite Q helps."""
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
        if self.network_only:
            # Q → ∞: P⁻ → ∞, so the gain on positions → I and P⁺ → R_k.
            covariances = np.stack([np.diag(r) for r in self.pseudo_noise])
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
        if self.network_only:
            means = np.array(observations, dtype=float)
        else:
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


NETWORK_ONLY = "network-only"
"""Key of the Q → ∞ candidate (the LSTM alone) in :attr:`FusionChoice.validation_ade`."""


@dataclass(frozen=True)
class FusionSelection:
    """When validation may choose a finite Q over the LSTM alone (see the module docstring)."""

    grid: tuple[float, ...] = Q_GRID
    """Finite process-noise levels tried, Q = q·I9."""
    min_trajectories: int = 10
    """Fewer validation trajectories than this: follow the LSTM without testing. Below
    about ten, the spread of per-trajectory errors (heavy-tailed: one circling flight
    can dominate) is itself too uncertain for a paired test to mean anything."""
    significance: float = 0.05
    """One-sided level of the paired t-test, before the Bonferroni correction over ``grid``."""

    def __post_init__(self) -> None:
        if not self.grid or any(not (math.isfinite(q) and q > 0) for q in self.grid):
            raise MuasInputError(f"fusion Q grid must hold positive numbers, got {self.grid}")
        if self.min_trajectories < 2:
            raise MuasInputError(
                f"fusion min_trajectories must be >= 2, got {self.min_trajectories}"
            )
        if not 0 < self.significance < 1:
            raise MuasInputError(f"fusion significance must be in (0, 1), got {self.significance}")


@dataclass(frozen=True)
class FusionChoice:
    """What :func:`fit_fusion` chose on validation, and why."""

    process_noise: float | None
    """The chosen q of Q = q·I, or ``None`` for the LSTM alone (Q → ∞)."""
    validation_ade: dict[str, float]
    """Validation ADE over all windows, m, of every candidate: ``str(q)`` and
    :data:`NETWORK_ONLY`."""
    best_q: float
    """The finite q with the lowest validation ADE (the one tested)."""
    trajectories: int
    """Validation trajectories (the paired test's sample size)."""
    gain_m: float
    """Mean over validation trajectories of (LSTM ADE − fused ADE at ``best_q``), m."""
    standard_error_m: float
    """Standard error of ``gain_m``, m (NaN with fewer than two trajectories)."""
    critical_t: float
    """The t value ``gain_m / standard_error_m`` had to exceed (NaN when not tested)."""
    reason: str
    """One line: the rule that decided."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: NaN as ``None``."""
        return {
            k: None if isinstance(v, float) and math.isnan(v) else v
            for k, v in asdict(self).items()
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FusionChoice:
        """Inverse of :meth:`to_dict`."""

        def number(key: str) -> float:
            return math.nan if data[key] is None else float(data[key])

        chosen = data["process_noise"]
        return cls(
            process_noise=None if chosen is None else float(chosen),
            validation_ade={str(k): float(v) for k, v in data["validation_ade"].items()},
            best_q=float(data["best_q"]),
            trajectories=int(data["trajectories"]),
            gain_m=number("gain_m"),
            standard_error_m=number("standard_error_m"),
            critical_t=number("critical_t"),
            reason=str(data["reason"]),
        )


def _trajectory_means(values: FloatArray, traj_ids: NDArray[np.object_]) -> FloatArray:
    """Mean of ``values`` (n,) per trajectory, in sorted id order."""
    _, index = np.unique(traj_ids.astype(str), return_inverse=True)
    sums = np.bincount(index, weights=values)
    result: FloatArray = sums / np.bincount(index)
    return result


def fit_fusion(
    network: NeuralPredictor,
    val: Windows,
    base: EkfSettings | None = None,
    selection: FusionSelection | None = None,
) -> tuple[EkfLstmPredictor, FusionChoice]:
    """Fit R_k from the network's validation residuals and choose Q (module docstring).

    Args:
        network: the trained LSTM.
        val: validation windows, with their trajectory ids (the test pairs by trajectory).
        base: filter settings other than Q (Table 1's by default).
        selection: the candidates and the rule; defaults when ``None``.

    Returns:
        The fused predictor, with its validation RMSE(t), and the choice.
    """
    base = base or EkfSettings()
    selection = selection or FusionSelection()
    if len(val) == 0:
        raise MuasInputError("the fusion needs validation windows to fit R_k")
    observations = network.predict_positions(val.history)  # the same for every Q: once
    residual = observations - val.future
    pseudo_noise = np.maximum(np.mean(residual**2, axis=0), 1e-4)  # (H, 3)
    lstm_error = np.linalg.norm(residual, axis=-1).mean(axis=1)  # per window, m
    ade: dict[str, float] = {NETWORK_ONLY: float(lstm_error.mean())}
    best: tuple[EkfLstmPredictor, FloatArray, FloatArray] | None = None
    for q in selection.grid:
        candidate = EkfLstmPredictor(network, pseudo_noise, replace(base, process_noise=q))
        state = apply_gains(val.history, candidate._f, candidate._history_gains)
        fused = candidate._fuse(state, observations).mean
        error = np.linalg.norm(fused - val.future, axis=-1).mean(axis=1)
        ade[str(q)] = float(error.mean())
        if best is None or ade[str(q)] < ade[str(best[0].ekf.process_noise)]:
            best = (candidate, fused, error)
    assert best is not None  # FusionSelection refuses an empty grid
    fused_predictor, fused_mean, fused_error = best
    best_q = fused_predictor.ekf.process_noise
    gains = _trajectory_means(lstm_error - fused_error, val.traj_ids)
    n = len(gains)
    gain = float(gains.mean())
    se = float(gains.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    critical = math.nan
    if n < selection.min_trajectories:
        chosen = False
        reason = (
            f"{n} validation trajectories, fewer than the {selection.min_trajectories} "
            "needed to choose: the LSTM alone (Q → ∞)"
        )
    else:
        level = selection.significance / len(selection.grid)
        critical = float(student_t.ppf(1 - level, n - 1))
        chosen = gain > 0 and (se == 0 or gain > critical * se)
        verdict = "exceeds" if chosen else "does not exceed"
        reason = (
            f"Q = {best_q:g}·I gains {gain:.1f} ± {se:.1f} m per trajectory over "
            f"{n} validation trajectories; t {verdict} {critical:.2f} "
            f"(one-sided {selection.significance:g}, Bonferroni over {len(selection.grid)} Q)"
        ) + ("" if chosen else ": the LSTM alone (Q → ∞)")
    choice = FusionChoice(
        process_noise=best_q if chosen else None,
        validation_ade=ade,
        best_q=best_q,
        trajectories=n,
        gain_m=gain,
        standard_error_m=se,
        critical_t=critical,
        reason=reason,
    )
    if chosen:
        predictor, mean = fused_predictor, fused_mean
    else:
        predictor = EkfLstmPredictor(network, pseudo_noise, base, network_only=True)
        mean = observations
    step_rmse = np.sqrt(np.mean((mean - val.future) ** 2, axis=(0, 2)))
    return replace(predictor, step_rmse=step_rmse), choice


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
