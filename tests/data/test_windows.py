"""The window shape, trajectory-level splits, sliding windows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from muas.data import TableError, TrajectoryTable
from muas.data.windows import DEFAULT_WINDOW, WindowSpec, make_windows, split_by_trajectory


def _table(n_per_class: int = 10, n_points: int = 61, dt: float = 0.1) -> TrajectoryTable:
    rng = np.random.default_rng(0)
    frames = []
    t = np.arange(n_points) * dt
    for maneuver in ("level", "dive"):
        for k in range(n_per_class):
            start = rng.normal(0, 1000, 3)
            frames.append(
                pd.DataFrame(
                    {
                        "traj_id": f"{maneuver}-{k}",
                        "t": t,
                        "x": start[0] + 50 * t,
                        "y": start[1] + 0 * t,
                        "z": start[2] - (10 * t if maneuver == "dive" else 0 * t),
                        "maneuver": maneuver,
                    }
                )
            )
    return TrajectoryTable.from_frame(pd.concat(frames, ignore_index=True))


def test_split_is_by_trajectory_stratified_and_seeded() -> None:
    table = _table(20)
    split = split_by_trajectory(table, seed=1)
    parts = [set(split.train), set(split.val), set(split.test)]
    assert sum(len(p) for p in parts) == 40
    assert not parts[0] & parts[1]
    assert not parts[0] & parts[2]
    assert not parts[1] & parts[2]
    for maneuver in ("level", "dive"):
        assert sum(i.startswith(maneuver) for i in split.train) == 14
        assert sum(i.startswith(maneuver) for i in split.val) == 3
    assert split_by_trajectory(table, seed=1) == split
    assert split_by_trajectory(table, seed=2) != split


def _pieces_table(aircraft: int = 12, pieces: int = 3) -> TrajectoryTable:
    """Imported-ADS-B-like ids ICAO-CALL-k: each aircraft's track cut into pieces."""
    t = np.arange(40.0)
    frames = [
        pd.DataFrame(
            {
                "traj_id": f"a{a:05x}-CALL{a}-{k}",
                "t": t + 100.0 * k,
                "x": 50.0 * t,
                "y": 10.0 * a + 0 * t,
                "z": 500.0 + 0 * t,
                "icao24": f"a{a:05x}",
            }
        )
        for a in range(aircraft)
        for k in range(pieces)
    ]
    return TrajectoryTable.from_frame(pd.concat(frames, ignore_index=True))


def test_the_pieces_of_one_aircraft_stay_in_one_part() -> None:
    split = split_by_trajectory(_pieces_table(), seed=0)
    part_of = {i: name for name in ("train", "val", "test") for i in split.part(name)}
    assert len(part_of) == 36
    by_aircraft: dict[str, set[str]] = {}
    for traj_id, name in part_of.items():
        by_aircraft.setdefault(traj_id.split("-")[0], set()).add(name)
    assert all(len(names) == 1 for names in by_aircraft.values())
    # The fractions count aircraft: 12 -> 8 / 2 / 2, three pieces each.
    assert (len(split.train), len(split.val), len(split.test)) == (24, 6, 6)


def test_an_aircraft_of_two_sources_is_two_units_and_generated_ids_are_single() -> None:
    from muas.data.combine import combine_tables

    real = _pieces_table(aircraft=6)
    generated = _table(6)
    combined = combine_tables([real, real, generated], ["one", "two", "gen"], 1.0)
    split = split_by_trajectory(combined, seed=3)
    part_of = {i: name for name in ("train", "val", "test") for i in split.part(name)}
    groups: dict[str, set[str]] = {}
    for traj_id, name in part_of.items():
        if not traj_id.startswith("gen/"):
            source, rest = traj_id.split("/")
            groups.setdefault(f"{source}/{rest.split('-')[0]}", set()).add(name)
    assert len(groups) == 12
    assert all(len(names) == 1 for names in groups.values())
    # Generated trajectories (no aircraft address) are split one by one, as before.
    assert sum(i.startswith("gen/") for i in part_of) == 12


def test_no_validation_or_test_window_comes_from_a_training_trajectory() -> None:
    table = _table(10)
    split = split_by_trajectory(table, seed=0)
    train = make_windows(table, 10, 20, step_s=0.1, ids=split.train)
    held_out = [make_windows(table, 10, 20, step_s=0.1, ids=split.part(p)) for p in ("val", "test")]
    train_samples = {tuple(p) for p in np.round(train.history.reshape(-1, 3), 6)}
    for windows in held_out:
        assert not set(windows.traj_ids) & set(split.train)
        samples = {tuple(p) for p in np.round(windows.future.reshape(-1, 3), 6)}
        assert not samples & train_samples


def test_windows_at_the_predictor_step() -> None:
    table = _table(2, n_points=401, dt=0.1)  # 40 s
    windows = make_windows(table, history=10, horizon=20, step_s=1.0)
    assert windows.history.shape == (4 * 12, 10, 3)
    assert windows.future.shape == (4 * 12, 20, 3)
    step = windows.future[:, 0] - windows.history[:, -1]
    np.testing.assert_allclose(step[:, 0], 50.0)  # 50 m/s east, one 1 s step


def test_coarse_data_is_refused() -> None:
    table = _table(2, n_points=61, dt=2.0)
    with pytest.raises(TableError, match=r"step \(2 s\) is coarser than the model's step \(1 s\)"):
        make_windows(table, step_s=1.0)


def test_too_short_for_any_window() -> None:
    with pytest.raises(TableError, match="no trajectory is long enough"):
        make_windows(_table(2, n_points=61, dt=0.1), step_s=1.0)


def test_default_window_is_the_papers_and_cuts_windows_of_its_shape() -> None:
    assert WindowSpec(history=10, horizon=20, step_s=1.0) == DEFAULT_WINDOW
    assert DEFAULT_WINDOW.span_s == 30.0
    windows = make_windows(_table(2, n_points=401, dt=0.1))
    assert windows.history.shape[1:] == (DEFAULT_WINDOW.history, 3)
    assert windows.future.shape[1:] == (DEFAULT_WINDOW.horizon, 3)
    assert windows.step_s == DEFAULT_WINDOW.step_s
