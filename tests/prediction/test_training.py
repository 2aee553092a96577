"""Training, representations, fusion and model directories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from muas.data.table import TrajectoryTable
from muas.data.windows import make_windows
from muas.errors import MuasInputError
from muas.prediction.neural import NetworkSettings, NeuralPredictor, SequenceNet
from muas.prediction.pipeline import ModelBundle
from muas.prediction.representation import TrackAligned, rotate
from muas.prediction.store import ModelDirError, load_bundle
from tests.conftest import run_muas


def test_a_short_training_run_lowers_validation_loss(small_bundle: ModelBundle) -> None:
    for name in ("cnn", "lstm"):
        losses = small_bundle.logs[name].val_loss
        assert len(losses) == 3
        assert min(losses[1:]) < losses[0]


def test_split_has_no_shared_trajectory(small_bundle: ModelBundle) -> None:
    split = small_bundle.split
    assert not set(split.train) & (set(split.val) | set(split.test))
    assert not set(split.val) & set(split.test)


def test_track_representation_is_translation_and_rotation_invariant() -> None:
    # Holds for any weights, so an untrained network shows it.
    settings = NetworkSettings(architecture="lstm", hidden=16, layers=1, output="direct")
    net = SequenceNet(settings, input_length=9)
    predictor = NeuralPredictor(net, TrackAligned((40.0, 5.0, 2.0)), 1.0, np.ones(20), "lstm")
    rng = np.random.default_rng(0)
    history = np.cumsum(rng.normal(0, 30, (4, 10, 3)), axis=1)
    angle = np.full(4, 0.7)
    shift = np.array([1500.0, -800.0, 120.0])
    moved = rotate(history, angle) + shift
    expected = rotate(predictor.forecast(history).mean, angle) + shift
    np.testing.assert_allclose(predictor.forecast(moved).mean, expected, atol=1e-3)


def test_one_step_rollout_feeds_predictions_back() -> None:
    settings = NetworkSettings(architecture="cnn", hidden=8, layers=1, output="one-step")
    net = SequenceNet(settings, input_length=9)
    predictor = NeuralPredictor(net, TrackAligned((40.0, 5.0, 2.0)), 1.0, np.ones(20), "cnn")
    history = np.cumsum(np.ones((2, 10, 3)) * [40.0, 3.0, 0.5], axis=1)
    forecast = predictor.forecast(history).mean
    assert forecast.shape == (2, 20, 3)
    # The second step is the one-step prediction from the window ending at the first.
    window = np.concatenate([history[:, 1:], forecast[:, :1]], axis=1)
    np.testing.assert_allclose(predictor.forecast(window).mean[:, 0], forecast[:, 1], atol=1e-6)


def test_fusion_is_never_worse_than_the_lstm_on_validation(
    small_bundle: ModelBundle, small_dataset: TrajectoryTable
) -> None:
    choice = small_bundle.fusion
    assert choice is not None
    assert "10.0" in choice.validation_ade  # Table 1's Q is among the candidates
    val = make_windows(small_dataset, ids=small_bundle.split.val)
    lstm = small_bundle.predictors["lstm"].forecast(val.history).mean
    fused = small_bundle.predictors["ekf-lstm"].forecast(val.history).mean
    ade = lambda f: float(np.linalg.norm(f - val.future, axis=-1).mean())  # noqa: E731
    assert ade(fused) <= ade(lstm) * 1.02
    chosen = "network-only" if choice.process_noise is None else str(choice.process_noise)
    assert choice.validation_ade[chosen] == pytest.approx(ade(fused), rel=1e-6)


def test_save_and_load_give_identical_forecasts(
    small_bundle: ModelBundle, saved_bundle: Path
) -> None:
    loaded = load_bundle(saved_bundle)
    history = np.cumsum(np.ones((3, 10, 3)) * [35.0, 10.0, 0.5], axis=1)
    assert sorted(loaded.predictors) == sorted(small_bundle.predictors)
    for name, predictor in small_bundle.predictors.items():
        before, after = predictor.forecast(history), loaded.predictors[name].forecast(history)
        np.testing.assert_allclose(after.mean, before.mean, rtol=1e-6, err_msg=name)
        np.testing.assert_allclose(after.rmse, before.rmse, rtol=1e-6, err_msg=name)
    assert loaded.split == small_bundle.split
    assert loaded.train_settings == small_bundle.train_settings
    # Every predictor's per-window spread (fitted on validation) is stored and reloaded.
    assert sorted(loaded.spreads) == sorted(small_bundle.predictors)
    for name in small_bundle.predictors:
        before = small_bundle.predictor(name, "per-window").forecast(history)
        after = loaded.predictor(name, "per-window").forecast(history)
        np.testing.assert_allclose(after.rmse, before.rmse, rtol=1e-9, err_msg=name)
        np.testing.assert_array_equal(after.mean, loaded.predictors[name].forecast(history).mean)
    # And the horizontal and vertical ones apart (per-window-hv), the learned ones included.
    assert sorted(loaded.spreads_hv) == sorted(small_bundle.predictors)
    for name in small_bundle.predictors:
        before = small_bundle.predictor(name, "per-window-hv").forecast(history)
        after = loaded.predictor(name, "per-window-hv").forecast(history)
        assert after.vertical_rmse is not None
        assert before.vertical_rmse is not None
        np.testing.assert_allclose(after.rmse, before.rmse, rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(after.vertical_rmse, before.vertical_rmse, rtol=1e-9)


def _older_copy(saved: Path, copy: Path, *keys: str) -> Path:
    """A copy of the model directory ``saved`` whose config lacks ``keys`` (as one written
    before they existed)."""
    copy.mkdir()
    for item in saved.iterdir():
        (copy / item.name).write_bytes(item.read_bytes())
    config = json.loads((copy / "config.json").read_text())
    for key in keys:
        del config[key]
    (copy / "config.json").write_text(json.dumps(config))
    return copy


def test_a_model_directory_from_before_the_hv_spreads_refuses_them_only(
    saved_bundle: Path, tmp_path: Path
) -> None:
    loaded = load_bundle(
        _older_copy(saved_bundle, tmp_path / "older", "spread_horizontal", "spread_vertical")
    )
    assert loaded.spreads_hv == {}
    assert sorted(loaded.spreads) == sorted(loaded.predictors)
    assert loaded.predictor("lstm", "per-window").forecast(np.ones((10, 3))).vertical_rmse is None
    with pytest.raises(MuasInputError, match="'lstm' model has no per-window-hv spread"):
        loaded.predictor("lstm", "per-window-hv")


def test_a_model_directory_without_spreads_loads_averaged_only(
    saved_bundle: Path, tmp_path: Path
) -> None:
    copy = _older_copy(saved_bundle, tmp_path / "old", "spread")
    loaded = load_bundle(copy)
    assert loaded.spreads == {}
    assert loaded.predictor("ctr") is loaded.predictors["ctr"]
    with pytest.raises(MuasInputError, match="'ctr' model has no per-window spread"):
        loaded.predictor("ctr", "per-window")
    # A campaign that would fail every run on it says so once, before any work.
    out = tmp_path / "campaign"
    args = ["--model-dir", str(copy), "--methods", "vo-mpc:lstm", "--spread", "per-window"]
    result = run_muas("campaign", *args, "--out", str(out))
    assert result.returncode == 2
    assert "'lstm' model has no per-window spread" in result.stderr
    assert not out.exists()


def test_bad_model_directories(tmp_path: Path, saved_bundle: Path) -> None:
    with pytest.raises(ModelDirError, match="not a model directory"):
        load_bundle(tmp_path)
    copy = tmp_path / "copy"
    copy.mkdir()
    for item in saved_bundle.iterdir():
        (copy / item.name).write_bytes(item.read_bytes())
    config = json.loads((copy / "config.json").read_text())
    config["format_version"] = 99
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(ModelDirError, match="model format 99"):
        load_bundle(copy)
    config["format_version"] = 1
    (copy / "config.json").write_text(json.dumps(config))
    (copy / "lstm.pt").unlink()
    with pytest.raises(ModelDirError, match=r"lstm\.pt is missing"):
        load_bundle(copy)


def test_tracker_filters_noisy_measurements(small_bundle: ModelBundle) -> None:
    from muas.prediction.fusion import EkfLstmTracker

    lstm = small_bundle.predictors["lstm"]
    assert isinstance(lstm, NeuralPredictor)
    tracker = EkfLstmTracker(lstm, measurement_noise_m=10.0)
    rng = np.random.default_rng(0)
    t = np.arange(60.0)
    truth = np.stack(
        [np.column_stack([50 * t, 0 * t, 500 + 0 * t]), np.column_stack([0 * t, 45 * t, 800 + t])],
        axis=1,
    )  # (T, 2 aircraft, 3)
    errors_raw, errors_filtered = [], []
    for k in range(len(t)):
        measured = truth[k] + rng.normal(0, 10.0, (2, 3))
        filtered = tracker.step(measured)
        assert filtered.shape == (2, 3)
        if k >= 20:  # after the filter and the LSTM prior have warmed up
            errors_raw.append(np.linalg.norm(measured - truth[k], axis=-1))
            errors_filtered.append(np.linalg.norm(filtered - truth[k], axis=-1))
    assert np.mean(errors_filtered) < np.mean(errors_raw)


@pytest.mark.parametrize("name", ["speed", "ctr-residual"])
def test_the_speed_representations_train_save_and_load(
    small_dataset: TrajectoryTable, tmp_path: Path, name: str
) -> None:
    from muas.prediction.pipeline import TrainingPlan, train_models
    from muas.prediction.store import save_bundle

    plan = TrainingPlan(epochs=2, seed=0, networks=("cnn",), representation=name)  # type: ignore[arg-type]
    bundle = train_models(small_dataset, plan)
    cnn = bundle.predictors["cnn"]
    assert isinstance(cnn, NeuralPredictor)
    assert cnn.representation.name == name
    assert bundle.train_settings["cnn"].representation == name
    loaded = load_bundle(save_bundle(bundle, tmp_path / "model"))
    config = json.loads((tmp_path / "model" / "config.json").read_text())
    assert config["networks"]["cnn"]["input_channels"] == 4
    history = np.cumsum(np.ones((3, 10, 3)) * [35.0, 10.0, 0.5], axis=1)
    np.testing.assert_allclose(
        loaded.predictors["cnn"].forecast(history).mean, cnn.forecast(history).mean, rtol=1e-6
    )


def test_a_model_directory_without_input_channels_or_loss_loads(
    small_dataset: TrajectoryTable, tmp_path: Path
) -> None:
    # Directories written before the speed representation have no input_channels
    # (their track input has three), and before the loss option no loss (MSE).
    from muas.prediction.pipeline import TrainingPlan, train_models
    from muas.prediction.store import save_bundle

    plan = TrainingPlan(epochs=1, seed=0, networks=("cnn",), representation="track", loss="mse")
    bundle = train_models(small_dataset, plan)
    old = save_bundle(bundle, tmp_path / "old")
    config = json.loads((old / "config.json").read_text())
    for spec in config["networks"].values():
        assert spec.pop("input_channels") == 3
        assert spec["train"].pop("loss") == "mse"
    (old / "config.json").write_text(json.dumps(config))
    history = np.cumsum(np.ones((2, 10, 3)) * [35.0, 10.0, 0.5], axis=1)
    loaded = load_bundle(old)
    assert loaded.train_settings["cnn"].loss == "mse"
    for name in config["networks"]:
        np.testing.assert_allclose(
            loaded.predictors[name].forecast(history).mean,
            bundle.predictors[name].forecast(history).mean,
            rtol=1e-6,
        )


def test_an_unknown_loss_is_refused_by_name() -> None:
    from muas.prediction.pipeline import TrainingPlan
    from muas.prediction.training import TrainSettings

    with pytest.raises(MuasInputError, match="unknown loss 'l1'"):
        TrainSettings(loss="l1")  # type: ignore[arg-type]
    with pytest.raises(MuasInputError, match="unknown loss 'l1'"):
        TrainingPlan(loss="l1")  # type: ignore[arg-type]


def test_a_learned_predictor_flies_nmac_alerting_with_its_own_hv_spreads(
    saved_bundle: Path, tmp_path: Path
) -> None:
    """With a directory's per-window-hv spreads a learned forecast can drive the NMAC-volume
    alert (its horizontal and vertical spreads apart), as a physical predictor's prior does."""
    out = tmp_path / "sim"
    args = ["--model-dir", str(saved_bundle), "--method", "risk-mpc:lstm", "--risk-volume", "nmac"]
    result = run_muas("simulate", *args, "--out", str(out))
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["predictor"], metrics["risk_volume"], metrics["spread"]) == (
        "lstm",
        "nmac",
        "per-window-hv",
    )
    assert metrics["success"]
    assert metrics["alert_time_s"] is not None
