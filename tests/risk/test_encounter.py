"""Risk over an encounter, the command line, and calibration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.data import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.kinematic import ConstantTurnRate, ConstantVelocity
from muas.prediction.priors import physical_predictor
from muas.risk import TdcEstimator, TdcSettings
from muas.risk.calibration import EncounterWorld, reliability
from muas.risk.encounter import encounter_risk
from tests.conftest import run_muas


def head_on_table(offset_m: float = 5.0, dt: float = 0.1) -> pd.DataFrame:
    t = np.arange(0, 60, dt)
    own = pd.DataFrame({"traj_id": "uav", "t": t, "x": 20 * t, "y": 0 * t, "z": 300 + 0 * t})
    intruder = pd.DataFrame(
        {"traj_id": "c172", "t": t, "x": 2100 - 50 * t, "y": offset_m + 0 * t, "z": 300 + 0 * t}
    )
    return pd.concat([own, intruder], ignore_index=True)


def test_alert_comes_before_closest_approach() -> None:
    table = TrajectoryTable.from_frame(head_on_table())
    predictor = physical_predictor("ctr")
    result = encounter_risk(
        table, "uav", "c172", predictor, predictor, TdcEstimator(), np.random.default_rng(0)
    )
    closest = result.t[np.argmin(result.true_distance_m)]
    assert closest == pytest.approx(30.0)
    assert len(result.alert_times) > 0
    assert result.alert_times[0] < closest - 5.0  # warning at least 5 s ahead
    assert result.t[0] == pytest.approx(9.0)  # the first full 10 s history
    far = encounter_risk(
        TrajectoryTable.from_frame(head_on_table(offset_m=3000.0)),
        "uav",
        "c172",
        predictor,
        predictor,
        TdcEstimator(),
        np.random.default_rng(0),
    )
    assert not far.estimate.alert.any()


def test_encounter_errors() -> None:
    table = TrajectoryTable.from_frame(head_on_table())
    predictor = ConstantTurnRate()
    rng = np.random.default_rng(0)
    with pytest.raises(MuasInputError, match="are the same trajectory"):
        encounter_risk(table, "uav", "uav", predictor, predictor, TdcEstimator(), rng)
    frame = head_on_table()
    frame.loc[frame["traj_id"] == "c172", "t"] += 100.0
    with pytest.raises(MuasInputError, match="have no common time span"):
        encounter_risk(
            TrajectoryTable.from_frame(frame),
            "uav",
            "c172",
            predictor,
            predictor,
            TdcEstimator(),
            rng,
        )


def test_risk_command_writes_the_report(tmp_path: Path) -> None:
    data = tmp_path / "encounter.csv"
    head_on_table().to_csv(data, index=False)
    out = tmp_path / "risk"
    result = run_muas(
        "risk",
        "--data",
        str(data),
        "--own",
        "uav",
        "--intruder",
        "c172",
        "--predictor",
        "ctr",
        "--out",
        str(out),
        "--rule",
        "time-aligned",
    )
    assert result.returncode == 0, result.stderr
    frame = pd.read_csv(out / "risk.csv")
    assert list(frame.columns[:4]) == ["t", "p_step", "p_total", "alert"]
    assert set(frame["alert"]) <= {0, 1}
    assert frame["p_total"].between(0, 1).all()
    assert (frame["p_total"] >= frame["p_step"] - 1e-12).all()
    summary = json.loads((out / "risk.json").read_text())
    assert summary["min_distance_m"] == pytest.approx(5.0)
    assert summary["first_alert_s"] < 30.0
    assert (out / "figures" / "cones.png").stat().st_size > 10_000
    assert (out / "figures" / "probability.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--own", "uav", "--intruder", "nope", "--predictor", "ctr"],
            "unknown trajectory id 'nope'",
        ),
        (
            ["--own", "uav", "--intruder", "c172", "--predictor", "ctr", "--trials", "0"],
            "trials must be an integer >= 1",
        ),
        (["--own", "uav", "--intruder", "c172"], "give --model-dir DIR or --predictor"),
        (
            ["--own", "uav", "--intruder", "c172", "--predictor", "ctr", "--cone-steps", "15"],
            "need 24",
        ),
    ],
)
def test_risk_command_bad_input(tmp_path: Path, args: list[str], message: str) -> None:
    data = tmp_path / "encounter.csv"
    head_on_table().to_csv(data, index=False)
    result = run_muas("risk", "--data", str(data), "--out", str(tmp_path / "out"), *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert not (tmp_path / "out").exists()


def test_time_aligned_is_better_calibrated_than_any_pair() -> None:
    estimators = {
        "any-pair": TdcEstimator(TdcSettings(joint_steps=1)),
        "time-aligned": TdcEstimator(TdcSettings(joint_steps=1, rule="time-aligned")),
    }
    scores, table = reliability(EncounterWorld(), ConstantTurnRate(), estimators, n=400, seed=3)
    brier = dict(zip(scores["estimator"], scores["brier"], strict=True))
    assert brier["time-aligned"] < brier["any-pair"]
    observed = scores["observed"].iloc[0]
    any_pair_mean = scores.loc[scores["estimator"] == "any-pair", "mean_p"].iloc[0]
    assert any_pair_mean > observed  # the paper's rule overstates the risk
    assert table["count"].sum() == 2 * 400


def test_each_forecasts_own_spread_scores_better_than_one_averaged_rmse() -> None:
    # CV misses turning intruders by more the faster and harder they turn: a spread
    # fitted per window says so, one RMSE(t) averaged over encounters cannot.
    estimators = {"time-aligned": TdcEstimator(TdcSettings(joint_steps=1, rule="time-aligned"))}
    brier = {
        spread: reliability(
            EncounterWorld(), ConstantVelocity(), estimators, n=400, seed=3, spread=spread
        )[0]["brier"].iloc[0]
        for spread in ("averaged", "per-window")
    }
    assert brier["per-window"] < brier["averaged"] - 0.005
    with pytest.raises(ValueError, match="unknown spread 'wide'"):
        reliability(EncounterWorld(), ConstantVelocity(), estimators, n=10, spread="wide")
