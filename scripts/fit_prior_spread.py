"""Refit the per-window spread priors of the physical predictors (``prior_spread.json``).

    .venv/bin/python scripts/fit_prior_spread.py [--tracks 600] [--seed 20261217]

The in-loop ``cv``, ``ctr``, ``blend`` and ``ekf`` without a model directory need a spread for
each forecast (``muas.prediction.priors``). This fits a
:class:`muas.prediction.spread.SpreadModel` to each predictor's errors on traffic
sampled from the three shipped MIT Lincoln Laboratory encounter models (models of
real OpenSky traffic: fixed-wing with and without code 1200, rotorcraft; every
altitude layer as the model draws it), ``--tracks`` 300 s tracks per model at the
default window (L = 10, H = 20 at 1 s), every window (stride 1), with N(0, σ²)
noise on each history, σ uniform in [0, 10] m (the tracker's error; the residual
feature measures it). The seed is not one a campaign uses for its intruders.
Each predictor gets a spread per axis over all three (``spread``: the ``per-window``
spread) and its horizontal and vertical spreads apart (``spread_horizontal``,
``spread_vertical``: ``per-window-hv``). Writes src/muas/prediction/prior_spread.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from muas import __version__
from muas.data import TrajectoryTable
from muas.data.encounter_model import load_encounter_model, sample_tracks, tracks_frame
from muas.data.windows import DEFAULT_WINDOW, make_windows
from muas.prediction.ekf import KalmanPredictor
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.spread import fit_spread

MODELS = ("fwse-1200exclude", "fwse-1200only", "rotorcraft")
NOISE_M = 10.0
OUT = Path(__file__).resolve().parents[1] / "src/muas/prediction/prior_spread.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", type=int, default=600)
    parser.add_argument("--seed", type=int, default=20261217)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    frames = []
    for name in MODELS:
        model = load_encounter_model(name)
        tracks = sample_tracks(model, args.tracks, 300.0, rng, dt_s=1.0)
        frames.append(tracks_frame(tracks, model.name))
    table = TrajectoryTable.from_frame(pd.concat(frames, ignore_index=True), source="prior")
    window = DEFAULT_WINDOW
    windows = make_windows(table, window.history, window.horizon, window.step_s)
    # In the loop the predictor sees tracked, not true, positions: each history gets
    # N(0, σ²) noise with σ uniform in [0, NOISE_M] (the future stays the truth), so the
    # residual feature spans what tracks show.
    sigma = rng.uniform(0.0, NOISE_M, (len(windows), 1, 1))
    history = windows.history + rng.normal(size=windows.history.shape) * sigma
    spreads = {}
    by_axes: dict[str, dict[str, object]] = {"horizontal": {}, "vertical": {}}
    for predictor in (ConstantVelocity(), ConstantTurnRate(), BlendedTurn(), KalmanPredictor()):
        predicted = predictor.forecast(history).mean
        spreads[predictor.name] = fit_spread(history, windows.future, predicted).to_dict()
        for axes in ("horizontal", "vertical"):
            by_axes[axes][predictor.name] = fit_spread(
                history, windows.future, predicted, axes=axes
            ).to_dict()
        print(predictor.name, "fitted on", len(windows), "windows")
    document = {
        "about": (
            "Per-window spread priors of the physical predictors (muas.prediction.spread), "
            "fitted by scripts/fit_prior_spread.py"
        ),
        "muas_version": __version__,
        "models": list(MODELS),
        "tracks_per_model": args.tracks,
        "duration_s": 300.0,
        "seed": args.seed,
        "windows": len(windows),
        "history_noise_m": [0.0, NOISE_M],
        "window": {"history": window.history, "horizon": window.horizon, "step_s": window.step_s},
        "spread": spreads,
        "spread_horizontal": by_axes["horizontal"],
        "spread_vertical": by_axes["vertical"],
    }
    OUT.write_text(json.dumps(document, indent=1) + "\n")
    print("wrote", OUT)


if __name__ == "__main__":
    main()
