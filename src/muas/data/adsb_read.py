"""Reading ADS-B state vectors: files and ``traffic`` objects -> one state-vector frame.

Input columns (as the ``traffic`` library and OpenSky name them):
``timestamp`` (epoch seconds or milliseconds, or date-times), ``icao24``,
``latitude`` / ``longitude`` (deg), ``altitude`` (barometric, ft); optional
``callsign``, ``geoaltitude`` (ft), ``groundspeed`` (kt), ``track`` (deg from
north, clockwise), ``vertical_rate`` (ft/min), ``onground``.

:func:`read_inputs` reads any mix of files (JSON records or lines, CSV,
Parquet, optionally gzipped) and DataFrames into one frame;
:func:`state_vector_frame` turns that into the columns the cleaning works on
(:mod:`muas.data.adsb`), with units in their names and unreadable values as
NaN. Nothing is dropped here.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import pyarrow as pa
from numpy.typing import NDArray

from muas.errors import MuasInputError

REQUIRED = ("timestamp", "icao24", "latitude", "longitude")
Altitude = Literal["barometric", "geometric"]
ALTITUDE_COLUMNS: dict[str, str] = {"barometric": "altitude", "geometric": "geoaltitude"}
"""The input column each altitude choice reads."""
FILE_SUFFIXES = (".json", ".json.gz", ".jsonl", ".jsonl.gz", ".csv", ".csv.gz", ".parquet")
"""What a folder given as input is searched for."""


class AdsbInputError(MuasInputError):
    """An ADS-B input that cannot be read or lacks the required columns."""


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
        seconds: NDArray[np.float64] = numeric.to_numpy(dtype=float, na_value=np.nan)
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


def check_columns(frame: pd.DataFrame, name: str, altitude: Altitude) -> None:
    """Raise :class:`AdsbInputError` naming the required columns ``frame`` lacks."""
    missing = [c for c in (*REQUIRED, ALTITUDE_COLUMNS[altitude]) if c not in frame.columns]
    if missing:
        raise AdsbInputError(
            f"{name}: missing ADS-B column(s) {', '.join(missing)} "
            f"(found: {', '.join(map(str, frame.columns[:20]))})"
        )


def read_inputs(inputs: Sequence[Any], altitude: Altitude) -> tuple[pd.DataFrame, list[str]]:
    """All ``inputs`` (paths, DataFrames, ``traffic`` objects) stacked, and their names.

    Raises:
        AdsbInputError: no input, an unreadable one, or one without the required columns.
    """
    frames, names = [], []
    for item in inputs:
        if isinstance(item, str | Path):
            frame, name = read_state_vectors(item), str(item)
        else:
            frame, name = as_frame(item), f"<{type(item).__name__}>"
        check_columns(frame, name, altitude)
        names.append(name)
        frames.append(frame)
    if not frames:
        raise AdsbInputError("no ADS-B input given")
    return pd.concat(frames, ignore_index=True, sort=False), names


def _numeric(frame: pd.DataFrame, column: str) -> NDArray[np.float64]:
    if column not in frame.columns:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def state_vector_frame(raw: pd.DataFrame, altitude: Altitude) -> pd.DataFrame:
    """The state vectors in the cleaning's columns, one row per input row.

    Columns: ``time_s`` (epoch s), ``icao24`` (lower case), ``callsign`` (NA if
    blank), ``latitude`` / ``longitude`` (deg), ``altitude_ft`` (the chosen
    altitude), ``groundspeed_kt``, ``track_deg``, ``vertical_rate_fpm`` (NaN
    where missing or unreadable) and ``on_ground`` (True only where flagged).
    """
    icao = raw["icao24"].astype("string").str.strip().str.lower()
    callsign = (
        raw["callsign"].astype("string").str.strip()
        if "callsign" in raw.columns
        else pd.Series(pd.NA, index=raw.index, dtype="string")
    )
    on_ground = (
        raw["onground"].map(lambda v: v is True or str(v).lower() in ("true", "1"))
        if "onground" in raw.columns
        else pd.Series(False, index=raw.index)
    )
    return pd.DataFrame(
        {
            "time_s": epoch_seconds(raw["timestamp"]),
            "icao24": icao,
            "callsign": callsign.mask(callsign == ""),
            "latitude": _numeric(raw, "latitude"),
            "longitude": _numeric(raw, "longitude"),
            "altitude_ft": _numeric(raw, ALTITUDE_COLUMNS[altitude]),
            "groundspeed_kt": _numeric(raw, "groundspeed"),
            "track_deg": _numeric(raw, "track"),
            "vertical_rate_fpm": _numeric(raw, "vertical_rate"),
            "on_ground": on_ground.to_numpy(dtype=bool),
        }
    )


def iter_inputs(paths: Iterable[str | Path]) -> list[Path]:
    """Expand folders into the ADS-B files they hold (sorted)."""
    out: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            found = sorted(
                p for p in path.rglob("*") if p.is_file() and p.name.lower().endswith(FILE_SUFFIXES)
            )
            if not found:
                raise AdsbInputError(f"{path}: folder holds no ADS-B files")
            out.extend(found)
        else:
            out.append(path)
    return out
