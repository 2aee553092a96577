"""The demo's stages, each computing through a stage package and writing under ``out``.

Each returns what the summary and the page need (plain JSON-able values, kept
in the stage cache); the files it writes are listed in its docstring.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from muas.data import TrajectoryTable, import_state_vectors, write_table
from muas.data.generate import GenerationSettings, generate_dataset
from muas.data.resample import resample_table
from muas.data.samples import sample_path
from muas.data.windows import Windows
from muas.pipeline.cache import StageCache
from muas.pipeline.files import write_csv, write_json, write_npz, write_parquet, write_text
from muas.prediction.evaluation import evaluation_windows, forecast_all, table2
from muas.prediction.pipeline import TrainingPlan, train_models
from muas.prediction.store import load_bundle, save_bundle
from muas.reporting.figures import (
    avoidance_figure,
    cones_figure,
    plot_class_samples,
    prediction_figures,
    probability_figure,
    representative_windows,
    save_figure,
)
from muas.reporting.tables import table2_markdown, table3_markdown
from muas.risk import TdcEstimator, TdcSettings
from muas.risk.encounter import cones_at, encounter_risk
from muas.safety import NOISE_SIGMA_M
from muas.simulation import CampaignSettings, EncounterSampler, paired_counts, run_campaign, table3
from muas.simulation.airspace import AirspaceSettings, fly_airspace
from muas.simulation.airspace_campaign import TrafficSpec, method_table, trajectory_table
from muas.simulation.daa import daa_markdown, daa_table, risk_ratio_convergence, risk_reliability
from muas.simulation.methods import in_loop_predictor, parse_method
from muas.simulation.run import record_table, simulate
from muas.simulation.wiring import SimulationSettings, alert_on_threshold
from muas.types import FloatArray

Progress = Callable[[int, int], None]

AVOIDANCE_METHOD = "vo-mpc-alert"
"""The method of the one closed-loop avoidance the demo flies."""
RISK_PREDICTOR = "ekf-lstm"
"""The predictor of both aircraft in the risk stage."""


def adsb_stage(out: Path) -> dict[str, Any]:
    """The bundled OpenSky sample imported: ``adsb_sample.parquet``; its summary lines."""
    adsb, summary = import_state_vectors([sample_path()])
    write_table(adsb, out / "adsb_sample.parquet")
    return {"lines": summary.lines()}


def dataset_stage(
    out: Path, generation: GenerationSettings, seed: int
) -> tuple[TrajectoryTable, dict[str, Any]]:
    """A JSBSim dataset: ``maneuvers.parquet`` and ``figures/samples_<class>.png``."""
    dataset, report = generate_dataset(generation)
    write_table(dataset, out / "maneuvers.parquet")
    figures = plot_class_samples(dataset, out / "figures", seed=seed)
    return dataset, {
        "lines": report.lines(),
        "figures": [str(p.relative_to(out)) for p in figures],
    }


def models_stage(out: Path, dataset: TrajectoryTable, plan: TrainingPlan) -> dict[str, Any]:
    """Trained predictors (``models/``) evaluated on held-out windows: ``table2.csv``,
    ``table2.md``, ``figures/prediction_<class>.png`` and ``report_data/prediction.npz``."""
    bundle = train_models(dataset, plan)
    save_bundle(bundle, out / "models")
    windows = evaluation_windows(
        dataset, bundle.split, bundle.history, bundle.horizon, bundle.step_s
    )
    forecasts = forecast_all(bundle.predictors, windows.history)
    results = table2(forecasts, windows)
    write_csv(results[["maneuver", "metric", "model", "value"]], out / "table2.csv")
    write_text(out / "table2.md", table2_markdown(results))
    prediction_figures(forecasts, windows, out / "figures")
    write_npz(out / "report_data" / "prediction.npz", prediction_examples(forecasts, windows))
    return {}


def prediction_examples(
    forecasts: Mapping[str, FloatArray], windows: Windows
) -> dict[str, np.ndarray]:
    """One representative held-out window per class (median CV error), as named arrays
    ``<class>|history``, ``<class>|truth`` and ``<class>|model|<name>``: the page's 3-D plots."""
    arrays: dict[str, np.ndarray] = {}
    for label, i in representative_windows(forecasts, windows).items():
        arrays[f"{label}|history"] = windows.history[i]
        arrays[f"{label}|truth"] = windows.future[i]
        for name, f in forecasts.items():
            arrays[f"{label}|model|{name}"] = f[i]
    return arrays


def demo_encounter(table: TrajectoryTable, seed: int) -> TrajectoryTable:
    """A UAV at 25 m/s, straight and level, and a generated S-turn passing it at t = 30 s."""
    rng = np.random.default_rng(seed)
    frame = resample_table(table, 1.0).frame
    ids = sorted(frame.loc[frame["maneuver"] == "s_turn", "traj_id"].unique())
    intruder = frame[frame["traj_id"] == ids[int(rng.integers(len(ids)))]].copy()
    t = intruder["t"].to_numpy()
    meet = intruder.loc[np.isclose(t, 30.0), ["x", "y", "z"]].to_numpy()[0]
    heading = rng.uniform(0, 2 * np.pi)
    velocity = 25.0 * np.array([np.cos(heading), np.sin(heading), 0.0])
    own = meet + np.array([8.0, -6.0, 5.0]) + (t[:, None] - 30.0) * velocity
    uav = pd.DataFrame(
        {
            "traj_id": "uav",
            "t": t,
            "x": own[:, 0],
            "y": own[:, 1],
            "z": own[:, 2],
            "role": "unmanned",
            "aircraft": "small UAV",
        }
    )
    intruder = intruder.assign(traj_id="intruder")[
        ["traj_id", "t", "x", "y", "z", "role", "aircraft"]
    ]
    return TrajectoryTable.from_frame(
        pd.concat([uav, intruder], ignore_index=True), table.origin, {"source": "demo encounter"}
    )


def risk_stage(out: Path, dataset: TrajectoryTable, seed: int, tdc: TdcSettings) -> dict[str, Any]:
    """Collision risk over :func:`demo_encounter`: ``encounter.parquet``, ``risk.csv``,
    ``figures/probability.png``, ``figures/cones.png`` and ``report_data/cones.npz``."""
    encounter = demo_encounter(dataset, seed)
    write_table(encounter, out / "encounter.parquet")
    predictor = load_bundle(out / "models").predictors[RISK_PREDICTOR]
    risk = encounter_risk(
        encounter,
        "uav",
        "intruder",
        predictor,
        predictor,
        TdcEstimator(tdc),
        np.random.default_rng(seed),
    )
    estimate = risk.estimate
    write_csv(
        pd.DataFrame(
            {
                "t": risk.t,
                "p_step": estimate.p_step,
                "p_total": estimate.p_total,
                "alert": estimate.alert.astype(int),
                "distance_m": risk.true_distance_m,
            }
        ),
        out / "risk.csv",
    )
    save_figure(
        probability_figure(
            risk.t, estimate.p_step, estimate.p_total, tdc.alert_threshold, risk.true_distance_m
        ),
        out / "figures" / "probability.png",
    )
    worst = int(np.argmax(estimate.p_total))
    arrays: dict[str, np.ndarray] = {"t": np.array([risk.t[worst]])}
    matplotlib_cones = []
    at_worst = cones_at(risk, worst, tdc, 200, seed)
    for label, colour, key in (("UAV", "tab:blue", "own"), ("intruder", "tab:red", "intruder")):
        single, path, samples = at_worst[key]
        matplotlib_cones.append((label, colour, single, path, samples))
        for field_name in ("vertex", "axis", "length", "radius", "basis"):
            arrays[f"{label}|{field_name}"] = np.asarray(getattr(single, field_name))
        arrays[f"{label}|path"] = path
    title = f"cones at t = {risk.t[worst]:g} s, P_c = {estimate.p_step[worst]:.2f}"
    save_figure(cones_figure(matplotlib_cones, title), out / "figures" / "cones.png")
    write_npz(out / "report_data" / "cones.npz", arrays)
    first = risk.alert_times[0] if len(risk.alert_times) else None
    return {
        "closest_m": float(risk.true_distance_m.min()),
        "closest_s": float(risk.t[np.argmin(risk.true_distance_m)]),
        "first_alert_s": None if first is None else float(first),
        "title": title,
    }


def held_out_intruders(dataset: TrajectoryTable, model_dir: Path) -> TrajectoryTable:
    """The trajectories of ``dataset`` in the model directory's test split (``split.json``):
    the only ones the closed loop may fly as intruders."""
    split = json.loads((model_dir / "split.json").read_text(encoding="utf-8"))
    test = {str(i) for i in split["test"]}
    frame = dataset.frame[dataset.frame["traj_id"].astype(str).isin(test)]
    return dataset.replace_frame(frame, "test split")


def avoidance_stage(
    out: Path, dataset: TrajectoryTable, seed: int, simulation: SimulationSettings
) -> dict[str, Any]:
    """One encounter flown closed-loop at the single-run noise: ``run/trajectory.parquet``,
    ``run/metrics.json`` and ``figures/avoidance.png``."""
    encounter = EncounterSampler(dataset=dataset).draw(0, seed)
    method = parse_method(AVOIDANCE_METHOD)
    model_dir = str((out / "models").resolve())
    record = simulate(
        encounter, method, in_loop_predictor(method, model_dir), NOISE_SIGMA_M, seed, simulation
    )
    run = out / "run"
    write_table(record_table(record), run / "trajectory.parquet")
    write_json(run / "metrics.json", record.metrics)
    avoiding = np.array([m == "avoid" for m in record.mode])
    title = (
        f"{method.name}, {encounter.kind} intruder, σ = {NOISE_SIGMA_M:g} m: min 3-D separation "
        f"{record.metrics['min_distance_3d_m']:.1f} m"
    )
    save_figure(
        avoidance_figure(
            record.t,
            record.own[:, :3],
            record.intruder,
            record.nominal,
            avoiding,
            record.p_total,
            alert_on_threshold(method, simulation),
            simulation.collision_distance_m,
            title,
        ),
        out / "figures" / "avoidance.png",
    )
    return {
        "method": method.name,
        "kind": encounter.kind,
        "min_distance_3d_m": record.metrics["min_distance_3d_m"],
        "unmitigated_m": encounter.unmitigated_miss()[1],
        "title": title,
    }


def _resume_or_clear(folder: Path, cache: StageCache, name: str, started: str) -> None:
    """Keep ``folder``'s finished runs only if its campaign began under ``started``."""
    if folder.exists() and cache.load(name, started, []) is None:
        shutil.rmtree(folder)
    cache.store(name, started, {})


def campaign_stage(
    folder: Path,
    campaign: CampaignSettings,
    dataset: TrajectoryTable,
    cache: StageCache,
    started: str,
    jobs: int,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The campaign into ``folder``: its runs (``runs.parquet``), ``table3.csv`` and
    ``table3.md``. It resumes run by run; a campaign begun under another ``started`` key
    (other settings, not just more encounters) is removed first."""
    _resume_or_clear(folder, cache, "campaign-started", started)
    runs = run_campaign(campaign, folder, dataset, "local", jobs, progress=progress)
    table = table3(runs)
    write_csv(table, folder / "table3.csv")
    write_text(folder / "table3.md", table3_markdown(table, paired_counts(runs)))
    write_parquet(runs, folder / "runs.parquet")
    return {}


DAA_NOTE = (
    "demo size: {n} encounters per method, so every interval is wide; "
    "docs/evaluation.md has the 1 000-encounter figures"
)


def daa_stage(
    folder: Path,
    campaign: CampaignSettings,
    cache: StageCache,
    started: str,
    jobs: int,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """An encounter-model campaign (``campaign.suite`` a traffic suite, ``none`` among the
    methods) into ``folder``: ``runs.parquet``, ``daa.csv``, ``daa.md``,
    ``daa_reliability.csv`` and ``daa_convergence.csv`` (each risk ratio over the first n
    encounters). Resumes run by run like :func:`campaign_stage`."""
    _resume_or_clear(folder, cache, "daa-started", started)
    runs = run_campaign(campaign, folder, None, "local", jobs, progress=progress)
    daa = daa_table(runs, campaign.well_clear, require_none=True)
    scores, reliability = risk_reliability(runs, campaign.simulation.monitor.tdc.separation_m)
    convergence = risk_ratio_convergence(runs, campaign.well_clear)
    write_parquet(runs, folder / "runs.parquet")
    write_csv(daa, folder / "daa.csv")
    write_csv(
        reliability.merge(scores, on="noise", suffixes=("", "_all"))
        if len(reliability)
        else reliability,
        folder / "daa_reliability.csv",
    )
    write_csv(convergence, folder / "daa_convergence.csv")
    note = DAA_NOTE.format(n=campaign.encounters)
    write_text(
        folder / "daa.md", daa_markdown(daa, scores, reliability, campaign.suite_name, (note,))
    )
    return {}


def airspace_stage(
    folder: Path, traffic: TrafficSpec, methods: tuple[str, ...], seed: int, trials: int
) -> dict[str, Any]:
    """One shared airspace flown by every method (``muas airspace``'s runs, in this
    process): ``airspace.csv`` (the method table) and ``trajectories-risk-mpc.parquet``."""
    scenario = traffic.draw(seed)
    settings = AirspaceSettings(
        tdc=TdcSettings(rule="time-aligned", joint="event", trials=trials),
        screen_trials=min(100, trials),
    )
    rows = []
    folder.mkdir(parents=True, exist_ok=True)
    for method in methods:
        result = fly_airspace(scenario, method, settings)
        rows.append({**result.summary(), "seed": seed, "error": None})
        if method == "risk-mpc":
            write_table(trajectory_table(result), folder / "trajectories-risk-mpc.parquet")
    write_csv(method_table(pd.DataFrame(rows)), folder / "airspace.csv")
    return {}
