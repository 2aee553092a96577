"""One closed-loop run: fly an encounter with a method at a noise level, and score it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from muas.control import step_state, uav_preset
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.simulation.encounters import Encounter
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


def simulate(
    encounter: Encounter,
    method: Method,
    predictor: Predictor,
    noise_sigma_m: float,
    seed: int,
    settings: SimulationSettings | None = None,
    solver: str = "osqp",
) -> RunRecord:
    """Fly ``encounter`` closed-loop (SPEC §7). Seeds: noise and process noise come from
    ``seed`` alone, so every method meets the same measurements (paired comparisons)."""
    settings = settings or SimulationSettings()
    model = uav_preset(encounter.preset)
    if not math.isclose(model.dt_s, encounter.dt_s):
        raise MuasInputError(
            f"encounter step {encounter.dt_s} s differs from the UAV's {model.dt_s} s"
        )
    noise_rng, process_rng, risk_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    path = encounter.nominal
    monitor = build_monitor(
        method, predictor, model, path, noise_sigma_m, risk_rng, settings, solver
    )
    model = monitor.model
    steps = encounter.steps
    t: FloatArray = np.arange(steps + 1, dtype=np.float64) * encounter.dt_s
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
    for i in range(steps + 1):
        noise = (
            noise_rng.normal(0.0, noise_sigma_m, (2, 3)) if noise_sigma_m > 0 else np.zeros((2, 3))
        )
        decision = monitor.step(
            float(t[i]), own[i, :3] + noise[0], encounter.intruder_positions[i] + noise[1]
        )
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
    tdc = settings.monitor.tdc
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
