"""Faults: drawn and applied as stated, survived by the monitor; the default loop unchanged."""

from __future__ import annotations

import json
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.errors import MuasInputError
from muas.prediction.priors import physical_predictor
from muas.simulation import CampaignSettings, Encounter, parse_method, run_campaign, simulate
from muas.simulation.campaign import Task, prepare_folder, run_task
from muas.simulation.faults import (
    FAULT_KINDS,
    FailingPredictor,
    Fault,
    FaultSettings,
    apply_fault,
    draw_fault,
)
from muas.simulation.methods import resolve_method
from muas.simulation.sensors import AdsbSensor, WhiteSensor, white_reports
from muas.simulation.suites import TrafficSuiteSettings
from muas.simulation.wiring import SimulationSettings, with_tdc

CTR = physical_predictor("ctr")
SIMULATION = with_tdc(SimulationSettings(), trials=200)


def head_on(duration_s: float = 25.0, start_m: float = 1250.0) -> Encounter:
    t = np.arange(round(duration_s / 0.1) + 1) * 0.1
    intruder = np.array([start_m, 2.0, 300.0]) + t[:, None] * np.array([-50.0, 0.0, 0.0])
    return Encounter(
        "head-on", np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]), intruder, 0.1
    )


def _method(name: str):  # type: ignore[no-untyped-def]
    return resolve_method(parse_method(name), None)


def test_white_sensor_without_faults_is_the_paper_s_loop_unchanged() -> None:
    # Pinned from the code before sensors and faults existed (same encounter, seed, trials),
    # to 1e-9: a newer numpy changes the last digits of the same computation (seen:
    # 5.579166331936837 -> 5.579166331936727 with numpy 2.4.6), not what was flown.
    encounter = head_on()
    none = simulate(encounter, _method("none"), CTR, 2.0, 12345, SIMULATION)
    pinned = partial(pytest.approx, rel=1e-9)
    assert none.metrics["min_separation_3d_m"] == pinned(5.579166331936837)
    assert none.own[-1, 0] == pinned(500.1991554820205)
    assert none.own[-1, 1] == pinned(-2.403447973751144)
    assert none.metrics["mean_deviation_m"] == pinned(3.035000855357093)
    avoid = simulate(encounter, _method("vo-mpc-alert"), CTR, 2.0, 12345, SIMULATION)
    # The same code flies this avoidance differently on a fresh install (numpy 2.4.6, OSQP
    # 1.1.3: 21.53 m, 8 fallbacks; the pinned build: 22.30 m, 9), the solver's iterations
    # amplifying last-digit differences: its outcome is pinned, not its digits.
    assert avoid.metrics["alert_time_s"] == 9.0
    assert avoid.metrics["min_separation_3d_m"] > 20.0
    assert avoid.metrics["fallbacks"] <= 10
    # Naming the defaults changes nothing, and adds no columns.
    named = simulate(
        encounter, _method("none"), CTR, 2.0, 12345, SIMULATION, sensor=WhiteSensor(), faults=None
    )
    np.testing.assert_array_equal(named.own, none.own)
    np.testing.assert_array_equal(named.p_total, none.p_total)
    assert "fault" not in none.metrics
    assert "sensor" not in none.metrics


def test_faults_are_drawn_with_the_stated_probabilities_and_windows() -> None:
    settings = FaultSettings()
    t = np.arange(601) * 0.1
    reports = white_reports(np.zeros((601, 3)), np.zeros((601, 3)))
    draws = [draw_fault(settings, t, 45.0, reports, np.random.default_rng(s)) for s in range(3000)]
    kinds = pd.Series([NONE if f is None else f.kind for f in draws]).value_counts() / len(draws)
    assert kinds[NONE] == pytest.approx(0.25, abs=0.03)
    for kind in FAULT_KINDS:
        assert kinds[kind] == pytest.approx(0.75 / 6, abs=0.025)
    for fault in draws:
        if fault is None:
            continue
        assert 45.0 - 15.0 - 1e-9 <= fault.start_s <= 45.0 - 1.0 + 1e-9
        length = fault.end_s - fault.start_s
        if fault.kind == "track-lost":
            assert 1.0 <= length <= 10.0
        elif fault.kind == "outlier":
            assert 0.0 <= length <= 0.2 + 1e-9  # 1-3 reports at 10 Hz
            assert 200.0 <= np.hypot(*fault.offset_m[:2]) <= 800.0
        elif fault.kind == "nan":
            assert length <= 0.4 + 1e-9
        elif fault.kind == "solver":
            assert 1.0 <= length <= 5.0


NONE = "none"


def test_surveillance_faults_change_the_reports_as_stated() -> None:
    t = np.arange(101) * 0.1
    truth = np.column_stack([t * 50.0, np.zeros(101), np.full(101, 300.0)])
    reports = white_reports(truth, np.zeros((101, 3)))
    window = (t >= 3.0 - 1e-9) & (t <= 5.0 + 1e-9)
    lost = apply_fault(Fault("track-lost", 3.0, 5.0), reports, t)
    assert not lost.delivered[window].any()
    assert lost.delivered[~window].all()
    outlier = apply_fault(Fault("outlier", 3.0, 3.2, (300.0, 0.0, 0.0)), reports, t)
    moved = np.linalg.norm(outlier.position - truth, axis=1)
    assert np.flatnonzero(moved > 0).tolist() == [30, 31, 32]
    frozen = apply_fault(Fault("frozen", 3.0, 5.0), reports, t)
    np.testing.assert_array_equal(frozen.position[window], np.tile(truth[29], (21, 1)))
    nan = apply_fault(Fault("nan", 3.0, 3.1), reports, t)
    assert np.isnan(nan.position[30:32]).all()
    assert nan.delivered[30:32].all()
    assert apply_fault(Fault("solver", 3.0, 5.0), reports, t) is reports


def test_the_failing_predictor_returns_nan_only_while_failing() -> None:
    wrapped = FailingPredictor(CTR)
    history = np.cumsum(np.ones((1, CTR.history, 3)), axis=1)
    np.testing.assert_array_equal(wrapped.forecast(history).mean, CTR.forecast(history).mean)
    wrapped.failing = True
    assert np.isnan(wrapped.forecast(history).mean).all()
    assert (wrapped.horizon, wrapped.step_s) == (CTR.horizon, CTR.step_s)


@pytest.mark.parametrize("sensor", ["white", "adsb"])
@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_a_closed_loop_run_survives_every_fault(kind: str, sensor: str) -> None:
    faults = FaultSettings(probability=1.0, kinds=(kind,), earliest_lead_s=8.0, latest_lead_s=4.0)  # type: ignore[arg-type]
    task = Task(
        head_on(),
        0,
        2.0,
        _method("vo-mpc-alert"),
        7,
        SIMULATION,
        "osqp",
        None,
        AdsbSensor() if sensor == "adsb" else WhiteSensor(),
        faults,
    )
    row = run_task(task)
    assert row["error"] is None
    assert row["fault"] == kind
    assert row["sensor"] == sensor
    assert 0.0 < row["fault_start_s"] <= row["fault_end_s"] <= 25.0
    if kind == "track-lost":
        assert row["missing_measurements"] >= (10 if sensor == "white" else 1)
    elif kind == "outlier" and sensor == "white":
        # Every outlier (200-800 m off, σ = 2 m) is gated out.
        expected = round((row["fault_end_s"] - row["fault_start_s"]) / 0.1) + 1
        assert row["rejected_measurements"] == expected
    elif kind == "frozen":
        # Every frozen report is a repeat of the last one before the fault: set aside.
        steps = np.arange(0.0, 30.0, 0.1)
        in_window = (steps >= row["fault_start_s"] - 1e-9) & (steps <= row["fault_end_s"] + 1e-9)
        frozen = int(in_window.sum())
        expected = frozen if sensor == "white" else row["repeated_measurements"]
        assert row["repeated_measurements"] == expected >= 1
        assert row["rejected_measurements"] == 0
    elif kind == "nan":
        assert row["missing_measurements"] >= 1
    elif kind == "solver":
        assert row["forced_solver_failures"] > 0
    elif kind == "predictor":
        assert row["nonfinite_forecasts"] >= 1
        assert row["alert_time_s"] is not None


@pytest.mark.parametrize("kind", ["solver", "predictor"])
def test_risk_mpc_survives_its_solver_and_predictor_failing(kind: str) -> None:
    faults = FaultSettings(probability=1.0, kinds=(kind,), earliest_lead_s=8.0, latest_lead_s=4.0)  # type: ignore[arg-type]
    record = simulate(
        head_on(), _method("risk-mpc"), CTR, 2.0, 7, SIMULATION, sensor=AdsbSensor(), faults=faults
    )
    assert record.metrics["fault"] == kind
    assert np.all(np.isfinite(record.own))
    counter = "forced_solver_failures" if kind == "solver" else "nonfinite_forecasts"
    assert record.metrics[counter] > 0


SHORT_TRAFFIC = TrafficSuiteSettings(
    time_to_cpa_s=(8.0, 9.0), after_cpa_s=3.0, min_start_range_m=0.0
)


def test_a_faulted_adsb_campaign_records_faults_and_their_table(tmp_path: Path) -> None:
    from muas.cli.simulation_commands import write_campaign_outputs

    settings = CampaignSettings(
        encounters=3,
        noise_levels=(2.0,),
        methods=("none", "vo-mpc-alert"),
        seed=1,
        simulation=SIMULATION,
        suite=SHORT_TRAFFIC,
        risk_ratios=True,
        sensor=AdsbSensor(),
        faults=FaultSettings(probability=1.0),
    )
    runs = run_campaign(settings, tmp_path / "c", None, jobs=1)
    assert runs["error"].isna().all()
    # Paired: both methods of an encounter met the same fault and the same reports.
    by_index = runs.groupby("index")
    assert (by_index["fault"].nunique() == 1).all()
    assert (by_index["fault_start_s"].nunique() == 1).all()
    assert (by_index["reports"].nunique() == 1).all()
    assert set(runs["sensor"]) == {"adsb"}
    write_campaign_outputs(runs, tmp_path / "c", settings)
    table = pd.read_csv(tmp_path / "c" / "daa_faults.csv")
    assert list(table.columns[:8]) == [
        "noise",
        "method",
        "fault",
        "n",
        "collision_pct",
        "nmac_pct",
        "lowc_pct",
        "failed_runs",
    ]
    assert table["n"].sum() == len(runs)
    assert set(table["fault"]) == set(runs["fault"])
    assert "## Per fault" in (tmp_path / "c" / "daa.md").read_text(encoding="utf-8")
    # Another sensor or no faults on the same folder is refused for resume.
    for other in (
        CampaignSettings(**{**_fields(settings), "sensor": WhiteSensor()}),
        CampaignSettings(**{**_fields(settings), "faults": None}),
    ):
        with pytest.raises(MuasInputError, match="other settings"):
            prepare_folder(other, tmp_path / "c")
    marker = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert marker["settings"]["sensor"]["name"] == "adsb"
    assert marker["settings"]["faults"]["probability"] == 1.0


def _fields(settings: CampaignSettings) -> dict:  # type: ignore[type-arg]
    return {name: getattr(settings, name) for name in settings.__dataclass_fields__}


def test_the_default_fingerprint_has_no_sensor_or_fault_keys() -> None:
    # A campaign folder of an earlier version (white, no faults) still resumes.
    fingerprint = CampaignSettings().fingerprint()
    assert "sensor" not in fingerprint
    assert "faults" not in fingerprint
    assert "innovation_gate" not in fingerprint["simulation"]["monitor"]
    assert "sensor" in CampaignSettings(sensor=AdsbSensor()).fingerprint()


def test_an_unknown_sensor_exits_2_with_one_line(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "muas.cli.main", "campaign", "--sensor", "radar", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == ["muas: error: unknown --sensor 'radar' (choose from white, adsb)"]
    assert not out.exists()
