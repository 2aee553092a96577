"""The command line as a user runs it: exit codes, messages, files written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from muas.data import TrajectoryTable, read_table, write_table
from tests.conftest import straight_frame


def muas(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "muas.cli.main", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        check=False,
    )


@pytest.mark.parametrize(
    "command",
    [
        "info",
        "import-adsb",
        "generate",
        "train",
        "evaluate",
        "risk",
        "simulate",
        "campaign",
        "bench",
        "demo",
        "sample-traffic",
        "airspace",
    ],
)
def test_every_command_has_help_with_an_example(command: str) -> None:
    from muas.cli.commands import COMMANDS

    assert command in COMMANDS
    result = muas(command, "--help")
    assert result.returncode == 0
    assert "Example:" in result.stdout
    assert f"muas {command}" in result.stdout


def test_info_summarises(tmp_path: Path) -> None:
    path = write_table(
        TrajectoryTable.from_frame(straight_frame(3, 21, dt=0.5)), tmp_path / "a.csv"
    )
    result = muas("info", str(path))
    assert result.returncode == 0, result.stderr
    assert "trajectories  3" in result.stdout
    assert "rows          63" in result.stdout
    assert "step          0.5 s" in result.stdout
    assert "maneuvers     level 3" in result.stdout
    as_json = json.loads(muas("info", "--json", str(path)).stdout)
    assert as_json[str(path)]["duration_max_s"] == 10.0


def test_bad_table_exits_2_with_one_message(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    frame = straight_frame()
    frame.loc[5, "t"] = frame.loc[4, "t"]
    frame.to_csv(path, index=False)
    result = muas("info", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("muas: error: ")
    assert "bad.csv: trajectory 'T0', row 6: duplicate t" in lines[0]


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    result = muas("--debug", "info", str(tmp_path / "missing.parquet"))
    assert result.returncode == 2
    assert "Traceback" in result.stderr


def test_bad_usage_exits_2() -> None:
    assert muas("info").returncode == 2
    assert muas("no-such-command").returncode == 2
    assert muas("import-adsb", "x.json", "--out", "y.parquet", "--dt", "abc").returncode == 2


def test_import_adsb_writes_a_valid_table(adsb_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sub" / "traffic.parquet"
    result = muas(
        "import-adsb",
        str(adsb_dir / "rega_zh.json.gz"),
        str(adsb_dir / "ajaccio.json.gz"),
        "--out",
        str(out),
        "--dt",
        "1",
    )
    assert result.returncode == 0, result.stderr
    assert "read 2968 state vectors of 2 aircraft from 2 file(s)" in result.stdout
    assert "wrote 2 trajectories" in result.stdout
    assert read_table(out).n_trajectories == 2


@pytest.mark.parametrize(
    ("make_input", "message"),
    [
        (lambda d: d / "missing.json", "missing.json: no such file"),
        (lambda d: _write(d / "junk.json.gz", b"\x1f\x8b\x08garbage"), "junk.json.gz: cannot read"),
        (lambda d: _write(d / "cols.csv", b"a,b\n1,2\n"), "missing ADS-B column(s) timestamp"),
    ],
)
def test_import_adsb_bad_input_leaves_nothing(tmp_path: Path, make_input, message: str) -> None:
    source = make_input(tmp_path)
    out = tmp_path / "out.parquet"
    result = muas("import-adsb", str(source), "--out", str(out))
    assert result.returncode == 2
    assert message in result.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_import_adsb_rejects_a_bad_out_suffix(adsb_dir: Path, tmp_path: Path) -> None:
    result = muas(
        "import-adsb", str(adsb_dir / "rega_zh.json.gz"), "--out", str(tmp_path / "x.txt")
    )
    assert result.returncode == 2
    assert "unknown table format '.txt'" in result.stderr


def test_bench_quick_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    result = muas("bench", "--quick", "--only", "data.table", "--out", str(out))
    assert result.returncode == 0, result.stderr
    document = json.loads(out.read_text())
    assert [r["name"] for r in document] == ["data.table.read"]
    record = document[0]
    assert {"name", "median_s", "p95_s", "max_s", "n"} <= record.keys()
    assert 0 < record["median_s"] <= record["p95_s"] <= record["max_s"]
    assert muas("bench", "--only", "nothing.here").returncode == 2


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


SCENARIO = """
[own]
position = [0.0, 0.0, 300.0]
velocity = [20.0, 0.0, 0.0]

[intruder]
position = [1200.0, 3.0, 300.0]
velocity = [-50.0, 0.0, 0.0]

[sim]
duration_s = 30.0
noise_sigma_m = 1.0
seed = 1
"""


def test_simulate_writes_metrics_trajectory_and_figure(tmp_path: Path) -> None:
    scenario = tmp_path / "head-on.toml"
    scenario.write_text(SCENARIO)
    out = tmp_path / "run"
    result = muas(
        "simulate",
        "--scenario",
        str(scenario),
        "--method",
        "vo-mpc-alert",
        "--noise",
        "0.5",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("resolved")
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "min_distance_m",
        "min_distance_3d_m",
        "success",
        "mean_collision_prob",
        "alert_time_s",
        "fallbacks",
    ):
        assert key in metrics
    assert metrics["noise_sigma_m"] == 0.5
    assert metrics["success"] is True
    table = read_table(out / "trajectory.parquet")
    assert set(table.traj_ids) == {"uav", "intruder"}
    assert {"p_step", "p_total", "alert", "mode"} <= set(table.frame.columns)
    assert (out / "avoidance.png").stat().st_size > 10_000


def test_simulate_with_the_nmac_risk_volume_alerts_and_resolves_the_head_on(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    args = ("--method", "risk-mpc:blend", "--risk-volume", "nmac", "--vertical-pass", "off")
    result = muas("simulate", *args, "--out", str(out))
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] is True
    assert metrics["separation_threshold_m"] == 152.4
    assert metrics["alert_time_s"] is not None
    assert metrics["min_separation_h_m"] > 152.4  # the plan keeps 160 m, past the NMAC radius
    # Free to pass above or below (``muas simulate``'s default: the best measured loop), it
    # passes over or under the intruder, off its path by a quarter as much.
    above = tmp_path / "above"
    result = muas("simulate", "--out", str(above))
    assert result.returncode == 0, result.stderr
    vertical = json.loads((above / "metrics.json").read_text())
    chosen = ("method", "predictor", "risk_volume", "spread", "vertical_pass")
    assert [vertical[key] for key in chosen] == [
        "risk-mpc:blend",
        "blend",
        "nmac",
        "per-window-hv",
        "cheapest",
    ]
    assert vertical["nmac"] is False
    assert vertical["min_separation_h_m"] < 50.0
    assert vertical["min_separation_3d_m"] > 30.48
    assert vertical["max_deviation_m"] < 0.5 * metrics["max_deviation_m"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        # The paper's methods keep the paper's risk; an explicit spread or volume is kept.
        (["--method", "vo-mpc"], ["vo-mpc", "ctr", "sphere", "averaged", "off", 40.0]),
        (
            ["--spread", "per-window"],
            ["risk-mpc:blend", "blend", "sphere", "per-window", "off", 40.0],
        ),
        (
            ["--risk-volume", "sphere"],
            ["risk-mpc:blend", "blend", "sphere", "averaged", "off", 40.0],
        ),
        (
            ["--vertical-pass", "fallback"],
            ["risk-mpc:blend", "blend", "nmac", "per-window-hv", "fallback", 152.4],
        ),
    ],
)
def test_simulate_fills_the_options_left_out_with_the_best_measured_fitting_ones(
    args: list[str], expected: list[object]
) -> None:
    from muas.cli.simulation_commands import simulate_loop
    from muas.simulation.wiring import risk_tdc_settings

    options = dict(zip(args[::2], args[1::2], strict=True))
    parsed, settings, choices = simulate_loop(
        options.get("--method"),
        None,
        options.get("--spread"),
        options.get("--risk-volume"),
        options.get("--vertical-pass"),
    )
    got = [parsed.name, parsed.predictor, *choices.values()]
    assert [*got, risk_tdc_settings(parsed, settings).separation_m] == expected


def test_simulate_with_a_model_directory_flies_its_predictor_with_the_paper_s_risk(
    tmp_path: Path,
) -> None:
    from muas.cli.simulation_commands import simulate_loop

    # Only the directory's config is read to resolve the names (as a campaign's parent does).
    (tmp_path / "config.json").write_text(json.dumps({"calibration": {"lstm": {}, "ekf-lstm": {}}}))
    parsed, _, choices = simulate_loop(None, tmp_path, None, None, None)
    assert (parsed.name, parsed.predictor) == ("risk-mpc", "ekf-lstm")
    # A learned forecast has no per-window-hv spread: the sphere, averaged, no vertical pass.
    assert choices == {"risk_volume": "sphere", "spread": "averaged", "vertical_pass": "off"}
    # A physical predictor named beside the directory takes the best measured loop.
    _, _, choices = simulate_loop("risk-mpc:blend", tmp_path, None, None, None)
    assert choices["risk_volume"] == "nmac"
    assert choices["vertical_pass"] == "cheapest"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            ("noise_sigma_m = 1.0", "noise_sigma_m = 1.0\ngusts = 2"),
            "unknown key(s) gusts in [sim]",
        ),
        (("velocity = [-50.0, 0.0, 0.0]", "velocity = [-500.0, 0.0, 0.0]"), "beyond a manned"),
    ],
)
def test_simulate_refuses_a_bad_scenario_and_writes_nothing(
    tmp_path: Path, edit: tuple[str, str], message: str
) -> None:
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SCENARIO.replace(*edit))
    out = tmp_path / "run"
    result = muas("simulate", "--scenario", str(scenario), "--method", "mpc", "--out", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert message in lines[0]
    assert str(scenario) in lines[0]
    assert not out.exists()


def test_simulate_flies_the_adsb_sensor_with_an_injected_fault(tmp_path: Path) -> None:
    out = tmp_path / "lost"
    args = ("--sensor", "adsb", "--fault", "track-lost", "--seed", "3", "--out", str(out))
    result = muas("simulate", *args)
    assert result.returncode == 0, result.stderr
    assert "fault track-lost" in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["sensor"] == "adsb"
    assert metrics["fault"] == "track-lost"
    lost_s = metrics["fault_end_s"] - metrics["fault_start_s"]
    assert 1.0 <= lost_s <= 10.0
    # 1 Hz reports over the 40 s encounter, none while the track is lost, some dropped.
    assert metrics["reports"] <= 41 - int(lost_s)
    assert 0.5 <= metrics["sensor_latency_s"] <= 1.5


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fault", "gremlin"], "unknown --fault 'gremlin'"),
        (["--faults", "--fault", "nan"], "not both"),
        (["--sensor", "radar"], "unknown --sensor 'radar'"),
        (["--spread", "wide"], "unknown spread 'wide'"),
        # risk-mpc's loop options on another method, or contradicting each other.
        (["--method", "vo-mpc", "--risk-volume", "nmac"], "nmac is risk-mpc's alert; vo-mpc"),
        (["--method", "mpc", "--vertical-pass", "cheapest"], "cheapest is risk-mpc's plan"),
        (
            ["--risk-volume", "nmac", "--spread", "averaged"],
            "uses the per-window-hv spread; --spread averaged contradicts it",
        ),
    ],
)
def test_simulate_refuses_bad_sensor_and_fault_options(
    tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "new" / "run"
    result = muas("simulate", *args, "--out", str(out))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert message in result.stderr
    assert not (tmp_path / "new").exists()  # nothing written, not even OUT's parent


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--methods", "mpc,warp"], "unknown method 'warp'"),
        (["--noise", "0.5,abc"], "--noise must be comma-separated numbers"),
        (["--methods", "mpc:lstm"], "needs --model-dir"),
        (["--encounters", "0"], "--encounters must be >= 1"),
        (
            ["--spread", "wide"],
            "unknown spread 'wide' (choose from averaged, per-window, per-window-hv)",
        ),
        (
            ["--risk-volume", "nmac", "--spread", "per-window"],
            "--risk-volume nmac uses the per-window-hv spread; --spread per-window contradicts it",
        ),
    ],
)
def test_campaign_refuses_bad_options(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "c"
    result = muas("campaign", *args, "--out", str(out))
    assert result.returncode == 2
    assert message in result.stderr
    assert not out.exists()


def test_the_help_test_covers_every_command() -> None:
    from muas.cli.commands import COMMANDS

    source = Path(__file__).read_text(encoding="utf-8")
    missing = [name for name in COMMANDS if f'"{name}",' not in source]
    assert not missing


def test_train_on_generated_and_real_tables(small_dataset, adsb_dir: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from muas.data import import_state_vectors

    generated, real = tmp_path / "jsbsim.parquet", tmp_path / "rega_zh.parquet"
    write_table(small_dataset, generated)
    write_table(import_state_vectors([adsb_dir / "rega_zh.json.gz"])[0], real)
    out = tmp_path / "models"
    args = ("--data", str(generated), "--data", str(real), "--network", "cnn", "--epochs", "1")
    options = ("--loss", "displacement", "--representation", "ctr-residual")
    result = muas("train", *args, *options, "--out", str(out))
    assert result.returncode == 0, result.stderr
    config = json.loads((out / "config.json").read_text())
    assert config["networks"]["cnn"]["train"]["loss"] == "displacement"
    assert config["networks"]["cnn"]["train"]["representation"] == "ctr-residual"
    sources = config["data"]["sources"]
    assert [s["name"] for s in sources] == ["jsbsim", "rega_zh"]
    assert [s["step_s"] for s in sources] == [0.1, 1.0]
    twice = muas("train", "--data", str(real), "--data", str(real), "--out", str(tmp_path / "m2"))
    assert twice.returncode == 2
    assert "given twice" in twice.stderr
    assert not (tmp_path / "m2").exists()
