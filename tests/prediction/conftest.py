"""A small generated dataset and a quickly trained model bundle, shared by the prediction tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from muas.data.table import TrajectoryTable
from muas.prediction.pipeline import ModelBundle, TrainingPlan, train_models


@pytest.fixture(scope="session")
def small_bundle(small_dataset: TrajectoryTable) -> ModelBundle:
    return train_models(small_dataset, TrainingPlan(epochs=3, seed=0))


@pytest.fixture(scope="session")
def saved_bundle(small_bundle: ModelBundle, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from muas.prediction.store import save_bundle

    return save_bundle(small_bundle, tmp_path_factory.mktemp("models") / "model")
