"""Shared airspace: scenarios, the field's resolvers, muas against them, the command."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from muas.cli.main import main
from muas.control import DEFAULT
from muas.control.resolvers import MvpResolver, OrcaResolver, ResolverSettings
from muas.errors import MuasInputError
from muas.safety import WaypointRoute
from muas.simulation.airspace import AirspaceSettings, _Routes, fly_airspace
from muas.simulation.airspace_campaign import poisson_interval, rate_ratio
from muas.simulation.airspace_scenario import (
    AirspaceScenario,
    MannedFlight,
    UavMission,
    generate_scenario,
    load_airspace_scenario,
)


def _straight_flight(
    name: str, start: list[float], velocity: list[float], steps: int
) -> MannedFlight:
    t = np.arange(steps)[:, None] * 0.1
    positions = np.asarray(start) + t * np.asarray(velocity)
    return MannedFlight(name, 0, positions, np.tile(velocity, (steps, 1)).astype(float))


def _head_on(duration: float = 80.0) -> AirspaceScenario:
    """One UAV east at 20 m/s and a manned aircraft west at 50 m/s, on one line."""
    route = np.array([[500.0, 3000.0, 100.0], [5500.0, 3000.0, 100.0]])
    steps = round(duration / 0.1) + 1
    flight = _straight_flight("manned-head-on", [4000.0, 3000.0, 100.0], [-50.0, 0.0, 0.0], steps)
    return AirspaceScenario(6000.0, duration, (UavMission(route, 20.0),), (flight,))


def test_drawn_scenarios_repeat_and_keep_the_manned_slots_filled() -> None:
    a = generate_scenario(3, 2, 4.0, 300.0, seed=5)
    b = generate_scenario(3, 2, 4.0, 300.0, seed=5)
    assert [f.name for f in a.manned] == [f.name for f in b.manned]
    np.testing.assert_array_equal(a.manned[-1].positions, b.manned[-1].positions)
    # Two slots: exactly two manned aircraft at every step, not counting the arrivals'
    # lead-ins (which overlap the aircraft they replace).
    present = np.zeros(a.steps, dtype=int)
    for flight in a.manned:
        lead = _lead_steps(flight)
        present[flight.start_step + lead : min(flight.end_step, a.steps)] += 1
    assert np.all(present == 2)
    starts = np.array([u.waypoints[0] for u in a.uavs])
    gaps = np.linalg.norm(starts[:, None, :2] - starts[None, :, :2], axis=-1)
    assert np.min(gaps[np.triu_indices(3, 1)]) >= 500.0
    for uav in a.uavs:  # inside the area, at one height in the sUAS band
        assert np.all((uav.waypoints[:, :2] >= 0) & (uav.waypoints[:, :2] <= 4000.0))
        assert 30.0 < uav.waypoints[0, 2] < 122.0
    # Arrivals fly 3 km straight and level to the edge first (seen from a UAV's sensor
    # range, not appearing beside it); the drawn track starts on the edge.
    arrivals = [f for f in a.manned if f.start_step + _lead_steps(f) > 0]
    assert arrivals
    for flight in arrivals:
        lead = _lead_steps(flight)
        assert lead > 0
        edge = flight.positions[lead, :2]
        assert np.isclose(min(*edge, *(4000.0 - edge)), 0.0, atol=1e-6)
        travelled = np.linalg.norm(flight.positions[lead] - flight.positions[0])
        if flight.start_step > 0:  # (a lead-in is cut at the run's start)
            assert travelled == pytest.approx(3000.0, abs=10.0)
        np.testing.assert_allclose(flight.positions[:lead, 2], flight.positions[lead, 2])


def _lead_steps(flight: MannedFlight, area: float = 4000.0) -> int:
    """Steps of a flight's lead-in: those before it first reaches the area (its edge)."""
    xy = flight.positions[:, :2]
    on = np.flatnonzero(np.all((xy >= -1e-6) & (xy <= area + 1e-6), axis=1))
    return int(on[0]) if len(on) else len(xy)


def test_events_count_after_the_monitors_warm_up() -> None:
    # A manned aircraft 300 m ahead, head-on: the NMAC comes 4 s in, before any monitor
    # has the 10 s of history for its first assessment.
    route = np.array([[500.0, 3000.0, 100.0], [5500.0, 3000.0, 100.0]])
    flight = _straight_flight("manned-close", [800.0, 3000.0, 100.0], [-50.0, 0.0, 0.0], 301)
    scenario = AirspaceScenario(6000.0, 30.0, (UavMission(route, 20.0),), (flight,))
    counted = fly_airspace(scenario, "none", AirspaceSettings(warmup_s=0.0))
    warm = fly_airspace(scenario, "none")
    assert sum(p.nmac for p in counted.pairs.values()) == 1
    assert sum(p.nmac for p in warm.pairs.values()) == 0
    assert warm.flight_hours == pytest.approx(20.0 / 3600)
    with pytest.raises(MuasInputError, match="warm-up"):
        fly_airspace(scenario, "none", AirspaceSettings(warmup_s=30.0))


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: AirspaceSettings(warmup_s=-1.0), "warm-up must be >= 0"),
        (lambda: AirspaceSettings(plan_threads=0), "plan threads must be >= 1"),
        (lambda: generate_scenario(3, 2, 4.0, 60.0, entry_lead_m=-5.0), "lead-in must be >= 0"),
    ],
)
def test_bad_airspace_settings_are_refused(make: Any, message: str) -> None:
    with pytest.raises(MuasInputError, match=message):
        make()


def test_all_routes_at_once_equal_each_route() -> None:
    scenario = generate_scenario(4, 0, 3.0, 200.0, seed=2)
    routes = _Routes(scenario)
    times = np.array([0.0, 13.3, 77.0, 150.0, 199.9])
    many = routes.states(times)
    for i, uav in enumerate(scenario.uavs):
        single = WaypointRoute(uav.waypoints, uav.speed_mps).states(times)
        np.testing.assert_allclose(many[i], single, atol=1e-9)


def test_mvp_resolves_a_head_on_conflict_to_the_protected_zone() -> None:
    # BlueSky's detection and MVP on a head-on pair 1 km apart: the commanded velocity
    # moves the closest approach out to about the protected radius against an intruder
    # that keeps its course (MVP sizes each aircraft's share for the full intrusion; its
    # head-on rule takes the miss as 10 m, so one aircraft alone reaches 0.92 R here).
    settings = ResolverSettings()
    mvp = MvpResolver(DEFAULT, settings)
    own = np.array([0.0, 0.0, 100.0, 20.0, 0.0, 0.0])
    intruder = np.array([[1000.0, 5.0, 100.0, -50.0, 0.0, 0.0]])
    command, conflict = mvp.resolve(own, intruder)
    assert conflict
    assert command is not None
    relative_p = intruder[0, :2] - own[:2]
    relative_v = intruder[0, 3:5] - command[:2]
    t_cpa = -float(relative_p @ relative_v) / float(relative_v @ relative_v)
    miss = float(np.linalg.norm(relative_p + t_cpa * relative_v))
    assert 0.9 * settings.protected_radius_m <= miss <= 1.1 * settings.protected_radius_m, miss
    # A pair that passes 1 km apart, or meets beyond the 20 s look-ahead, is no conflict.
    far = intruder.copy()
    far[0, 1] = 1000.0
    assert mvp.resolve(own, far) == (None, False)
    late = intruder.copy()
    late[0, 0] = 2000.0  # closest approach 28.6 s ahead
    assert mvp.resolve(own, late) == (None, False)


def test_orca_takes_its_half_of_a_head_on_conflict() -> None:
    # ORCA assumes the other agent takes half the avoidance: against an intruder that keeps
    # its course the UAV's new velocity opens about half of the protected radius.
    settings = ResolverSettings()
    orca = OrcaResolver(DEFAULT, settings)
    own = np.array([0.0, 0.0, 100.0, 20.0, 0.0, 0.0])
    intruder = np.array([[1000.0, 5.0, 100.0, -50.0, 0.0, 0.0]])
    command, changed = orca.resolve(own, intruder, own[3:6])
    assert changed
    assert command is not None
    relative_p = intruder[0, :2] - own[:2]
    relative_v = intruder[0, 3:5] - command[:2]
    t_cpa = -float(relative_p @ relative_v) / float(relative_v @ relative_v)
    miss = float(np.linalg.norm(relative_p + t_cpa * relative_v))
    assert 0.4 * settings.protected_radius_m < miss < settings.protected_radius_m, miss
    # An aircraft far above the UAV's band is not an ORCA neighbour.
    high = intruder.copy()
    high[0, 2] = 400.0
    assert orca.resolve(own, high, own[3:6]) == (None, False)


@pytest.mark.parametrize("method", ["risk-mpc", "mvp", "orca"])
def test_every_method_resolves_a_head_on_collision_course(method: str) -> None:
    scenario = _head_on()
    unmitigated = fly_airspace(scenario, "none")
    pair = ("uav-000", "manned-head-on")
    assert unmitigated.pairs[pair].nmac == 1
    assert unmitigated.pairs[pair].min_distance_m < 20.0
    result = fly_airspace(scenario, method)
    events = result.pairs[pair]
    assert events.nmac == 0, (method, events)
    assert events.min_horizontal_m > 120.0
    assert result.summary()["alerts"] >= 1


def test_the_same_seed_gives_the_same_run() -> None:
    scenario = generate_scenario(3, 2, 3.0, 40.0, seed=1)
    a = fly_airspace(scenario, "risk-mpc").summary()
    b = fly_airspace(scenario, "risk-mpc").summary()
    for key in ("wall_s", "real_time_factor", "median_step_ms", "max_step_ms"):
        a.pop(key), b.pop(key)
    assert a == b


def test_plans_solved_side_by_side_are_the_same_plans() -> None:
    scenario = generate_scenario(12, 6, 3.0, 25.0, seed=4)
    one = fly_airspace(scenario, "risk-mpc")
    two = fly_airspace(scenario, "risk-mpc", AirspaceSettings(plan_threads=2))
    assert one.plans > 20  # several UAVs plan at the same assessments
    np.testing.assert_array_equal(one.uav_positions, two.uav_positions)
    assert (one.alerts, one.plans, one.plan_failures) == (two.alerts, two.plans, two.plan_failures)


def _crossing_uavs() -> AirspaceScenario:
    """Two UAVs crossing at right angles, meeting at (3000, 3000) at t ≈ 100 s."""
    east = np.array([[1000.0, 3000.0, 100.0], [5500.0, 3000.0, 100.0]])
    north = np.array([[3000.0, 1000.0, 100.0], [3000.0, 5500.0, 100.0]])
    return AirspaceScenario(6000.0, 130.0, (UavMission(east, 20.0), UavMission(north, 20.0)), ())


def test_between_uavs_the_right_hand_rule_lets_one_stand_on() -> None:
    # The north-bound UAV comes from the east-bound one's right: the east-bound gives way
    # under both rules; under the right-hand rule the north-bound keeps its route.
    scenario = _crossing_uavs()
    none = fly_airspace(scenario, "none")
    assert none.pairs[("uav-000", "uav-001")].nmac == 1
    deviation = {}
    for rule in ("cooperative", "right-hand"):
        result = fly_airspace(scenario, "risk-mpc", AirspaceSettings(uav_rule=rule))  # type: ignore[arg-type]
        assert result.pairs[("uav-000", "uav-001")].nmac == 0, rule
        offset = np.linalg.norm(result.uav_positions - result.nominal_positions, axis=-1)
        deviation[rule] = offset.max(axis=0)  # per UAV
    assert deviation["right-hand"][0] > 50.0  # the give-way UAV manoeuvres
    assert deviation["right-hand"][1] < 0.5 * deviation["cooperative"][1]


def test_poisson_and_rate_ratio_intervals() -> None:
    low, high = poisson_interval(0, 10.0)
    assert low == 0.0
    assert high == pytest.approx(0.3689, abs=1e-3)  # 3.689 / 10 h: the exact 95 % bound
    low, high = poisson_interval(10, 1.0)
    assert (low, high) == pytest.approx((4.795, 18.39), abs=1e-2)
    ratio, low, high = rate_ratio(1, 20)
    assert ratio == pytest.approx(0.05)
    assert low < 0.05 < high < 0.35
    assert math.isnan(rate_ratio(0, 0)[1])


GOOD = """
[airspace]
area_km = 6
duration_s = 60
seed = 3

[[uav]]
speed_mps = 20
waypoints = [[500, 3000, 100], [5500, 3000, 100]]

[[uav]]
speed_mps = 22
waypoints = [[3000, 500, 110], [3000, 5500, 110]]

[manned]
count = 2
"""


def test_a_scenario_file_flies_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "air.toml"
    path.write_text(GOOD)
    scenario, _ = load_airspace_scenario(path)
    assert len(scenario.uavs) == 2
    assert len({f.start_step for f in scenario.manned if f.start_step == 0}) == 1
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(
            [
                "airspace",
                "--scenario",
                str(path),
                "--methods",
                "none,risk-mpc",
                "--jobs",
                "1",
                "--out",
                str(out),
            ]
        )
    assert exit_info.value.code == 0
    table = pd.read_csv(out / "airspace.csv")
    assert table["method"].tolist() == ["none", "risk-mpc"]
    # Two UAVs for 60 s, less the monitors' 10 s warm-up.
    assert table["flight_hours"].tolist() == pytest.approx([2 * 50 / 3600] * 2)
    pairs = pd.read_parquet(out / "pairs.parquet")
    assert set(pairs["method"]) <= {"none", "risk-mpc"}
    assert (out / "trajectories-risk-mpc.parquet").exists()
    assert "| none |" in (out / "airspace.md").read_text()
    # The same command resumes from the checkpoint (nothing flown again); other settings
    # on the same folder are refused.
    command = [
        "airspace",
        "--scenario",
        str(path),
        "--methods",
        "none,risk-mpc",
        "--jobs",
        "1",
        "--out",
        str(out),
    ]
    with pytest.raises(SystemExit) as exit_info:
        main(command)
    assert exit_info.value.code == 0
    assert "resuming: 2 run(s) already done, 0 to fly" in capsys.readouterr().err
    pd.testing.assert_frame_equal(pd.read_csv(out / "airspace.csv"), table)
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--noise", "1"])
    assert exit_info.value.code == 2
    assert "holds an airspace campaign with other settings" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[[3000, 500, 110]", "[[520, 3000, 100]"), "start 20 m apart"),
        (("[5500, 3000, 100]]", "[6500, 3000, 100]]"), "waypoint 1 .* is outside the 6000 m area"),
        (("[manned]", "[wind]"), "unknown section \\[wind\\]"),
    ],
)
def test_bad_scenario_files_exit_2_with_one_line(
    tmp_path: Path, change: tuple[str, str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(*change, 1))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["airspace", "--scenario", str(path), "--out", str(out)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert pytest.importorskip("re").search(message, err[0]), err[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rule", "left-hand"], "unknown UAV rule 'left-hand'"),
        (["--methods", "none,tcas"], "unknown airspace method 'tcas'"),
        (["--uavs", "0"], "--uavs must be at least 1"),
    ],
)
def test_bad_options_exit_2(
    tmp_path: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["airspace", *args, "--duration", "20", "--out", str(out)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_overlapping_starts_are_refused() -> None:
    route = np.array([[500.0, 500.0, 100.0], [900.0, 500.0, 100.0]])
    twin = UavMission(route + np.array([30.0, 0.0, 0.0]), 20.0)
    with pytest.raises(MuasInputError, match="UAV 0 and UAV 1 start 30 m apart"):
        AirspaceScenario(2000.0, 10.0, (UavMission(route, 20.0), twin), ()).check()


@pytest.mark.slow
def test_ray_flies_the_same_airspace_rows_as_the_local_pool(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    path = tmp_path / "air.toml"
    path.write_text(GOOD)
    tables = {}
    for executor in ("local", "ray"):
        out = tmp_path / executor
        with pytest.raises(SystemExit) as exit_info:
            main(
                [
                    "airspace",
                    "--scenario",
                    str(path),
                    "--methods",
                    "none,mvp",
                    "--jobs",
                    "1",
                    "--executor",
                    executor,
                    "--out",
                    str(out),
                ]
            )
        assert exit_info.value.code == 0
        runs = pd.read_csv(out / "runs.csv")
        tables[executor] = runs.drop(
            columns=["wall_s", "real_time_factor", "median_step_ms", "max_step_ms"]
        )
    pd.testing.assert_frame_equal(tables["local"], tables["ray"])


def test_long_routes_in_a_small_area_are_drawn() -> None:
    # A waypoint in a corner leaves no room for a turn of at most 90°: the route still
    # goes on (any turn after 200 tries) and most turns stay within 90°.
    scenario = generate_scenario(3, 0, 1.0, 3600.0, seed=0)
    for uav in scenario.uavs:
        legs = np.diff(uav.waypoints[:, :2], axis=0)
        assert np.linalg.norm(legs, axis=1).sum() >= uav.speed_mps * 3600.0
        gentle = np.einsum("ij,ij->i", legs[1:], legs[:-1]) >= 0
        assert gentle.mean() > 0.8


def test_real_adsb_traffic_is_replayed_as_the_manned_aircraft(
    adsb_dir: Path, tmp_path: Path
) -> None:
    # A real OpenSky sample (a Rega helicopter over Zurich): its flights, resampled to
    # 0.1 s and moved to the area's centre, are the manned traffic of an airspace run.
    from muas.data import import_state_vectors, write_table
    from muas.simulation.airspace_campaign import TrafficSpec

    table, _ = import_state_vectors([adsb_dir / "rega_zh.json.gz"])
    path = write_table(table, tmp_path / "rega.parquet")
    spec = TrafficSpec(n_uavs=3, area_km=6.0, duration_s=90.0, manned_table=str(path))
    scenario = spec.draw(0)
    assert scenario.manned
    first = scenario.manned[0]
    assert first.name.startswith("manned-")
    # The flight is the table's track moved (not reshaped): at the table's own sample
    # times its offsets from the start equal the table's.
    track = table.trajectory(first.name.removeprefix("manned-"))
    t = track["t"].to_numpy() - table.frame["t"].min()
    inside = (t >= first.start_step * 0.1) & (t <= (first.end_step - 1) * 0.1)
    k = np.round(t[inside] / 0.1).astype(int) - first.start_step
    offsets = first.positions[k] - first.positions[k[0]]
    expected = track[["x", "y", "z"]].to_numpy()[inside]
    np.testing.assert_allclose(offsets, expected - expected[0], atol=1e-6)
    # The traffic's extent is centred on the area.
    every = np.concatenate([f.positions for f in scenario.manned])
    centre = (every[:, :2].min(axis=0) + every[:, :2].max(axis=0)) / 2
    np.testing.assert_allclose(centre, [3000.0, 3000.0], atol=50.0)
    result = fly_airspace(scenario, "none")
    assert result.flight_hours == pytest.approx(3 * (90 - 10) / 3600)  # less the warm-up
