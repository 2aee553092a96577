"""``muas demo``: the pipeline end to end on small embedded defaults.

Stages, each writing under the output folder:

1. a real ADS-B sample (bundled) imported into a trajectory table;
2. a small JSBSim maneuver dataset (all five classes) with sample figures;
3. the predictors trained (default preset, few epochs) and evaluated: Table 2;
4. collision risk over an encounter built from the dataset: a UAV flying
   straight and level and a generated S-turning aircraft placed to pass it.

The closed-loop campaign (Table 3) and the HTML report join when their
stages land. ``summary.md`` lists what was written.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from muas.data import TrajectoryTable, import_state_vectors, write_table
from muas.data.generate import GenerationSettings, generate_dataset
from muas.data.resample import resample_table
from muas.data.samples import sample_path
from muas.prediction.evaluation import evaluation_windows, forecast_all, table2
from muas.prediction.pipeline import TrainingPlan, train_models
from muas.prediction.store import save_bundle
from muas.reporting.figures import (
    plot_class_samples,
    prediction_figures,
    probability_figure,
    save_figure,
)
from muas.reporting.tables import table2_markdown
from muas.risk import TdcEstimator, TdcSettings
from muas.risk.encounter import encounter_risk

log = logging.getLogger("muas")
Stage = Callable[[str], None]


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs."""

    out_dir: Path = Path("muas-demo")
    """Where every stage writes."""
    seed: int = 0
    """Seed of every random stage."""
    per_class: int = 6
    """Generated trajectories per maneuver class."""
    epochs: int = 20
    """Training epochs (early stopping may end sooner)."""


@dataclass(frozen=True)
class DemoResult:
    """Paths the demo wrote."""

    out_dir: Path
    summary: Path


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


def run_demo(settings: DemoSettings, stage: Stage | None = None) -> DemoResult:
    """Run every available stage; ``stage`` is told each stage's name as it starts."""
    announce = stage or (lambda name: log.info("%s", name))
    out = settings.out_dir
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# muas demo", ""]

    announce("1/4 importing a real ADS-B sample")
    adsb, adsb_summary = import_state_vectors([sample_path()])
    write_table(adsb, out / "adsb_sample.parquet")
    lines += [
        "## ADS-B import (real OpenSky sample)",
        "",
        *[f"- {x}" for x in adsb_summary.lines()],
        "",
    ]

    announce("2/4 generating a JSBSim maneuver dataset")
    dataset, report = generate_dataset(
        GenerationSettings(per_class=settings.per_class, seed=settings.seed)
    )
    write_table(dataset, out / "maneuvers.parquet")
    figures = plot_class_samples(dataset, out / "figures", seed=settings.seed)
    lines += [
        "## Dataset",
        "",
        *[f"- {x}" for x in report.lines()],
        *[f"- figure: {p.relative_to(out)}" for p in figures],
        "",
    ]

    announce("3/4 training and evaluating the predictors")
    bundle = train_models(dataset, TrainingPlan(epochs=settings.epochs, seed=settings.seed))
    save_bundle(bundle, out / "models")
    windows = evaluation_windows(
        dataset, bundle.split, bundle.history, bundle.horizon, bundle.step_s
    )
    forecasts = forecast_all(bundle.predictors, windows.history)
    results = table2(forecasts, windows)
    results[["maneuver", "metric", "model", "value"]].to_csv(out / "table2.csv", index=False)
    markdown = table2_markdown(results)
    (out / "table2.md").write_text(markdown)
    prediction_figures(forecasts, windows, out / "figures")
    lines += [markdown, ""]

    announce("4/4 estimating collision risk over an encounter")
    encounter = demo_encounter(dataset, settings.seed)
    write_table(encounter, out / "encounter.parquet")
    predictor = bundle.predictors["ekf-lstm"]
    tdc = TdcSettings(rule="time-aligned")
    risk = encounter_risk(
        encounter,
        "uav",
        "intruder",
        predictor,
        predictor,
        TdcEstimator(tdc),
        np.random.default_rng(settings.seed),
    )
    pd.DataFrame(
        {
            "t": risk.t,
            "p_step": risk.estimate.p_step,
            "p_total": risk.estimate.p_total,
            "alert": risk.estimate.alert.astype(int),
            "distance_m": risk.true_distance_m,
        }
    ).to_csv(out / "risk.csv", index=False)
    save_figure(
        probability_figure(
            risk.t,
            risk.estimate.p_step,
            risk.estimate.p_total,
            tdc.alert_threshold,
            risk.true_distance_m,
        ),
        out / "figures" / "probability.png",
    )
    first = risk.alert_times[0] if len(risk.alert_times) else None
    lines += [
        "## Collision risk (TDC, time-aligned rule, EKF-LSTM forecasts)",
        "",
        f"- closest approach {risk.true_distance_m.min():.0f} m at "
        f"{risk.t[np.argmin(risk.true_distance_m)]:g} s",
        f"- first alert at {first:g} s" if first is not None else "- no alert",
        "- figure: figures/probability.png",
        "",
    ]
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    return DemoResult(out_dir=out, summary=summary)
