"""``muas demo``: the pipeline end to end on small embedded defaults, ending in report.html.

Stages, each writing under the output folder:

1. a real ADS-B sample (bundled) imported into a trajectory table;
2. a small JSBSim maneuver dataset (all five classes) with sample figures;
3. the predictors trained (default preset) and evaluated on held-out
   trajectories: Table 2;
4. collision risk over an encounter: a UAV straight and level and a
   generated S-turning aircraft passing it (dispersion cones, Figures 9, 11);
5. one closed-loop avoidance (Figure 12);
6. a small campaign: Table 3 (both of the paper's methods, three noise levels);
7. report.html, self-contained, with everything above.

A stage whose settings, seed and inputs have not changed since the last run
in the same folder is reused (its key is kept in ``.cache/``), unless
``fresh``. The campaign also resumes run by run.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from muas import __version__
from muas.control import DEFAULT
from muas.data import TrajectoryTable, import_state_vectors, read_table, write_table
from muas.data.generate import GenerationSettings, generate_dataset
from muas.data.io import atomic_path
from muas.data.resample import resample_table
from muas.data.samples import sample_path
from muas.data.windows import Windows
from muas.prediction.evaluation import evaluation_windows, forecast_all, table2
from muas.prediction.pipeline import TrainingPlan, train_models
from muas.prediction.store import load_bundle, save_bundle
from muas.reporting import interactive
from muas.reporting.figures import (
    avoidance_figure,
    cones_figure,
    plot_class_samples,
    prediction_figures,
    probability_figure,
    representative_windows,
    save_figure,
)
from muas.reporting.report import ReportSection, render_report, table2_html, table3_html
from muas.reporting.tables import table2_markdown, table3_markdown
from muas.risk import Cones, TdcEstimator, TdcSettings
from muas.risk.encounter import cones_at, encounter_risk
from muas.simulation import (
    CampaignSettings,
    EncounterSampler,
    SimulationSettings,
    paired_counts,
    parse_method,
    run_campaign,
    simulate,
    table3,
)
from muas.simulation.campaign import in_loop_predictor
from muas.simulation.run import record_table, with_tdc

log = logging.getLogger("muas")
Stage = Callable[[str], None]
Progress = Callable[[int, int], None]
STAGES = 7


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs (defaults: about 5 minutes on 2 cores)."""

    out_dir: Path = Path("muas-demo")
    """Where every stage writes."""
    seed: int = 0
    """Seed of every random stage."""
    per_class: int = 6
    """Generated trajectories per maneuver class."""
    epochs: int = 20
    """Training epochs (early stopping may end sooner)."""
    encounters: int = 30
    """Campaign encounters per (noise, method) cell."""
    noise_levels: tuple[float, ...] = (0.5, 1.0, 2.0)
    methods: tuple[str, ...] = ("mpc", "vo-mpc")
    """The paper's two methods (VO within 75 m); see docs/simulation.md for the variants."""
    trials: int = 1000
    """TDC Monte Carlo trials (paper: 1000)."""
    jobs: int = field(default_factory=lambda: max(1, len(os.sched_getaffinity(0))))
    """Campaign worker processes (does not change the result)."""


@dataclass(frozen=True)
class DemoResult:
    """Paths the demo wrote."""

    out_dir: Path
    summary: Path
    report: Path
    reused: tuple[str, ...]
    """Stages taken from an earlier run."""


class _Cache:
    """Stage keys in ``out/.cache``: a stage is reused when its key and outputs are there."""

    def __init__(self, out: Path) -> None:
        self.folder = out / ".cache"

    @staticmethod
    def key(*parts: Any) -> str:
        text = json.dumps([__version__, *parts], sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def load(self, name: str, key: str, outputs: list[Path]) -> dict[str, Any] | None:
        path = self.folder / f"{name}.json"
        if not path.exists() or not all(p.exists() for p in outputs):
            return None
        record: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return record if record.get("key") == key else None

    def store(self, name: str, key: str, data: dict[str, Any]) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.folder / f"{name}.json") as tmp:
            tmp.write_text(json.dumps({"key": key, **data}, default=str, indent=1))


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


def run_demo(
    settings: DemoSettings,
    stage: Stage | None = None,
    fresh: bool = False,
    progress: Progress | None = None,
) -> DemoResult:
    """Run every stage (reusing unchanged ones); ``stage`` hears each stage's name."""
    announce = stage or (lambda name: log.info("%s", name))
    out = settings.out_dir
    if fresh and out.exists():
        for name in (".cache", "campaign", "run", "models", "figures"):
            shutil.rmtree(out / name, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    cache = _Cache(out)
    reused: list[str] = []
    lines = ["# muas demo", ""]
    data_dir = out / "report_data"

    def begin(number: int, name: str, record: dict[str, Any] | None) -> bool:
        if record is not None:
            reused.append(name)
        announce(f"{number}/{STAGES} {name}" + (" (reused)" if record is not None else ""))
        return record is None

    # 1. ADS-B ------------------------------------------------------------------------------
    key = cache.key("adsb")
    record = cache.load("adsb", key, [out / "adsb_sample.parquet"])
    if begin(1, "importing a real ADS-B sample", record):
        adsb, adsb_summary = import_state_vectors([sample_path()])
        write_table(adsb, out / "adsb_sample.parquet")
        record = {"lines": adsb_summary.lines()}
        cache.store("adsb", key, record)
    assert record is not None
    adsb_lines = list(record["lines"])
    lines += ["## ADS-B import (real OpenSky sample)", "", *[f"- {x}" for x in adsb_lines], ""]

    # 2. dataset ---------------------------------------------------------------------------
    generation = GenerationSettings(per_class=settings.per_class, seed=settings.seed)
    key = cache.key("dataset", asdict(generation))
    record = cache.load("dataset", key, [out / "maneuvers.parquet"])
    if begin(2, "generating a JSBSim maneuver dataset", record):
        dataset, generation_report = generate_dataset(generation)
        write_table(dataset, out / "maneuvers.parquet")
        figures = plot_class_samples(dataset, out / "figures", seed=settings.seed)
        record = {
            "lines": generation_report.lines(),
            "figures": [str(p.relative_to(out)) for p in figures],
        }
        cache.store("dataset", key, record)
    else:
        dataset = read_table(out / "maneuvers.parquet")
    assert record is not None
    dataset_key = key
    lines += ["## Dataset", "", *[f"- {x}" for x in record["lines"]], ""]

    # 3. predictors and Table 2 ------------------------------------------------------------
    plan = TrainingPlan(epochs=settings.epochs, seed=settings.seed)
    key = cache.key("models", dataset_key, asdict(plan))
    outputs = [out / "models", out / "table2.csv", data_dir / "prediction.npz"]
    record = cache.load("models", key, outputs)
    if begin(3, "training and evaluating the predictors (Table 2)", record):
        bundle = train_models(dataset, plan)
        save_bundle(bundle, out / "models")
        windows = evaluation_windows(
            dataset, bundle.split, bundle.history, bundle.horizon, bundle.step_s
        )
        forecasts = forecast_all(bundle.predictors, windows.history)
        results = table2(forecasts, windows)
        results[["maneuver", "metric", "model", "value"]].to_csv(out / "table2.csv", index=False)
        (out / "table2.md").write_text(table2_markdown(results))
        prediction_figures(forecasts, windows, out / "figures")
        _save_prediction_examples(forecasts, windows, data_dir / "prediction.npz")
        record = {}
        cache.store("models", key, record)
    models_key = key
    table2_frame = pd.read_csv(out / "table2.csv")
    lines += [table2_markdown(table2_frame), ""]

    # 4. risk over one encounter -------------------------------------------------------------
    tdc = TdcSettings(rule="time-aligned", trials=settings.trials)
    key = cache.key("risk", models_key, asdict(tdc))
    record = cache.load("risk", key, [out / "risk.csv", data_dir / "cones.npz"])
    if begin(4, "estimating collision risk over an encounter (cones)", record):
        record = _risk_stage(out, dataset, settings.seed, tdc)
        cache.store("risk", key, record)
    assert record is not None
    lines += [
        "## Collision risk (TDC, time-aligned rule, EKF-LSTM forecasts)",
        "",
        f"- closest approach {record['closest_m']:.0f} m at {record['closest_s']:g} s",
        f"- first alert at {record['first_alert_s']:g} s"
        if record["first_alert_s"] is not None
        else "- no alert",
        "",
    ]

    # 5. one closed-loop avoidance ----------------------------------------------------------
    simulation = with_tdc(SimulationSettings(), trials=settings.trials)
    key = cache.key("avoidance", models_key, dataset_key, asdict(simulation), settings.seed)
    record = cache.load("avoidance", key, [out / "run" / "trajectory.parquet"])
    if begin(5, "flying one encounter closed-loop (VO-MPC)", record):
        record = _avoidance_stage(out, dataset, settings.seed, simulation)
        cache.store("avoidance", key, record)
    assert record is not None
    avoidance = record
    lines += [
        "## Closed-loop avoidance (one encounter, σ = 1 m)",
        "",
        f"- {avoidance['method']}: minimum 3-D separation {avoidance['min_distance_3d_m']:.1f} m "
        f"(unmitigated {avoidance['unmitigated_m']:.1f} m)",
        "",
    ]

    # 6. campaign: Table 3 ----------------------------------------------------------------------
    campaign = CampaignSettings(
        encounters=settings.encounters,
        noise_levels=settings.noise_levels,
        methods=settings.methods,
        seed=settings.seed,
        model_dir=str((out / "models").resolve()),
        simulation=simulation,
    )
    key = cache.key(
        "campaign", models_key, dataset_key, campaign.fingerprint(), settings.encounters
    )
    campaign_dir = out / "campaign"
    record = cache.load("campaign", key, [campaign_dir / "table3.csv"])
    if begin(6, f"running a campaign: {settings.encounters} encounters per cell (Table 3)", record):
        # The campaign resumes run by run; only other settings (not more encounters)
        # make it start again.
        started = cache.key("campaign", models_key, dataset_key, campaign.fingerprint())
        if campaign_dir.exists() and cache.load("campaign-started", started, []) is None:
            shutil.rmtree(campaign_dir)
        cache.store("campaign-started", started, {})
        runs = run_campaign(
            campaign, campaign_dir, dataset, "local", settings.jobs, progress=progress
        )
        table = table3(runs)
        table.to_csv(campaign_dir / "table3.csv", index=False)
        (campaign_dir / "table3.md").write_text(table3_markdown(table, paired_counts(runs)))
        runs.to_parquet(campaign_dir / "runs.parquet", index=False)
        record = {}
        cache.store("campaign", key, record)
    runs = pd.read_parquet(campaign_dir / "runs.parquet")
    table = pd.read_csv(campaign_dir / "table3.csv")
    lines += [table3_markdown(table, paired_counts(runs)), ""]

    # 7. report ---------------------------------------------------------------------------------
    announce(f"7/{STAGES} writing report.html")
    report = _write_report(
        out, settings, dataset, table2_frame, table, runs, adsb_lines, avoidance, tdc, simulation
    )
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    return DemoResult(out_dir=out, summary=summary, report=report, reused=tuple(reused))


def _save_prediction_examples(
    forecasts: dict[str, np.ndarray], windows: Windows, path: Path
) -> None:
    """One representative held-out window per class (median CV error): the report's 3-D plots."""
    arrays: dict[str, np.ndarray] = {}
    for label, i in representative_windows(forecasts, windows).items():
        arrays[f"{label}|history"] = windows.history[i]
        arrays[f"{label}|truth"] = windows.future[i]
        for name, f in forecasts.items():
            arrays[f"{label}|model|{name}"] = f[i]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        np.savez(handle, allow_pickle=False, **arrays)


def _risk_stage(out: Path, dataset: TrajectoryTable, seed: int, tdc: TdcSettings) -> dict[str, Any]:
    encounter = demo_encounter(dataset, seed)
    write_table(encounter, out / "encounter.parquet")
    predictor = load_bundle(out / "models").predictors["ekf-lstm"]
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
    pd.DataFrame(
        {
            "t": risk.t,
            "p_step": estimate.p_step,
            "p_total": estimate.p_total,
            "alert": estimate.alert.astype(int),
            "distance_m": risk.true_distance_m,
        }
    ).to_csv(out / "risk.csv", index=False)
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
    with atomic_path(out / "report_data" / "cones.npz") as tmp, tmp.open("wb") as handle:
        np.savez(handle, allow_pickle=False, **arrays)
    first = risk.alert_times[0] if len(risk.alert_times) else None
    return {
        "closest_m": float(risk.true_distance_m.min()),
        "closest_s": float(risk.t[np.argmin(risk.true_distance_m)]),
        "first_alert_s": None if first is None else float(first),
        "title": title,
    }


def _avoidance_stage(
    out: Path, dataset: TrajectoryTable, seed: int, simulation: SimulationSettings
) -> dict[str, Any]:
    encounter = EncounterSampler(dataset=dataset).draw(0, seed)
    method = parse_method("vo-mpc-alert")
    model_dir = str((out / "models").resolve())
    record = simulate(
        encounter, method, in_loop_predictor(method, model_dir), 1.0, seed, simulation
    )
    run = out / "run"
    run.mkdir(parents=True, exist_ok=True)
    write_table(record_table(record), run / "trajectory.parquet")
    (run / "metrics.json").write_text(json.dumps(record.metrics, indent=2) + "\n")
    avoiding = np.array([m == "avoid" for m in record.mode])
    title = (
        f"{method.name}, {encounter.kind} intruder, σ = 1 m: min 3-D separation "
        f"{record.metrics['min_distance_3d_m']:.1f} m"
    )
    save_figure(
        avoidance_figure(
            record.t,
            record.own[:, :3],
            record.intruder,
            record.nominal,
            avoiding,
            record.p_step,
            simulation.tdc.alert_threshold,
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


def _write_report(
    out: Path,
    settings: DemoSettings,
    dataset: TrajectoryTable,
    table2_frame: pd.DataFrame,
    table: pd.DataFrame,
    runs: pd.DataFrame,
    adsb_lines: list[str],
    avoidance: dict[str, Any],
    tdc: TdcSettings,
    simulation: SimulationSettings,
) -> Path:
    sections = []
    data = ReportSection("1. Data")
    data.text("ADS-B import of a real OpenSky sample: " + "; ".join(adsb_lines))
    data.figure(interactive.samples_3d(dataset))
    sections.append(data)

    prediction = ReportSection("2. Trajectory prediction — Table 2")
    prediction.text(
        "ADE, FDE and per-axis RMSE (m) on held-out trajectories (split by trajectory: no "
        "window of a test trajectory was seen in training), 10 s history, 20 s horizon. The "
        "paper's values come from its own, unpublished data: compare orders and rankings, "
        "not digits. This demo trains on a small set for a few epochs."
    )
    prediction.raw(table2_html(table2_frame))
    examples = np.load(out / "report_data" / "prediction.npz")
    classes = sorted({k.split("|")[0] for k in examples.files})
    for label in classes:
        forecasts = {
            k.split("|")[2]: examples[k] for k in examples.files if k.startswith(f"{label}|model|")
        }
        prediction.figure(
            interactive.prediction_3d(
                examples[f"{label}|history"],
                examples[f"{label}|truth"],
                forecasts,
                f"{label}: a typical held-out window (median constant-velocity error)",
            )
        )
    sections.append(prediction)

    risk_section = ReportSection("3. Collision risk — dispersion cones")
    cones_data = np.load(out / "report_data" / "cones.npz")
    cones = {}
    for label in ("UAV", "intruder"):
        cone = Cones(
            *(
                cones_data[f"{label}|{name}"]
                for name in ("vertex", "axis", "length", "radius", "basis")
            )
        )
        cones[label] = (cone, cones_data[f"{label}|path"])
    risk_section.figure(
        interactive.cones_3d(
            cones,
            {"UAV": "#1f77b4", "intruder": "#d62728"},
            f"Dispersion cones at t = {float(cones_data['t'][0]):g} s (like Figure 9)",
        )
    )
    risk = pd.read_csv(out / "risk.csv")
    risk_section.figure(
        interactive.probability_2d(
            risk["t"].to_numpy(),
            risk["p_step"].to_numpy(),
            risk["p_total"].to_numpy(),
            tdc.alert_threshold,
            risk["distance_m"].to_numpy(),
        )
    )
    sections.append(risk_section)

    control = ReportSection("4. Avoidance in closed loop")
    track = read_table(out / "run" / "trajectory.parquet").frame
    own = track[track["traj_id"] == "uav"]
    intruder = track[track["traj_id"] == "intruder"][["x", "y", "z"]].to_numpy()
    t = own["t"].to_numpy()
    sampler = EncounterSampler(dataset=dataset)
    nominal = sampler.draw(0, settings.seed).nominal.states(t)[:, :3]
    own_xyz = own[["x", "y", "z"]].to_numpy()
    control.figure(
        interactive.avoidance_3d(
            own_xyz, nominal, intruder, (own["mode"] == "avoid").to_numpy(), avoidance["title"]
        )
    )
    control.figure(
        interactive.separation_2d(
            t,
            np.linalg.norm(own_xyz - intruder, axis=1),
            simulation.collision_distance_m,
            own["p_step"].to_numpy(),
        )
    )
    sections.append(control)

    campaign = ReportSection("5. Campaign — Table 3")
    campaign.text(
        f"{settings.encounters} near-collision encounters per cell (UAV straight and level; "
        "the intruder flies a dataset maneuver or a steady turn, placed to pass within 3 m "
        "horizontally and 3 m vertically), the same encounters and the same measurement noise "
        "for every method. Success: the 3-D separation never fell below "
        f"{simulation.collision_distance_m:g} m. The paper's encounter set is not published."
    )
    campaign.raw(table3_html(table, paired_counts(runs)))
    sections.append(campaign)

    pngs = sorted(str(p.relative_to(out)) for p in (out / "figures").glob("*.png"))
    report_settings = {
        "seed": settings.seed,
        "dataset": f"{settings.per_class} trajectories per class (JSBSim c172x, 60 s at 0.1 s)",
        "training": f"default preset, {settings.epochs} epochs",
        "TDC": f"rule {tdc.rule}, D_s {tdc.separation_m:g} m, threshold {tdc.alert_threshold:g},"
        f" {tdc.trials} trials, k = {tdc.joint_steps}, Tc = {tdc.cone_steps}",
        "UAV (default preset)": f"|a_h| ≤ {DEFAULT.max_accel_horizontal_mps2:g} m/s², "
        f"|a_z| ≤ {DEFAULT.max_accel_vertical_mps2:g} m/s², speed "
        f"{DEFAULT.min_speed_mps:g}–{DEFAULT.max_speed_mps:g} m/s, N = {DEFAULT.horizon}",
        "avoidance": f"d_min {simulation.avoidance.d_min_m:g} m, VO radius "
        f"{simulation.avoidance.vo_radius_m:g} m, δ {simulation.avoidance.delta:g}, "
        f"collision distance {simulation.collision_distance_m:g} m",
        "campaign": f"{settings.encounters} encounters × noise {list(settings.noise_levels)} × "
        f"methods {list(settings.methods)}",
    }
    page = render_report("muas demo report", sections, report_settings, pngs)
    path = out / "report.html"
    with atomic_path(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
