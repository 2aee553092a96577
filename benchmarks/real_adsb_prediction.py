"""Learned predictors vs CV and CTR on real ADS-B flights they never saw (issue 16's goal).

    python benchmarks/real_adsb_prediction.py TABLE [TABLE ...] [--extra GEN.parquet ...]
        [--representations track,speed] [--networks lstm,cnn] [--epochs 30]
        [--train-stride 10] [--test-stride 3] [--out results.csv]

``--networks ''`` measures the physical baselines (cv, ctr, blend) alone.

Each TABLE is a ``muas import-adsb`` table; they are combined as ``muas train``
combines them (ids ``FILE/ID``). Whole flights (the id without import-adsb's
``-k`` piece number) are split 70/15/15 per source group (a table's name up to its
first ``_``: ``calibration``, ``gliders``, ...), with the seeded hash of
``spread_calibration.py``, so the pieces of one flight never straddle parts and
every group is in the test split. ``--extra`` tables (generated or
encounter-model traffic) join the training and validation parts only, never
the test part. Every network is trained with the default preset's settings
(direct output, 2 x 64 LSTM / 2 x 32 CNN, Adam 1e-3 halved on plateau, 5 m
history-noise augmentation, mirrored windows), once per representation, on
training windows taken every ``--train-stride`` steps; early stopping on the
validation windows. Printed: ADE / FDE / RMSE (the paper's three metrics,
20 s horizon) on the test windows, pooled over windows and per group, and the
mean over groups (each kind of flight weighs the same).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from muas.data.combine import combine_tables, source_names
from muas.data.table import read_table
from muas.data.windows import Windows, make_windows
from muas.prediction.base import Forecast, Predictor, error_metrics
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.pipeline import TrainingPlan, train_settings
from muas.prediction.spread import fit_spread
from muas.prediction.training import train_network
from spread_calibration import group_of, scores, split_flights


class Blend:
    """Exploratory stacking: CTR + w(t)·(network − CTR), w per step fitted on validation
    by least squares (w = 0: CTR, w = 1: the network)."""

    def __init__(self, network: Predictor, val: Windows) -> None:
        self.network, self.ctr = network, ConstantTurnRate()
        base = self.ctr.forecast(val.history).mean
        delta = network.forecast(val.history).mean - base
        target = val.future - base
        self.weight = np.sum(delta * target, axis=(0, 2)) / np.sum(delta**2, axis=(0, 2))

    def forecast(self, history: np.ndarray) -> Forecast:
        base = self.ctr.forecast(history)
        mean = base.mean + self.weight[None, :, None] * (
            self.network.forecast(history).mean - base.mean
        )
        return Forecast(mean=mean, rmse=base.rmse)


class Ensemble:
    """The mean forecast of several trained networks (exploratory, in this script only)."""

    def __init__(self, members: list[Predictor]) -> None:
        self.members = members

    def forecast(self, history: np.ndarray) -> Forecast:
        forecasts = [m.forecast(history) for m in self.members]
        mean = np.mean([f.mean for f in forecasts], axis=0)
        return Forecast(mean=mean, rmse=forecasts[0].rmse)


def evaluate(
    name: str, predictor: Predictor, val: Windows, test: Windows, group: np.ndarray
) -> list[dict[str, object]]:
    """ADE / FDE / RMSE per group, and the per-window spread's interval coverage (fitted
    on the validation windows, as ``muas train`` fits it)."""
    predicted = predictor.forecast(test.history).mean
    spread = fit_spread(val.history, val.future, predictor.forecast(val.history).mean)
    sigma, interval_z = spread.spread(test.history), spread.interval_z
    rows = []
    per_group = []
    for label in ["all", *sorted(set(group))]:
        mask = np.ones(len(group), bool) if label == "all" else group == label
        m = error_metrics(predicted[mask], test.future[mask])
        cover = scores(predicted[mask] - test.future[mask], sigma[mask], interval_z)
        rows.append(
            {
                "model": name,
                "group": label,
                "windows": m.n,
                "ade": m.ade,
                "fde": m.fde,
                "rmse": m.rmse,
                "cov68": cover["cov68"],
                "cov95": cover["cov95"],
                "nll": cover["nll"],
            }
        )
        if label != "all":
            per_group.append(m)
    rows.append(
        {
            "model": name,
            "group": "group-mean",
            "windows": sum(m.n for m in per_group),
            "ade": float(np.mean([m.ade for m in per_group])),
            "fde": float(np.mean([m.fde for m in per_group])),
            "rmse": float(np.mean([m.rmse for m in per_group])),
        }
    )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", type=Path)
    parser.add_argument("--extra", type=Path, action="append", default=[])
    parser.add_argument("--representations", default="track,speed")
    parser.add_argument("--networks", default="lstm,cnn")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--loss", default="mse", choices=["mse", "displacement"])
    parser.add_argument("--patience", type=int, default=6)
    parser.add_argument("--train-stride", type=int, default=10)
    parser.add_argument("--val-stride", type=int, default=10)
    parser.add_argument("--test-stride", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()

    table = combine_tables([read_table(p) for p in args.tables], source_names(args.tables), 1.0)
    ids = sorted(table.frame["traj_id"].unique())
    part_of = split_flights(ids, seed=args.seed)
    stride = {"train": args.train_stride, "val": args.val_stride, "test": args.test_stride}
    windows = {
        part: make_windows(
            table, 10, 20, 1.0, stride=stride[part], ids=[i for i in ids if part_of[i] == part]
        )
        for part in ("train", "val", "test")
    }
    for path in args.extra:
        extra = read_table(path)
        extra_ids = sorted(extra.frame["traj_id"].unique())
        extra_part = split_flights(extra_ids, seed=args.seed, pieces=False)
        for part in ("train", "val"):
            # The extra traffic's own test part trains too: only real flights are tested.
            wanted = (part, "test") if part == "train" else (part,)
            chosen = [i for i in extra_ids if extra_part[i] in wanted]
            more = make_windows(extra, 10, 20, 1.0, stride=stride[part], ids=chosen)
            windows[part] = Windows.concatenate([windows[part], more])
    train, val, test = windows["train"], windows["val"], windows["test"]
    group = np.array([group_of(str(i)) for i in test.traj_ids])
    print(
        f"windows: {len(train)} train, {len(val)} validation, {len(test)} test; "
        f"test flights {len({i for i in ids if part_of[i] == 'test'})}; groups "
        + ", ".join(f"{g} {int((group == g).sum())}" for g in sorted(set(group))),
        flush=True,
    )
    rows: list[dict[str, object]] = []
    baselines: list[Predictor] = [ConstantVelocity(), ConstantTurnRate(), BlendedTurn()]
    for predictor in baselines:
        rows += evaluate(predictor.name, predictor, val, test, group)
    trained: list[Predictor] = []
    for representation in args.representations.split(","):
        for network in filter(None, args.networks.split(",")):
            plan = TrainingPlan(
                representation=representation,
                seed=args.seed,  # type: ignore[arg-type]
                patience=args.patience,
                epochs=args.epochs,
                loss=args.loss,
            )
            settings = train_settings(plan, network)
            start = time.perf_counter()
            model, log = train_network(train, val, settings, network)
            name = f"{network}-{representation}" + ("-ade" if args.loss != "mse" else "")
            print(
                f"{name}: best epoch {log.best_epoch} of {len(log.val_loss)}, "
                f"{time.perf_counter() - start:.0f} s",
                flush=True,
            )
            rows += evaluate(name, model, val, test, group)
            trained.append(model)
            blend = Blend(model, val)
            print(f"{name}+ctr blend weights {np.round(blend.weight[[0, 4, 9, 19]], 2)}")
            rows += evaluate(f"{name}+ctr", blend, val, test, group)  # type: ignore[arg-type]
            frame = pd.DataFrame(rows)
            if args.out:
                frame.to_csv(args.out, index=False)
            show = frame[frame.group.isin(["all", "group-mean"])]
            print(show.round(3).to_string(index=False), flush=True)
    if len(trained) > 1:
        # The networks' mean forecast, and it blended with CTR as each network is above.
        ensemble = Ensemble(trained)
        rows += evaluate("ensemble", ensemble, val, test, group)  # type: ignore[arg-type]
        blend = Blend(ensemble, val)  # type: ignore[arg-type]
        rows += evaluate("ensemble+ctr", blend, val, test, group)  # type: ignore[arg-type]
    frame = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(frame.round(3).to_string(index=False))
    if args.out:
        frame.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
