"""The EKF–LSTM's choice of Q: it may leave the LSTM only where validation shows it helps."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from muas.data.windows import Windows
from muas.errors import MuasInputError
from muas.prediction.base import rmse_per_step
from muas.prediction.ekf import EkfSettings
from muas.prediction.fusion import (
    NETWORK_ONLY,
    EkfLstmPredictor,
    FusionSelection,
    fit_fusion,
)
from muas.prediction.neural import NetworkSettings, NeuralPredictor, SequenceNet
from muas.prediction.pipeline import ModelBundle
from muas.prediction.representation import TrackAligned
from muas.prediction.store import load_bundle


def untrained_lstm() -> NeuralPredictor:
    """An LSTM with seeded random weights: a poor forecaster, so a kinematic prior helps."""
    torch.manual_seed(0)
    net = SequenceNet(NetworkSettings(architecture="lstm", hidden=8, layers=1), input_length=9)
    net.eval()
    return NeuralPredictor(net, TrackAligned((40.0, 5.0, 2.0)), 1.0, np.ones(20), "lstm")


def straight_flights(trajectories: int, windows_each: int = 12, seed: int = 0) -> Windows:
    """Constant-velocity flights (35–70 m/s, any heading): what the CA prior predicts exactly."""
    rng = np.random.default_rng(seed)
    history, future, ids = [], [], []
    for j in range(trajectories):
        heading = rng.uniform(0, 2 * np.pi)
        velocity = rng.uniform(35, 70) * np.array([np.cos(heading), np.sin(heading), 0.0])
        velocity[2] = rng.uniform(-3, 3)
        start = rng.uniform(-5000, 5000, 3)
        t = np.arange(windows_each + 29, dtype=float)
        track = start + t[:, None] * velocity
        for k in range(windows_each):
            history.append(track[k : k + 10])
            future.append(track[k + 10 : k + 30])
            ids.append(f"flight-{j}")
    n = len(ids)
    return Windows(
        history=np.stack(history),
        future=np.stack(future),
        traj_ids=np.array(ids, dtype=object),
        maneuvers=np.full(n, "level", dtype=object),
        t0=np.zeros(n),
        step_s=1.0,
    )


def test_too_few_validation_trajectories_follow_the_lstm_exactly() -> None:
    network = untrained_lstm()
    val = straight_flights(5, windows_each=40)  # 200 windows, but only 5 flights
    fused, choice = fit_fusion(network, val)
    assert choice.process_noise is None
    assert choice.trajectories == 5
    assert "fewer than the 10 needed" in choice.reason
    # The kinematic prior would have helped here: the rule does not look, it cannot tell.
    assert choice.validation_ade[str(choice.best_q)] < choice.validation_ade[NETWORK_ONLY]
    test = straight_flights(3, seed=1)
    assert np.array_equal(fused.forecast(test.history).mean, network.forecast(test.history).mean)
    expected_rmse = rmse_per_step(network.forecast(val.history).mean, val.future)
    np.testing.assert_allclose(fused.step_rmse, expected_rmse, rtol=1e-12)


def test_many_trajectories_where_the_prior_clearly_helps_choose_a_finite_q() -> None:
    network = untrained_lstm()
    val = straight_flights(30)
    fused, choice = fit_fusion(network, val)
    assert choice.process_noise is not None
    assert choice.process_noise == choice.best_q == fused.ekf.process_noise
    assert not fused.network_only
    assert choice.trajectories == 30
    assert choice.gain_m > choice.critical_t * choice.standard_error_m > 0
    # Chosen on validation, it also helps on other flights of the same kind.
    test = straight_flights(10, seed=2)
    ade = lambda f: float(np.linalg.norm(f - test.future, axis=-1).mean())  # noqa: E731
    assert ade(fused.forecast(test.history).mean) < 0.5 * ade(network.forecast(test.history).mean)


def test_no_significant_gain_follows_the_lstm() -> None:
    # Enough trajectories, but a test that demands more evidence than there is.
    network = untrained_lstm()
    strict = FusionSelection(significance=1e-300)
    _, choice = fit_fusion(network, straight_flights(30), selection=strict)
    assert choice.process_noise is None
    assert "does not exceed" in choice.reason


def test_fusion_selection_refuses_bad_settings() -> None:
    with pytest.raises(MuasInputError, match="Q grid"):
        FusionSelection(grid=())
    with pytest.raises(MuasInputError, match="min_trajectories"):
        FusionSelection(min_trajectories=1)
    with pytest.raises(MuasInputError, match="significance"):
        FusionSelection(significance=1.5)


def test_the_choice_survives_a_reload(small_bundle: ModelBundle, saved_bundle: Path) -> None:
    # The small bundle's validation split holds 5 trajectories: the LSTM alone.
    assert small_bundle.fusion is not None
    assert small_bundle.fusion.process_noise is None
    loaded = load_bundle(saved_bundle)
    assert loaded.fusion == small_bundle.fusion
    fused = loaded.predictors["ekf-lstm"]
    assert isinstance(fused, EkfLstmPredictor)
    assert fused.network_only
    history = np.cumsum(np.ones((3, 10, 3)) * [35.0, 10.0, 0.5], axis=1)
    assert np.array_equal(
        fused.forecast(history).mean, loaded.predictors["lstm"].forecast(history).mean
    )


def test_a_model_directory_without_the_choice_fuses_with_its_q(
    saved_bundle: Path, tmp_path: Path
) -> None:
    # Directories written before the choice existed: their stored Q, as then.
    old = shutil.copytree(saved_bundle, tmp_path / "old")
    config = json.loads((old / "config.json").read_text())
    del config["fusion"]["network_only"], config["fusion"]["choice"]
    config["fusion"]["process_noise"] = 0.1
    (old / "config.json").write_text(json.dumps(config))
    loaded = load_bundle(old)
    assert loaded.fusion is None
    fused = loaded.predictors["ekf-lstm"]
    assert isinstance(fused, EkfLstmPredictor)
    assert not fused.network_only
    lstm = loaded.predictors["lstm"]
    assert isinstance(lstm, NeuralPredictor)
    expected = EkfLstmPredictor(lstm, fused.pseudo_noise, EkfSettings(process_noise=0.1))
    history = np.cumsum(np.ones((3, 10, 3)) * [35.0, 10.0, 0.5], axis=1)
    np.testing.assert_allclose(fused.forecast(history).mean, expected.forecast(history).mean)
    assert not np.allclose(fused.forecast(history).mean, lstm.forecast(history).mean)
