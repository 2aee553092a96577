"""A short description of a trajectory table, as ``muas info`` prints it."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from muas.data.resample import median_step
from muas.data.table import POSITION_COLUMNS, TrajectoryTable


@dataclass(frozen=True)
class TableSummary:
    """Counts, step, durations, classes and spatial extent of a table."""

    trajectories: int
    rows: int
    step_s: float
    """Median time step over all trajectories."""
    duration_min_s: float
    duration_median_s: float
    duration_max_s: float
    maneuvers: dict[str, int]
    """Trajectories per maneuver class (empty without a ``maneuver`` column)."""
    roles: dict[str, int]
    extent_min_m: tuple[float, float, float]
    extent_max_m: tuple[float, float, float]
    has_velocities: bool
    origin: dict[str, float] | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _per_trajectory_counts(table: TrajectoryTable, column: str) -> dict[str, int]:
    if column not in table.frame.columns:
        return {}
    first = table.frame.groupby("traj_id", sort=False)[column].first()
    return {str(k): int(v) for k, v in first.value_counts().sort_index().items()}


def summarize(table: TrajectoryTable) -> TableSummary:
    """Describe ``table``."""
    times = table.frame.groupby("traj_id", sort=False)["t"]
    durations = (times.max() - times.min()).to_numpy()
    positions = table.frame[list(POSITION_COLUMNS)].to_numpy(dtype=float)
    low, high = positions.min(axis=0), positions.max(axis=0)
    return TableSummary(
        trajectories=table.n_trajectories,
        rows=len(table),
        step_s=median_step(table),
        duration_min_s=float(durations.min()),
        duration_median_s=float(np.median(durations)),
        duration_max_s=float(durations.max()),
        maneuvers=_per_trajectory_counts(table, "maneuver"),
        roles=_per_trajectory_counts(table, "role"),
        extent_min_m=(float(low[0]), float(low[1]), float(low[2])),
        extent_max_m=(float(high[0]), float(high[1]), float(high[2])),
        has_velocities=table.has_velocities,
        origin=table.origin.to_dict() if table.origin else None,
    )
