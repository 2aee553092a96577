"""Prediction commands: ``train`` and ``evaluate``."""

from __future__ import annotations

import contextlib
import logging
from dataclasses import replace
from pathlib import Path

import click
import pandas as pd

from muas.cli.progress import progress_bar
from muas.data import read_table
from muas.data.combine import combine_tables, source_names
from muas.data.io import atomic_directory, check_output_directory
from muas.errors import MuasInputError
from muas.prediction.evaluation import (
    evaluation_windows,
    forecast_all,
    interval_coverage,
    noisy,
    table2,
)
from muas.prediction.fusion import EkfLstmPredictor
from muas.prediction.pipeline import PRESETS, TrainingPlan, train_models, train_settings
from muas.prediction.registry import NETWORKS
from muas.prediction.representation import REPRESENTATIONS
from muas.prediction.spread import WithSpread
from muas.prediction.store import load_bundle, save_bundle
from muas.prediction.training import LOSSES, EpochCallback
from muas.reporting.figures import prediction_figures
from muas.reporting.tables import table2_markdown

log = logging.getLogger("muas")


@click.command("train")
@click.option(
    "--data",
    "data",
    required=True,
    multiple=True,
    type=click.Path(path_type=Path),
    help="Trajectory table; repeat to train on several (each at its own step, ids "
    "prefixed with the file's name).",
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Model directory.")
@click.option(
    "--preset",
    type=click.Choice(list(PRESETS)),
    default="default",
    show_default=True,
    help="'default': track-aligned input, direct output, displacement (ADE) loss, "
    "small networks (CPU); "
    "'paper': absolute Min-Max input, one-step rollout, 2 x 1000 LSTM (GPU).",
)
@click.option("--epochs", type=int, default=None, help="Maximum epochs (default: the preset's).")
@click.option(
    "--representation",
    type=click.Choice(REPRESENTATIONS),
    default=None,
    help="Override the preset's network input: absolute (the paper's), track (heading- "
    "and position-invariant), speed (also speed-invariant, the speed as an input), "
    "ctr-residual (the speed input; the network corrects the CTR forecast).",
)
@click.option(
    "--loss",
    type=click.Choice(LOSSES),
    default=None,
    help="Override the preset's training loss: mse (the paper's) or displacement (the "
    "mean position error in metres, i.e. the ADE).",
)
@click.option(
    "--seed", default=0, show_default=True, type=int, help="Split, init and shuffle seed."
)
@click.option(
    "--network",
    "networks",
    multiple=True,
    type=click.Choice(NETWORKS),
    default=NETWORKS,
    show_default=True,
    help="Networks to train.",
)
def train(
    data: tuple[Path, ...],
    out: Path,
    preset: str,
    epochs: int | None,
    representation: str | None,
    loss: str | None,
    seed: int,
    networks: tuple[str, ...],
) -> None:
    """Train the CNN, LSTM and EKF-LSTM and calibrate CV, CTR and EKF.

    The data are split by trajectory (70/15/15 per maneuver class, seeded);
    networks train with the preset's loss and Adam, batch 32, shuffled, keeping the best
    validation checkpoint. The model directory holds weights, scalers,
    settings, validation RMSE(t) of every model, and the split.

    \b
    Example:
      muas train --data maneuvers.parquet --out models/ --epochs 60
      muas train --data maneuvers.parquet --data adsb.parquet --out models/
    """
    check_output_directory(out, "config.json")
    plan = TrainingPlan(
        preset=preset,
        epochs=epochs,
        seed=seed,
        networks=networks,
        representation=representation,  # type: ignore[arg-type]
        loss=loss,  # type: ignore[arg-type]
    )
    names = source_names(data)
    table = combine_tables([read_table(p) for p in data], names, plan.step_s)
    with contextlib.ExitStack() as stack:

        def on_epoch(name: str) -> EpochCallback:
            total = train_settings(plan, name).max_epochs
            advance = stack.enter_context(progress_bar(f"training {name}", total))

            def callback(epoch: int, train_loss: float, val_loss: float) -> None:
                advance(1, status=f"loss {train_loss:.4g} / val {val_loss:.4g}")

            return callback

        bundle = train_models(table, plan, on_epoch)
    save_bundle(bundle, out)
    click.echo(f"wrote {out}")


@click.command("evaluate")
@click.option("--data", required=True, type=click.Path(path_type=Path), help="Trajectory table.")
@click.option(
    "--model-dir", required=True, type=click.Path(path_type=Path), help="From muas train."
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Report folder.")
@click.option("--horizon", type=int, default=None, help="Steps to score (default: the model's H).")
@click.option(
    "--noise",
    "noise_m",
    type=float,
    default=0.0,
    show_default=True,
    help="Add N(0, σ²) position noise to the histories, m.",
)
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the noise.")
def evaluate(
    data: Path, model_dir: Path, out: Path, horizon: int | None, noise_m: float, seed: int
) -> None:
    """Score every model on held-out trajectories: Table 2 and one figure per class.

    With --noise, the EKF-LSTM is told the noise level and filters the
    measured history before forecasting (the other models see it raw).
    Uses the model's test split when DATA is its training set, else every
    trajectory of DATA the model never saw. Writes table2.csv
    (maneuver, metric, model, value), table2.md (with the paper's figures),
    coverage.csv (share of per-axis errors inside the nominal 68 % and 95 %
    intervals, and the Gaussian NLL, with the averaged RMSE(t) and with each
    forecast's own spread where the directory has one) and
    figures/prediction_<class>.png.

    \b
    Example:
      muas evaluate --data maneuvers.parquet --model-dir models/ --out report/
    """
    check_output_directory(out, "table2.csv")
    if noise_m < 0:
        raise MuasInputError(f"--noise must be >= 0, got {noise_m}")
    bundle = load_bundle(model_dir)
    if horizon is not None and not 1 <= horizon <= bundle.horizon:
        raise MuasInputError(
            f"--horizon must be in 1..{bundle.horizon} (the model's), got {horizon}"
        )
    table = read_table(data)
    windows = evaluation_windows(table, bundle.split, bundle.history, bundle.horizon, bundle.step_s)
    history = noisy(windows.history, noise_m, seed)
    steps = horizon or bundle.horizon
    predictors = dict(bundle.predictors)
    fused = predictors.get("ekf-lstm")
    if noise_m > 0 and isinstance(fused, EkfLstmPredictor):
        # The fusion knows its sensor: it filters the measured history first.
        predictors["ekf-lstm"] = replace(fused, measurement_noise_m=noise_m)
    forecasts = {k: v[:, :steps] for k, v in forecast_all(predictors, history).items()}
    truncated = replace(windows, future=windows.future[:, :steps])
    results = table2(forecasts, truncated)
    per_window = {name: bundle.predictor(name, "per-window") for name in bundle.spreads}
    if noise_m > 0 and "ekf-lstm" in per_window:
        per_window["ekf-lstm"] = WithSpread(predictors["ekf-lstm"], bundle.spreads["ekf-lstm"])
    coverage = pd.concat(
        [
            interval_coverage(predictors, history, windows.future),
            interval_coverage(per_window, history, windows.future, spread="per-window"),
        ],
        ignore_index=True,
    )
    with atomic_directory(out, "table2.csv") as tmp:
        results[["maneuver", "metric", "model", "value"]].to_csv(tmp / "table2.csv", index=False)
        (tmp / "table2.md").write_text(table2_markdown(results))
        coverage.to_csv(tmp / "coverage.csv", index=False)
        for path in prediction_figures(forecasts, truncated, tmp / "figures"):
            log.info("figure %s", path.name)
    average = results[(results["maneuver"] == "average") & (results["metric"] == "ADE")]
    for _, row in average.iterrows():
        click.echo(f"{row['model']:>9s}  ADE {row['value']:8.1f} m")
    click.echo(f"wrote {out}")
