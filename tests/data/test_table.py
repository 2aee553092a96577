"""The trajectory table: validation messages, round trips, metadata."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.data import GeodeticOrigin, TableError, TrajectoryTable, read_table, write_table
from muas.data.io import atomic_directory
from muas.data.table import sidecar_path, validate_frame
from tests.conftest import straight_frame


def test_valid_frame_is_grouped_and_typed(frame: pd.DataFrame) -> None:
    shuffled = frame.sample(frac=1.0, random_state=1)  # rows of trajectories interleaved
    # Interleaving breaks per-trajectory order, so sort by t within each first.
    shuffled = shuffled.sort_values("t", kind="stable")
    table = TrajectoryTable.from_frame(shuffled)
    assert table.n_trajectories == 2
    for _, rows in table.groups():
        assert np.all(np.diff(rows["t"].to_numpy()) > 0)
    assert table.frame["t"].dtype == np.float64
    assert table.positions("T1").shape == (20, 3)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda f: f.drop(columns="z"), r"missing required column\(s\) z"),
        (lambda f: f.iloc[0:0], "the table is empty"),
        (
            lambda f: f.assign(x=f["x"].where(f.index != 4, np.nan)),
            r"trajectory 'T0', row 5: column 'x' is nan",
        ),
        (
            lambda f: f.assign(y=f["y"].where(f.index != 21, np.inf)),
            r"trajectory 'T1', row 22: column 'y' is inf",
        ),
        (
            lambda f: f.assign(t=f["t"].where(f.index != 3, f["t"].iloc[2])),
            r"trajectory 'T0', row 4: duplicate t: t=1 s after t=1 s \(row 3\)",
        ),
        (
            lambda f: f.assign(t=f["t"].where(f.index != 3, 0.2)),
            r"trajectory 'T0', row 4: t is not increasing: t=0.2 s after t=1 s \(row 3\)",
        ),
        (
            lambda f: f.assign(x=f["x"].astype(object).where(f.index != 7, "abc")),
            r"trajectory 'T0', row 8: column 'x' holds 'abc', which is not a number",
        ),
        (lambda f: f.assign(z=True), "column 'z' holds booleans"),
        (lambda f: f.iloc[:21], r"trajectory 'T1', row 21: the trajectory has a single point"),
        (
            lambda f: f.assign(vx=1.0, vy=2.0),
            "velocity columns come as a set: found vx, vy but not vz",
        ),
        (lambda f: f.assign(role="pilot"), r"row 1: role 'pilot' is not one of manned, unmanned"),
        (
            lambda f: f.assign(traj_id=f["traj_id"].where(f.index != 2, None)),
            "row 3: traj_id is missing",
        ),
        (
            lambda f: f.assign(traj_id=f["traj_id"].where(f.index != 2, "  ")),
            "row 3: traj_id is empty",
        ),
    ],
)
def test_each_problem_has_its_message(frame: pd.DataFrame, mutate, message: str) -> None:
    with pytest.raises(TableError, match=message):
        validate_frame(mutate(frame), source="flights.csv")


def test_message_names_the_source(frame: pd.DataFrame) -> None:
    with pytest.raises(TableError, match=r"^flights\.csv: "):
        validate_frame(frame.drop(columns="x"), source="flights.csv")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_lossless(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(3)
    frame = straight_frame(3, 50, dt=0.1)
    # Awkward floats: full 17-digit mantissas must survive CSV.
    frame["x"] = frame["x"] + rng.normal(0, 1e-3, len(frame))
    frame["vx"], frame["vy"], frame["vz"] = rng.normal(size=(3, len(frame)))
    frame["risk"] = rng.random(len(frame))  # extra columns are carried
    origin = GeodeticOrigin(47.3, 8.5, 410.0)
    table = TrajectoryTable.from_frame(frame, origin, {"dt_s": 0.1})
    path = write_table(table, tmp_path / f"table{suffix}")
    back = read_table(path)
    pd.testing.assert_frame_equal(back.frame, table.frame)
    assert back.origin == origin
    assert back.metadata == {"dt_s": 0.1}


def test_csv_to_parquet_to_csv(tmp_path: Path) -> None:
    table = TrajectoryTable.from_frame(straight_frame(), GeodeticOrigin(1.0, 2.0, 3.0))
    first = read_table(write_table(table, tmp_path / "a.csv"))
    second = read_table(write_table(first, tmp_path / "b.parquet"))
    third = read_table(write_table(second, tmp_path / "c.csv"))
    pd.testing.assert_frame_equal(third.frame, table.frame)
    assert third.origin == table.origin
    assert sidecar_path(tmp_path / "c.csv").is_file()


def test_bad_file_messages(tmp_path: Path) -> None:
    with pytest.raises(TableError, match=r"no such file"):
        read_table(tmp_path / "missing.parquet")
    with pytest.raises(TableError, match=r"unknown table format '\.txt'"):
        read_table(tmp_path / "x.txt")
    garbage = tmp_path / "garbage.parquet"
    garbage.write_bytes(b"not parquet at all")
    with pytest.raises(TableError, match=r"garbage\.parquet: cannot read as parquet"):
        read_table(garbage)
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("traj_id,t,x,y,z\nA,0,0,0,0\nA,1,1,1\nA,2,2,2,2,9\n")
    with pytest.raises(TableError, match=r"bad\.csv: cannot read as csv"):
        read_table(bad_csv)


def test_csv_row_numbers_match_the_file(tmp_path: Path) -> None:
    path = tmp_path / "rows.csv"
    path.write_text("traj_id,t,x,y,z\nA,0,0,0,0\nA,1,1,1,1\nA,2,2,,2\n")
    with pytest.raises(TableError, match=r"rows\.csv: trajectory 'A', row 3: column 'y' is nan"):
        read_table(path)


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    table = TrajectoryTable.from_frame(straight_frame())
    target = tmp_path / "out.parquet"
    bad = table.frame.assign(x=object())  # pyarrow cannot convert this column
    broken = TrajectoryTable(bad)
    with pytest.raises(Exception):  # noqa: B017, PT011 - pyarrow's own error type
        write_table(broken, target)
    assert list(tmp_path.iterdir()) == []


def test_unknown_trajectory_is_named(frame: pd.DataFrame) -> None:
    table = TrajectoryTable.from_frame(frame)
    with pytest.raises(TableError, match=r"unknown trajectory id 'nope' \(the table has T0, T1\)"):
        table.trajectory("nope")


def test_numeric_ids_become_strings() -> None:
    frame = straight_frame().assign(traj_id=lambda f: (f["traj_id"] == "T1").astype(int))
    table = TrajectoryTable.from_frame(frame)
    assert table.traj_ids == ["0", "1"]


def test_written_files_get_the_ordinary_mode(tmp_path: Path) -> None:
    # Atomic writes go through a private temporary file; the result must not stay private.
    path = write_table(TrajectoryTable.from_frame(straight_frame()), tmp_path / "t.parquet")
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_output_folders_get_the_ordinary_mode(tmp_path: Path) -> None:
    with atomic_directory(tmp_path / "out", "marker.txt") as folder:
        (folder / "marker.txt").write_text("x")
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o777 & ~umask
