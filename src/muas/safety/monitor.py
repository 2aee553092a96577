"""The online safety logic of one UAV: track, predict, assess, decide (paper §2.4).

:class:`SafetyMonitor` is the component a flight stack embeds. Each control
period it takes the measured positions of the UAV and of one intruder and
returns a :class:`Decision`: the collision risk, whether an alert is up, the
acceleration to command, and why. The simulator drives it exactly as a
flight stack would; nothing in it knows the truth.

Per step: both aircraft are filtered (a :class:`~muas.safety.tracking.Tracker`
each); at each predictor step (1 s) both are forecast from their filtered
histories and the risk estimator gives P_c and P_total; the alerting rule
turns that into an alert; an alert or the intruder inside the VO activation
range switches the UAV from its nominal path to the avoidance controller,
whose first control is applied. The UAV returns to its nominal path once no
alert has been raised for ``release_s`` and the aircraft are diverging.

The monitor takes its parts: the trackers (a factory), the predictor, the risk
estimator, the controller and the alerting rule. Left out, the trackers, the
estimator and the rule are the paper's (Kalman trackers, TDC, threshold on
P_total), built from :class:`MonitorSettings`.

Imperfect surveillance (docs/evaluation.md, "Sensors and faults"): the intruder's
measurement may be missing at a step (``None`` or NaN: its tracker coasts), carry
its age (a delayed report, fused at its time of validity), be gated out by
the tracker, or repeat the previous report exactly (a frozen one: set aside as
missing by the tracker). Until the intruder's first measurement there is nothing to assess
or avoid. A forecast (or risk estimate) that is not finite raises the alert:
fail-safe, because the last assessment says nothing about a conflict that
develops while the predictor is down, and the avoidance controller needs only
the tracker's estimate; the fault is counted (``nonfinite_forecasts``).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from muas.control.base import Controller, ControlProblem, ControlResult, IntruderForecast
from muas.control.model import UavModel, saturate_control
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.risk.base import RiskEstimator
from muas.risk.encounter import path_from_forecast
from muas.risk.tdc import TdcEstimator, TdcSettings
from muas.safety.alerting import AlertRule, ThresholdAlert
from muas.safety.fleet import blend_near_term, turn_extrapolations
from muas.safety.paths import NominalPath, state_at
from muas.safety.tracking import (
    REPEAT_MOTION_M,
    KalmanTracker,
    TrackCounts,
    Tracker,
    TrackerFactory,
    kalman_trackers,
    turn_extrapolation,
)
from muas.types import FloatArray

Mode = Literal["nominal", "avoid"]
Activation = Literal["range", "alert"]
ControlPrediction = Literal["tracker", "forecast"]

NOISE_SIGMA_M = 1.0
"""σ of the position measurements when nothing else is said (one run, one scenario), m."""


@dataclass(frozen=True)
class MonitorSettings:
    """How the monitor decides; the defaults are the paper's where it gives them."""

    noise_sigma_m: float = NOISE_SIGMA_M
    """σ of the position measurements the trackers assume, metres."""
    tdc: TdcSettings = field(default_factory=TdcSettings)
    """The risk estimator's settings (paper: D_s = 40 m, P_t = 0.1, 1000 trials)."""
    vo_activation: Activation = "range"
    """``range``: the VO applies while the intruder is within ``vo_range_m`` (the
    paper); ``alert``: from the alert on, for as long as the UAV avoids."""
    vo_range_m: float = 75.0
    """VO activation range, metres (paper: 75)."""
    release_s: float = 3.0
    """Back to the nominal path after this long without an alert, once diverging."""
    release_horizontal_m: float = 0.0
    """Avoidance also goes on while the intruder is this close horizontally, m, diverging
    or not: a UAV that passed above or below must not climb or descend back to its path
    beside the intruder (an NMAC is within 152.4 m across and ±30.48 m). 0: no such
    hold (the paper's)."""
    tracking_gain: float = 0.25
    """k_p of the nominal path-following law a = k_p Δp + 2√k_p Δv, 1/s²."""
    jerk_sigma: float = 3.0
    """Trackers' process noise, m/s³."""
    intruder_sigma_m: tuple[float, float, float] | None = None
    """Per-axis σ (x, y, z) of the intruder's measurements the intruder tracker assumes
    (its R), metres, where the sensor differs from ``noise_sigma_m`` (ADS-B: the NACp's
    horizontal σ and the geometric-altitude σ); None: ``noise_sigma_m``."""
    sensor_error_in_risk: bool = True
    """Where ``intruder_sigma_m`` is set (a sensor other than the white noise the
    predictor's RMSE(t) was measured with), add its per-axis RMS error in quadrature to
    the intruder's forecast spread at every step, for the TDC cones and the planner's
    margin. An error correlated over a minute (ADS-B's Gauss-Markov error, τ = 60 s)
    does not average out in the track, so the whole 20 s forecast is that far off;
    False: the spread of the predictor alone (the cones then understate the risk)."""
    innovation_gate: float | None = None
    """Chi-square threshold (3 dof) of the intruder tracker's innovation gate (e.g.
    :data:`~muas.safety.tracking.CHI2_GATE_3DOF`); None: no gate (the paper's)."""
    repeat_motion_m: float | None = REPEAT_MOTION_M
    """The intruder tracker sets aside a report that repeats the previous one exactly
    while the track moves more than this since (a frozen report, treated as missing; see
    :class:`~muas.safety.tracking.KalmanTracker`), metres; None: every report is fused."""
    near_term_s: float = 0.0
    """Over this many seconds from now the forecast path of both aircraft fades from the
    trackers' coordinated-turn extrapolation (weight 1 now) into the predictor's forecast
    (weight 1 from ``near_term_s`` on), linearly, before the risk estimate and the planner
    see it. A predictor fitted to a 10 s window of 1 Hz positions lags a manoeuvre by
    seconds (its turn rate is the window's average: an intruder that reverses its turn
    is forecast still turning the old way), while the trackers' state at 10 Hz has the
    current velocity and acceleration. The spread stays the predictor's. 0: the
    predictor's forecast alone (the paper's)."""
    control_prediction: ControlPrediction = "tracker"
    """Where the controller's intruder positions (over its 2–4 s horizon) come from:
    ``tracker``, a coordinated-turn extrapolation of the latest filtered state at the
    control rate (the paper: "the most recent state estimates"), or ``forecast``, the
    in-loop predictor's 1 s forecast interpolated (older by up to one predictor step)."""

    def __post_init__(self) -> None:
        if not self.noise_sigma_m >= 0:
            raise MuasInputError(f"noise sigma must be >= 0 m, got {self.noise_sigma_m}")
        if not self.release_horizontal_m >= 0:
            raise MuasInputError(
                f"release_horizontal_m must be >= 0 m, got {self.release_horizontal_m}"
            )
        if self.control_prediction not in ("tracker", "forecast"):
            raise MuasInputError(
                f"control prediction must be tracker or forecast, got {self.control_prediction!r}"
            )
        if self.vo_activation not in ("range", "alert"):
            raise MuasInputError(
                f"VO activation must be range or alert, got {self.vo_activation!r}"
            )
        if self.intruder_sigma_m is not None and (
            len(self.intruder_sigma_m) != 3 or not all(s > 0 for s in self.intruder_sigma_m)
        ):
            raise MuasInputError(
                f"intruder sigma must be three values > 0 m, got {self.intruder_sigma_m}"
            )
        if self.innovation_gate is not None and not self.innovation_gate > 0:
            raise MuasInputError(f"innovation gate must be > 0, got {self.innovation_gate}")
        if self.repeat_motion_m is not None and not self.repeat_motion_m >= 0:
            raise MuasInputError(f"repeat motion must be >= 0 m, got {self.repeat_motion_m}")
        if not (math.isfinite(self.near_term_s) and self.near_term_s >= 0):
            raise MuasInputError(f"near term must be >= 0 s, got {self.near_term_s}")
        for name in ("vo_range_m", "release_s", "tracking_gain", "jerk_sigma"):
            if not getattr(self, name) > 0:
                raise MuasInputError(f"monitor {name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class Decision:
    """What the monitor decided at one step."""

    t: float
    mode: Mode
    alert: bool
    """P_total of the latest assessment above the threshold."""
    p_step: float
    """Latest P_c (NaN before the first assessment)."""
    p_total: float
    assessed: bool
    """A new risk assessment was made at this step."""
    accel: FloatArray
    """(3,) acceleration command, m/s²."""
    vo_active: bool
    own_estimate: FloatArray
    """(6,) filtered UAV state."""
    intruder_estimate: FloatArray
    """(6,) filtered intruder state (NaN before its first measurement)."""
    control: ControlResult | None
    """The avoidance controller's answer (None in nominal mode)."""
    step_time_s: float
    """Wall time of this step (tracking, prediction, risk and control)."""


class SafetyMonitor:
    """Online risk assessment and avoidance for one UAV against one intruder."""

    def __init__(
        self,
        model: UavModel,
        path: NominalPath,
        predictor: Predictor,
        controller: Controller | None,
        settings: MonitorSettings | None = None,
        rng: np.random.Generator | None = None,
        *,
        trackers: TrackerFactory | None = None,
        estimator: RiskEstimator | None = None,
        alerting: AlertRule | None = None,
    ) -> None:
        """Args:
        model: the UAV (control step, horizon, limits).
        path: its nominal path.
        predictor: forecasts both aircraft at its own step from filtered histories.
        controller: the avoidance controller (None: never avoids, ``none``).
        settings: thresholds and ranges; the defaults are the paper's.
        rng: the risk estimator's random numbers.
        trackers: makes one tracker per aircraft (default: Kalman at the control step; the
            intruder's with ``settings.intruder_sigma_m`` and ``settings.innovation_gate``).
        estimator: the risk estimator (default: TDC with ``settings.tdc``).
        alerting: the alerting rule (default: P_total above ``settings.tdc.alert_threshold``).
        """
        self.model = model
        self.path = path
        self.predictor = predictor
        self.controller = controller
        self.settings = settings or MonitorSettings()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        s = self.settings
        self.trackers = trackers or kalman_trackers(model.dt_s, s.noise_sigma_m, s.jerk_sigma)
        self.intruder_trackers = trackers or self._default_intruder_trackers()
        self.estimator: RiskEstimator = estimator or TdcEstimator(s.tdc)
        self.alerting: AlertRule = alerting or ThresholdAlert(s.tdc.alert_threshold)
        sigma = s.intruder_sigma_m if s.sensor_error_in_risk else None
        # Per-axis mean variance: the cones are round, the error need not be. Also on both
        # columns of a per-window-hv spread: taking them apart (ADS-B: σ 37.8 m across,
        # 23 m up, against the mean's 33.6 m on both) was measured worse on 1 000
        # encounter-model encounters (NMAC 7 → 10, alerts later: docs/evaluation.md).
        self._sensor_var = 0.0 if sigma is None else float(np.mean(np.square(sigma)))
        ratio = predictor.step_s / model.dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise MuasInputError(
                f"the predictor's step ({predictor.step_s} s) must be a multiple of the "
                f"control step ({model.dt_s} s)"
            )
        self._ratio = round(ratio)
        needed = self.settings.tdc.steps_needed
        if predictor.horizon < needed:
            raise MuasInputError(
                f"the predictor forecasts {predictor.horizon} steps; the TDC needs {needed}"
            )
        self.reset()

    def _default_intruder_trackers(self) -> TrackerFactory:
        s = self.settings
        if (
            s.intruder_sigma_m is None
            and s.innovation_gate is None
            and s.repeat_motion_m == REPEAT_MOTION_M
        ):
            return kalman_trackers(self.model.dt_s, s.noise_sigma_m, s.jerk_sigma)

        def make() -> Tracker:
            return KalmanTracker(
                self.model.dt_s,
                s.noise_sigma_m,
                s.jerk_sigma,
                measurement_sigmas_m=s.intruder_sigma_m,
                gate=s.innovation_gate,
                repeat_motion_m=s.repeat_motion_m,
            )

        return make

    def reset(self) -> None:
        """Forget everything (a new encounter)."""
        self._own = self.trackers()
        self._intruder = self.intruder_trackers()
        self.nonfinite_forecasts = 0
        """Assessments whose forecast or risk was not finite (each raised the alert)."""
        self.alerting.reset()
        length = (self.predictor.history - 1) * self._ratio + 1
        self._history: deque[FloatArray] = deque(maxlen=length)
        self._steps = 0
        self._mode: Mode = "nominal"
        self._alert = False
        self._last_alert_t = -math.inf
        self._p_step = math.nan
        self._p_total = math.nan
        self._forecast_t = math.nan
        self._forecast_path: FloatArray | None = None
        self._forecast_rmse: FloatArray | None = None
        self._forecast_vertical_rmse: FloatArray | None = None
        self._forecast_ok = True
        if self.controller is not None:
            self.controller.reset()

    def start(self, own_state: FloatArray) -> None:
        """Optionally initialise the UAV's tracker with its known state [p, v] (6,)."""
        self._own.start(own_state[:3], own_state[3:])

    def _assess(self, t: float) -> bool:
        if len(self._history) < self._history.maxlen:  # type: ignore[operator]
            return False
        window = np.stack(list(self._history)[:: self._ratio], axis=1)  # (2, L, 3)
        forecast = self.predictor.forecast(window)
        if not (np.all(np.isfinite(forecast.mean)) and np.all(np.isfinite(forecast.rmse))):
            return self._forecast_failed()
        path, rmse = path_from_forecast(window, forecast)
        if self.settings.near_term_s > 0:
            path = self._near_term(path)
        if self._sensor_var > 0.0:
            rmse = rmse.copy()
            rmse[1] = np.sqrt(rmse[1] ** 2 + self._sensor_var)
        estimate = self.estimator.estimate(path[:1], rmse[:1], path[1:], rmse[1:], self.rng)
        if not (np.isfinite(estimate.p_step[0]) and np.isfinite(estimate.p_total[0])):
            return self._forecast_failed()
        self._forecast_ok = True
        self._p_step = float(estimate.p_step[0])
        self._p_total = float(estimate.p_total[0])
        self._alert = self.alerting.update(estimate)
        self._forecast_t = t
        self._forecast_path = path[1]
        # The planner's margin: the intruder's (horizontal, where the spread has two).
        self._forecast_rmse = rmse[1] if rmse.ndim == 2 else rmse[1, :, 0]
        self._forecast_vertical_rmse = None if rmse.ndim == 2 else rmse[1, :, 1]
        return True

    def _near_term(self, path: FloatArray) -> FloatArray:
        """Both forecast paths (2, H+1, 3) with their first ``near_term_s`` faded in from the
        trackers' extrapolation (``MonitorSettings.near_term_s``)."""
        step = self.predictor.step_s
        times = np.arange(path.shape[1], dtype=np.float64) * step
        states = np.stack([self._own.state, self._intruder.state])
        tracked = turn_extrapolations(states, times)
        return blend_near_term(path, tracked, step, self.settings.near_term_s)

    def _forecast_failed(self) -> bool:
        """A forecast or risk that is not finite: raise the alert (fail-safe, see the module
        docstring), keep the last P values and forecast, count it. Not an assessment."""
        self.nonfinite_forecasts += 1
        self._alert = True
        self._forecast_ok = False
        return False

    @property
    def track_counts(self) -> TrackCounts:
        """What the intruder's tracker did with its measurements in this encounter."""
        return self._intruder.counts

    def intruder_prediction(self, t: float, intruder: FloatArray) -> FloatArray:
        """Intruder positions (N+1, 3) at t + k·Δt for the controller (see
        ``MonitorSettings.control_prediction``). ``forecast``: the latest forecast moved
        to start at the current estimate; constant velocity before the first one."""
        n, dt = self.model.horizon, self.model.dt_s
        offsets: FloatArray = np.arange(n + 1, dtype=np.float64) * dt
        if self.settings.control_prediction == "tracker":
            return turn_extrapolation(self._intruder.state, offsets)
        if self._forecast_path is None:
            result: FloatArray = intruder[:3] + offsets[:, None] * intruder[3:]
            return result
        age = t - self._forecast_t
        times = np.arange(len(self._forecast_path)) * self.predictor.step_s
        query = age + offsets
        path = self._forecast_path
        along = np.column_stack([np.interp(query, times, path[:, i]) for i in range(3)])
        # Beyond the forecast: continue the last segment.
        beyond = query > times[-1]
        if beyond.any():
            last_v = (path[-1] - path[-2]) / self.predictor.step_s
            along[beyond] = path[-1] + (query[beyond] - times[-1])[:, None] * last_v
        now = np.array([np.interp(age, times, path[:, i]) for i in range(3)])
        shifted: FloatArray = along + (intruder[:3] - now)
        return shifted

    def _intruder_forecast(self, t: float) -> IntruderForecast | None:
        """The latest forecast of the intruder for planners that look past the controller's
        horizon, with the nominal path at the forecast's steps from now."""
        if not getattr(self.controller, "uses_forecast", False):
            return None
        if self._forecast_path is None or self._forecast_rmse is None or not self._forecast_ok:
            return None
        if not (
            np.all(np.isfinite(self._forecast_path)) and np.all(np.isfinite(self._forecast_rmse))
        ):
            return None  # a predictor fault: the planner keeps its last plan
        step = self.predictor.step_s
        offsets = np.arange(len(self._forecast_path), dtype=np.float64) * step
        return IntruderForecast(
            age_s=max(t - self._forecast_t, 0.0),
            step_s=step,
            positions=self._forecast_path,
            spread_m=self._forecast_rmse,
            reference=self.path.states(t + offsets),
            vertical_spread_m=self._forecast_vertical_rmse,
            position_sigma_m=math.sqrt(self._sensor_var),
            made_s=self._forecast_t,
        )

    @staticmethod
    def _observe(tracker: Tracker, measurement: FloatArray | None, age_s: float) -> FloatArray:
        if measurement is None:
            return tracker.coast()
        z = np.asarray(measurement, dtype=float)
        return tracker.update(z) if age_s == 0.0 else tracker.update(z, age_s)

    def step(
        self,
        t: float,
        own_measurement: FloatArray | None,
        intruder_measurement: FloatArray | None,
        intruder_age_s: float = 0.0,
    ) -> Decision:
        """One control period at time ``t`` (s): measured positions (3,) of both aircraft.

        A measurement may be missing (``None`` or NaN: that tracker coasts);
        ``intruder_age_s`` is how long ago the intruder's measurement was valid (a delayed
        report, fused at its time of validity and extrapolated to ``t``)."""
        started = time.perf_counter()
        own = self._observe(self._own, own_measurement, 0.0)
        intruder = self._observe(self._intruder, intruder_measurement, intruder_age_s)
        if not self._intruder.started:
            return self._untracked(t, own, started)
        self._history.append(np.array((own[:3], intruder[:3])))
        assessed = False
        if self._steps % self._ratio == 0:
            assessed = self._assess(t)
        self._steps += 1
        if self._alert:
            self._last_alert_t = t
        relative = intruder[:3] - own[:3]
        # np.linalg.norm of a vector is sqrt(x·x): the same number without its overhead.
        distance = math.sqrt(float(relative @ relative))
        closing = float(relative @ (intruder[3:] - own[3:])) < 0
        s = self.settings
        in_range = distance < s.vo_range_m
        if self.controller is not None:
            if self._alert or in_range:
                self._mode = "avoid"
            elif self._mode == "avoid" and not closing and t - self._last_alert_t >= s.release_s:
                beside = float(np.hypot(relative[0], relative[1])) < s.release_horizontal_m
                if not beside:
                    self._mode = "nominal"
        vo_active = self._mode == "avoid" and (in_range if s.vo_activation == "range" else True)
        result = None
        if self._mode == "avoid" and self.controller is not None:
            n, dt = self.model.horizon, self.model.dt_s
            times: FloatArray = t + np.arange(n + 1, dtype=np.float64) * dt
            reference = self.path.states(times)
            problem = ControlProblem(
                own,
                reference,
                self.intruder_prediction(t, intruder),
                self._own.velocity_covariance + self._intruder.velocity_covariance,
                vo_active,
                forecast=self._intruder_forecast(t),
            )
            result = self.controller.solve(problem)
            accel = result.accel
        else:
            # Only the reference now (the horizon's are the controller's).
            accel = self._follow_path(state_at(self.path, t), own)
        return Decision(
            t=t,
            mode=self._mode,
            alert=self._alert,
            p_step=self._p_step,
            p_total=self._p_total,
            assessed=assessed,
            accel=accel,
            vo_active=vo_active,
            own_estimate=own,
            intruder_estimate=intruder,
            control=result,
            step_time_s=time.perf_counter() - started,
        )

    def _follow_path(self, reference: FloatArray, own: FloatArray) -> FloatArray:
        """The nominal path-following law a = k_p Δp + 2√k_p Δv, saturated (3,) m/s²."""
        kp = self.settings.tracking_gain
        gain = 2 * math.sqrt(kp)
        # On floats (every nominal step): the same products and sums as the array form.
        e = (reference - own).tolist()
        command = np.array([kp * e[i] + gain * e[i + 3] for i in range(3)])
        accel: FloatArray = saturate_control(command, self.model)
        return accel

    def _untracked(self, t: float, own: FloatArray, started: float) -> Decision:
        """No intruder measurement yet: fly the nominal path, nothing to assess."""
        accel = self._follow_path(state_at(self.path, t), own)
        return Decision(
            t=t,
            mode=self._mode,
            alert=self._alert,
            p_step=self._p_step,
            p_total=self._p_total,
            assessed=False,
            accel=accel,
            vo_active=False,
            own_estimate=own,
            intruder_estimate=np.full(6, np.nan),
            control=None,
            step_time_s=time.perf_counter() - started,
        )
