"""Several trajectory tables as one training set (``muas train --data A --data B ...``).

Each table keeps its own step: the windows are cut at the predictor's step
by ``muas.data.windows.make_windows`` (each trajectory resampled onto its own
grid by linear interpolation when finer, with the shifted-grid augmentation of
the training split). A table coarser than the predictor's step is refused
here, naming it: upsampling would invent the motion the predictor is meant to
learn (ADS-B folders that report every 5–30 s need a model trained at a coarser
step). :func:`combine_tables` stacks the tables:

- trajectory ids become ``SOURCE/ID`` (``SOURCE`` = the file's stem, or the
  stem with its position when two files share one), so ids never collide and
  the split by trajectory still never cuts a trajectory;
- columns are the ones every table has, plus ``interpolated`` (False where a
  table has none: generated data are never bridged), ``icao24`` ("" where a
  table has none; the split keeps each aircraft in one part) and the velocity columns
  only where every table has them; other columns are dropped;
- the combined table has no geodetic origin (each source has its own ENU
  frame; the predictors see positions relative to each window), and its
  metadata lists the sources with their rows, trajectories and steps.

One table is returned unchanged (same ids, same split as before).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from muas.data.resample import median_step
from muas.data.table import REQUIRED_COLUMNS, VELOCITY_COLUMNS, TableError, TrajectoryTable
from muas.data.windows import AIRCRAFT_COLUMN

_TOLERANCE = 0.01  # as muas.data.windows.at_step
FLAG_COLUMN = "interpolated"
"""The ADS-B import's marker of bridged samples (muas.data.adsb)."""


def source_names(paths: Sequence[Path]) -> list[str]:
    """A distinct label per file: its stem, with its position where stems repeat.

    Raises:
        TableError: the same file is given twice.
    """
    resolved = [Path(p).resolve() for p in paths]
    for i, path in enumerate(resolved):
        if path in resolved[:i]:
            raise TableError(f"--data {paths[i]} is given twice")
    stems = [_stem(Path(p)) for p in paths]
    return [stem if stems.count(stem) == 1 else f"{stem}-{i + 1}" for i, stem in enumerate(stems)]


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".parquet", ".pq", ".csv"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def combine_tables(
    tables: Sequence[TrajectoryTable], names: Sequence[str], step_s: float
) -> TrajectoryTable:
    """One table from several, each at ``step_s`` (module docstring).

    Args:
        tables: the tables, in order.
        names: a distinct label per table (:func:`source_names`), used in ids and errors.
        step_s: the predictor's step, s.

    Raises:
        TableError: a table coarser than ``step_s`` (named), or no tables.
    """
    if not tables:
        raise TableError("no trajectory tables to train on")
    if len(tables) != len(names) or len(set(names)) != len(names):
        raise TableError("every table needs its own name")
    if len(tables) == 1:
        return tables[0]
    for table, name in zip(tables, names, strict=True):
        current = median_step(table)
        if current > step_s * (1 + _TOLERANCE):
            raise TableError(
                f"{name}: the data's step ({current:g} s) is coarser than the model's step "
                f"({step_s:g} s); use data sampled at least as finely, or a model trained "
                "at a coarser step"
            )
    common = set.intersection(*(set(t.frame.columns) for t in tables))
    keep = [c for c in tables[0].frame.columns if c in common]
    if not all(set(VELOCITY_COLUMNS) <= set(t.frame.columns) for t in tables):
        keep = [c for c in keep if c not in VELOCITY_COLUMNS]
    # Kept where any table has them: the bridging marker (False where absent), and
    # the aircraft address ("" where absent), by which the split keeps an aircraft's
    # pieces in one part.
    fills: dict[str, Any] = {FLAG_COLUMN: False, AIRCRAFT_COLUMN: ""}
    for column in fills:
        if any(column in t.frame.columns for t in tables) and column not in keep:
            keep.append(column)
    frames = []
    for table, name in zip(tables, names, strict=True):
        frame = table.frame
        missing = {c: v for c, v in fills.items() if c in keep and c not in frame.columns}
        if missing:
            frame = frame.assign(**missing)
        frame = frame[keep].assign(traj_id=name + "/" + frame["traj_id"].astype(str))
        frames.append(frame)
    combined = pd.concat(frames, ignore_index=True)
    if FLAG_COLUMN in combined.columns:
        combined[FLAG_COLUMN] = combined[FLAG_COLUMN].astype(bool)
    assert set(REQUIRED_COLUMNS) <= set(combined.columns)
    sources = [
        {
            "name": name,
            "rows": len(original),
            "trajectories": original.n_trajectories,
            "step_s": round(median_step(original), 6),
            **(
                {"report_step_s": original.metadata["report_step_s"]}
                if "report_step_s" in original.metadata
                else {}
            ),
        }
        for original, name in zip(tables, names, strict=True)
    ]
    return TrajectoryTable.from_frame(
        combined, None, {"sources": sources}, source="combined tables"
    )
