"""Model directories: everything ``evaluate``, ``risk`` and ``simulate`` load.

Layout::

    MODEL_DIR/
      config.json     format version, muas / torch versions, step, L, H, preset,
                      network settings, representations, calibration RMSE(t),
                      fusion R_k, Q and whether it follows the LSTM alone
                      (``network_only``; absent in directories of earlier
                      versions, which read as ``false``: their fused Q),
                      training logs
      split.json      trajectory ids of train / val / test
      lstm.pt, cnn.pt state_dicts, loaded with ``weights_only=True``

A directory written by another format version, or missing a file, is refused
with one clear error.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from muas import __version__
from muas.data.io import atomic_directory
from muas.data.windows import Split
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.calibration import Calibrated
from muas.prediction.ekf import EkfSettings, KalmanPredictor
from muas.prediction.fusion import EkfLstmPredictor, FusionChoice
from muas.prediction.kinematic import ConstantTurnRate, ConstantVelocity
from muas.prediction.neural import NetworkSettings, NeuralPredictor, SequenceNet
from muas.prediction.pipeline import ModelBundle
from muas.prediction.representation import representation_from_dict
from muas.prediction.spread import SpreadModel
from muas.prediction.training import TrainLog, TrainSettings

FORMAT_VERSION = 1


class ModelDirError(MuasInputError):
    """A model directory that is missing, incomplete or incompatible."""


def _rmse(predictor: Predictor) -> list[float]:
    if isinstance(predictor, Calibrated | NeuralPredictor):
        return [float(v) for v in predictor.step_rmse]
    if isinstance(predictor, EkfLstmPredictor) and predictor.step_rmse is not None:
        return [float(v) for v in predictor.step_rmse]
    raise TypeError(f"{predictor.name} has no stored RMSE(t)")


def save_bundle(bundle: ModelBundle, directory: str | Path) -> Path:
    """Write ``bundle`` to ``directory`` (replaced whole, atomically)."""
    directory = Path(directory)
    networks: dict[str, Any] = {}
    for name in ("cnn", "lstm"):
        predictor = bundle.predictors.get(name)
        if isinstance(predictor, NeuralPredictor):
            networks[name] = {
                "network": predictor.settings.to_dict(),
                "representation": predictor.representation.to_dict(),
                "input_length": _input_shape(predictor)[0],
                "input_channels": _input_shape(predictor)[1],
                "train": bundle.train_settings[name].to_dict()
                if name in bundle.train_settings
                else None,
            }
    config: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "muas_version": __version__,
        "torch_version": torch.__version__,
        "step_s": bundle.step_s,
        "history": bundle.history,
        "horizon": bundle.horizon,
        "preset": bundle.preset,
        "networks": networks,
        "calibration": {name: _rmse(p) for name, p in bundle.predictors.items()},
        "logs": {name: log.to_dict() for name, log in bundle.logs.items()},
        "data": bundle.data,
        "spread": {name: model.to_dict() for name, model in bundle.spreads.items()},
        "spread_horizontal": {name: h.to_dict() for name, (h, _) in bundle.spreads_hv.items()},
        "spread_vertical": {name: v.to_dict() for name, (_, v) in bundle.spreads_hv.items()},
    }
    fused = bundle.predictors.get("ekf-lstm")
    if isinstance(fused, EkfLstmPredictor):
        config["fusion"] = {
            "process_noise": fused.ekf.process_noise,
            "measurement_noise": fused.ekf.measurement_noise,
            "pseudo_noise": fused.pseudo_noise.tolist(),
            "network_only": fused.network_only,
        }
        if bundle.fusion is not None:
            config["fusion"]["choice"] = bundle.fusion.to_dict()
    with atomic_directory(directory, marker="config.json") as tmp:
        (tmp / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        (tmp / "split.json").write_text(json.dumps(bundle.split.to_dict()) + "\n")
        for name in networks:
            predictor = bundle.predictors[name]
            assert isinstance(predictor, NeuralPredictor)
            torch.save(predictor.net.state_dict(), tmp / f"{name}.pt")
    return directory


def _input_shape(predictor: NeuralPredictor) -> tuple[int, int]:
    """(L_in, channels) of the network's input."""
    probe = np.zeros((1, predictor.history, 3))
    shape = predictor.representation.inputs(probe).shape
    return int(shape[1]), int(shape[2])


def load_bundle(directory: str | Path) -> ModelBundle:
    """Read a model directory written by :func:`save_bundle`.

    Raises:
        ModelDirError: missing directory or file, or another format version.
    """
    directory = Path(directory)
    config_path = directory / "config.json"
    if not config_path.is_file():
        raise ModelDirError(
            f"{directory}: not a model directory (no config.json); run 'muas train'"
        )
    try:
        config = json.loads(config_path.read_text())
        split = Split.from_dict(json.loads((directory / "split.json").read_text()))
    except (OSError, ValueError, KeyError) as exc:
        raise ModelDirError(f"{directory}: unreadable model directory: {exc}") from exc
    version = config.get("format_version")
    if version != FORMAT_VERSION:
        raise ModelDirError(
            f"{directory}: model format {version!r} was written by muas "
            f"{config.get('muas_version', '?')}; this muas {__version__} reads format "
            f"{FORMAT_VERSION}: retrain with 'muas train'"
        )
    step, history, horizon = float(config["step_s"]), int(config["history"]), int(config["horizon"])
    calibration = {k: np.asarray(v) for k, v in config["calibration"].items()}
    predictors: dict[str, Predictor] = {}
    for baseline in (
        ConstantVelocity(history, horizon, step),
        ConstantTurnRate(history, horizon, step),
        KalmanPredictor(history, horizon, step),
    ):
        if baseline.name in calibration:
            predictors[baseline.name] = Calibrated(baseline, calibration[baseline.name])
    train_settings: dict[str, TrainSettings] = {}
    for name, spec in config["networks"].items():
        settings = NetworkSettings(**spec["network"])
        # Directories written before the speed representation have 3 channels.
        channels = int(spec.get("input_channels", 3))
        net = SequenceNet(settings, int(spec["input_length"]), channels)
        weights = directory / f"{name}.pt"
        if not weights.is_file():
            raise ModelDirError(f"{directory}: {name}.pt is missing")
        try:
            net.load_state_dict(torch.load(weights, weights_only=True))
        except (RuntimeError, OSError, ValueError) as exc:
            raise ModelDirError(f"{directory}: {name}.pt does not fit its config: {exc}") from exc
        net.eval()
        if spec.get("train"):
            stored = dict(spec["train"])
            stored["network"] = NetworkSettings(**stored["network"])
            train_settings[name] = TrainSettings(**stored)
        predictors[name] = NeuralPredictor(
            net=net,
            representation=representation_from_dict(spec["representation"]),
            step_s=step,
            step_rmse=calibration[name],
            name=name,
        )
    fusion = config.get("fusion")
    lstm = predictors.get("lstm")
    if fusion and isinstance(lstm, NeuralPredictor):
        predictors["ekf-lstm"] = EkfLstmPredictor(
            network=lstm,
            pseudo_noise=np.asarray(fusion["pseudo_noise"]),
            ekf=EkfSettings(
                process_noise=float(fusion["process_noise"]),
                measurement_noise=float(fusion["measurement_noise"]),
            ),
            step_rmse=calibration.get("ekf-lstm"),
            # Written before the choice existed: those directories always fused with their Q.
            network_only=bool(fusion.get("network_only", False)),
        )
    logs = {name: TrainLog(**entry) for name, entry in config.get("logs", {}).items()}
    try:
        # Directories written before per-window spreads have none (averaged RMSE(t) only).
        spreads = {
            name: SpreadModel.from_dict(entry)
            for name, entry in config.get("spread", {}).items()
            if name in predictors
        }
        # And before the horizontal and vertical ones apart (no per-window-hv spread).
        horizontal, vertical = (
            config.get("spread_horizontal", {}),
            config.get("spread_vertical", {}),
        )
        spreads_hv = {
            name: (SpreadModel.from_dict(horizontal[name]), SpreadModel.from_dict(vertical[name]))
            for name in horizontal
            if name in vertical and name in predictors
        }
    except (ValueError, KeyError, TypeError) as exc:
        raise ModelDirError(f"{directory}: unreadable per-window spread: {exc}") from exc
    return ModelBundle(
        predictors=predictors,
        split=split,
        step_s=step,
        history=history,
        horizon=horizon,
        preset=str(config.get("preset", "?")),
        train_settings=train_settings,
        logs=logs,
        data=dict(config.get("data", {})),
        fusion=FusionChoice.from_dict(fusion["choice"]) if fusion and "choice" in fusion else None,
        spreads=spreads,
        spreads_hv=spreads_hv,
    )
