"""ADS-B import: OpenSky / ``traffic`` state vectors -> trajectory table.

Input columns (as the ``traffic`` library and OpenSky name them):
``timestamp`` (epoch seconds or milliseconds, or date-times), ``icao24``,
``latitude`` / ``longitude`` (deg), ``altitude`` (barometric, ft); optional
``callsign``, ``geoaltitude`` (ft), ``groundspeed`` (kt), ``track`` (deg from
north, clockwise), ``vertical_rate`` (ft/min), ``onground``.

What the import does, in order, counting every row it drops:

1. drops rows with a missing or out-of-range field (latitude beyond ±90,
   altitude outside [-2 000, 60 000] ft, ...) and, by default, rows on ground;
2. drops repeated time stamps of one aircraft, and stale positions (the same
   latitude and longitude again while the aircraft reports ground speed);
3. converts to ENU metres about an origin (given, or the median position);
4. rejects physically impossible jumps: a sample that implies a horizontal
   speed above ``max_speed_mps`` or a vertical speed above
   ``max_vertical_speed_mps`` from the last accepted sample is dropped. When
   the samples after a jump agree with each other for ``jump_confirm_samples``
   samples, the jump is taken as real (a time or position discontinuity) and
   the track is split there instead;
5. splits each aircraft's track at gaps of more than ``max_gap_steps``
   missing steps, and drops pieces shorter than ``min_duration_s``. A step is
   ``dt_s`` or the aircraft's own median reporting interval, whichever is
   longer, so that a 5 s feed imported at 1 s is not split at every sample;
6. resamples each piece to multiples of ``dt_s``. Velocities come from the
   reported ground speed, track and vertical rate where present, else from
   positions.

Barometric altitude is used as height by default (it is what every ADS-B
message carries); ``altitude="geometric"`` takes ``geoaltitude``.
"""

from __future__ import annotations

import gzip
import json
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import pyarrow as pa
from numpy.typing import NDArray

from muas.data.geo import GeodeticOrigin, geodetic_to_enu
from muas.data.resample import time_grid
from muas.data.table import TrajectoryTable
from muas.data.units import FOOT_M, FOOT_PER_MINUTE_MPS, KNOT_MPS
from muas.errors import MuasInputError

REQUIRED = ("timestamp", "icao24", "latitude", "longitude")
MIN_ALTITUDE_FT = -2_000.0
MAX_ALTITUDE_FT = 60_000.0
STALE_SPEED_KT = 5.0
"""Above this ground speed an unchanged position is a stale one."""


class AdsbInputError(MuasInputError):
    """An ADS-B input that cannot be read or lacks the required columns."""


@dataclass(frozen=True)
class AdsbImportSettings:
    """How state vectors become trajectories."""

    dt_s: float = 1.0
    """Output step in seconds; 1 s suits the predictors (their default step)."""
    max_gap_steps: int = 3
    """A track is split where more than this many steps of ``dt_s`` are missing."""
    min_duration_s: float = 30.0
    """Pieces shorter than this are dropped (30 s holds one 10 s history + 20 s horizon)."""
    max_speed_mps: float = 400.0
    """Horizontal speed no aircraft in ADS-B airspace reaches (about 780 kt)."""
    max_vertical_speed_mps: float = 120.0
    """Vertical speed beyond any airliner or GA aircraft (about 23 600 ft/min)."""
    jump_confirm_samples: int = 5
    """Consistent samples after a jump that make it a real discontinuity (split, not drop)."""
    altitude: Literal["barometric", "geometric"] = "barometric"
    """Which altitude column becomes z."""
    drop_on_ground: bool = True
    """Drop rows flagged ``onground`` (taxiing is not airborne traffic)."""
    role: str = "manned"
    """Value of the ``role`` column of every imported trajectory."""
    origin: GeodeticOrigin | None = None
    """ENU origin; ``None`` takes the median latitude and longitude at 0 m."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise MuasInputError(f"--dt must be a positive number of seconds, got {self.dt_s}")
        if self.max_gap_steps < 0:
            raise MuasInputError(f"max_gap_steps must be >= 0, got {self.max_gap_steps}")
        if self.min_duration_s < self.dt_s:
            raise MuasInputError(
                f"min_duration_s ({self.min_duration_s}) must be at least one step ({self.dt_s})"
            )
        if self.max_speed_mps <= 0 or self.max_vertical_speed_mps <= 0:
            raise MuasInputError("speed limits must be positive")
        if self.altitude not in ("barometric", "geometric"):
            raise MuasInputError(f"altitude must be barometric or geometric, got {self.altitude!r}")
        if self.role not in ("manned", "unmanned"):
            raise MuasInputError(f"role must be manned or unmanned, got {self.role!r}")


@dataclass
class AdsbImportSummary:
    """What an import read, dropped, split and wrote."""

    files: list[str] = field(default_factory=list)
    rows_read: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    """Rows dropped, by reason."""
    aircraft: int = 0
    jump_splits: int = 0
    gap_splits: int = 0
    pieces_too_short: int = 0
    trajectories: int = 0
    rows_written: int = 0
    median_input_step_s: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {
            "files": self.files,
            "rows_read": self.rows_read,
            "dropped": dict(self.dropped),
            "aircraft": self.aircraft,
            "jump_splits": self.jump_splits,
            "gap_splits": self.gap_splits,
            "pieces_too_short": self.pieces_too_short,
            "trajectories": self.trajectories,
            "rows_written": self.rows_written,
            "median_input_step_s": self.median_input_step_s,
        }

    def lines(self) -> list[str]:
        """Human-readable summary, one fact a line."""
        out = [
            f"read {self.rows_read} state vectors of {self.aircraft} aircraft "
            f"from {len(self.files)} file(s); median input step {self.median_input_step_s:.3g} s",
        ]
        for reason, count in sorted(self.dropped.items()):
            out.append(f"dropped {count} rows: {reason}")
        out.append(
            f"split {self.gap_splits} times at gaps and {self.jump_splits} times at confirmed "
            f"jumps; dropped {self.pieces_too_short} pieces too short"
        )
        out.append(f"wrote {self.trajectories} trajectories, {self.rows_written} rows")
        return out


def read_state_vectors(path: str | Path) -> pd.DataFrame:
    """Read one file of state vectors: JSON (records or lines), CSV or Parquet, optionally .gz.

    Raises:
        AdsbInputError: the file is missing, truncated, or not of its format.
    """
    path = Path(path)
    if not path.is_file():
        raise AdsbInputError(f"{path}: no such file")
    name = path.name.lower()
    base = name[:-3] if name.endswith(".gz") else name
    try:
        if base.endswith((".json", ".jsonl")):
            opener = gzip.open if name.endswith(".gz") else open
            with opener(path, "rt", encoding="utf-8") as handle:
                text = handle.read()
            frame = _frame_from_json(text)
        elif base.endswith(".csv"):
            frame = pd.read_csv(path, dtype={"icao24": str, "callsign": str}, low_memory=False)
        elif base.endswith((".parquet", ".pq")):
            frame = pd.read_parquet(path)
        else:
            raise AdsbInputError(
                f"{path}: unknown ADS-B format "
                "(use .json, .jsonl, .csv or .parquet, optionally .gz)"
            )
    except AdsbInputError:
        raise
    except Exception as exc:  # truncated gzip, bad JSON/CSV, pyarrow's own types on corrupt files
        raise AdsbInputError(f"{path}: cannot read: {exc}") from exc
    return frame


def _frame_from_json(text: str) -> pd.DataFrame:
    stripped = text.lstrip()
    if stripped.startswith("["):
        records = json.loads(stripped)
    elif stripped.startswith("{") and "\n{" in stripped:
        records = [json.loads(line) for line in stripped.splitlines() if line.strip()]
    else:
        document = json.loads(stripped)
        # pandas' "columns" orientation: {"col": {"0": v, ...}, ...}
        if isinstance(document, dict) and all(isinstance(v, dict) for v in document.values()):
            return pd.DataFrame(document)
        records = document if isinstance(document, list) else [document]
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise ValueError("JSON is not a list of state-vector objects")
    return pd.DataFrame.from_records(records)


def as_frame(data: Any) -> pd.DataFrame:
    """A DataFrame from a DataFrame or a ``traffic`` ``Flight`` / ``Traffic`` (its ``.data``)."""
    if isinstance(data, pd.DataFrame):
        return data
    inner = getattr(data, "data", None)
    if isinstance(inner, pd.DataFrame):
        return inner
    raise AdsbInputError(
        f"expected a DataFrame or a traffic Flight/Traffic, got {type(data).__name__}"
    )


def epoch_seconds(values: pd.Series) -> NDArray[np.float64]:
    """Time stamps as float epoch seconds (NaN where unreadable).

    Numbers are read as seconds, or milliseconds / microseconds / nanoseconds
    when their size says so; text and date-times are parsed as UTC.
    """
    if isinstance(values.dtype, pd.ArrowDtype) and pa.types.is_timestamp(
        values.dtype.pyarrow_dtype
    ):
        # traffic's Flight.data holds timestamp[ns, tz=UTC][pyarrow], which
        # pandas' datetime checks do not recognise.
        arrow_type = values.dtype.pyarrow_dtype
        target: Any = (
            pd.DatetimeTZDtype(arrow_type.unit, arrow_type.tz)
            if arrow_type.tz
            else np.dtype(f"datetime64[{arrow_type.unit}]")
        )
        values = values.astype(target)
    if pd.api.types.is_datetime64_any_dtype(values):
        stamps = pd.to_datetime(values, utc=True)
        return _datetimes_to_seconds(stamps)
    numeric = pd.to_numeric(values, errors="coerce")
    if numeric.notna().sum() >= max(1, values.notna().sum() // 2):
        seconds = numeric.to_numpy(dtype=float, na_value=np.nan)
        magnitude = np.nanmedian(np.abs(seconds)) if np.isfinite(seconds).any() else 0.0
        for threshold, scale in ((1e17, 1e-9), (1e14, 1e-6), (1e11, 1e-3)):
            if magnitude > threshold:
                return seconds * scale
        return seconds
    stamps = pd.to_datetime(values, utc=True, errors="coerce", format="mixed")
    return _datetimes_to_seconds(stamps)


def _datetimes_to_seconds(stamps: pd.Series) -> NDArray[np.float64]:
    nanoseconds = stamps.dt.tz_convert("UTC").dt.tz_localize(None).astype("datetime64[ns]")
    out: NDArray[np.float64] = nanoseconds.astype("int64").to_numpy(dtype=float) / 1e9
    out[stamps.isna().to_numpy()] = np.nan
    return out


def import_state_vectors(
    inputs: Sequence[Any], settings: AdsbImportSettings | None = None
) -> tuple[TrajectoryTable, AdsbImportSummary]:
    """Turn state vectors into a trajectory table.

    Args:
        inputs: file paths, DataFrames, or ``traffic`` Flight/Traffic objects.
        settings: import settings; defaults when ``None``.

    Returns:
        The table (ENU about the chosen origin, one trajectory per aircraft
        flight piece, step ``settings.dt_s``) and a summary of what was dropped.

    Raises:
        AdsbInputError: unreadable input, missing columns, or nothing left.
    """
    settings = settings or AdsbImportSettings()
    summary = AdsbImportSummary()
    frames = []
    for item in inputs:
        if isinstance(item, str | Path):
            frame, name = read_state_vectors(item), str(item)
        else:
            frame, name = as_frame(item), f"<{type(item).__name__}>"
        _check_columns(frame, name, settings)
        summary.files.append(name)
        frames.append(frame)
    if not frames:
        raise AdsbInputError("no ADS-B input given")
    raw = pd.concat(frames, ignore_index=True, sort=False)
    summary.rows_read = len(raw)
    clean = _clean_rows(raw, settings, summary)
    if clean.empty:
        raise AdsbInputError(_nothing_left(summary, "no valid state vector"))
    origin = settings.origin or GeodeticOrigin(
        float(clean["latitude"].median()), float(clean["longitude"].median()), 0.0
    )
    altitude_ft = clean["altitude_ft"].to_numpy()
    enu = geodetic_to_enu(clean["latitude"], clean["longitude"], altitude_ft * FOOT_M, origin)
    clean[["x", "y", "z"]] = enu
    time_origin = math.floor(clean["time_s"].min() / settings.dt_s) * settings.dt_s
    steps = clean.groupby("icao24", sort=False)["time_s"].diff().dropna()
    summary.median_input_step_s = float(steps.median()) if len(steps) else float("nan")
    summary.aircraft = int(clean["icao24"].nunique())
    pieces = []
    for icao24, rows in clean.groupby("icao24", sort=True):
        pieces.extend(_track_pieces(str(icao24), rows, settings, summary, time_origin))
    if not pieces:
        raise AdsbInputError(_nothing_left(summary, "no trajectory is left"))
    out = pd.concat(pieces, ignore_index=True)
    summary.trajectories = int(out["traj_id"].nunique())
    summary.rows_written = len(out)
    metadata = {
        "source": "adsb",
        "dt_s": settings.dt_s,
        "time_origin_utc_s": time_origin,
        "time_origin_utc": pd.Timestamp(time_origin, unit="s", tz="UTC").isoformat(),
        "altitude": settings.altitude,
    }
    table = TrajectoryTable.from_frame(out, origin, metadata, source="imported ADS-B")
    return table, summary


def _nothing_left(summary: AdsbImportSummary, what: str) -> str:
    hint = ""
    if summary.pieces_too_short and math.isfinite(summary.median_input_step_s):
        hint = (
            f"; the input's median step is {summary.median_input_step_s:.3g} s: if that is "
            "coarser than --dt, pass a larger --dt, or lower the minimum duration"
        )
    return f"{what} after cleaning ({'; '.join(summary.lines())}){hint}"


def _check_columns(frame: pd.DataFrame, name: str, settings: AdsbImportSettings) -> None:
    altitude = "geoaltitude" if settings.altitude == "geometric" else "altitude"
    missing = [c for c in (*REQUIRED, altitude) if c not in frame.columns]
    if missing:
        raise AdsbInputError(
            f"{name}: missing ADS-B column(s) {', '.join(missing)} "
            f"(found: {', '.join(map(str, frame.columns[:20]))})"
        )


def _numeric(frame: pd.DataFrame, column: str) -> NDArray[np.float64]:
    if column not in frame.columns:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def _clean_rows(
    raw: pd.DataFrame, settings: AdsbImportSettings, summary: AdsbImportSummary
) -> pd.DataFrame:
    altitude_column = "geoaltitude" if settings.altitude == "geometric" else "altitude"
    icao = raw["icao24"].astype("string").str.strip().str.lower()
    callsign = (
        raw["callsign"].astype("string").str.strip()
        if "callsign" in raw.columns
        else pd.Series(pd.NA, index=raw.index, dtype="string")
    )
    clean = pd.DataFrame(
        {
            "time_s": epoch_seconds(raw["timestamp"]),
            "icao24": icao,
            "callsign": callsign.mask(callsign == ""),
            "latitude": _numeric(raw, "latitude"),
            "longitude": _numeric(raw, "longitude"),
            "altitude_ft": _numeric(raw, altitude_column),
            "groundspeed_kt": _numeric(raw, "groundspeed"),
            "track_deg": _numeric(raw, "track"),
            "vertical_rate_fpm": _numeric(raw, "vertical_rate"),
        }
    )
    checks: list[tuple[str, NDArray[np.bool_]]] = [
        ("time stamp missing or unreadable", ~np.isfinite(clean["time_s"].to_numpy())),
        ("icao24 missing", (icao.isna() | (icao == "")).to_numpy(dtype=bool)),
        (
            "latitude missing or beyond ±90°",
            ~(np.abs(clean["latitude"].to_numpy()) <= 90.0),
        ),
        (
            "longitude missing or beyond ±180°",
            ~(np.abs(clean["longitude"].to_numpy()) <= 180.0),
        ),
        (
            f"{altitude_column} missing or outside [{MIN_ALTITUDE_FT:g}, {MAX_ALTITUDE_FT:g}] ft",
            ~(
                (clean["altitude_ft"].to_numpy() >= MIN_ALTITUDE_FT)
                & (clean["altitude_ft"].to_numpy() <= MAX_ALTITUDE_FT)
            ),
        ),
    ]
    if settings.drop_on_ground and "onground" in raw.columns:
        on_ground = raw["onground"].map(lambda v: v is True or str(v).lower() in ("true", "1"))
        checks.append(("on ground", on_ground.to_numpy(dtype=bool)))
    dropped = np.zeros(len(clean), dtype=bool)
    for reason, bad in checks:
        new = bad & ~dropped  # each row counts once, under its first reason
        if new.any():
            summary.dropped[reason] += int(new.sum())
        dropped |= bad
    clean = clean[~dropped].sort_values(["icao24", "time_s"], kind="stable")
    duplicate = clean.duplicated(["icao24", "time_s"], keep="first").to_numpy()
    if duplicate.any():
        summary.dropped["repeated time stamp of the same aircraft"] += int(duplicate.sum())
    clean = clean[~duplicate]
    # A state vector whose time advanced but whose position did not, while the
    # aircraft reports ground speed, carries a stale position (the feed repeats
    # the last one it had); interpolating over it is closer to the truth.
    same_aircraft = clean["icao24"].eq(clean["icao24"].shift()).fillna(False).to_numpy(dtype=bool)
    same_place = (
        clean["latitude"].eq(clean["latitude"].shift())
        & clean["longitude"].eq(clean["longitude"].shift())
    ).to_numpy(dtype=bool)
    moving = ~(clean["groundspeed_kt"].to_numpy() <= STALE_SPEED_KT)  # NaN counts as moving
    stale = same_aircraft & same_place & moving
    if stale.any():
        summary.dropped["stale position (repeated while moving)"] += int(stale.sum())
    return clean[~stale].reset_index(drop=True)


def reject_jumps(
    time_s: NDArray[np.float64],
    enu_m: NDArray[np.float64],
    max_speed_mps: float,
    max_vertical_speed_mps: float,
    confirm_samples: int,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Find samples of one track that imply impossible speeds.

    Args:
        time_s: shape (n,), strictly increasing seconds.
        enu_m: shape (n, 3), ENU metres.

    Returns:
        ``keep`` (n,) booleans, and ``split_before`` (n,) booleans marking kept
        samples that start a new piece after a confirmed discontinuity.
    """
    n = time_s.size
    keep = np.ones(n, dtype=bool)
    split_before = np.zeros(n, dtype=bool)

    def plausible(a: int, b: int) -> bool:
        elapsed = float(time_s[b] - time_s[a])
        horizontal = float(np.hypot(*(enu_m[b, :2] - enu_m[a, :2])))
        vertical = abs(float(enu_m[b, 2] - enu_m[a, 2]))
        return (
            horizontal <= max_speed_mps * elapsed and vertical <= max_vertical_speed_mps * elapsed
        )

    if n < 2:
        return keep, split_before
    elapsed = np.diff(time_s)
    horizontal = np.hypot(*np.diff(enu_m[:, :2], axis=0).T)
    vertical = np.abs(np.diff(enu_m[:, 2]))
    if np.all(horizontal <= max_speed_mps * elapsed) and np.all(
        vertical <= max_vertical_speed_mps * elapsed
    ):
        return keep, split_before  # the usual case: nothing to reject
    last = 0
    run: list[int] = []
    i = 1
    while i < n:
        if plausible(last, i):
            last, run = i, []
        elif run and plausible(run[-1], i):
            run.append(i)
            if len(run) >= confirm_samples:
                # The samples after the jump agree among themselves: a real
                # discontinuity. Keep them and start a new piece at the first.
                keep[run] = True
                split_before[run[0]] = True
                last, run = i, []
                i += 1
                continue
        else:
            run = [i]
        keep[i] = last == i
        i += 1
    return keep, split_before


def _track_pieces(
    icao24: str,
    rows: pd.DataFrame,
    settings: AdsbImportSettings,
    summary: AdsbImportSummary,
    time_origin: float,
) -> list[pd.DataFrame]:
    time_s = rows["time_s"].to_numpy()
    enu = rows[["x", "y", "z"]].to_numpy()
    keep, split_before = reject_jumps(
        time_s,
        enu,
        settings.max_speed_mps,
        settings.max_vertical_speed_mps,
        settings.jump_confirm_samples,
    )
    if (~keep).any():
        summary.dropped["impossible jump (speed beyond limits)"] += int((~keep).sum())
    summary.jump_splits += int(split_before.sum())
    rows = rows[keep]
    split_before = split_before[keep]
    time_s = rows["time_s"].to_numpy()
    native_step = float(np.median(np.diff(time_s))) if time_s.size > 1 else settings.dt_s
    max_gap_s = (settings.max_gap_steps + 1) * max(settings.dt_s, native_step)
    gap = np.concatenate([[False], np.diff(time_s) > max_gap_s + 1e-9])
    summary.gap_splits += int(gap.sum())
    piece_index = np.cumsum(gap | split_before)
    pieces = []
    for k in np.unique(piece_index):
        piece = rows[piece_index == k]
        duration = piece["time_s"].iloc[-1] - piece["time_s"].iloc[0] if len(piece) else 0.0
        if len(piece) < 2 or duration < settings.min_duration_s:
            summary.pieces_too_short += 1
            continue
        pieces.append(_resample_piece(icao24, int(k), piece, settings, time_origin))
    return pieces


def _resample_piece(
    icao24: str, k: int, piece: pd.DataFrame, settings: AdsbImportSettings, time_origin: float
) -> pd.DataFrame:
    time_s = piece["time_s"].to_numpy()
    grid = time_grid(time_s[0], time_s[-1], settings.dt_s)
    query = np.clip(grid, time_s[0], time_s[-1])
    columns: dict[str, Any] = {}
    for axis in ("x", "y", "z"):
        columns[axis] = np.interp(query, time_s, piece[axis].to_numpy())
    columns.update(_velocities(piece, time_s, query, columns))
    callsigns = piece["callsign"].dropna()
    callsign = str(callsigns.mode().iloc[0]) if len(callsigns) else ""
    traj_id = f"{icao24}-{callsign or 'nocall'}-{k}"
    frame = pd.DataFrame({"traj_id": traj_id, "t": grid - time_origin, **columns})
    frame["role"] = settings.role
    frame["icao24"] = icao24
    frame["callsign"] = callsign
    return frame


def _velocities(
    piece: pd.DataFrame,
    time_s: NDArray[np.float64],
    query: NDArray[np.float64],
    positions: dict[str, NDArray[np.float64]],
) -> dict[str, NDArray[np.float64]]:
    speed = piece["groundspeed_kt"].to_numpy() * KNOT_MPS
    track = np.radians(piece["track_deg"].to_numpy())
    climb = piece["vertical_rate_fpm"].to_numpy() * FOOT_PER_MINUTE_MPS
    reported = {"vx": speed * np.sin(track), "vy": speed * np.cos(track), "vz": climb}
    out: dict[str, NDArray[np.float64]] = {}
    for (name, values), axis in zip(reported.items(), ("x", "y", "z"), strict=True):
        valid = np.isfinite(values)
        if valid.sum() >= 2:
            # Interpolate components, not angles, so that track wraps at 360° are harmless.
            out[name] = np.interp(query, time_s[valid], values[valid])
        else:
            edge: Literal[1, 2] = 2 if query.size > 2 else 1
            out[name] = np.gradient(positions[axis], query, edge_order=edge)
    return out


def iter_inputs(paths: Iterable[str | Path]) -> list[Path]:
    """Expand folders into the ADS-B files they hold (sorted)."""
    out: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            found = sorted(
                p
                for p in path.rglob("*")
                if p.is_file()
                and any(
                    p.name.lower().endswith(s)
                    for s in (
                        ".json",
                        ".json.gz",
                        ".jsonl",
                        ".jsonl.gz",
                        ".csv",
                        ".csv.gz",
                        ".parquet",
                    )
                )
            )
            if not found:
                raise AdsbInputError(f"{path}: folder holds no ADS-B files")
            out.extend(found)
        else:
            out.append(path)
    return out
