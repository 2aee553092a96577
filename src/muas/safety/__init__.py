"""The online safety logic a flight stack embeds (paper §2.4): track, predict, assess, decide.

Public API::

    from muas.safety import SafetyMonitor, MonitorSettings, StraightPath
    monitor = SafetyMonitor(uav, path, predictor, controller)
    decision = monitor.step(t, own_measured_position, intruder_measured_position)

Parts the monitor takes (each replaceable without editing it): trackers
(:mod:`muas.safety.tracking`), a predictor (:mod:`muas.prediction`), a risk
estimator (:mod:`muas.risk`), a controller (:mod:`muas.control`) and an
alerting rule (:mod:`muas.safety.alerting`). Nothing here knows the truth or
the simulator (:mod:`muas.simulation` drives the monitor as a flight stack would).
"""

from muas.safety.alerting import (
    AlertFilterSettings,
    AlertRule,
    FilteredAlert,
    ThresholdAlert,
    make_alert_rule,
)
from muas.safety.monitor import NOISE_SIGMA_M, Decision, MonitorSettings, SafetyMonitor
from muas.safety.paths import NominalPath, StraightPath, WaypointRoute
from muas.safety.tracking import (
    KalmanTracker,
    Tracker,
    TrackerFactory,
    kalman_trackers,
    turn_extrapolation,
)

__all__ = [
    "NOISE_SIGMA_M",
    "AlertFilterSettings",
    "AlertRule",
    "Decision",
    "FilteredAlert",
    "KalmanTracker",
    "MonitorSettings",
    "NominalPath",
    "SafetyMonitor",
    "StraightPath",
    "ThresholdAlert",
    "Tracker",
    "TrackerFactory",
    "WaypointRoute",
    "kalman_trackers",
    "make_alert_rule",
    "turn_extrapolation",
]
