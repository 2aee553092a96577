"""The benchmark cases of every stage. Each stage adds its own here."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from muas.benchmarking.harness import BenchCase, Operation
from muas.data import TrajectoryTable, import_state_vectors, read_table, resample_table, write_table
from muas.data.generate import GenerationSettings, generate_dataset
from muas.data.windows import Windows
from muas.prediction.base import Predictor
from muas.prediction.ekf import KalmanPredictor
from muas.prediction.fusion import EkfLstmPredictor
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.neural import NeuralPredictor, SequenceNet
from muas.prediction.pipeline import TrainingPlan, train_settings
from muas.prediction.priors import physical_predictor, prior_spread
from muas.prediction.representation import Representation, SpeedNormalised, TrackAligned
from muas.prediction.spread import WithSpread
from muas.prediction.training import train_network
from muas.risk import TdcEstimator, TdcSettings
from muas.types import FloatArray


def synthetic_state_vectors(n_rows: int, seed: int = 0) -> pd.DataFrame:
    """One aircraft flying a slow turn at 1 Hz with ADS-B-like noise, as state vectors."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_rows, dtype=float)
    heading = np.radians(90.0 + 0.5 * t)
    speed_kt = 150.0
    metres = np.cumsum(
        speed_kt * 0.514444 * np.column_stack([np.sin(heading), np.cos(heading)]), axis=0
    )
    lat = 47.0 + metres[:, 1] / 111_320.0 + rng.normal(0, 2e-5, n_rows)
    lon = 8.0 + metres[:, 0] / (111_320.0 * np.cos(np.radians(47.0)))
    return pd.DataFrame(
        {
            "timestamp": 1.7e9 + t,
            "icao24": "abc123",
            "callsign": "TEST1",
            "latitude": lat,
            "longitude": lon,
            "altitude": 3000.0 + 0.1 * t,
            "groundspeed": speed_kt,
            "track": np.degrees(heading) % 360.0,
            "vertical_rate": 6.0,
        }
    )


def synthetic_table(
    n_trajectories: int, n_points: int, dt: float = 0.1, seed: int = 0
) -> TrajectoryTable:
    """Straight trajectories with random headings, for I/O timings."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_points) * dt
    frames = []
    for k in range(n_trajectories):
        velocity = rng.normal(0, 40, 3) * [1, 1, 0.1]
        positions = rng.normal(0, 1000, 3) + t[:, None] * velocity
        frames.append(
            pd.DataFrame(
                {
                    "traj_id": f"T{k:04d}",
                    "t": t,
                    "x": positions[:, 0],
                    "y": positions[:, 1],
                    "z": positions[:, 2],
                    "maneuver": "level",
                }
            )
        )
    return TrajectoryTable.from_frame(pd.concat(frames, ignore_index=True))


def _table_read(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    n_traj, n_points = (20, 600) if quick else (250, 600)
    folder = Path(tempfile.mkdtemp(prefix="muas-bench-"))
    path = folder / "table.parquet"
    write_table(synthetic_table(n_traj, n_points), path)
    return (lambda: read_table(path)), {"rows": n_traj * n_points, "format": "parquet"}


def _adsb_import(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    n_rows = 2_000 if quick else 20_000
    frame = synthetic_state_vectors(n_rows)
    return (lambda: import_state_vectors([frame])), {"rows": n_rows}


def _resample(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    n_traj = 20 if quick else 250
    table = synthetic_table(n_traj, 600, dt=0.1)
    return (lambda: resample_table(table, 1.0)), {"rows": n_traj * 600, "dt_s": 1.0}


def _generate(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    per_class = 1 if quick else 4
    settings = GenerationSettings(per_class=per_class, seed=0)
    return (lambda: generate_dataset(settings)), {
        "trajectories": 5 * per_class,
        "duration_s": settings.duration_s,
        "dt_s": settings.dt_s,
        "jobs": "all cores",
    }


def _predictors(quick: bool) -> dict[str, Predictor]:
    """Every Table 2 predictor at the default preset's size (untrained weights: latency only)."""
    settings = train_settings(TrainingPlan(), "lstm")
    cnn_settings = train_settings(TrainingPlan(), "cnn")
    # The preset's representation, so that the latency is the default model's.
    representation: Representation = (
        SpeedNormalised(3.5, 0.5)
        if settings.representation == "speed"
        else TrackAligned((40.0, 5.0, 2.0))
    )
    channels = representation.inputs(np.zeros((1, settings.network.history, 3))).shape[2]
    horizon = settings.network.horizon
    lstm = NeuralPredictor(
        SequenceNet(settings.network, 9, channels), representation, 1.0, np.ones(horizon), "lstm"
    )
    cnn = NeuralPredictor(
        SequenceNet(cnn_settings.network, 9, channels),
        representation,
        1.0,
        np.ones(horizon),
        "cnn",
    )
    return {
        "cv": ConstantVelocity(),
        "ctr": ConstantTurnRate(),
        "blend": BlendedTurn(),
        "ekf": KalmanPredictor(),
        "cnn": cnn,
        "lstm": lstm,
        "ekf-lstm": EkfLstmPredictor(lstm, np.full((horizon, 3), 100.0)),
    }


def _forecast_case(model: str, n_aircraft: int, per_window: bool = False) -> BenchCase:
    """One forecast of ``n_aircraft`` windows; ``per_window``: with each window's own spread
    (:class:`muas.prediction.spread.WithSpread`): the physical models with their in-loop
    prior, ``lstm`` wrapped with ``ctr``'s prior (a spread model costs the same whatever it
    was fitted to)."""

    def setup(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
        predictor: Predictor = _predictors(quick)[model]
        if per_window:
            if model == "lstm":
                predictor = WithSpread(predictor, prior_spread("ctr"))
            else:
                predictor = physical_predictor(model, "per-window")
        rng = np.random.default_rng(0)
        history = np.cumsum(rng.normal([40, 5, 0], [5, 5, 1], (n_aircraft, 10, 3)), axis=1)
        return (lambda: predictor.forecast(history)), {
            "aircraft": n_aircraft,
            "history": 10,
            "horizon": 20,
            "preset": "default",
            **({"spread": "per-window"} if per_window else {}),
            "torch_threads": torch.get_num_threads(),
        }

    kind = "forecast-per-window" if per_window else "forecast"
    return BenchCase(f"prediction.{model}.{kind}.{n_aircraft}", setup, repeats=50, quick_repeats=5)


def _train_epoch(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    # One epoch of the default LSTM on as many windows as a 100-trajectory set
    # gives (100 x 31 windows x 3 phases x 2 mirrored).
    n_windows = 2_000 if quick else 18_600
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal([40, 0, 0], [3, 3, 1], (n_windows, 30, 3)), axis=1)
    windows = Windows(
        path[:, :10],
        path[:, 10:],
        np.full(n_windows, "x", dtype=object),
        np.full(n_windows, "level", dtype=object),
        np.zeros(n_windows),
        1.0,
    )
    settings = replace(train_settings(TrainingPlan(epochs=1), "lstm"), mirror=False, patience=0)
    return (
        lambda: train_network(windows, windows.select(np.arange(n_windows) < 500), settings, "lstm")
    ), {
        "windows": n_windows,
        "architecture": "lstm",
        "hidden": settings.network.hidden,
        "batch_size": settings.batch_size,
    }


def _crossing_pairs(n_pairs: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Forecast paths (P, 21, 3) and RMSE (P, 21) of crossing encounters with random miss."""
    rng = np.random.default_rng(seed)
    steps = np.arange(21.0)[:, None]
    own = np.array([0.0, 0.0, 300.0]) + steps * [50.0, 0.0, 0.0]
    miss = rng.uniform(0, 150, n_pairs)
    intruder = np.stack(
        [np.array([500.0, -500.0 + m, 300.0]) + steps * [0.0, 50.0, 0.0] for m in miss]
    )
    rmse = np.broadcast_to(np.linspace(0.0, 40.0, 21), (n_pairs, 21))
    return np.broadcast_to(own, intruder.shape), rmse, intruder, rmse


def _tdc_case(name: str, joint_steps: int, n_pairs: int, rule: str) -> BenchCase:
    def setup(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
        settings = TdcSettings(joint_steps=joint_steps, rule=rule)  # type: ignore[arg-type]
        estimator = TdcEstimator(settings)
        own, rmse_own, intruder, rmse_intruder = _crossing_pairs(n_pairs)
        rng = np.random.default_rng(0)
        return (lambda: estimator.estimate(own, rmse_own, intruder, rmse_intruder, rng)), {
            "pairs": n_pairs,
            "trials": settings.trials,
            "levels": settings.levels,
            "joint_steps": joint_steps,
            "rule": rule,
            "geometry": "crossing, miss 0-150 m",
        }

    return BenchCase(name, setup, repeats=50, quick_repeats=5, warmup=3)


def _control_case(method: str, solver: str, encounter: str) -> BenchCase:
    def setup(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
        from muas.control import DEFAULT, make_controller
        from muas.control.scenarios import fly, standard_encounter

        controller = make_controller(method, solver, DEFAULT)
        scenario = standard_encounter(encounter)
        fallbacks: list[int] = []

        def operation() -> object:
            flown = fly(controller, scenario)
            fallbacks.append(flown.results[-1].fallbacks)
            return flown.solve_times_s

        return operation, {
            "preset": "default",
            "horizon": DEFAULT.horizon,
            "encounter": encounter,
            "steps_per_run": round(scenario.duration_s / DEFAULT.dt_s),
            "fallbacks_per_run": fallbacks,
        }

    return BenchCase(
        f"control.{method}.{solver}.{encounter}",
        setup,
        repeats=3,
        quick_repeats=1,
        warmup=0,
        self_timed=True,
    )


def _simulation_step(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    from muas.prediction.priors import physical_predictor
    from muas.simulation import EncounterSampler, parse_method, simulate

    encounter = EncounterSampler().draw(0, 0)
    predictor = physical_predictor("ctr")
    method = parse_method("vo-mpc-alert")

    def operation() -> object:
        return simulate(encounter, method, predictor, 1.0, 0).step_time_s

    return operation, {
        "method": "vo-mpc-alert",
        "predictor": "ctr",
        "noise_sigma_m": 1.0,
        "steps_per_run": encounter.steps + 1,
        "note": "one monitor step: 2 trackers, forecast + TDC every 10th step, MPC when avoiding",
    }


def _risk_mpc_case(encounter_name: str, vertical: bool = False) -> BenchCase:
    """``risk-mpc``'s decision time in the closed loop (its strategic plans need the
    monitor's forecasts, which the controllers' own test bench does not make); with
    ``vertical``, NMAC alerting and plans free to pass above or below
    (``vertical_passes(nmac_alerting())``: three strategic QPs at a conflict's first plan)."""

    def setup(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
        from muas.control.scenarios import standard_encounter
        from muas.prediction.priors import physical_predictor
        from muas.simulation import Encounter, parse_method, simulate

        scenario = standard_encounter(encounter_name, time_to_cpa_s=20.0)
        steps = round((scenario.duration_s + 12.0) / 0.1)
        t = np.arange(steps + 1, dtype=np.float64) * 0.1
        encounter = Encounter(
            encounter_name,
            scenario.own_position,
            scenario.own_velocity,
            scenario.intruder.positions(t),
            0.1,
        )
        from muas.simulation.wiring import SimulationSettings, nmac_alerting, vertical_passes

        settings = vertical_passes(nmac_alerting()) if vertical else SimulationSettings()
        predictor = physical_predictor("ctr", settings.prior_spread)
        method = parse_method("risk-mpc")

        def operation() -> object:
            record = simulate(encounter, method, predictor, 1.0, 0, settings)
            times: FloatArray = record.solve_time_s[np.isfinite(record.solve_time_s)]
            return times

        return operation, {
            "preset": "default",
            "encounter": encounter_name,
            "noise_sigma_m": 1.0,
            "predictor": "ctr",
            "settings": "vertical_passes(nmac_alerting())" if vertical else "default",
            "note": "per avoidance step: strategic replan (1 s x 20 s QP) when a forecast is "
            "new, then the tactical VO-MPC",
        }

    name = "risk-mpc-vertical" if vertical else "risk-mpc"
    return BenchCase(
        f"control.{name}.osqp.{encounter_name}",
        setup,
        repeats=2,
        quick_repeats=1,
        warmup=0,
        self_timed=True,
    )


def _simulation_campaign(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
    from muas.simulation import CampaignSettings, run_campaign

    encounters = 2 if quick else 10
    settings = CampaignSettings(
        encounters=encounters, noise_levels=(0.5, 1.0, 2.0), methods=("mpc", "vo-mpc"), seed=0
    )
    data, _ = generate_dataset(GenerationSettings(per_class=2, seed=0))
    jobs = max(1, len(os.sched_getaffinity(0)))
    runs = encounters * 3 * 2

    def operation() -> object:
        with tempfile.TemporaryDirectory() as folder:
            return run_campaign(settings, Path(folder) / "c", data, "local", jobs)

    return operation, {
        "runs": runs,
        "jobs": jobs,
        "note": "median_s / runs = seconds per run; 6000 runs take 6000 × that",
    }


AIRSPACE_DENSITY_PER_KM2 = 0.3
"""Aircraft per km² of the airspace bench: the issue's 20 UAVs and 10 manned in 10 × 10 km."""


def _airspace_case(n_aircraft: int) -> BenchCase:
    """One 10 Hz step of an airspace with ``n_aircraft`` (2/3 UAVs running ``risk-mpc``, 1/3
    manned), at the density of 30 aircraft in 100 km² (the area grows with n)."""

    def setup(quick: bool) -> tuple[Operation, Mapping[str, Any]]:
        from muas.simulation.airspace import fly_airspace
        from muas.simulation.airspace_scenario import generate_scenario

        n_uavs = max(1, round(2 * n_aircraft / 3))
        n_manned = n_aircraft - n_uavs
        area_km = float(np.sqrt(n_aircraft / AIRSPACE_DENSITY_PER_KM2))
        duration = 20.0 if quick else 40.0
        scenario = generate_scenario(n_uavs, n_manned, area_km, duration, seed=0)

        def operation() -> object:
            result = fly_airspace(scenario, "risk-mpc")
            times: FloatArray = result.step_time_s
            return times

        return operation, {
            "uavs": n_uavs,
            "manned": n_manned,
            "area_km": round(area_km, 2),
            "simulated_s": duration,
            "note": "per 0.1 s step, every sensor, track, monitor (forecast + TDC at 1 Hz, "
            "the first 10 s without) and plan; real time needs a mean step <= 100 ms",
        }

    return BenchCase(
        f"airspace.step.{n_aircraft}", setup, repeats=1, quick_repeats=1, warmup=0, self_timed=True
    )


def all_cases() -> list[BenchCase]:
    """Every benchmark case muas has, in pipeline order."""
    return [
        BenchCase("data.table.read", _table_read, repeats=10),
        BenchCase("data.adsb.import", _adsb_import, repeats=10),
        BenchCase("data.resample", _resample, repeats=10),
        BenchCase("data.generate", _generate, repeats=5, quick_repeats=1, warmup=1),
        *[
            _forecast_case(model, n)
            for model in ("cv", "ctr", "blend", "ekf", "cnn", "lstm", "ekf-lstm")
            for n in (1, 100)
        ],
        *[
            _forecast_case(model, n, per_window=True)
            for model in ("cv", "ctr", "blend", "ekf", "lstm")
            for n in (1, 100)
        ],
        BenchCase(
            "prediction.lstm.train_epoch", _train_epoch, repeats=3, quick_repeats=1, warmup=1
        ),
        _tdc_case("risk.tdc.step", 1, 1, "any-pair"),
        _tdc_case("risk.tdc.joint", 10, 1, "any-pair"),
        _tdc_case("risk.tdc.step.100", 1, 100, "any-pair"),
        _tdc_case("risk.tdc-aligned.step", 1, 1, "time-aligned"),
        _tdc_case("risk.tdc-aligned.joint", 10, 1, "time-aligned"),
        *[
            _control_case(method, solver, encounter)
            for method in ("mpc", "vo-mpc")
            for solver in ("osqp", "ipopt")
            for encounter in ("head-on", "crossing")
        ],
        *[_risk_mpc_case(encounter) for encounter in ("head-on", "crossing")],
        *[_risk_mpc_case(encounter, vertical=True) for encounter in ("head-on", "crossing")],
        BenchCase(
            "simulation.step",
            _simulation_step,
            repeats=2,
            quick_repeats=1,
            warmup=1,
            self_timed=True,
        ),
        BenchCase(
            "simulation.campaign", _simulation_campaign, repeats=2, quick_repeats=1, warmup=0
        ),
        *[_airspace_case(n) for n in (10, 100, 300, 1000)],
    ]
