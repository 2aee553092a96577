"""Physical baselines: constant velocity (CV), constant turn rate (CTR) and their blend.

CV and CTR are fitted to the whole history by least squares, so that measurement
noise on one sample does not wreck the forecast (a two-point CV does: the
trial in the predictor issue saw 334 m ADE with 10 m noise, against 233 m for
a least-squares fit).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from muas.data.windows import DEFAULT_WINDOW
from muas.errors import MuasInputError
from muas.prediction.base import Forecast, check_history
from muas.types import FloatArray


@lru_cache(maxsize=64)
def _line_fit(length: int) -> tuple[FloatArray, FloatArray]:
    """Least-squares line through ``length`` equally spaced samples.

    Returns the pseudo-inverse (2, L) mapping samples to (intercept at the
    last sample, slope per step), and the centred sample times (L,); read-only,
    cached per length (the loop forecasts once a second with the same length,
    and the SVD was a fifth of a CTR forecast).
    """
    steps = np.arange(length, dtype=float) - (length - 1)  # last sample at 0
    design = np.column_stack([np.ones(length), steps])
    pinv = np.linalg.pinv(design)
    pinv.flags.writeable = False
    steps.flags.writeable = False
    return pinv, steps


def _fit_spread(residuals: FloatArray, steps: FloatArray, future: FloatArray) -> FloatArray:
    """Prediction standard error of a line fit at ``future`` steps, per window: (n, H)."""
    n_samples = steps.size
    dof = max(n_samples - 2, 1)
    sigma = np.sqrt(np.sum(residuals**2, axis=(1, 2)) / (3 * dof))  # per-axis noise level
    centre = steps.mean()
    leverage = 1.0 / n_samples + (future - centre) ** 2 / np.sum((steps - centre) ** 2)
    result: FloatArray = sigma[:, None] * np.sqrt(leverage)[None, :]
    return result


@dataclass(frozen=True)
class ConstantVelocity:
    """Straight-line forecast from a least-squares velocity fit over the history.

    Exact on straight, constant-speed flight. Its model-based uncertainty is
    the line fit's prediction error, which ignores maneuvers: calibrate it on
    validation data (:class:`muas.prediction.calibration.Calibrated`) before
    it feeds a risk estimate.
    """

    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    name: str = "cv"

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        mean, coefficients = self._mean(windows)
        _, steps = _line_fit(self.history)
        future = np.arange(1, self.horizon + 1, dtype=float)
        fitted = coefficients[:, None, 0] + steps[None, :, None] * coefficients[:, None, 1]
        rmse = _fit_spread(windows - fitted, steps, future)
        return Forecast(mean=mean, rmse=rmse)

    def _mean(self, windows: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The forecast mean (n, H, 3) of checked ``windows`` (n, L, 3) and the line's
        coefficients (n, 2, 3): what :class:`BlendedTurn`'s weights need, no spread."""
        pinv, _ = _line_fit(self.history)
        coefficients: FloatArray = np.einsum("kl,nld->nkd", pinv, windows)  # (n, 2, 3)
        future = np.arange(1, self.horizon + 1, dtype=float)
        mean: FloatArray = (
            coefficients[:, None, 0] + future[None, :, None] * coefficients[:, None, 1]
        )
        return mean, coefficients


@dataclass(frozen=True)
class ConstantTurnRate:
    """Steady horizontal turn at constant speed, with constant climb rate.

    The horizontal model works on chords (the displacements between
    consecutive samples): on a circle sampled at a fixed step every chord has
    the same length and turns by the same angle, so fitting the chord
    headings with a line (turn rate per step) and averaging chord lengths
    (speed) makes the forecast exact on a steady turn and on a straight line.
    The fitted path is anchored where it best matches the whole history
    (least-squares offset), not at the last, noisiest, sample. The vertical is
    a least-squares line, as in :class:`ConstantVelocity`.
    """

    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    name: str = "ctr"

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        mean, rebuilt, anchor, z_fit = self._fit(windows)
        _, steps = _line_fit(windows.shape[1])
        future = np.arange(1, self.horizon + 1, dtype=float)
        fitted = np.concatenate(
            [
                rebuilt + (anchor - windows[:, -1, :2])[:, None, :],
                (z_fit[0][:, None] + steps[None, :] * z_fit[1][:, None])[..., None],
            ],
            axis=-1,
        )
        rmse = _fit_spread(windows - fitted, steps, future)
        return Forecast(mean=mean, rmse=rmse)

    def _fit(self, windows: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The forecast mean (n, H, 3) of checked ``windows`` (n, L, 3), with the rebuilt
        horizontal history (n, L, 2), its anchor (n, 2) and the vertical line (2, n) that
        the spread needs (:class:`BlendedTurn`'s weights use the mean alone)."""
        n, length = windows.shape[:2]
        chords = np.diff(windows[:, :, :2], axis=1)  # (n, L-1, 2)
        heading = np.unwrap(np.arctan2(chords[..., 0], chords[..., 1]), axis=1)
        pinv, chord_steps = _line_fit(length - 1)
        heading_fit = pinv @ heading.T  # (2, n): heading of the last chord, turn per step
        last_heading, turn = heading_fit[0], heading_fit[1]
        chord_length = np.linalg.norm(chords, axis=-1).mean(axis=1)
        # Anchor: rebuild the history backwards from the last sample along the
        # fitted chords, and shift by the mean misfit.
        back = last_heading[:, None] + chord_steps[None, :] * turn[:, None]
        back_chords = chord_length[:, None, None] * np.stack([np.sin(back), np.cos(back)], -1)
        rebuilt = windows[:, -1:, :2] - np.concatenate(
            [np.cumsum(back_chords[:, ::-1], axis=1)[:, ::-1], np.zeros((n, 1, 2))], axis=1
        )
        anchor = windows[:, -1, :2] + (windows[:, :, :2] - rebuilt).mean(axis=1)
        ahead = last_heading[:, None] + np.arange(1, self.horizon + 1)[None, :] * turn[:, None]
        ahead_chords = chord_length[:, None, None] * np.stack([np.sin(ahead), np.cos(ahead)], -1)
        horizontal = anchor[:, None, :] + np.cumsum(ahead_chords, axis=1)
        pinv_z, _ = _line_fit(length)
        z_fit = pinv_z @ windows[:, :, 2].T  # (2, n)
        future = np.arange(1, self.horizon + 1, dtype=float)
        vertical = z_fit[0][:, None] + future[None, :] * z_fit[1][:, None]
        mean = np.concatenate([horizontal, vertical[..., None]], axis=-1)
        return mean, rebuilt, anchor, z_fit


@dataclass(frozen=True)
class BlendedTurn:
    """CV and CTR blended per window by how well each predicted its own recent past.

    Each model is fitted to the history without its last ``held_out`` samples and
    forecasts them; the full-history forecasts are then averaged with weights
    inverse to those errors (horizontal mean square): a steady turn, which CTR
    follows and CV does not, gets CTR; a weave or a turn reversal, where CTR
    carries a turn that has already reversed, gets CV's average heading; straight
    flight gets about half of each (they agree there). This is a light form of
    multiple-model prediction: the models' recent errors choose between them, with
    no assumption about the noise level. Why: in the closed loop CTR failed on
    weaving intruders and CV on circling ones, on disjoint encounters
    (benchmarks/results/2026-12-18-default-1000-risk-mpc-cv.md).

    The model-based spread is the mixture's: the weighted variances plus the
    models' disagreement. With fewer than ``held_out`` + 4 samples the weights
    are one half each.
    """

    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    name: str = "blend"
    held_out: int = 4
    """Last history samples each model forecasts from the ones before them."""

    def __post_init__(self) -> None:
        if self.held_out < 1:
            raise MuasInputError(f"{self.name}: held_out must be at least 1, got {self.held_out}")

    def ctr_weight(self, windows: FloatArray) -> FloatArray:
        """Weight (n,) of the CTR forecast for each history window (n, L, 3), in [0, 1].

        Raises:
            MuasInputError: the windows are not (n, L, 3) or not finite."""
        length = np.shape(windows)[-2] if np.ndim(windows) >= 2 else 0
        checked = check_history(windows, length, self.name)
        return self._ctr_weight(checked)

    def _ctr_weight(self, windows: FloatArray) -> FloatArray:
        """:meth:`ctr_weight` of checked windows."""
        n, length = windows.shape[:2]
        fit = length - self.held_out
        if fit < 4:  # CTR needs three chords to fit a turn and test it
            return np.full(n, 0.5)
        early, truth = windows[:, :fit], windows[:, fit:, :2]
        errors = []
        # The means alone (``early`` is a slice of checked windows): the same numbers as
        # the forecasts' means, without their spreads.
        cv = ConstantVelocity(fit, self.held_out, self.step_s)._mean(early)[0]
        ctr = ConstantTurnRate(fit, self.held_out, self.step_s)._fit(early)[0]
        for predicted in (cv[..., :2], ctr[..., :2]):
            errors.append(np.mean(np.sum((predicted - truth) ** 2, axis=-1), axis=1))
        cv_error, ctr_error = errors
        total = cv_error + ctr_error
        # Equal (e.g. exact) fits: no evidence either way.
        weight: FloatArray = np.where(total > 1e-12, cv_error / np.maximum(total, 1e-12), 0.5)
        return weight

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        cv = ConstantVelocity(self.history, self.horizon, self.step_s).forecast(windows)
        ctr = ConstantTurnRate(self.history, self.horizon, self.step_s).forecast(windows)
        w = self._ctr_weight(windows)[:, None]
        mean = w[..., None] * ctr.mean + (1.0 - w[..., None]) * cv.mean
        disagreement = np.sum((ctr.mean - cv.mean) ** 2, axis=-1) / 3.0  # per axis
        variance = w * ctr.rmse**2 + (1.0 - w) * cv.rmse**2 + w * (1.0 - w) * disagreement
        return Forecast(mean=mean, rmse=np.sqrt(variance))
