"""ADS-B import on real OpenSky samples and on broken feeds."""

from __future__ import annotations

import gzip
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.data import (
    AdsbImportSettings,
    AdsbInputError,
    GeodeticOrigin,
    import_state_vectors,
    read_table,
    write_table,
)
from muas.data.adsb import reject_jumps
from muas.data.adsb_read import epoch_seconds, read_state_vectors
from muas.data.geo import enu_to_geodetic
from muas.data.windows import make_windows
from muas.errors import MuasInputError

SAMPLES = ["rega_zh", "rega_sg", "belevingsvlucht", "ajaccio", "alpi_italiane"]


@pytest.mark.parametrize("name", SAMPLES)
def test_real_flights_become_valid_tables(adsb_dir: Path, name: str, tmp_path: Path) -> None:
    table, summary = import_state_vectors([adsb_dir / f"{name}.json.gz"])
    back = read_table(write_table(table, tmp_path / "out.parquet"))  # validates again
    assert back.n_trajectories == summary.trajectories >= 1
    for _, rows in back.groups():
        steps = np.diff(rows["t"].to_numpy())
        np.testing.assert_allclose(steps, 1.0, atol=1e-6)  # resampled to --dt
        assert rows["t"].iloc[-1] - rows["t"].iloc[0] >= 30.0
        positions = rows[["x", "y", "z"]].to_numpy()
        speed_from_positions = np.linalg.norm(np.diff(positions, axis=0), axis=1) / steps
        assert speed_from_positions.max() < 400.0  # no impossible jump survives
        reported = np.linalg.norm(rows[["vx", "vy"]].to_numpy(), axis=1)
        assert reported.max() < 300.0
    assert back.metadata["dt_s"] == 1.0
    assert back.origin is not None


def test_drop_counts_on_real_flights(adsb_dir: Path) -> None:
    # Regression figures for these files; each count was inspected by hand.
    # Without bridging (the import of earlier versions), as then:
    unbridged = AdsbImportSettings(bridge_gap_s=0.0)
    _, zurich = import_state_vectors([adsb_dir / "rega_zh.json.gz"], unbridged)
    assert zurich.rows_read == 339
    assert dict(zurich.dropped) == {"stale position (repeated while moving)": 3}
    assert zurich.trajectories == 1
    _, tour = import_state_vectors([adsb_dir / "belevingsvlucht.json.gz"], unbridged)
    assert tour.rows_read == 16_005
    assert tour.dropped["impossible jump (speed beyond limits)"] == 179
    assert tour.dropped["stale position (repeated while moving)"] == 360
    _, gallen = import_state_vectors([adsb_dir / "rega_sg.json.gz"], unbridged)
    assert gallen.dropped["stale position (repeated while moving)"] == 126
    assert gallen.pieces_too_short == 19
    assert (tour.trajectories, tour.gap_splits) == (90, 112)


def test_bridging_keeps_real_flights_whole(adsb_dir: Path) -> None:
    # The same feeds with the default 20 s bridge: the stale positions and missing
    # reports are interpolated across, and far more history survives.
    path = adsb_dir / "rega_sg.json.gz"
    old, old_summary = import_state_vectors([path], AdsbImportSettings(bridge_gap_s=0.0))
    new, summary = import_state_vectors([path])
    assert summary.dropped == old_summary.dropped  # the same reports are distrusted
    assert (old_summary.pieces_too_short, summary.pieces_too_short) == (19, 0)
    assert summary.gap_splits == 1  # the one gap longer than 20 s (on the ground)
    assert len(make_windows(old)) == 923
    assert len(make_windows(new)) == 1_092
    assert summary.interpolated_rows == int(new.frame["interpolated"].sum()) == 196
    assert "interpolated" not in old.frame.columns
    assert any("bridged 61 gaps" in line for line in summary.lines())


def _turning_feed(seconds: int = 300) -> pd.DataFrame:
    """A 1 Hz feed of an aircraft at 60 m/s in a standard-rate (3 °/s) left turn."""
    t = np.arange(float(seconds))
    omega, speed = np.radians(3.0), 60.0
    radius = speed / omega
    heading = omega * t  # track angle from north, counter-clockwise here (left turn)
    east = -radius * (1 - np.cos(heading))
    north = radius * np.sin(heading)
    up = 1000.0 + 2.0 * t
    origin = GeodeticOrigin(47.0, 8.0, 0.0)
    geodetic = enu_to_geodetic(np.column_stack([east, north, up]), origin)
    velocity_east, velocity_north = -speed * np.sin(heading), speed * np.cos(heading)
    return pd.DataFrame(
        {
            "timestamp": 1.6e9 + t,
            "icao24": "abc123",
            "callsign": "TEST1",
            "latitude": geodetic[:, 0],
            "longitude": geodetic[:, 1],
            "altitude": geodetic[:, 2] / 0.3048,
            "groundspeed": speed / 0.514444,
            "track": np.degrees(np.arctan2(velocity_east, velocity_north)) % 360,
            "vertical_rate": 2.0 / 0.3048 * 60,
        }
    )


_ORIGIN = AdsbImportSettings(origin=GeodeticOrigin(47.0, 8.0, 0.0))


def test_a_short_gap_is_bridged_and_marked() -> None:
    feed = _turning_feed()
    truth, _ = import_state_vectors([feed], _ORIGIN)
    gapped = feed.drop(index=range(100, 104))  # reports at 99 s and 104 s: a 5 s gap
    table, summary = import_state_vectors([gapped], _ORIGIN)
    assert table.n_trajectories == 1
    rows = table.frame
    np.testing.assert_array_equal(rows.loc[rows["interpolated"], "t"], [100, 101, 102, 103])
    assert summary.bridged_gaps == 1
    assert summary.interpolated_rows == 4
    # On the arc (Hermite through the reported velocities), not on its chord.
    error = np.linalg.norm(rows[["x", "y", "z"]].to_numpy() - truth.frame[["x", "y", "z"]], axis=1)
    assert error.max() < 0.5
    # The earlier rule splits a 5 s gap at 1 Hz.
    old, _ = import_state_vectors([gapped], replace(_ORIGIN, bridge_gap_s=0.0))
    assert old.n_trajectories == 2


def test_a_long_gap_is_still_split() -> None:
    feed = _turning_feed()
    table, summary = import_state_vectors([feed.drop(index=range(100, 159))], _ORIGIN)
    assert table.n_trajectories == 2  # 60 s between reports: longer than the 20 s bridge
    assert summary.gap_splits == 1
    assert not table.frame["interpolated"].any()


def test_stale_positions_are_replaced_by_interpolation() -> None:
    feed = _turning_feed()
    truth, _ = import_state_vectors([feed], _ORIGIN)
    stale = feed.copy()
    stale.loc[200:207, ["latitude", "longitude"]] = stale.loc[199, ["latitude", "longitude"]].values
    table, summary = import_state_vectors([stale], _ORIGIN)
    assert summary.dropped["stale position (repeated while moving)"] == 8
    assert table.n_trajectories == 1
    rows = table.frame.set_index("t")
    assert rows.loc[200.0:207.0, "interpolated"].all()
    error = np.linalg.norm(rows[["x", "y", "z"]].to_numpy() - truth.frame[["x", "y", "z"]], axis=1)
    assert error.max() < 2.0  # not frozen at the stale position (60 m/s: 480 m off by the end)


def test_bridge_setting_is_checked() -> None:
    with pytest.raises(MuasInputError, match="bridge_gap_s must be"):
        AdsbImportSettings(bridge_gap_s=-1.0)


def test_reported_velocity_agrees_with_positions(adsb_dir: Path) -> None:
    # Checks the units: knots, degrees clockwise from north, ft/min.
    table, _ = import_state_vectors([adsb_dir / "rega_zh.json.gz"])
    rows = table.frame
    from_positions = np.gradient(rows[["x", "y", "z"]].to_numpy(), rows["t"].to_numpy(), axis=0)
    reported = rows[["vx", "vy", "vz"]].to_numpy()
    error = np.median(np.abs(from_positions - reported), axis=0)
    assert error[0] < 3.0  # m/s, east
    assert error[1] < 3.0  # m/s, north
    assert error[2] < 2.0  # m/s, vertical


def test_altitude_in_feet_becomes_metres(adsb_dir: Path) -> None:
    raw = read_state_vectors(adsb_dir / "rega_zh.json.gz")
    first = raw.iloc[0]
    origin = GeodeticOrigin(float(first["latitude"]), float(first["longitude"]), 0.0)
    table, _ = import_state_vectors([raw], AdsbImportSettings(origin=origin))
    row = table.frame.iloc[0]
    assert row["z"] == pytest.approx(first["altitude"] * 0.3048, abs=1.0)
    assert abs(row["x"]) < 50
    assert abs(row["y"]) < 50


def test_every_file_format_gives_the_same_table(adsb_dir: Path, tmp_path: Path) -> None:
    raw = read_state_vectors(adsb_dir / "rega_zh.json.gz")
    raw.to_csv(tmp_path / "s.csv", index=False)
    raw.to_csv(tmp_path / "s.csv.gz", index=False)
    raw.to_parquet(tmp_path / "s.parquet")
    raw.to_json(tmp_path / "s.jsonl", orient="records", lines=True)
    reference, _ = import_state_vectors([adsb_dir / "rega_zh.json.gz"])
    for name in ("s.csv", "s.csv.gz", "s.parquet", "s.jsonl"):
        table, _ = import_state_vectors([tmp_path / name])
        pd.testing.assert_frame_equal(table.frame, reference.frame, check_exact=False, rtol=1e-9)


def test_traffic_like_objects_and_datetime_stamps(adsb_dir: Path) -> None:
    raw = read_state_vectors(adsb_dir / "rega_zh.json.gz")
    reference, _ = import_state_vectors([raw])

    class Flight:  # what traffic.core.Flight exposes: a .data DataFrame
        def __init__(self, data: pd.DataFrame) -> None:
            self.data = data

    as_datetimes = raw.assign(timestamp=pd.to_datetime(raw["timestamp"], unit="ms", utc=True))
    table, _ = import_state_vectors([Flight(as_datetimes)])
    pd.testing.assert_frame_equal(table.frame, reference.frame)
    as_text = raw.assign(timestamp=as_datetimes["timestamp"].dt.strftime("%Y-%m-%dT%H:%M:%SZ"))
    table, _ = import_state_vectors([as_text])
    pd.testing.assert_frame_equal(table.frame, reference.frame)


def test_garbage_rows_are_dropped_and_counted(adsb_dir: Path) -> None:
    raw = read_state_vectors(adsb_dir / "rega_zh.json.gz")
    broken = raw.copy()
    broken.loc[10, "latitude"] = 95.0
    broken.loc[11, "longitude"] = np.nan
    broken.loc[12, "altitude"] = 99_999.0
    broken.loc[13, "timestamp"] = None
    broken.loc[14, "icao24"] = None
    broken.loc[200, "latitude"] += 0.5  # a 55 km spoofed jump for one sample
    _, summary = import_state_vectors([broken])
    assert summary.dropped["latitude missing or beyond ±90°"] == 1
    assert summary.dropped["longitude missing or beyond ±180°"] == 1
    assert summary.dropped["altitude missing or outside [-2000, 60000] ft"] == 1
    assert summary.dropped["time stamp missing or unreadable"] == 1
    assert summary.dropped["icao24 missing"] == 1
    assert summary.dropped["impossible jump (speed beyond limits)"] == 1
    assert summary.trajectories == 1


def test_time_error_splits_the_track(adsb_dir: Path) -> None:
    raw = read_state_vectors(adsb_dir / "rega_zh.json.gz")
    shifted = raw.copy()
    shifted.loc[150:160, "timestamp"] += 3_600_000  # one hour late, in milliseconds
    _, summary = import_state_vectors([shifted], AdsbImportSettings(bridge_gap_s=0.0))
    assert summary.gap_splits == 2
    assert summary.pieces_too_short == 1  # the 11 late samples
    assert summary.trajectories == 2
    # Bridged, the 11 s hole they leave is interpolated across: the flight stays whole.
    _, summary = import_state_vectors([shifted])
    assert summary.gap_splits == 1
    assert summary.pieces_too_short == 1
    assert summary.trajectories == 1
    assert summary.interpolated_rows == 11 + 3  # the hole, and the 3 stale positions


def test_reject_jumps_confirms_a_real_discontinuity() -> None:
    t = np.arange(20.0)
    enu = np.column_stack([50.0 * t, np.zeros(20), np.full(20, 500.0)])
    enu[10:, 0] += 100_000.0  # the track continues 100 km away: a time/position reset
    keep, split = reject_jumps(t, enu, 400.0, 120.0, confirm_samples=5)
    assert keep.all()
    assert np.flatnonzero(split).tolist() == [10]


def test_unreadable_inputs(tmp_path: Path, adsb_dir: Path) -> None:
    truncated = tmp_path / "cut.json.gz"
    truncated.write_bytes((adsb_dir / "rega_zh.json.gz").read_bytes()[:4000])
    with pytest.raises(AdsbInputError, match=r"cut\.json\.gz: cannot read"):
        import_state_vectors([truncated])
    not_json = tmp_path / "x.json"
    not_json.write_text("hello")
    with pytest.raises(AdsbInputError, match=r"x\.json: cannot read"):
        import_state_vectors([not_json])
    with gzip.open(tmp_path / "cols.json.gz", "wt") as handle:
        handle.write('[{"timestamp": 1, "lat": 2}]')
    with pytest.raises(AdsbInputError, match=r"missing ADS-B column\(s\) icao24, latitude"):
        import_state_vectors([tmp_path / "cols.json.gz"])
    (tmp_path / "x.txt").write_text("timestamp,icao24\n")
    with pytest.raises(AdsbInputError, match="unknown ADS-B format"):
        import_state_vectors([tmp_path / "x.txt"])


def test_the_reporting_step_is_recorded_and_a_coarse_feed_is_noted(adsb_dir: Path) -> None:
    ajaccio, coarse = import_state_vectors([adsb_dir / "ajaccio.json.gz"])
    assert ajaccio.metadata["report_step_s"] == pytest.approx(5.0, abs=0.5)
    note = coarse.coarse_note(1.0)
    assert note is not None
    assert "report every 5 s" in note
    assert "interpolation" in note
    zurich, fine = import_state_vectors([adsb_dir / "rega_zh.json.gz"])
    assert zurich.metadata["report_step_s"] == pytest.approx(1.0, abs=0.1)
    assert fine.coarse_note(1.0) is None
    # A coarser output step than the reports: nothing to note.
    assert coarse.coarse_note(5.0) is None


def test_coarse_feed_hint(adsb_dir: Path) -> None:
    settings = AdsbImportSettings(min_duration_s=100_000.0)
    with pytest.raises(AdsbInputError, match=r"no trajectory is left after cleaning"):
        import_state_vectors([adsb_dir / "ajaccio.json.gz"], settings)


@pytest.mark.parametrize("zone", ["UTC", None])
def test_arrow_timestamps_as_traffic_holds_them(zone: str | None) -> None:
    # traffic's Flight.data stores timestamp[ns, tz=UTC][pyarrow].
    import pyarrow as pa

    stamps = pd.Series(pd.to_datetime([1.7e9, 1.7e9 + 1], unit="s", utc=True))
    if zone is None:
        stamps = stamps.dt.tz_localize(None)
    arrow = stamps.astype(pd.ArrowDtype(pa.timestamp("ns", tz=zone)))
    np.testing.assert_allclose(epoch_seconds(arrow), [1.7e9, 1.7e9 + 1])


def test_epoch_seconds_units() -> None:
    seconds = pd.Series([1.7e9, 1.7e9 + 1])
    for scale in (1, 1e3, 1e6, 1e9):
        np.testing.assert_allclose(epoch_seconds(seconds * scale), seconds)
