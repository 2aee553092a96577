"""Physical predictors with a built-in RMSE(t), for use without a trained model directory.

The RMSE(t) tables were measured on the validation split of a generated
dataset (``muas generate --per-class 20 --seed 0``, Cessna 172, all five
maneuver classes, the default window of :data:`muas.data.windows.DEFAULT_WINDOW`:
L = 10, H = 20 at 1 s) when this version was released. They describe
maneuvering general-aviation traffic; a model directory trained on your own
data (``muas train``) gives calibrated ones.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any, Literal, get_args

import numpy as np

from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.calibration import Calibrated
from muas.prediction.ekf import KalmanPredictor
from muas.prediction.kinematic import BlendedTurn, ConstantTurnRate, ConstantVelocity
from muas.prediction.spread import SpreadAxes, SpreadModel, WithSpread

SpreadKind = Literal["averaged", "per-window", "per-window-hv"]
"""How a predictor's forecast spread is made: one RMSE(t) averaged over validation
windows, each window's own (:mod:`muas.prediction.spread`), or each window's own
horizontal and vertical spreads apart (``per-window-hv``: the physical predictors'
priors, and a model directory's since session 16; aircraft errors are mostly
horizontal, vertical 12 m against 45 m per axis at 10 s for ``blend`` on
encounter-model traffic)."""
SPREAD_KINDS: tuple[str, ...] = get_args(SpreadKind)

PRIOR_RMSE_M: dict[str, tuple[float, ...]] = {
    "cv": (
        26.9,
        40.0,
        54.3,
        69.4,
        85.2,
        101.7,
        118.6,
        136.1,
        153.9,
        172.0,
        190.5,
        209.1,
        228.0,
        247.2,
        266.7,
        286.5,
        306.8,
        327.5,
        348.7,
        370.4,
    ),
    "ctr": (
        10.0,
        20.8,
        34.7,
        50.8,
        68.9,
        88.4,
        108.9,
        130.3,
        152.2,
        174.6,
        197.3,
        220.5,
        244.0,
        267.7,
        291.3,
        314.6,
        337.4,
        359.4,
        380.5,
        401.1,
    ),
    "blend": (
        13.3,
        23.7,
        36.6,
        51.5,
        68.0,
        85.8,
        104.5,
        123.8,
        143.5,
        163.5,
        183.6,
        203.8,
        224.1,
        244.3,
        264.1,
        283.3,
        301.9,
        319.8,
        337.0,
        353.7,
    ),
    "ekf": (
        8.6,
        18.9,
        32.9,
        50.6,
        71.5,
        95.6,
        122.5,
        152.1,
        184.4,
        219.5,
        257.7,
        299.1,
        344.0,
        392.3,
        443.7,
        497.8,
        554.4,
        613.3,
        674.4,
        737.8,
    ),
}
"""Per-axis validation RMSE at steps 1..H of the default window, metres."""


@cache
def _prior_document() -> dict[str, Any]:
    document: dict[str, Any] = json.loads(
        resources.files("muas.prediction").joinpath("prior_spread.json").read_text()
    )
    return document


@cache
def prior_spread(name: str, axes: SpreadAxes = "all") -> SpreadModel:
    """The per-window spread prior of ``cv``, ``ctr``, ``blend`` or ``ekf``
    (``prior_spread.json``, fitted by scripts/fit_prior_spread.py on traffic sampled from
    the three shipped MIT LL encounter models; read once per process): per axis over all
    three (``all``), or the horizontal or vertical one."""
    key = "spread" if axes == "all" else f"spread_{axes}"
    return SpreadModel.from_dict(_prior_document()[key][name])


def check_spread_kind(kind: str) -> SpreadKind:
    """``kind`` if it names a :data:`SpreadKind`, else a :class:`MuasInputError`."""
    if kind not in SPREAD_KINDS:
        raise MuasInputError(f"unknown spread {kind!r} (choose from {', '.join(SPREAD_KINDS)})")
    return kind  # type: ignore[return-value]


def physical_predictor(name: str, spread: SpreadKind = "averaged") -> Predictor:
    """``cv``, ``ctr``, ``blend`` or ``ekf`` on the default window, with its prior spread.

    ``averaged``: the prior RMSE(t) above (generated maneuvering GA traffic);
    ``per-window``: each forecast's own spread from :func:`prior_spread`;
    ``per-window-hv``: its own horizontal and vertical spreads.
    """
    makers = {
        "cv": ConstantVelocity,
        "ctr": ConstantTurnRate,
        "blend": BlendedTurn,
        "ekf": KalmanPredictor,
    }
    if name not in makers:
        raise MuasInputError(f"unknown physical predictor {name!r} ({', '.join(makers)})")
    averaged = Calibrated(makers[name](), np.asarray(PRIOR_RMSE_M[name]))
    kind = check_spread_kind(spread)
    if kind == "averaged":
        return averaged
    if kind == "per-window-hv":
        return WithSpread(
            averaged, prior_spread(name, "horizontal"), prior_spread(name, "vertical")
        )
    return WithSpread(averaged, prior_spread(name))
