"""Per-window spread vs one averaged RMSE(t): interval coverage and NLL on held-out flights.

    python benchmarks/spread_calibration.py TABLE [TABLE ...] [--stride 3] [--out results.csv]

Each TABLE is a trajectory table (``muas import-adsb`` output, ``muas generate``,
``muas sample-traffic``); several are combined as ``muas train`` does (ids
``FILE/ID``). Whole flights are split 70/15/15 (the id without its ``-k`` piece
number is the flight, so pieces of one flight never straddle parts), stratified
by source group (a table's name up to its first ``_``, e.g. ``gliders``). On the
validation windows each physical predictor gets (a) the averaged RMSE(t) of
``muas train`` and (b) a :class:`muas.prediction.spread.SpreadModel` fitted to
its errors (``rms`` and ``coverage`` targets), beside the in-loop priors
(``prior-averaged``, ``prior-per-window``: :mod:`muas.prediction.priors`, fitted on
other traffic, and ``prior-per-window-hv``, its horizontal and vertical spreads apart,
scored per axis group: ``axes`` ``h`` the x, y errors, ``v`` the z errors; every other
row ``xyz``), and (c) ``per-window-hv-coverage``: the horizontal and vertical spreads
fitted on the validation windows, as ``muas train`` fits them; on the test windows we print the
share of per-axis errors inside the nominal 68 % and 95 % intervals (a per-window
model's with its own multipliers, the averaged RMSE(t)'s Gaussian) and the
Gaussian negative log-likelihood per axis (lower is better), overall and per group.
"""

from __future__ import annotations

import argparse
import hashlib
import re
from pathlib import Path

import numpy as np
import pandas as pd

from muas.data.combine import combine_tables, source_names
from muas.data.table import read_table
from muas.data.windows import make_windows
from muas.prediction.base import rmse_per_step
from muas.prediction.ekf import KalmanPredictor
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.priors import physical_predictor
from muas.prediction.spread import fit_spread

Z68, Z95 = 0.9944578832097535, 1.959963984540054


def flight_of(traj_id: str, pieces: bool) -> str:
    # import-adsb's ids are ICAO-CALLSIGN-k, k the piece of the track.
    return re.sub(r"-\d+$", "", traj_id) if pieces else traj_id


def group_of(traj_id: str) -> str:
    """The source group: the table's name up to its first ``_`` (one table: ``all``)."""
    return traj_id.split("/")[0].split("_")[0] if "/" in traj_id else "all"


def split_flights(ids: list[str], seed: int = 0, pieces: bool = True) -> dict[str, str]:
    """Trajectory id -> train/val/test, whole flights per part, stratified by group."""
    groups: dict[str, list[str]] = {}
    for flight in sorted({flight_of(i, pieces) for i in ids}):
        groups.setdefault(group_of(flight), []).append(flight)
    part: dict[str, str] = {}
    for flights in groups.values():
        order = sorted(flights, key=lambda f: hashlib.sha256(f"{seed}:{f}".encode()).hexdigest())
        n = len(order)
        n_val = max(1, round(0.15 * n)) if n >= 3 else 0
        n_test = max(1, round(0.15 * n)) if n >= 3 else 0
        for k, flight in enumerate(order):
            part[flight] = "test" if k < n_test else "val" if k < n_test + n_val else "train"
    return {i: part[flight_of(i, pieces)] for i in ids}


def scores(
    error: np.ndarray, spread: np.ndarray, interval_z: np.ndarray | None = None
) -> dict[str, float]:
    """Coverage (68 %, 95 %, 95 % at the last step) and mean Gaussian NLL per axis.

    ``interval_z`` (H, 2): the spread model's own 68 % and 95 % multipliers (its
    standardised validation errors' quantiles); None: the Gaussian's."""
    s = np.maximum(spread, 1e-6)[..., None]
    z = np.abs(error) / s
    nll = 0.5 * np.log(2 * np.pi) + np.log(s) + 0.5 * z**2
    z68, z95 = (Z68, Z95) if interval_z is None else (interval_z[:, 0], interval_z[:, 1])
    z68 = np.broadcast_to(z68, spread.shape[1:])[None, :, None]
    z95 = np.broadcast_to(z95, spread.shape[1:])[None, :, None]
    return {
        "cov68": float((z <= z68).mean()),
        "cov95": float((z <= z95).mean()),
        "cov95_last": float((z[:, -1] <= z95[:, -1]).mean()),
        "nll": float(nll.mean()),
        "spread_last_m": float(np.median(spread[:, -1])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", type=Path)
    parser.add_argument("--stride", type=int, default=3)
    parser.add_argument("--out", type=Path)
    parser.add_argument(
        "--fit-groups", help="comma-separated groups whose validation windows fit (default all)"
    )
    parser.add_argument(
        "--no-pieces", action="store_true", help="ids are whole flights (not import-adsb's)"
    )
    args = parser.parse_args()
    tables = [read_table(p) for p in args.tables]
    table = combine_tables(tables, source_names(args.tables), 1.0)
    ids = sorted(table.frame["traj_id"].unique())
    part_of = split_flights(ids, pieces=not args.no_pieces)
    windows = {
        part: make_windows(
            table, 10, 20, 1.0, stride=args.stride, ids=[i for i in ids if part_of[i] == part]
        )
        for part in ("val", "test")
    }
    val, test = windows["val"], windows["test"]
    group = np.array([group_of(str(i)) for i in test.traj_ids])
    if args.fit_groups:
        keep = np.isin([group_of(str(i)) for i in val.traj_ids], args.fit_groups.split(","))
        val = val.select(keep)
    print(f"windows: {len(val)} validation, {len(test)} test; groups {sorted(set(group))}")
    rows = []
    for predictor in (ConstantVelocity(), ConstantTurnRate(), BlendedTurn(), KalmanPredictor()):
        val_mean = predictor.forecast(val.history).mean
        test_mean = predictor.forecast(test.history).mean
        error = test_mean - test.future
        averaged = np.broadcast_to(rmse_per_step(val_mean, val.future), error.shape[:2])
        spreads = {"averaged": (averaged, None)}
        # The in-loop priors (no model directory), fitted on other traffic.
        for kind in ("averaged", "per-window"):
            prior = physical_predictor(predictor.name, kind)  # type: ignore[arg-type]
            forecast = prior.forecast(test.history)
            spreads[f"prior-{kind}"] = (forecast.rmse, forecast.interval_z)
        for target in ("rms", "coverage"):
            model = fit_spread(val.history, val.future, val_mean, target=target)  # type: ignore[arg-type]
            spreads[f"per-window-{target}"] = (model.spread(test.history), model.interval_z)
        # Horizontal and vertical apart (``per-window-hv``, the NMAC alerting's spread):
        # the x, y errors against the horizontal spread, z against the vertical one.
        hv = physical_predictor(predictor.name, "per-window-hv")  # type: ignore[arg-type]
        forecast = hv.forecast(test.history)
        assert forecast.vertical_rmse is not None
        vertical_z = getattr(getattr(hv, "vertical", None), "interval_z", None)
        parts = [(mode, "xyz", error, spread, z) for mode, (spread, z) in spreads.items()]
        parts += [
            ("prior-per-window-hv", "h", error[..., :2], forecast.rmse, forecast.interval_z),
            ("prior-per-window-hv", "v", error[..., 2:], forecast.vertical_rmse, vertical_z),
        ]
        # The same two fitted on these flights' validation windows, as ``muas train`` fits
        # them for a model directory (``per-window-hv`` from the user's own traffic).
        for axes, columns in (("horizontal", slice(0, 2)), ("vertical", slice(2, 3))):
            model = fit_spread(val.history, val.future, val_mean, axes=axes)  # type: ignore[arg-type]
            parts.append(
                (
                    "per-window-hv-coverage",
                    axes[0],
                    error[..., columns],
                    model.spread(test.history),
                    model.interval_z,
                )
            )
        for mode, axes, err, spread, interval_z in parts:
            for name in ["all", *sorted(set(group) - {"all"})]:
                mask = np.ones(len(group), bool) if name == "all" else group == name
                rows.append(
                    {
                        "predictor": predictor.name,
                        "spread": mode,
                        "axes": axes,
                        "group": name,
                        "windows": int(mask.sum()),
                        **scores(err[mask], spread[mask], interval_z),
                    }
                )
    frame = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(frame.round(3).to_string(index=False))
    if args.out:
        frame.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
