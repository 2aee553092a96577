"""Train every predictor on one dataset: ``muas train``.

Steps: split by trajectory (70/15/15, stratified by maneuver, seeded); cut
windows at the predictor step (training windows augmented with shifted
resampling phases when the data are finer); train the CNN and the LSTM with
the preset's representation and output mode; fit the EKF–LSTM fusion (R_k
from LSTM validation residuals; a finite Q only where validation shows, by a
paired test across trajectories, that it beats the LSTM alone, see
:mod:`muas.prediction.fusion`); calibrate the RMSE(t) of the physical
baselines on validation windows.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from muas.data.fingerprint import table_fingerprints
from muas.data.table import TrajectoryTable
from muas.data.windows import DEFAULT_WINDOW, Split, Windows, make_windows, split_by_trajectory
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.calibration import calibrate
from muas.prediction.ekf import KalmanPredictor
from muas.prediction.fusion import FusionChoice, fit_fusion
from muas.prediction.kinematic import ConstantTurnRate, ConstantVelocity
from muas.prediction.neural import NetworkSettings, NeuralPredictor, OutputMode
from muas.prediction.priors import SpreadKind, check_spread_kind
from muas.prediction.registry import NETWORKS
from muas.prediction.representation import REPRESENTATIONS, RepresentationName
from muas.prediction.spread import SpreadModel, WithSpread, fit_spread
from muas.prediction.training import (
    LOSSES,
    EpochCallback,
    LossName,
    TrainLog,
    TrainSettings,
    train_network,
)

log = logging.getLogger("muas")


@dataclass(frozen=True)
class Preset:
    """A named network configuration."""

    representation: RepresentationName
    output: OutputMode
    lstm_hidden: int
    lstm_layers: int
    cnn_hidden: int
    cnn_layers: int
    learning_rate: float
    max_epochs: int
    phases: int
    """Resampling phases for training windows (1: none)."""
    history_noise_m: float = 0.0
    """Noise augmentation of training histories (see TrainSettings)."""
    loss: LossName = "mse"
    """Training loss (see TrainSettings): the paper's MSE, or the displacement (ADE)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


PRESETS: dict[str, Preset] = {
    # Chosen by measurement (see docs/prediction.md): track-aligned input, direct
    # multi-step output and the displacement (ADE) loss, small enough to train in
    # minutes on 2 cores. (Until 2026-12-17 the loss was the MSE.)
    "default": Preset(
        "track", "direct", 64, 2, 32, 2, 1e-3, 60, 3, history_noise_m=5.0, loss="displacement"
    ),
    # The paper's Table 1 / §2.1.3: absolute Min-Max input, one-step rollout,
    # 2 x 1000 LSTM, Adam 1e-4, 100 epochs. Meant for a GPU.
    "paper": Preset("absolute", "one-step", 1000, 2, 128, 2, 1e-4, 100, 1),
}


@dataclass(frozen=True)
class TrainingPlan:
    """What ``muas train`` does."""

    preset: str = "default"
    epochs: int | None = None
    """Override the preset's maximum epochs."""
    seed: int = 0
    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    networks: tuple[str, ...] = NETWORKS
    patience: int = 10
    representation: RepresentationName | None = None
    """Override the preset's input representation (``absolute``, ``track``, ``speed``)."""
    loss: LossName | None = None
    """Override the preset's training loss (``mse``, ``displacement``)."""

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise MuasInputError(
                f"unknown preset {self.preset!r} (choose from {', '.join(PRESETS)})"
            )
        unknown = set(self.networks) - set(NETWORKS)
        if unknown:
            raise MuasInputError(f"unknown network {sorted(unknown)[0]!r} ({', '.join(NETWORKS)})")
        if self.representation is not None and self.representation not in REPRESENTATIONS:
            raise MuasInputError(
                f"unknown representation {self.representation!r} "
                f"(choose from {', '.join(REPRESENTATIONS)})"
            )
        if self.loss is not None and self.loss not in LOSSES:
            raise MuasInputError(f"unknown loss {self.loss!r} (choose from {', '.join(LOSSES)})")
        if self.epochs is not None and self.epochs < 1:
            raise MuasInputError(f"--epochs must be >= 1, got {self.epochs}")


@dataclass
class ModelBundle:
    """Every trained predictor of one model directory, with how it was made."""

    predictors: dict[str, Predictor]
    split: Split
    step_s: float
    history: int
    horizon: int
    preset: str
    train_settings: dict[str, TrainSettings] = field(default_factory=dict)
    logs: dict[str, TrainLog] = field(default_factory=dict)
    fusion: FusionChoice | None = None
    """How the EKF–LSTM chose Q on validation (``None``: not fitted in this session)."""
    data: dict[str, Any] = field(default_factory=dict)
    spreads: dict[str, SpreadModel] = field(default_factory=dict)
    """Per-window spread of each predictor fitted on the validation split
    (:mod:`muas.prediction.spread`); absent where validation was too small."""
    spreads_hv: dict[str, tuple[SpreadModel, SpreadModel]] = field(default_factory=dict)
    """Each predictor's horizontal and vertical per-window spreads, fitted apart on the
    validation split (``per-window-hv``: what the NMAC volume, 500 ft across and only
    ±100 ft high, needs); absent where validation was too small or the directory
    predates them."""

    def predictor(self, name: str, spread: SpreadKind = "averaged") -> Predictor:
        """The predictor ``name`` with its averaged RMSE(t), or each forecast's own spread.

        Raises:
            MuasInputError: no such predictor, or no per-window spread for it.
        """
        if name not in self.predictors:
            raise MuasInputError(f"no {name!r} model (there are {', '.join(self.predictors)})")
        kind = check_spread_kind(spread)
        if kind == "averaged":
            return self.predictors[name]
        if kind == "per-window-hv":
            if name not in self.spreads_hv:
                raise MuasInputError(
                    f"the {name!r} model has no per-window-hv spread (its validation split "
                    "was too small, or the directory predates it): retrain with 'muas train', "
                    "or use --spread per-window or averaged"
                )
            horizontal, vertical = self.spreads_hv[name]
            return WithSpread(self.predictors[name], horizontal, vertical)
        if name not in self.spreads:
            raise MuasInputError(
                f"the {name!r} model has no per-window spread (its validation split was too "
                "small, or the directory predates it): retrain with 'muas train', or use "
                "--spread averaged"
            )
        return WithSpread(self.predictors[name], self.spreads[name])


def fit_spreads(
    predictors: dict[str, Predictor], val: Windows
) -> tuple[dict[str, SpreadModel], dict[str, tuple[SpreadModel, SpreadModel]]]:
    """Each predictor's per-window spreads fitted on the validation windows: per axis over
    all three, and the horizontal and vertical ones apart (predictors with too few windows
    to fit are left out, and logged)."""
    spreads: dict[str, SpreadModel] = {}
    spreads_hv: dict[str, tuple[SpreadModel, SpreadModel]] = {}
    for name, predictor in predictors.items():
        try:
            predicted = predictor.forecast(val.history).mean
            spreads[name] = fit_spread(val.history, val.future, predicted)
            spreads_hv[name] = (
                fit_spread(val.history, val.future, predicted, axes="horizontal"),
                fit_spread(val.history, val.future, predicted, axes="vertical"),
            )
        except ValueError as error:
            log.info("%s: no per-window spread: %s", name, error)
    return spreads, spreads_hv


def train_settings(plan: TrainingPlan, architecture: str) -> TrainSettings:
    preset = PRESETS[plan.preset]
    hidden, layers = (
        (preset.lstm_hidden, preset.lstm_layers)
        if architecture == "lstm"
        else (preset.cnn_hidden, preset.cnn_layers)
    )
    network = NetworkSettings(
        architecture=architecture,  # type: ignore[arg-type]
        hidden=hidden,
        layers=layers,
        output=preset.output,
        history=plan.history,
        horizon=plan.horizon,
    )
    return TrainSettings(
        network=network,
        representation=plan.representation or preset.representation,
        learning_rate=preset.learning_rate,
        max_epochs=plan.epochs or preset.max_epochs,
        history_noise_m=preset.history_noise_m,
        loss=plan.loss or preset.loss,
        patience=plan.patience,
        seed=plan.seed,
    )


def split_windows(
    table: TrajectoryTable, split: Split, plan: TrainingPlan, phases: int
) -> dict[str, Windows]:
    """Windows of each split part (only training windows get the extra phases)."""
    return {
        part: make_windows(
            table,
            plan.history,
            plan.horizon,
            plan.step_s,
            ids=split.part(part),
            phases=phases if part == "train" else 1,
        )
        for part in ("train", "val", "test")
    }


def _note_coarse_reports(table: TrajectoryTable, step_s: float) -> None:
    """Log each imported ADS-B source whose reports are coarser than the model's step:
    its windows are then mostly interpolation between reports (the network learns
    from them as they are; see docs/prediction.md)."""
    sources = table.metadata.get("sources") or [
        {"name": "the data", "report_step_s": table.metadata.get("report_step_s")}
    ]
    for source in sources:
        report = source.get("report_step_s")
        if isinstance(report, int | float) and report > 1.5 * step_s:
            log.info(
                "%s: reports every %.3g s (median); its %g s samples between reports are "
                "linear interpolation",
                source["name"],
                report,
                step_s,
            )


def train_models(
    table: TrajectoryTable,
    plan: TrainingPlan,
    on_epoch: Callable[[str], EpochCallback] | None = None,
) -> ModelBundle:
    """Train and calibrate every predictor of Table 2 on ``table``.

    Args:
        on_epoch: given a network name, returns its per-epoch callback (progress).
    """
    split = split_by_trajectory(table, seed=plan.seed)
    if not split.val or not split.test:
        raise MuasInputError(
            "the data are too small to split by trajectory: at least 3 trajectories per "
            "maneuver class are needed"
        )
    windows = split_windows(table, split, plan, PRESETS[plan.preset].phases)
    train, val = windows["train"], windows["val"]
    log.info(
        "windows: %d train, %d validation, %d test", len(train), len(val), len(windows["test"])
    )
    _note_coarse_reports(table, plan.step_s)
    predictors: dict[str, Predictor] = {}
    for baseline in (
        ConstantVelocity(plan.history, plan.horizon, plan.step_s),
        ConstantTurnRate(plan.history, plan.horizon, plan.step_s),
        KalmanPredictor(plan.history, plan.horizon, plan.step_s),
    ):
        predictors[baseline.name] = calibrate(baseline, val.history, val.future)
    bundle = ModelBundle(
        predictors=predictors,
        split=split,
        step_s=plan.step_s,
        history=plan.history,
        horizon=plan.horizon,
        preset=plan.preset,
        data={
            "trajectories": table.n_trajectories,
            "rows": len(table),
            # Several tables (muas.data.combine): each source's name, size and step.
            **({"sources": table.metadata["sources"]} if "sources" in table.metadata else {}),
            # What a campaign checks its intruders against (SPEC §9: never the
            # trajectories the predictor learned from), by content.
            "trajectory_fingerprints": table_fingerprints(
                table, set(split.part("train")) | set(split.part("val"))
            ),
        },
    )
    for name in plan.networks:
        settings = train_settings(plan, name)
        callback = on_epoch(name) if on_epoch is not None else None
        network, train_log = train_network(train, val, settings, name, callback)
        predictors[name] = network
        bundle.train_settings[name] = settings
        bundle.logs[name] = train_log
        log.info(
            "%s: best validation loss %.4g at epoch %d of %d (%.0f s)",
            name,
            min(train_log.val_loss),
            train_log.best_epoch,
            len(train_log.val_loss),
            train_log.wall_s,
        )
    lstm = predictors.get("lstm")
    if isinstance(lstm, NeuralPredictor):
        fused, choice = fit_fusion(lstm, val)
        predictors["ekf-lstm"] = fused
        bundle.fusion = choice
        log.info("ekf-lstm: %s", choice.reason)
    spreads, spreads_hv = fit_spreads(predictors, val)
    bundle.spreads.update(spreads)
    bundle.spreads_hv.update(spreads_hv)
    return bundle
