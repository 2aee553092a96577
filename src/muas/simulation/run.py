"""One closed-loop run: fly an encounter with a method at a noise level, and score it.

The intruder is seen through a sensor (:mod:`muas.simulation.sensors`: the paper's
white noise by default, or ADS-B) and a run may draw a fault
(:mod:`muas.simulation.faults`, off by default). With the white sensor and no
faults a run is exactly the paper's closed loop (the same rows as before either
existed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from muas.control import step_state, uav_preset
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.safety import SafetyMonitor
from muas.simulation.encounters import Encounter
from muas.simulation.faults import (
    NO_FAULT,
    FailingPredictor,
    Fault,
    FaultSettings,
    apply_fault,
    draw_fault,
)
from muas.simulation.methods import Method
from muas.simulation.metrics import (
    NMAC_HORIZONTAL_M,
    NMAC_VERTICAL_M,
    WELL_CLEAR_NAMES,
    closest_approach,
    first_loss_of_well_clear_s,
    first_time_inside,
    window_minimum_m,
)
from muas.simulation.sensors import (
    AdsbSensor,
    IntruderReports,
    Sensor,
    WhiteSensor,
    intruder_reports,
)
from muas.simulation.wiring import SimulationSettings, build_monitor
from muas.types import FloatArray


@dataclass(frozen=True)
class RunRecord:
    """A flown run: per-step arrays (T+1 samples) and its metrics."""

    t: FloatArray
    own: FloatArray
    """(T+1, 6) true UAV state."""
    intruder: FloatArray
    """(T+1, 3) true intruder position."""
    nominal: FloatArray
    """(T+1, 3) UAV nominal position."""
    p_step: FloatArray
    """(T+1,) latest P_c at each step (NaN before the first assessment)."""
    p_total: FloatArray
    assessed: FloatArray
    """(T+1,) 1 where a new assessment was made."""
    alert: FloatArray
    mode: list[str]
    solve_time_s: FloatArray
    """(T+1,) avoidance solve time (NaN where none)."""
    step_time_s: FloatArray
    fallbacks: int
    metrics: dict[str, Any]
    distance_violation_m: FloatArray | None = None
    """(T+1,) largest violation of the planned distance rows the solver accepted at each
    step (an optimal solve with positive slack), metres; NaN where no solve."""
    vo_violation_mps: FloatArray | None = None
    """(T+1,) the same for the VO half-spaces, m/s."""


SLACK_TOLERANCE = 1e-6
"""A constraint violation above this (m or m/s) counts as accepted slack."""


def event_metrics(
    t: FloatArray,
    own: FloatArray,
    intruder: FloatArray,
    nominal: FloatArray,
    alert: FloatArray,
    p_total: FloatArray,
    assessed: FloatArray,
    distance_violation_m: FloatArray,
    vo_violation_mps: FloatArray,
    collision_distance_m: float,
    unmitigated_cpa_s: float,
    window_s: float,
    reach_s: float,
) -> dict[str, Any]:
    """SPEC §9 per-run metrics, on the piecewise-linear relative motion.

    Args:
        t: (T,) seconds.
        own: (T, 6) true UAV states [p, v], m and m/s.
        intruder: (T, 3) true intruder positions, m.
        nominal: (T, 3) UAV nominal positions, m.
        alert, p_total, assessed: (T,) per-step alert flag, latest P_total, 1 where assessed.
        distance_violation_m, vo_violation_mps: (T,) accepted slack per step (NaN: no solve).
        collision_distance_m: 3-D separation below this is a collision.
        unmitigated_cpa_s: when the unmitigated encounter's closest approach happens.
        window_s: what an assessment's P_total is scored against: the smallest 3-D
            separation over the next ``window_s`` (k predictor steps).
        reach_s: the same over the cones' whole reach ((k − 1 + Tc) steps).
    """
    relative = intruder - own[:, :3]
    velocity = (np.gradient(intruder, t, axis=0) if len(t) > 1 else np.zeros_like(intruder)) - own[
        :, 3:
    ]
    separation = closest_approach(t, relative)
    nmac_time = first_time_inside(t, relative, NMAC_HORIZONTAL_M, NMAC_VERTICAL_M)
    alerts = np.flatnonzero(alert > 0)
    alert_time = float(t[alerts[0]]) if len(alerts) else None
    slack = np.nan_to_num(distance_violation_m, nan=0.0)
    vo_slack = np.nan_to_num(vo_violation_mps, nan=0.0)
    at = np.flatnonzero(assessed > 0)
    times = t[at]
    metrics: dict[str, Any] = {
        "min_separation_3d_m": separation.distance_3d_m,
        "min_separation_h_m": separation.horizontal_m,
        "time_of_min_separation_s": separation.time_3d_s,
        "collision": bool(separation.distance_3d_m < collision_distance_m),
        "nmac": nmac_time is not None,
        "nmac_time_s": nmac_time,
    }
    for name in WELL_CLEAR_NAMES:
        key = "lowc_" + name.replace("-", "_")
        lost = first_loss_of_well_clear_s(name, t, relative, velocity)
        metrics[key] = lost is not None
        metrics[key + "_time_s"] = lost
    metrics.update(
        {
            "unmitigated_t_cpa_s": float(unmitigated_cpa_s),
            "alert_lead_s": None if alert_time is None else float(unmitigated_cpa_s - alert_time),
            "mean_deviation_m": float(np.linalg.norm(own[:, :3] - nominal, axis=1).mean()),
            "max_slack_m": float(slack.max()) if len(slack) else 0.0,
            "max_vo_slack_mps": float(vo_slack.max()) if len(vo_slack) else 0.0,
            "slack_steps": int(np.sum((slack > SLACK_TOLERANCE) | (vo_slack > SLACK_TOLERANCE))),
            "assessment_t_s": [float(v) for v in times],
            "assessment_p_total": [float(v) for v in p_total[at]],
            "assessment_min_separation_m": [
                float(v) for v in window_minimum_m(t, relative, times, window_s)
            ],
            "assessment_min_separation_reach_m": [
                float(v) for v in window_minimum_m(t, relative, times, reach_s)
            ],
        }
    )
    return metrics


def run_metrics(
    t: FloatArray,
    own: FloatArray,
    intruder: FloatArray,
    nominal: FloatArray,
    p_step_assessed: FloatArray,
    alert: FloatArray,
    solve_time_s: FloatArray,
    fallbacks: int,
    collision_distance_m: float,
) -> dict[str, Any]:
    """SPEC §7 metrics from arrays: positions (T, 3), probabilities at assessments (M,)."""
    gap = own - intruder
    horizontal = np.hypot(gap[:, 0], gap[:, 1])
    distance = np.linalg.norm(gap, axis=1)
    alerts = np.flatnonzero(alert > 0)
    flown = float(np.sum(np.linalg.norm(np.diff(own, axis=0), axis=1)))
    planned = float(np.sum(np.linalg.norm(np.diff(nominal, axis=0), axis=1)))
    solves = solve_time_s[np.isfinite(solve_time_s)]
    i_min = int(np.argmin(distance))
    return {
        "min_distance_m": float(horizontal.min()),
        "min_distance_3d_m": float(distance.min()),
        "time_of_min_distance_s": float(t[i_min]),
        "success": bool(distance.min() >= collision_distance_m),
        "mean_collision_prob": float(np.mean(p_step_assessed)) if len(p_step_assessed) else None,
        "max_collision_prob": float(np.max(p_step_assessed)) if len(p_step_assessed) else None,
        "alert_time_s": float(t[alerts[0]]) if len(alerts) else None,
        "max_deviation_m": float(np.linalg.norm(own - nominal, axis=1).max()),
        "final_deviation_m": float(np.linalg.norm(own[-1] - nominal[-1])),
        "extra_distance_m": flown - planned,
        "solves": len(solves),
        "mean_solve_ms": float(np.mean(solves) * 1e3) if len(solves) else None,
        "max_solve_ms": float(np.max(solves) * 1e3) if len(solves) else None,
        "fallbacks": int(fallbacks),
    }


@dataclass(frozen=True)
class Surveillance:
    """What a run measures, fixed before it flies (the same for every method)."""

    t: FloatArray
    """(T+1,) s."""
    noise: FloatArray
    """(T+1, 2, 3) white measurement noise of the UAV (row 0) and the intruder (row 1), m."""
    reports: IntruderReports
    """The intruder's reports, the fault applied."""
    fault: Fault | None
    process_rng: np.random.Generator
    risk_rng: np.random.Generator


def surveillance(
    encounter: Encounter,
    noise_sigma_m: float,
    seed: int,
    sensor: Sensor,
    faults: FaultSettings | None,
) -> Surveillance:
    """The run's random streams, noise, intruder reports and fault from its seed.

    ``SeedSequence(seed).spawn(5)``: noise, process noise, risk, sensor, fault (the first
    three children of spawn(5) are spawn(3)'s: the paper's streams are unchanged)."""
    noise_rng, process_rng, risk_rng, sensor_rng, fault_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)
    )
    steps = encounter.steps
    t: FloatArray = np.arange(steps + 1, dtype=np.float64) * encounter.dt_s
    noise = (
        noise_rng.normal(0.0, noise_sigma_m, (steps + 1, 2, 3))
        if noise_sigma_m > 0
        else np.zeros((steps + 1, 2, 3))
    )
    reports = intruder_reports(sensor, t, encounter.intruder_positions, noise[:, 1], sensor_rng)
    fault: Fault | None = None
    if faults is not None:
        fault = draw_fault(faults, t, encounter.unmitigated_cpa_s, reports, fault_rng)
        reports = apply_fault(fault, reports, t)
    return Surveillance(t, noise, reports, fault, process_rng, risk_rng)


def simulate(
    encounter: Encounter,
    method: Method,
    predictor: Predictor,
    noise_sigma_m: float,
    seed: int,
    settings: SimulationSettings | None = None,
    solver: str = "osqp",
    sensor: Sensor | None = None,
    faults: FaultSettings | None = None,
) -> RunRecord:
    """Fly ``encounter`` closed-loop (SPEC §7). Seeds: noise, process noise, the sensor's
    and the fault's random numbers come from ``seed`` alone, so every method meets the
    same measurements, reports and fault (paired comparisons).

    ``sensor`` (default :class:`WhiteSensor`): how the intruder is seen; the UAV's own
    navigation is always white noise of σ = ``noise_sigma_m`` at every step. ``faults``
    (default None: none): the run draws at most one fault. Either one adds the keys of
    :func:`robustness_metrics` to the run's metrics."""
    settings = settings or SimulationSettings()
    sensor = sensor or WhiteSensor()
    model = uav_preset(encounter.preset)
    if not math.isclose(model.dt_s, encounter.dt_s):
        raise MuasInputError(
            f"encounter step {encounter.dt_s} s differs from the UAV's {model.dt_s} s"
        )
    seen = surveillance(encounter, noise_sigma_m, seed, sensor, faults)
    process_rng, risk_rng = seen.process_rng, seen.risk_rng
    t, noise, reports, fault = seen.t, seen.noise, seen.reports, seen.fault
    steps = encounter.steps
    robust = isinstance(sensor, AdsbSensor) or faults is not None
    if robust:
        settings = _robust_settings(settings, sensor, faults)
    failing = (
        FailingPredictor(predictor) if fault is not None and fault.kind == "predictor" else None
    )
    path = encounter.nominal
    monitor = build_monitor(
        method, failing or predictor, model, path, noise_sigma_m, risk_rng, settings, solver
    )
    model = monitor.model
    state = np.concatenate([encounter.own_position, encounter.own_velocity])
    monitor.start(state)
    own = np.empty((steps + 1, 6))
    own[0] = state
    p_step = np.full(steps + 1, np.nan)
    p_total = np.full(steps + 1, np.nan)
    assessed = np.zeros(steps + 1)
    alert = np.zeros(steps + 1)
    solve = np.full(steps + 1, np.nan)
    distance_violation = np.full(steps + 1, np.nan)
    vo_violation = np.full(steps + 1, np.nan)
    step_time = np.full(steps + 1, np.nan)
    modes: list[str] = []
    fallbacks = 0
    forced_solves = 0
    solver_fault = fault is not None and fault.kind == "solver"
    for i in range(steps + 1):
        if solver_fault and monitor.controller is not None:
            assert fault is not None
            # RiskMpcController and PlanningController both have this hook.
            setattr(monitor.controller, "force_failure", fault.active(float(t[i])))  # noqa: B010
        if failing is not None:
            assert fault is not None
            failing.failing = fault.active(float(t[i]))
        intruder_measurement = reports.position[i] if reports.delivered[i] else None
        decision = monitor.step(
            float(t[i]), own[i, :3] + noise[i, 0], intruder_measurement, float(reports.age_s[i])
        )
        if solver_fault and decision.control is not None and monitor.controller is not None:
            forced_solves += int(getattr(monitor.controller, "force_failure", False))
        p_step[i], p_total[i] = decision.p_step, decision.p_total
        assessed[i] = decision.assessed
        alert[i] = decision.alert
        modes.append(decision.mode)
        step_time[i] = decision.step_time_s
        if decision.control is not None:
            solve[i] = decision.control.solve_time_s
            distance_violation[i] = decision.control.distance_violation_m
            vo_violation[i] = decision.control.vo_violation_mps
            fallbacks = decision.control.fallbacks
        if i < steps:
            own[i + 1] = step_state(own[i], decision.accel, model, process_rng)
    nominal = path.states(t)[:, :3]
    metrics = run_metrics(
        t,
        own[:, :3],
        encounter.intruder_positions,
        nominal,
        p_step[assessed > 0],
        alert,
        solve,
        fallbacks,
        settings.collision_distance_m,
    )
    metrics["avoid_steps"] = sum(m == "avoid" for m in modes)
    # The windows the run's own P_total looks over (risk-mpc's k where it has its own).
    tdc = monitor.settings.tdc
    metrics.update(
        event_metrics(
            t,
            own,
            encounter.intruder_positions,
            nominal,
            alert,
            p_total,
            assessed,
            distance_violation,
            vo_violation,
            settings.collision_distance_m,
            encounter.unmitigated_cpa_s,
            tdc.joint_steps * predictor.step_s,
            tdc.steps_needed * predictor.step_s,
        )
    )
    if robust:
        metrics.update(robustness_metrics(sensor, fault, reports, monitor, forced_solves))
    return RunRecord(
        t,
        own,
        encounter.intruder_positions,
        nominal,
        p_step,
        p_total,
        assessed,
        alert,
        modes,
        solve,
        step_time,
        fallbacks,
        metrics,
        distance_violation,
        vo_violation,
    )


def _robust_settings(
    settings: SimulationSettings, sensor: Sensor, faults: FaultSettings | None
) -> SimulationSettings:
    """The monitor's settings for this sensor: the intruder tracker's R from the sensor,
    and its innovation gate (the sensor's, else the faults' when faults are on)."""
    gate = sensor.innovation_gate
    if gate is None and faults is not None:
        gate = faults.innovation_gate
    sigma = sensor.sigmas_m if isinstance(sensor, AdsbSensor) else None
    monitor = replace(settings.monitor, intruder_sigma_m=sigma, innovation_gate=gate)
    return replace(settings, monitor=monitor)


def robustness_metrics(
    sensor: Sensor,
    fault: Fault | None,
    reports: IntruderReports,
    monitor: SafetyMonitor,
    forced_solves: int,
) -> dict[str, Any]:
    """The sensor and fault of a run and what the monitor did with them.

    Keys: ``sensor``, ``sensor_latency_s``, ``fault`` (a kind, or ``none``),
    ``fault_start_s``, ``fault_end_s`` (None without a fault), ``reports`` (intruder
    reports delivered), ``missing_measurements`` (reports due but not delivered, and
    delivered ones that were NaN), ``rejected_measurements`` (by the innovation gate),
    ``stale_measurements``, ``repeated_measurements`` (frozen repeats treated as missing),
    ``track_restarts``, ``nonfinite_forecasts`` (each raised the
    alert) and ``forced_solver_failures`` (solves failed by the solver fault)."""
    counts = monitor.track_counts
    return {
        "sensor": sensor.name,
        "sensor_latency_s": float(reports.latency_s),
        "fault": NO_FAULT if fault is None else fault.kind,
        "fault_start_s": None if fault is None else float(fault.start_s),
        "fault_end_s": None if fault is None else float(fault.end_s),
        "reports": int(reports.delivered.sum()),
        "missing_measurements": int((reports.due & ~reports.delivered).sum()) + counts.nonfinite,
        "rejected_measurements": int(counts.rejected),
        "stale_measurements": int(counts.stale),
        "repeated_measurements": int(counts.repeated),
        "track_restarts": int(counts.restarts),
        "nonfinite_forecasts": int(monitor.nonfinite_forecasts),
        "forced_solver_failures": int(forced_solves),
    }


def record_table(record: RunRecord) -> TrajectoryTable:
    """Both aircraft as a trajectory table, with the UAV's per-step risk and mode."""
    t = record.t
    velocity_b = np.gradient(record.intruder, t, axis=0)
    common = {
        "p_step": record.p_step,
        "p_total": record.p_total,
        "alert": record.alert.astype(int),
        "mode": record.mode,
    }
    own = pd.DataFrame(
        {
            "traj_id": "uav",
            "t": t,
            **dict(zip(("x", "y", "z", "vx", "vy", "vz"), record.own.T, strict=True)),
            "role": "unmanned",
            **common,
        }
    )
    intruder = pd.DataFrame(
        {
            "traj_id": "intruder",
            "t": t,
            **dict(zip(("x", "y", "z"), record.intruder.T, strict=True)),
            **dict(zip(("vx", "vy", "vz"), velocity_b.T, strict=True)),
            "role": "manned",
            **common,
        }
    )
    return TrajectoryTable.from_frame(pd.concat([own, intruder], ignore_index=True))
