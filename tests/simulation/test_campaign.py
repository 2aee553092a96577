"""Campaigns: executors agree, interruptions lose nothing, failures are counted."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from muas.data import write_table
from muas.errors import MuasInputError
from muas.simulation import CampaignSettings, SimulationSettings, SuiteSettings, run_campaign
from muas.simulation.campaign import CHECKPOINT, Task, make_tasks, run_local, run_task
from muas.simulation.faults import FaultSettings
from muas.simulation.provenance import (
    DEFAULT_INTRUDER_SEED_OFFSET,
    FINGERPRINT_KEY,
    check_intruders_unseen,
    table_fingerprints,
)
from muas.simulation.suites import TrafficDraw, TrafficSampler, TrafficSuiteSettings
from muas.simulation.wiring import with_tdc
from tests.conftest import run_muas

# Short encounters and fewer Monte Carlo trials keep these tests to seconds.
SUITE = SuiteSettings(time_to_cpa_s=(10.0, 12.0), after_cpa_s=4.0)
SIMULATION = with_tdc(SimulationSettings(), trials=200)
TIMING = ["mean_solve_ms", "max_solve_ms"]  # measured wall time: not part of the result


def _settings(**changes: Any) -> CampaignSettings:
    base: dict[str, Any] = {
        "encounters": 3,
        "noise_levels": (1.0,),
        "methods": ("none", "vo-mpc-alert"),
        "seed": 2,
        "simulation": SIMULATION,
        "suite": SUITE,
    }
    base.update(changes)
    return CampaignSettings(**base)


def _rows(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=TIMING).reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(small_dataset, tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:  # type: ignore[no-untyped-def]
    return run_campaign(_settings(), tmp_path_factory.mktemp("ref") / "c", small_dataset, jobs=1)


def test_a_campaign_has_one_row_per_run(reference: pd.DataFrame) -> None:
    assert len(reference) == 3 * 1 * 2
    assert reference["error"].isna().all()
    none = reference[reference["method"] == "none"]
    assert not none["success"].any()  # the suite is near-collision: doing nothing fails
    assert set(reference["predictor"]) == {"ctr"}


def test_executors_and_job_counts_give_identical_rows(
    small_dataset,
    reference: pd.DataFrame,
    tmp_path: Path,  # type: ignore[no-untyped-def]
) -> None:
    pooled = run_campaign(_settings(), tmp_path / "pool", small_dataset, jobs=2)
    pd.testing.assert_frame_equal(_rows(pooled), _rows(reference))
    on_ray = run_campaign(_settings(), tmp_path / "ray", small_dataset, executor="ray", jobs=2)
    pd.testing.assert_frame_equal(_rows(on_ray), _rows(reference))


def test_a_failing_run_is_recorded_and_the_campaign_goes_on(small_dataset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    settings = _settings(methods=("none:ctr", "mpc:ekf-lstm"), model_dir=str(tmp_path / "missing"))
    runs = run_campaign(settings, tmp_path / "c", small_dataset, jobs=1)
    failed = runs[runs["method"] == "mpc:ekf-lstm"]
    assert failed["error"].notna().all()
    assert failed["error"].str.contains("missing").all()
    assert runs[runs["method"] == "none:ctr"]["error"].isna().all()


_MARKER_ENV = "MUAS_TEST_DIE_ONCE"


def _die_once(task: Task) -> dict[str, Any]:
    marker = Path(os.environ[_MARKER_ENV]) / task.encounter.name
    if task.index == 1 and not marker.exists():
        marker.touch()
        os._exit(3)  # the worker process dies mid-run
    return run_task(task)


def test_a_dead_worker_is_retried_once(small_dataset, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv(_MARKER_ENV, str(tmp_path))
    tasks = make_tasks(_settings(methods=("none",)), small_dataset)
    rows: list[dict[str, Any]] = []
    run_local(tasks, 2, rows.append, function=_die_once)
    assert sorted(r["index"] for r in rows) == [0, 1, 2]
    assert all(r["error"] is None for r in rows)


def test_kill_and_resume_loses_nothing(small_dataset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    data = tmp_path / "intruders.parquet"
    write_table(small_dataset, data)
    out = tmp_path / "campaign"
    command = [
        sys.executable,
        "-c",
        "import sys; from muas.cli.main import main; main(sys.argv[1:])",
        "campaign",
        "--encounters",
        "3",
        "--noise",
        "1.0",
        "--methods",
        "none,vo-mpc-alert",
        "--seed",
        "2",
        "--data",
        str(data),
        "--out",
        str(out),
        "--jobs",
        "1",
        "--trials",
        "200",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoint = out / CHECKPOINT
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if checkpoint.exists() and len(checkpoint.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    kept = len(checkpoint.read_text().splitlines())
    assert 2 <= kept < 6
    assert not (out / "table3.csv").exists()
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{kept} already done" in resumed.stderr
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 6
    # Same rows as an uninterrupted campaign with these settings (the CLI's default suite).
    uninterrupted = run_campaign(
        _settings(suite=SuiteSettings()), tmp_path / "again", small_dataset, jobs=1
    )
    pd.testing.assert_frame_equal(_rows(runs), _rows(uninterrupted), check_dtype=False)
    table = pd.read_csv(out / "table3.csv")
    assert list(table.columns[:6]) == [
        "noise",
        "method",
        "min_distance_m",
        "success_rate_pct",
        "mean_collision_prob_pct",
        "n",
    ]
    assert table["n"].tolist() == [3, 3]
    assert json.loads((out / "campaign.json").read_text())["settings"]["seed"] == 2


def test_different_methods_meet_the_same_measurement_noise(small_dataset) -> None:  # type: ignore[no-untyped-def]
    # Before its first avoidance step a run's UAV path depends only on the noise it
    # measured (the tracker feeds the path-following law), so two *different*
    # methods of the same encounter and noise level fly the same path until then,
    # and a run with another seed does not.
    from muas.prediction.priors import physical_predictor
    from muas.simulation import simulate

    tasks = make_tasks(_settings(methods=("none", "vo-mpc-alert")), small_dataset)
    first, second = tasks[0], tasks[1]
    assert first.encounter is second.encounter
    assert first.method.name != second.method.name
    assert first.seed == second.seed
    ctr = physical_predictor("ctr")
    runs = [
        simulate(t.encounter, t.method, ctr, t.noise_sigma_m, t.seed, SIMULATION)
        for t in (first, second)
    ]
    avoiding = [i for i, mode in enumerate(runs[1].mode) if mode == "avoid"]
    assert avoiding
    assert avoiding[0] > 50
    until = avoiding[0]
    np.testing.assert_array_equal(runs[0].own[:until], runs[1].own[:until])
    assert not np.array_equal(runs[0].own[until + 5 :], runs[1].own[until + 5 :])
    other = simulate(first.encounter, first.method, ctr, first.noise_sigma_m, first.seed + 1)
    assert not np.array_equal(other.own[1:until], runs[0].own[1:until])


# -- the DAA suites, outputs and checks (SPEC §9) ----------------------------------------

SHORT_TRAFFIC = TrafficSuiteSettings(
    time_to_cpa_s=(8.0, 9.0), after_cpa_s=3.0, min_start_range_m=0.0
)


def test_an_encounter_model_campaign_records_events_and_geometry(tmp_path: Path) -> None:
    settings = _settings(encounters=2, suite=SHORT_TRAFFIC, risk_ratios=True)
    assert settings.suite_name == "encounter-model"
    fingerprint = settings.fingerprint()
    assert fingerprint["suite"]["name"] == "encounter-model"
    assert fingerprint["well_clear"] == "suas"
    assert fingerprint["risk_ratios"] is True
    assert _settings(encounters=2, suite=SHORT_TRAFFIC, well_clear="do365").fingerprint() != (
        _settings(encounters=2, suite=SHORT_TRAFFIC).fingerprint()
    )
    # The per-window spread is another experiment; the averaged default leaves the
    # fingerprint as earlier versions wrote it (their folders still resume).
    assert "prior_spread" not in fingerprint["simulation"]
    # So do the sphere and the round discs of the paper's conflict volume.
    assert "risk_mpc_vertical_separation_m" not in fingerprint["simulation"]
    assert "risk_mpc_joint_steps" not in fingerprint["simulation"]
    assert "vertical_spread_scale" not in fingerprint["simulation"]["monitor"]["tdc"]
    assert "risk_mpc_vertical_volume" not in fingerprint["simulation"]
    assert "vertical_volume" not in fingerprint["simulation"]["monitor"]["tdc"]
    flat = replace(SIMULATION, risk_mpc_vertical_separation_m=30.48)
    assert _settings(simulation=flat).fingerprint() != _settings().fingerprint()
    cylinder = replace(flat, risk_mpc_vertical_volume="cylinder")
    assert _settings(simulation=cylinder).fingerprint() != _settings(simulation=flat).fingerprint()
    assert "level_when_unknown" not in fingerprint["simulation"]["risk_mpc"]
    # The plan's forecast memory is on (session 17): a folder flown before it (no key)
    # resumes only with it off.
    assert fingerprint["simulation"]["risk_mpc"]["forecast_memory_s"] == 3.0
    latest_only = replace(SIMULATION, risk_mpc=replace(SIMULATION.risk_mpc, forecast_memory_s=0.0))
    assert (
        "forecast_memory_s"
        not in _settings(simulation=latest_only).fingerprint()["simulation"]["risk_mpc"]
    )
    # ADS-B's longer look-ahead for NMAC alerting changes nothing with the white sensor.
    from muas.simulation.sensors import AdsbSensor
    from muas.simulation.wiring import nmac_alerting

    nmac = nmac_alerting(SIMULATION)
    white = _settings(simulation=nmac).fingerprint()["simulation"]
    assert "risk_mpc_surveillance_joint_steps" not in white
    adsb = _settings(simulation=nmac, sensor=AdsbSensor()).fingerprint()["simulation"]
    assert adsb["risk_mpc_surveillance_joint_steps"] == 10
    across = replace(SIMULATION, risk_mpc=replace(SIMULATION.risk_mpc, level_when_unknown=True))
    assert _settings(simulation=across).fingerprint() != _settings().fingerprint()
    per_window = replace(SIMULATION, prior_spread="per-window")
    assert _settings(simulation=per_window).fingerprint()["simulation"]["prior_spread"] == (
        "per-window"
    )
    # Setting frozen repeats aside changes only faulted runs: a faulted fingerprint says so
    # (a faulted folder flown when they were fused does not resume), others are unchanged.
    assert "repeat_motion_m" not in fingerprint["simulation"]["monitor"]
    faulted = _settings(faults=FaultSettings()).fingerprint()
    assert faulted["simulation"]["monitor"]["repeat_motion_m"] == 1.0
    runs = run_campaign(settings, tmp_path / "c", None, jobs=1)
    assert runs["error"].isna().all()
    assert set(runs["kind"]) == {"fwse-1200exclude"}
    for key in (
        "geometry_miss_m",
        "geometry_t_cpa_s",
        "geometry_intruder_speed_mps",
        "geometry_crossing_deg",
        "geometry_altitude_layer",
        "nmac",
        "lowc_suas",
        "lowc_do365",
        "lowc_do365_noncoop",
        "alert_lead_s",
        "max_slack_m",
        "slack_steps",
        "min_separation_3d_m",
        "assessment_p_total",
    ):
        assert key in runs.columns, key
    # The continuous minimum is never above the sampled one.
    assert (runs["min_separation_3d_m"] <= runs["min_distance_3d_m"] + 1e-9).all()
    assert (runs["unmitigated_t_cpa_s"] == runs["geometry_t_cpa_s"]).all()
    from muas.cli.simulation_commands import write_campaign_outputs

    write_campaign_outputs(runs, tmp_path / "c", settings)
    daa = pd.read_csv(tmp_path / "c" / "daa.csv")
    assert daa["n"].tolist() == [2, 2]
    assert (daa.loc[daa["method"] == "none", "risk_ratio_nmac"].dropna() == 1.0).all()
    back = pd.read_parquet(tmp_path / "c" / "runs.parquet")
    assert len(back["assessment_p_total"].iloc[0]) == len(runs["assessment_p_total"].iloc[0])
    for name in ("daa.md", "daa_convergence.csv", "daa_convergence.png", "daa_reliability.csv"):
        assert (tmp_path / "c" / name).is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--suite", "bogus"], "unknown suite 'bogus'"),
        (["--encounter-model", "rotorcraft"], "the default suite does not use it"),
        (["--suite", "nuisance", "--encounter-model", "no-such"], "unknown encounter model"),
        (["--suite", "encounter-model", "--encounter-model", "BAD"], "bad.txt"),
        (["--well-clear", "tight"], "unknown --well-clear 'tight'"),
        (["--suite", "nuisance", "--data", "x.parquet"], "--data gives the default suite"),
    ],
)
def test_campaign_refuses_bad_daa_options(tmp_path: Path, args: list[str], message: str) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("# labels_initial\nnot a model\n")
    args = [str(bad) if a == "BAD" else a for a in args]
    out = tmp_path / "out"
    result = run_muas(
        "campaign", "--encounters", "1", "--noise", "1", *args, "--out", str(out), timeout_s=120
    )
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert message in lines[0]
    assert not out.exists()


def _model_dir(path: Path, ids: list[str], fingerprints: dict[str, str] | None) -> Path:
    path.mkdir()
    data: dict[str, Any] = {"trajectories": len(ids)}
    if fingerprints is not None:
        data[FINGERPRINT_KEY] = fingerprints
    config = {
        "format_version": 1,
        "step_s": 1.0,
        "history": 10,
        "horizon": 20,
        "calibration": {},
        "networks": {},
        "data": data,
    }
    (path / "config.json").write_text(json.dumps(config))
    (path / "split.json").write_text(json.dumps({"train": ids[:-1], "val": ids[-1:], "test": []}))
    return path


def test_intruders_seen_in_training_are_refused_by_content(small_dataset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from muas.data import TrajectoryTable

    frame = small_dataset.frame
    ids = sorted(frame["traj_id"].unique())
    learned, unseen = ids[:3], ids[3:6]
    # The same flights under other ids and moved by 1 km are still the same content.
    copied = frame[frame["traj_id"].isin(learned[-1:] + unseen)].copy()
    copied["traj_id"] = "copy-" + copied["traj_id"]
    copied["x"] += 1000.0
    intruders = TrajectoryTable.from_frame(copied)
    stored = _model_dir(tmp_path / "m1", learned, table_fingerprints(small_dataset))
    with pytest.raises(
        MuasInputError, match=rf"1 intruder trajectory is the same flight.*{learned[-1]}"
    ):
        check_intruders_unseen(intruders, stored)
    clean = TrajectoryTable.from_frame(frame[frame["traj_id"].isin(unseen)])
    assert check_intruders_unseen(clean, stored) is True
    ids_only = _model_dir(tmp_path / "m2", learned, None)
    assert check_intruders_unseen(intruders, ids_only) is False  # cannot tell by content
    with pytest.raises(MuasInputError, match="same flight"):
        check_intruders_unseen(intruders, ids_only, training=small_dataset)
    with pytest.raises(MuasInputError, match="not that model's training table"):
        check_intruders_unseen(intruders, ids_only, training=clean)
    # The command line refuses before writing anything.
    data = write_table(intruders, tmp_path / "intruders.parquet")
    out = tmp_path / "out"
    result = run_muas(
        "campaign",
        "--encounters",
        "1",
        "--noise",
        "1",
        "--methods",
        "none:ctr",
        "--data",
        str(data),
        "--model-dir",
        str(stored),
        "--out",
        str(out),
        timeout_s=120,
    )
    assert result.returncode == 2, result.stderr
    assert "same flight as a train/val trajectory" in result.stderr
    assert not out.exists()


def test_the_default_intruders_are_not_a_default_training_set() -> None:
    assert DEFAULT_INTRUDER_SEED_OFFSET != 0
    import inspect

    from muas.cli import simulation_commands

    source = inspect.getsource(simulation_commands._intruder_dataset)
    assert "seed + DEFAULT_INTRUDER_SEED_OFFSET" in source


def test_an_encounter_model_run_is_drawn_by_its_worker_as_the_parent_would_draw_it() -> None:
    settings = _settings(encounters=2, suite=SHORT_TRAFFIC, methods=("none",))
    tasks = make_tasks(settings, None)
    # The runs carry their draw, not the encounter: nothing drawn for runs already done.
    assert all(isinstance(task.encounter, TrafficDraw) for task in tasks)
    assert [task.key[0] for task in tasks] == ["E00000", "E00001"]
    eager = TrafficSampler(SHORT_TRAFFIC).draw(1, settings.seed)
    lazy = tasks[1].drawn()
    assert lazy.name == eager.name
    np.testing.assert_array_equal(lazy.intruder_positions, eager.intruder_positions)
    assert lazy.geometry == eager.geometry
    row = run_task(tasks[1])
    assert row["error"] is None
    assert row["geometry_miss_m"] == eager.geometry["miss_m"]
    assert _rows(pd.DataFrame([row])).equals(
        _rows(pd.DataFrame([run_task(replace(tasks[1], encounter=eager))]))
    )
