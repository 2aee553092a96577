"""Resampling to a fixed step, gap splitting, and velocities from positions."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from muas.data.table import POSITION_COLUMNS, VELOCITY_COLUMNS, TableError, TrajectoryTable

# Times within this fraction of a step of a grid point count as on it, so that
# 0.1 s data written as 0.30000000000000004 does not lose a sample.
_GRID_TOLERANCE = 1e-6


def median_step(table: TrajectoryTable) -> float:
    """Median time step over all trajectories, seconds."""
    steps = table.frame.groupby("traj_id", sort=False)["t"].diff().dropna().to_numpy()
    return float(np.median(steps))


def time_grid(t_start: float, t_end: float, dt: float) -> NDArray[np.float64]:
    """Multiples of ``dt`` inside [t_start, t_end]; shape (n,), seconds.

    The grid is aligned to multiples of ``dt`` (not to ``t_start``) so that
    trajectories resampled separately share time stamps.
    """
    first = math.ceil(t_start / dt - _GRID_TOLERANCE)
    last = math.floor(t_end / dt + _GRID_TOLERANCE)
    return np.arange(first, last + 1, dtype=float) * dt


def hermite_bridge(
    t0: float | NDArray[np.float64],
    t1: float | NDArray[np.float64],
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    v0: NDArray[np.float64],
    v1: NDArray[np.float64],
    query: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cubic Hermite curves across gaps: positions and velocities at ``query``.

    Each curve passes through ``p0`` at ``t0`` and ``p1`` at ``t1`` with the
    velocities ``v0``, ``v1`` there (seconds, metres, m/s). For m query
    times and k axes: ``t0``, ``t1`` are scalars (one gap) or shape (m,)
    (the gap of each query); ``p0 … v1`` shape (k,) or (m, k). Across a turn
    the curve follows the arc where a straight line cuts the corner: over
    20 s of a standard-rate turn (3 °/s) at 60 m/s the chord passes up to
    154 m inside the arc, the Hermite curve at most 4 m off it (error
    ≤ v ω³ T⁴ / 384).

    Returns:
        positions and velocities, shape (m, k).
    """
    start = np.asarray(t0, dtype=float)
    duration = np.asarray(t1, dtype=float) - start
    s = (np.asarray(query, dtype=float) - start) / duration
    s, duration = s[:, None], np.broadcast_to(duration, s.shape)[:, None]
    s2, s3 = s * s, s * s * s
    positions = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * duration * v0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * duration * v1
    )
    velocities = (
        (6 * s2 - 6 * s) * (p0 - p1) / duration + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    )
    return positions, velocities


def split_at_gaps(table: TrajectoryTable, max_gap_s: float, min_points: int = 2) -> TrajectoryTable:
    """Split each trajectory where consecutive samples are more than ``max_gap_s`` apart.

    Pieces get ids ``ID``, ``ID.1``, ``ID.2`` ...; pieces with fewer than
    ``min_points`` samples are dropped. Raises :class:`TableError` if nothing is left.
    """
    frame = table.frame
    gap = frame.groupby("traj_id", sort=False)["t"].diff().to_numpy() > max_gap_s
    piece = pd.Series(gap.astype(int), index=frame.index).groupby(frame["traj_id"]).cumsum()
    suffix = np.where(piece.to_numpy() == 0, "", "." + piece.astype(str).to_numpy())
    out = frame.assign(traj_id=frame["traj_id"].astype(str) + suffix)
    sizes = out.groupby("traj_id", sort=False)["t"].transform("size")
    out = out[sizes >= min_points]
    if out.empty:
        raise TableError(
            f"no piece of at least {min_points} points is left after splitting at gaps"
        )
    return table.replace_frame(out, "split table")


def resample_table(
    table: TrajectoryTable, dt: float, max_gap_s: float | None = None
) -> TrajectoryTable:
    """Resample every trajectory onto multiples of ``dt`` by linear interpolation.

    Positions, velocities and other numeric columns are interpolated; boolean
    columns (such as ADS-B's ``interpolated``) are true where either sample
    around the new time is; text columns take the value of the last sample at
    or before each new time.

    Args:
        dt: the new step, seconds (> 0).
        max_gap_s: if given, a trajectory with a gap longer than this raises
            :class:`TableError` (split it first with :func:`split_at_gaps`).

    Raises:
        TableError: bad ``dt``, a gap too long, or a trajectory shorter than two steps.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise TableError(f"resampling step must be a positive number of seconds, got {dt}")
    frame = table.frame
    flags = [
        c
        for c in frame.columns
        if c not in ("traj_id", "t") and pd.api.types.is_bool_dtype(frame[c])
    ]
    numeric = [
        c
        for c in frame.columns
        if c not in ("traj_id", "t", *flags) and pd.api.types.is_numeric_dtype(frame[c])
    ]
    text = [c for c in frame.columns if c not in ("traj_id", "t", *numeric, *flags)]
    pieces = []
    for traj_id, rows in table.groups():
        t = rows["t"].to_numpy()
        if max_gap_s is not None and t.size > 1:
            gaps = np.diff(t)
            worst = int(np.argmax(gaps))
            if gaps[worst] > max_gap_s:
                raise TableError(
                    f"trajectory {traj_id!r}: gap of {gaps[worst]:g} s after t={t[worst]:g} s is "
                    f"longer than {max_gap_s:g} s; split the trajectory at its gaps first"
                )
        grid = time_grid(t[0], t[-1], dt)
        if grid.size < 2:
            raise TableError(
                f"trajectory {traj_id!r} spans {t[-1] - t[0]:g} s, less than two steps of {dt:g} s"
            )
        # Clamp to the data span: grid points within tolerance of the ends.
        query = np.clip(grid, t[0], t[-1])
        columns: dict[str, object] = {"traj_id": traj_id, "t": grid}
        for column in numeric:
            columns[column] = np.interp(query, t, rows[column].to_numpy(dtype=float))
        for column in flags:
            # Exactly on a sample: its own flag; between two: either one's.
            columns[column] = np.interp(query, t, rows[column].to_numpy(dtype=float)) > 0
        if text:
            previous = np.clip(
                np.searchsorted(t, query + _GRID_TOLERANCE * dt, "right") - 1, 0, None
            )
            for column in text:
                columns[column] = rows[column].to_numpy()[previous]
        pieces.append(pd.DataFrame(columns))
    out = pd.concat(pieces, ignore_index=True)[list(frame.columns)]
    return TrajectoryTable.from_frame(
        out, table.origin, {**table.metadata, "dt_s": dt}, source="resampled table"
    )


def with_velocities(table: TrajectoryTable) -> TrajectoryTable:
    """Add ``vx, vy, vz`` (m/s) from positions where the table has none.

    Uses second-order central differences (:func:`numpy.gradient` with the
    sample times), one-sided at the ends. A table that has velocities is
    returned as it is.
    """
    if table.has_velocities:
        return table
    frame = table.frame.copy()
    velocity = np.empty((len(frame), 3))
    for _, rows in table.groups():
        index = rows.index.to_numpy()
        t = rows["t"].to_numpy()
        positions = rows[list(POSITION_COLUMNS)].to_numpy(dtype=float)
        edge: Literal[1, 2] = 2 if t.size > 2 else 1
        velocity[index] = np.gradient(positions, t, axis=0, edge_order=edge)
    for k, column in enumerate(VELOCITY_COLUMNS):
        frame[column] = velocity[:, k]
    return table.replace_frame(frame, "table with velocities")
