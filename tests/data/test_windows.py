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
