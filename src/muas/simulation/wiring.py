"""Wiring a method's parts into a safety monitor: the one place that does it.

:class:`SimulationSettings` is what every run of a campaign shares;
:func:`build_monitor` turns a method (:mod:`muas.simulation.methods`), a
predictor and those settings into a :class:`~muas.safety.SafetyMonitor`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from muas.control import (
    AvoidanceSettings,
    Controller,
    RiskMpcController,
    RiskMpcSettings,
    UavModel,
    make_controller,
)
from muas.control.risk_mpc import VerticalRule
from muas.prediction.base import Predictor
from muas.prediction.priors import SpreadKind
from muas.risk.tdc import Joint, Rule, TdcSettings, Volume
from muas.safety import MonitorSettings, NominalPath, SafetyMonitor
from muas.safety.alerting import AlertFilterSettings, AlertRule, make_alert_rule
from muas.simulation.methods import Method
from muas.simulation.metrics import NMAC_HORIZONTAL_M, NMAC_VERTICAL_M

RISK_MPC_IMMEDIATE = 0.5
"""``risk-mpc``'s alert rises at once at an assessment with P_total above this."""


@dataclass(frozen=True)
class SimulationSettings:
    """What every run of a campaign shares."""

    collision_distance_m: float = 10.0
    """A run fails if the 3-D separation ever falls below this."""
    avoidance: AvoidanceSettings = field(default_factory=AvoidanceSettings)
    """d_min (25 m) and the VO's combined radius (25 m)."""
    monitor: MonitorSettings = field(default_factory=MonitorSettings)
    """The safety monitor's settings (TDC D_s = 40 m, P_t = 0.1, 1000 trials; VO range
    75 m; release 3 s). Its noise level and VO activation are set per run from the
    run's noise and method."""
    long_horizon: int = 40
    """Horizon of ``mpc-long`` (4 s), steps."""
    risk_mpc: RiskMpcSettings = field(default_factory=RiskMpcSettings)
    """How ``risk-mpc`` plans over the forecast (chance-constraint δ, right of way)."""
    risk_mpc_rule: Rule = "time-aligned"
    """TDC conflict rule of ``risk-mpc``'s risk estimate: the calibrated time-aligned
    rule (docs/risk.md). The paper's methods keep ``monitor.tdc.rule`` (any-pair), so
    that Table 3 stays the paper's reading."""
    risk_mpc_joint: Joint = "event"
    """How ``risk-mpc``'s P_total over the next k steps is computed: one event over the
    same Monte Carlo trials (the paper's methods keep the paper's product)."""
    risk_mpc_alert: AlertFilterSettings = field(
        default_factory=lambda: AlertFilterSettings(immediate_threshold=RISK_MPC_IMMEDIATE)
    )
    """``risk-mpc``'s alert filter (persistence 2 of 3, hysteresis 0.1 / 0.05, clear
    after 3 s, at once above P = 0.5); the paper's methods keep the plain threshold."""
    risk_mpc_near_term_s: float = 5.0
    """``risk-mpc``'s forecasts fade from the trackers' extrapolation into the predictor's
    over this many seconds (``MonitorSettings.near_term_s``); the paper's methods keep
    the monitor's (0: the predictor alone). Default suite, σ = 2 m: with the immediate
    alert it resolved 6 of the 7 late-detected roll intruders that risk-mpc failed."""
    risk_mpc_separation_m: float | None = None
    """D_s of ``risk-mpc``'s risk estimate, m: ``None`` keeps the monitor's (the paper's
    40 m); a user may set the separation its planner keeps (``plan_separation_m``,
    160 m, past the NMAC volume), so that the alert asks about the event the plan
    avoids."""
    risk_mpc_vertical_separation_m: float | None = None
    """Vertical half-height of ``risk-mpc``'s conflict volume, m
    (``TdcSettings.vertical_separation_m``): ``None`` keeps the sphere of radius D_s;
    with D_s = 152.4 and 30.48 the alert asks about the NMAC volume itself."""
    risk_mpc_vertical_volume: Volume = "ellipsoid"
    """Shape of that volume (``TdcSettings.vertical_volume``): the ellipsoid inside the
    cylinder (what NMAC alerting is measured best with), or the cylinder itself: it counts
    the rims the ellipsoid leaves out (where 4 of the first 25 NMACs of the encounter-model
    10 000 passed), and at the same threshold alerted more and resolved no more (session
    15: encounter-model 1 000 NMAC 1 → 2, nuisance alerts 4.6 → 6.3 %). Needs
    ``risk_mpc_vertical_separation_m``."""
    risk_mpc_joint_steps: int | None = None
    """k of ``risk-mpc``'s P_total (the cones starting 0..k−1 steps ahead, so a look-ahead
    of k − 1 + Tc steps): ``None`` keeps the monitor's (10: 19 s)."""
    risk_mpc_surveillance_joint_steps: int | None = None
    """k of ``risk-mpc``'s P_total where the intruder is seen by a sensor with its own
    error model (``MonitorSettings.intruder_sigma_m`` set: ADS-B), in place of
    ``risk_mpc_joint_steps``: a position known to tens of metres needs a wider miss, and
    so an earlier alert, than the white noise's few metres. ``None``: the same k."""
    risk_mpc_vertical_spread_scale: float = 1.0
    """``risk-mpc``'s cones' vertical extent relative to their horizontal one
    (``TdcSettings.vertical_spread_scale``; 1: round discs)."""
    prior_spread: SpreadKind = "averaged"
    """Spread of an in-loop physical predictor (no model directory): its prior RMSE(t)
    averaged over generated GA maneuvers, or each forecast's own spread fitted on
    encounter-model traffic (``per-window``, :mod:`muas.prediction.spread`)."""

    def __post_init__(self) -> None:
        for steps in (self.risk_mpc_joint_steps, self.risk_mpc_surveillance_joint_steps):
            if steps is not None:
                replace(self.monitor.tdc, joint_steps=steps)  # the TDC's own check, at once
        if self.risk_mpc_vertical_volume != "ellipsoid":
            # The TDC's own check, at once (not in a campaign's workers).
            replace(
                self.monitor.tdc,
                vertical_separation_m=self.risk_mpc_vertical_separation_m,
                vertical_volume=self.risk_mpc_vertical_volume,
            )


def risk_tdc_settings(method: Method, settings: SimulationSettings) -> TdcSettings:
    """The TDC settings of ``method``'s risk estimate: the monitor's, and for ``risk-mpc``
    its own rule, joint event, conflict volume and look-ahead (``risk_mpc_*``; the
    look-ahead for the sensor the monitor's settings name)."""
    tdc = settings.monitor.tdc
    if method.controller != "risk-mpc":
        return tdc
    tdc = replace(tdc, rule=settings.risk_mpc_rule, joint=settings.risk_mpc_joint)
    if settings.risk_mpc_separation_m is not None:
        tdc = replace(tdc, separation_m=settings.risk_mpc_separation_m)
    if settings.risk_mpc_vertical_separation_m is not None:
        tdc = replace(
            tdc,
            vertical_separation_m=settings.risk_mpc_vertical_separation_m,
            vertical_volume=settings.risk_mpc_vertical_volume,
        )
    joint_steps = settings.risk_mpc_joint_steps
    surveyed = settings.monitor.intruder_sigma_m is not None
    if surveyed and settings.risk_mpc_surveillance_joint_steps is not None:
        joint_steps = settings.risk_mpc_surveillance_joint_steps
    if joint_steps is not None:
        tdc = replace(tdc, joint_steps=joint_steps)
    if settings.risk_mpc_vertical_spread_scale != 1.0:
        tdc = replace(tdc, vertical_spread_scale=settings.risk_mpc_vertical_spread_scale)
    return tdc


def alert_on_threshold(method: Method, settings: SimulationSettings) -> float:
    """The P_total above which ``method``'s alert rises (or counts towards rising): the
    paper's threshold, and for ``risk-mpc`` its alert filter's on-threshold."""
    if method.controller == "risk-mpc":
        return settings.risk_mpc_alert.on_threshold
    return settings.monitor.tdc.alert_threshold


def build_monitor(
    method: Method,
    predictor: Predictor,
    model: UavModel,
    path: NominalPath,
    noise_sigma_m: float,
    rng: np.random.Generator,
    settings: SimulationSettings | None = None,
    solver: str = "osqp",
) -> SafetyMonitor:
    """The one place that wires a method's parts into a :class:`SafetyMonitor`: the
    controller (with the longer horizon for ``mpc-long``; the two-layer planner for
    ``risk-mpc``, whose risk estimate uses ``risk_mpc_rule``), the monitor settings for
    this noise level and VO activation, and the default trackers, estimator and alerting."""
    settings = settings or SimulationSettings()
    controller: Controller | None = None
    monitor_settings = replace(
        settings.monitor, noise_sigma_m=noise_sigma_m, vo_activation=method.activation
    )
    alerting: AlertRule | None = None
    if method.controller == "risk-mpc":
        controller = RiskMpcController(model, solver, settings.avoidance, settings.risk_mpc)
        controller.prepare(predictor.step_s, predictor.horizon)
        monitor_settings = replace(monitor_settings, tdc=risk_tdc_settings(method, settings))
        if settings.risk_mpc.vertical_pass_m is not None:
            # A pass above or below goes on until the intruder is past the plan separation
            # across: the nominal law would otherwise climb back beside it.
            release = max(
                monitor_settings.release_horizontal_m, settings.risk_mpc.plan_separation_m
            )
            monitor_settings = replace(monitor_settings, release_horizontal_m=release)
        alerting = make_alert_rule(settings.risk_mpc_alert)
        monitor_settings = replace(monitor_settings, near_term_s=settings.risk_mpc_near_term_s)
    elif method.controller is not None:
        if method.long_horizon:
            model = model.with_horizon(settings.long_horizon)
        controller = make_controller(method.controller, solver, model, settings.avoidance)
    return SafetyMonitor(
        model, path, predictor, controller, monitor_settings, rng, alerting=alerting
    )


NMAC_ALERT_THRESHOLD = 0.15
"""On-threshold of ``nmac_alerting()``'s alert filter (off at half of it): with vertical
passes, 1 000 encounters each, σ = 2 m, against 0.1 (session 14,
benchmarks/results/2026-12-21-session14.md): nuisance alerts 5.2 → 4.6 %, the
encounter-model NMACs the same one; at 0.2 nuisance 4.3 % but one NMAC more."""


NMAC_SURVEILLANCE_JOINT_STEPS = 10
"""k of ``nmac_alerting()``'s P_total with ADS-B (19 s ahead, against 15 s with the white
noise's k = 6): encounter-model 1 000, ADS-B, σ = 2 m (session 16,
benchmarks/results/2026-12-21-session16.md): NMAC 7 → 4 (RR 0.068 → 0.039; sign test 5 /
2, p = 0.45), LoWC in 29 encounters fewer and 3 more, median lead 14.3 → 17.8 s, alerts
55.5 → 70.9 %; on the nuisance 1 000 with ADS-B alerts 24.9 → 39.3 % (mean largest
deviation 28.3 → 48.9 m). The white sensor's runs are unchanged (its nuisance goal, ≤ 5 %,
is measured with it)."""


def nmac_alerting(settings: SimulationSettings | None = None) -> SimulationSettings:
    """``settings`` with ``risk-mpc``'s alert asking about the NMAC volume itself.

    The probability that the aircraft come within the NMAC volume (an ellipsoid 152.4 m
    across and ±30.48 m high, inside the 500 ft × ±100 ft cylinder) in the next 15 s
    (k = 6; 19 s, k = ``NMAC_SURVEILLANCE_JOINT_STEPS``, with ADS-B, whose position error
    needs a wider miss), with each forecast's own horizontal and vertical spreads
    (``per-window-hv``), instead of the paper's 40 m sphere over 19 s with the averaged
    prior RMSE(t), and an on-threshold of ``NMAC_ALERT_THRESHOLD`` (0.15; 0.1 before session
    14). Measured against the default on the same encounters in
    benchmarks/results/2026-12-21-nmac-alerting.md (docs/evaluation.md)."""
    settings = settings or SimulationSettings()
    alert = replace(
        settings.risk_mpc_alert,
        on_threshold=NMAC_ALERT_THRESHOLD,
        off_threshold=NMAC_ALERT_THRESHOLD / 2,
    )
    return replace(
        settings,
        prior_spread="per-window-hv",
        risk_mpc_separation_m=NMAC_HORIZONTAL_M,
        risk_mpc_vertical_separation_m=NMAC_VERTICAL_M,
        risk_mpc_joint_steps=6,
        risk_mpc_surveillance_joint_steps=NMAC_SURVEILLANCE_JOINT_STEPS,
        risk_mpc_alert=alert,
    )


def with_tdc(settings: SimulationSettings, **changes: Any) -> SimulationSettings:
    """``settings`` with the monitor's TDC settings changed (e.g. ``trials=200``)."""
    monitor = settings.monitor
    return replace(settings, monitor=replace(monitor, tdc=replace(monitor.tdc, **changes)))


VERTICAL_PASS_M = 40.0
"""How far above or below the intruder ``vertical_passes()`` plans, m: past the NMAC
volume's ±30.48 m by about what the tracking layer and the intruder's altitude noise take
from a plan (as the 160 m plan separation is past its 152.4 m)."""


def vertical_passes(
    settings: SimulationSettings | None = None, rule: VerticalRule = "cheapest"
) -> SimulationSettings:
    """``settings`` with ``risk-mpc``'s plan free to pass ``VERTICAL_PASS_M`` above or below
    the intruder as ``rule`` says (``RiskMpcSettings.vertical_rule``): the plan keeps the
    outside of a cylinder (the plan separation across or 40 m above or below), the
    tactical VO passes on the plan's side, and avoidance goes on until the intruder is
    past the plan separation across. Measured in benchmarks/results (docs/evaluation.md)."""
    settings = settings or SimulationSettings()
    risk = replace(settings.risk_mpc, vertical_pass_m=VERTICAL_PASS_M, vertical_rule=rule)
    return replace(settings, risk_mpc=risk)
