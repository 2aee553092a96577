"""The predictor registry: names, the default rule, building, and the CLI choices it feeds."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import pytest

from muas.cli.prediction_commands import train
from muas.cli.risk_commands import risk
from muas.errors import MuasInputError
from muas.prediction.calibration import Calibrated
from muas.prediction.priors import PRIOR_RMSE_M
from muas.prediction.registry import (
    LEARNED,
    NETWORKS,
    PHYSICAL,
    PREDICTORS,
    build_predictor,
    check_predictor_name,
    default_predictor_name,
    is_learned,
)


def test_names_in_table_2_order() -> None:
    assert PREDICTORS == ("cv", "ctr", "blend", "ekf", "cnn", "lstm", "ekf-lstm")
    assert PHYSICAL + LEARNED == PREDICTORS
    assert [is_learned(name) for name in PREDICTORS] == [False] * 4 + [True] * 3
    assert set(NETWORKS) < set(LEARNED)


@pytest.mark.parametrize(
    ("available", "expected"),
    [
        (None, "ctr"),
        (PREDICTORS, "ekf-lstm"),
        (("cv", "ctr", "ekf", "cnn", "lstm"), "lstm"),
        (("cv", "cnn"), "cnn"),
    ],
)
def test_default_rule(available: tuple[str, ...] | None, expected: str) -> None:
    assert default_predictor_name(available) == expected


def test_a_model_directory_without_a_learned_predictor_has_no_default() -> None:
    with pytest.raises(MuasInputError, match="no learned predictor"):
        default_predictor_name(("cv", "ctr", "ekf"))


def test_unknown_name_lists_the_choices() -> None:
    assert check_predictor_name("lstm") == "lstm"
    with pytest.raises(MuasInputError) as error:
        check_predictor_name("gru", "method 'mpc:gru'")
    message = str(error.value)
    assert "unknown predictor 'gru' in method 'mpc:gru'" in message
    assert "cv, ctr, blend, ekf, cnn, lstm, ekf-lstm" in message
    with pytest.raises(MuasInputError, match="unknown predictor 'gru'"):
        build_predictor("gru")


def test_physical_predictors_build_without_a_model_directory() -> None:
    for name in PHYSICAL:
        predictor = build_predictor(name)
        assert isinstance(predictor, Calibrated)
        assert predictor.name == name
    assert build_predictor(None).name == "ctr"
    with pytest.raises(MuasInputError, match="learned: give --model-dir"):
        build_predictor("lstm")


def test_a_model_directory_builds_its_own_predictors(saved_bundle: Path) -> None:
    assert build_predictor(None, saved_bundle).name == "ekf-lstm"
    for name in PREDICTORS:
        assert build_predictor(name, saved_bundle).name == name
    # Model directories hold no blend (Table 2 keeps SPEC's six): its built-in prior.
    blend = build_predictor("blend", saved_bundle)
    assert isinstance(blend, Calibrated)
    np.testing.assert_array_equal(blend.step_rmse, PRIOR_RMSE_M["blend"])


def _choices(command: click.Command, option: str) -> list[str]:
    (param,) = [p for p in command.params if p.name == option]
    assert isinstance(param.type, click.Choice)
    return list(param.type.choices)


def test_cli_choices_come_from_the_registry() -> None:
    assert _choices(risk, "predictor") == list(PREDICTORS)
    assert _choices(train, "networks") == list(NETWORKS)


def test_available_predictors_reads_a_model_directory_without_torch(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from muas.errors import MuasInputError
    from muas.prediction.registry import available_predictors, default_predictor_name

    (tmp_path / "config.json").write_text(
        json.dumps({"calibration": {"cv": [1.0], "ctr": [1.0], "cnn": [2.0]}})
    )
    assert available_predictors(tmp_path) == ("cv", "ctr", "cnn")
    assert default_predictor_name(available_predictors(tmp_path)) == "cnn"
    with pytest.raises(MuasInputError, match="not a model directory"):
        available_predictors(tmp_path / "missing")
    (tmp_path / "config.json").write_text("{")
    with pytest.raises(MuasInputError, match="not a muas model config"):
        available_predictors(tmp_path)
