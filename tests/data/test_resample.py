"""Resampling, gap splitting, velocities."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from muas.data import TableError, TrajectoryTable, resample_table, split_at_gaps, with_velocities
from muas.data.resample import hermite_bridge, median_step
from tests.conftest import straight_frame


def test_resampling_a_straight_line_is_exact() -> None:
    table = TrajectoryTable.from_frame(straight_frame(2, 41, dt=0.1))
    coarse = resample_table(table, 1.0)
    rows = coarse.trajectory("T1")
    np.testing.assert_allclose(rows["t"], np.arange(5.0))
    np.testing.assert_allclose(rows["x"], 10.0 + 30.0 * rows["t"])
    assert (rows["maneuver"] == "level").all()
    assert median_step(coarse) == pytest.approx(1.0)


def test_grid_is_aligned_to_multiples_of_the_step() -> None:
    frame = straight_frame(1, 30, dt=0.1).assign(t=lambda f: f["t"] + 0.35)
    rows = resample_table(TrajectoryTable.from_frame(frame), 0.5).frame
    np.testing.assert_allclose(rows["t"], [0.5, 1.0, 1.5, 2.0, 2.5, 3.0])


def test_gap_is_reported_or_split() -> None:
    frame = straight_frame(1, 20, dt=1.0)
    frame = frame[(frame["t"] < 5) | (frame["t"] > 12)]
    table = TrajectoryTable.from_frame(frame)
    with pytest.raises(TableError, match=r"trajectory 'T0': gap of 9 s after t=4 s"):
        resample_table(table, 1.0, max_gap_s=3.0)
    pieces = split_at_gaps(table, max_gap_s=3.0)
    assert pieces.traj_ids == ["T0", "T0.1"]
    assert len(pieces.trajectory("T0.1")) == 7


def test_velocities_from_positions() -> None:
    t = np.linspace(0, 10, 101)
    frame = pd.DataFrame({"traj_id": "A", "t": t, "x": 3 * t, "y": t**2, "z": 100 - 2 * t})
    table = with_velocities(TrajectoryTable.from_frame(frame))
    np.testing.assert_allclose(table.frame["vx"], 3.0)
    np.testing.assert_allclose(table.frame["vy"], 2 * t, atol=1e-9)  # 2nd order: exact on t^2
    np.testing.assert_allclose(table.frame["vz"], -2.0)


def test_too_short_for_the_step() -> None:
    table = TrajectoryTable.from_frame(straight_frame(1, 5, dt=0.1))
    with pytest.raises(TableError, match="less than two steps of 1 s"):
        resample_table(table, 1.0)


def test_hermite_bridge_follows_a_turn() -> None:
    # 20 s of a standard-rate turn at 60 m/s: the chord cuts 154 m inside the arc.
    omega, speed = np.radians(3.0), 60.0
    radius = speed / omega
    t = np.linspace(0.0, 20.0, 41)
    arc = radius * np.column_stack([np.sin(omega * t), 1 - np.cos(omega * t)])
    velocity = speed * np.column_stack([np.cos(omega * t), np.sin(omega * t)])
    positions, velocities = hermite_bridge(0.0, 20.0, arc[0], arc[-1], velocity[0], velocity[-1], t)
    bound = speed * omega**3 * 20.0**4 / 384  # the cubic Hermite error bound, 3.6 m
    assert np.linalg.norm(positions - arc, axis=1).max() <= bound
    np.testing.assert_allclose(positions[[0, -1]], arc[[0, -1]], atol=1e-9)
    np.testing.assert_allclose(velocities[[0, -1]], velocity[[0, -1]], atol=1e-9)
    chord = arc[0] + (t / 20.0)[:, None] * (arc[-1] - arc[0])
    assert np.linalg.norm(chord - arc, axis=1).max() > 150.0


def test_flag_columns_stay_flags_when_resampled() -> None:
    frame = straight_frame(1, 11, dt=1.0).assign(interpolated=False)
    frame.loc[4, "interpolated"] = True  # the sample at t = 4 s
    rows = resample_table(TrajectoryTable.from_frame(frame), 0.5).frame
    assert rows["interpolated"].dtype == bool
    flagged = rows.loc[rows["interpolated"], "t"].tolist()
    assert flagged == [3.5, 4.0, 4.5]  # on it, and between it and its neighbours
