"""The trajectory table: muas' interchange format (SPEC §2).

One row per sample. Required columns ``traj_id`` (string), ``t`` (s), ``x``,
``y``, ``z`` (m, local ENU); optional ``vx``, ``vy``, ``vz`` (m/s, all three or
none), ``maneuver``, ``role`` (``manned`` / ``unmanned``), ``aircraft``. Other
columns (per-step risk, ADS-B callsign, ...) are carried through untouched.

The geodetic origin of the ENU frame and other metadata live in the Parquet
schema metadata (key ``muas``) or, for CSV, in a sidecar ``FILE.csv.meta.json``.

Validation reports the first problem it finds as one :class:`TableError` that
names the file, the trajectory and the row. Rows count from 1 in the order of
the file, the header not counted.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from muas.data.geo import GeodeticOrigin
from muas.data.io import atomic_path
from muas.errors import MuasInputError

REQUIRED_COLUMNS = ("traj_id", "t", "x", "y", "z")
POSITION_COLUMNS = ("x", "y", "z")
VELOCITY_COLUMNS = ("vx", "vy", "vz")
LABEL_COLUMNS = ("maneuver", "role", "aircraft")
ROLES = ("manned", "unmanned")
FORMAT_VERSION = 1
METADATA_KEY = b"muas"
# pandas < 3 parses CSV floats with a fast, inexact parser unless told otherwise;
# pandas 3 is exact by default and deprecates the argument.
_CSV_PRECISION: dict[str, Any] = (
    {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
)
SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


class TableError(MuasInputError):
    """A trajectory table that breaks the contract of SPEC §2."""


@dataclass(frozen=True)
class TrajectoryTable:
    """A validated trajectory table.

    Build one with :meth:`from_frame` (which validates) or :func:`read_table`.
    Rows are grouped by trajectory (in order of first appearance) and sorted by
    time within each. Treat ``frame`` as read-only: derive a new table instead.
    """

    frame: pd.DataFrame
    """The rows, columns as in the module docstring."""
    origin: GeodeticOrigin | None = None
    """Anchor of the ENU frame, when known."""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    """Other JSON-serialisable facts (time origin, generator settings, ...)."""

    @classmethod
    def from_frame(
        cls,
        frame: pd.DataFrame,
        origin: GeodeticOrigin | None = None,
        metadata: Mapping[str, Any] | None = None,
        source: str = "table",
    ) -> TrajectoryTable:
        """Validate ``frame`` and wrap it; ``source`` names it in error messages."""
        return cls(validate_frame(frame, source), origin, dict(metadata or {}))

    @property
    def traj_ids(self) -> list[str]:
        """Trajectory ids in table order."""
        return list(pd.unique(self.frame["traj_id"]))

    @property
    def n_trajectories(self) -> int:
        return int(self.frame["traj_id"].nunique())

    @property
    def has_velocities(self) -> bool:
        return all(c in self.frame.columns for c in VELOCITY_COLUMNS)

    def __len__(self) -> int:
        return len(self.frame)

    def trajectory(self, traj_id: str) -> pd.DataFrame:
        """The rows of one trajectory; :class:`TableError` if the id is unknown."""
        rows = self.frame[self.frame["traj_id"] == traj_id]
        if rows.empty:
            known = ", ".join(self.traj_ids[:5])
            more = " ..." if self.n_trajectories > 5 else ""
            raise TableError(f"unknown trajectory id {traj_id!r} (the table has {known}{more})")
        return rows

    def groups(self) -> Iterator[tuple[str, pd.DataFrame]]:
        """Iterate ``(traj_id, rows)`` in table order."""
        for traj_id, rows in self.frame.groupby("traj_id", sort=False):
            yield str(traj_id), rows

    def positions(self, traj_id: str) -> NDArray[np.float64]:
        """Positions of one trajectory, shape (n, 3), metres ENU."""
        return self.trajectory(traj_id)[list(POSITION_COLUMNS)].to_numpy(dtype=float)

    def replace_frame(self, frame: pd.DataFrame, source: str = "table") -> TrajectoryTable:
        """A new validated table with the same origin and metadata."""
        return TrajectoryTable.from_frame(frame, self.origin, self.metadata, source)


def validate_frame(frame: pd.DataFrame, source: str = "table") -> pd.DataFrame:
    """Check ``frame`` against SPEC §2 and return a clean copy.

    The copy has ``traj_id`` as strings, numeric columns as float64, and rows
    grouped by trajectory and sorted by time. Raises :class:`TableError` naming
    ``source``, the trajectory and the (1-based) row of the first problem.
    """
    if not isinstance(frame, pd.DataFrame):
        raise TableError(f"{source}: expected a pandas DataFrame, got {type(frame).__name__}")
    if frame.empty:
        raise TableError(f"{source}: the table is empty (no rows)")
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise TableError(
            f"{source}: missing required column(s) {', '.join(missing)} "
            f"(found: {', '.join(map(str, frame.columns))})"
        )
    velocity_present = [c for c in VELOCITY_COLUMNS if c in frame.columns]
    if velocity_present and len(velocity_present) != len(VELOCITY_COLUMNS):
        absent = [c for c in VELOCITY_COLUMNS if c not in frame.columns]
        raise TableError(
            f"{source}: velocity columns come as a set: found {', '.join(velocity_present)} "
            f"but not {', '.join(absent)}"
        )
    out = frame.reset_index(drop=True).copy()
    out["traj_id"] = _check_ids(out["traj_id"], source)
    for column in ("t", *POSITION_COLUMNS, *velocity_present):
        out[column] = _check_numeric(out, column, source)
    for column in LABEL_COLUMNS:
        if column in out.columns:
            out[column] = _check_labels(out, column, source)
    _check_time_order(out, source)
    # Group trajectories in order of first appearance, time-sorted within each.
    order = pd.Categorical(out["traj_id"], categories=pd.unique(out["traj_id"]), ordered=True)
    out = out.assign(_order=order).sort_values(["_order", "t"], kind="stable")
    return out.drop(columns="_order").reset_index(drop=True)


def _row_label(out: pd.DataFrame, index: int) -> str:
    return f"trajectory {out['traj_id'].iloc[index]!r}, row {index + 1}"


def _check_ids(ids: pd.Series, source: str) -> pd.Series:
    missing = ids.isna().to_numpy()
    if missing.any():
        row = int(np.flatnonzero(missing)[0])
        raise TableError(f"{source}: row {row + 1}: traj_id is missing")
    as_text = ids.astype(str).str.strip()
    empty = (as_text == "").to_numpy()
    if empty.any():
        row = int(np.flatnonzero(empty)[0])
        raise TableError(f"{source}: row {row + 1}: traj_id is empty")
    return as_text.astype(object)


def _check_numeric(out: pd.DataFrame, column: str, source: str) -> pd.Series:
    values = out[column]
    if pd.api.types.is_bool_dtype(values):
        raise TableError(f"{source}: column {column!r} holds booleans, expected numbers")
    numeric = pd.to_numeric(values, errors="coerce")
    not_number = (numeric.isna() & values.notna()).to_numpy()
    if not_number.any():
        row = int(np.flatnonzero(not_number)[0])
        raise TableError(
            f"{source}: {_row_label(out, row)}: column {column!r} holds "
            f"{values.iloc[row]!r}, which is not a number"
        )
    array = numeric.to_numpy(dtype=float, na_value=np.nan)
    bad = ~np.isfinite(array)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise TableError(
            f"{source}: {_row_label(out, row)}: column {column!r} is {array[row]} "
            "(values must be finite numbers)"
        )
    return pd.Series(array, index=out.index, name=column)


def _check_labels(out: pd.DataFrame, column: str, source: str) -> pd.Series:
    values = out[column]
    missing = values.isna().to_numpy()
    if missing.any():
        row = int(np.flatnonzero(missing)[0])
        raise TableError(f"{source}: {_row_label(out, row)}: column {column!r} is missing")
    text = values.astype(str)
    if column == "role":
        bad = (~text.isin(ROLES)).to_numpy()
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise TableError(
                f"{source}: {_row_label(out, row)}: role {text.iloc[row]!r} is not one of "
                f"{', '.join(ROLES)}"
            )
    return text.astype(object)


def _check_time_order(out: pd.DataFrame, source: str) -> None:
    counts = out.groupby("traj_id", sort=False)["t"].transform("size").to_numpy()
    if (counts < 2).any():
        row = int(np.flatnonzero(counts < 2)[0])
        raise TableError(
            f"{source}: {_row_label(out, row)}: the trajectory has a single point "
            "(at least 2 are needed)"
        )
    step = out.groupby("traj_id", sort=False)["t"].diff().to_numpy()
    bad = step <= 0  # NaN (first row of each trajectory) compares False
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        previous = out.index[(out["traj_id"] == out["traj_id"].iloc[row]) & (out.index < row)][-1]
        t_now, t_before = out["t"].iloc[row], out["t"].iloc[previous]
        what = "duplicate t" if t_now == t_before else "t is not increasing"
        raise TableError(
            f"{source}: {_row_label(out, row)}: {what}: t={t_now:g} s after t={t_before:g} s "
            f"(row {previous + 1}); t must be strictly increasing within a trajectory"
        )


def table_format(path: Path) -> str:
    """``"csv"`` or ``"parquet"`` from the file name; :class:`TableError` otherwise."""
    fmt = SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise TableError(
            f"{path}: unknown table format {path.suffix!r} (use .parquet, .pq or .csv)"
        )
    return fmt


def sidecar_path(path: Path) -> Path:
    """Where the metadata of a CSV table lives."""
    return path.with_name(path.name + ".meta.json")


def _metadata_document(table: TrajectoryTable) -> dict[str, Any]:
    return {
        "format_version": FORMAT_VERSION,
        "origin": table.origin.to_dict() if table.origin else None,
        "metadata": dict(table.metadata),
    }


def _from_document(doc: Any, where: str) -> tuple[GeodeticOrigin | None, dict[str, Any]]:
    if not isinstance(doc, dict):
        raise TableError(f"{where}: metadata is not a JSON object")
    version = doc.get("format_version", FORMAT_VERSION)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise TableError(
            f"{where}: table format version {version!r} is newer than this muas reads "
            f"({FORMAT_VERSION}); upgrade muas"
        )
    origin_doc = doc.get("origin")
    origin = GeodeticOrigin.from_dict(origin_doc, where) if origin_doc else None
    return origin, dict(doc.get("metadata") or {})


def read_table(path: str | Path) -> TrajectoryTable:
    """Read and validate a CSV or Parquet trajectory table.

    Raises:
        TableError: the file is missing, unreadable, or breaks SPEC §2.
    """
    path = Path(path)
    fmt = table_format(path)
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    origin: GeodeticOrigin | None = None
    metadata: dict[str, Any] = {}
    try:
        if fmt == "parquet":
            arrow = pq.read_table(path)
            raw = (arrow.schema.metadata or {}).get(METADATA_KEY)
            if raw is not None:
                origin, metadata = _from_document(json.loads(raw), str(path))
            frame = arrow.to_pandas()
        else:
            frame = pd.read_csv(
                path,
                dtype={"traj_id": str, "maneuver": str, "role": str, "aircraft": str},
                **_CSV_PRECISION,
            )
            sidecar = sidecar_path(path)
            if sidecar.is_file():
                origin, metadata = _from_document(json.loads(sidecar.read_text()), str(sidecar))
    except TableError:
        raise
    except Exception as exc:  # OSError, parser errors, and pyarrow's own types on corrupt files
        raise TableError(f"{path}: cannot read as {fmt}: {exc}") from exc
    return TrajectoryTable.from_frame(frame, origin, metadata, source=str(path))


def write_table(table: TrajectoryTable, path: str | Path) -> Path:
    """Write ``table`` as CSV or Parquet (by suffix), atomically.

    The file (and a CSV's sidecar) is written to a temporary name in the same
    folder and renamed, so a failure leaves nothing at ``path``.
    """
    path = Path(path)
    fmt = table_format(path)
    document = json.dumps(_metadata_document(table), sort_keys=True)
    if fmt == "parquet":
        arrow = pa.Table.from_pandas(table.frame, preserve_index=False)
        arrow = arrow.replace_schema_metadata(
            {**(arrow.schema.metadata or {}), METADATA_KEY: document.encode()}
        )
        with atomic_path(path) as tmp:
            pq.write_table(arrow, tmp)
    else:
        with atomic_path(sidecar_path(path)) as tmp_meta, atomic_path(path) as tmp:
            table.frame.to_csv(tmp, index=False)
            tmp_meta.write_text(document + "\n")
    return path
