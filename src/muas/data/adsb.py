"""ADS-B import: state vectors -> cleaned, resampled trajectory table.

Reading the inputs (files, DataFrames, ``traffic`` objects) into one
state-vector frame is :mod:`muas.data.adsb_read`; this module cleans that
frame. What it does, in order, counting every row it drops:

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
5. bridges gaps (missing reports, and the stale positions dropped in 2) up
   to ``bridge_gap_s`` long and splits each aircraft's track at longer ones,
   then drops pieces shorter than ``min_duration_s``. A track is never split
   at a gap of ``max_gap_steps`` missing steps or fewer; a step is ``dt_s``
   or the aircraft's own median reporting interval, whichever is longer, so
   that a 5 s feed imported at 1 s is not split at every sample;
6. resamples each piece to multiples of ``dt_s``. Velocities come from the
   reported ground speed, track and vertical rate where present, else from
   positions. With bridging on (``bridge_gap_s > 0``), the rows inside a gap
   (more than 1.5 reporting intervals between the reports around them) are
   marked ``interpolated = True`` and follow the cubic Hermite curve through
   the reports at both ends with their reported velocities (a straight line
   where a velocity is missing or disagrees with the positions, see
   :data:`BRIDGE_SPEED_TOLERANCE`): a turning aircraft stays on its arc.
   ``bridge_gap_s = 0`` is the import of earlier versions, unchanged (gaps
   interpolated linearly up to ``max_gap_steps``, no ``interpolated``
   column).

Barometric altitude is used as height by default (it is what every ADS-B
message carries); ``altitude="geometric"`` takes ``geoaltitude``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from muas.data.adsb_read import (
    ALTITUDE_COLUMNS,
    AdsbInputError,
    Altitude,
    read_inputs,
    state_vector_frame,
)
from muas.data.geo import GeodeticOrigin, geodetic_to_enu
from muas.data.resample import hermite_bridge, time_grid
from muas.data.table import TrajectoryTable
from muas.data.units import FOOT_M, FOOT_PER_MINUTE_MPS, KNOT_MPS
from muas.data.windows import DEFAULT_WINDOW
from muas.errors import MuasInputError

MIN_ALTITUDE_FT = -2_000.0
MAX_ALTITUDE_FT = 60_000.0
STALE_SPEED_KT = 5.0
"""Above this ground speed an unchanged position is a stale one."""
GAP_INTERVALS = 1.5
"""Reports further apart than this many reporting intervals have a gap between them
(at least one report missing): the rows there are marked ``interpolated``."""
BRIDGE_SPEED_TOLERANCE = (0.25, 5.0)
"""(fraction of the reported speed, m/s): a gap whose mean velocity (chord over time)
differs from the mean of the reported end velocities by more than this is bridged
with a straight line, not a curve. A real turn of up to 90° across the gap stays
within 0.19 of the speed; more means the positions and velocities disagree (a
position time-stamped late, as OpenSky's feed has), and a curve forced through
both would overshoot."""


@dataclass(frozen=True)
class AdsbImportSettings:
    """How state vectors become trajectories."""

    dt_s: float = DEFAULT_WINDOW.step_s
    """Output step in seconds; the predictors' default step suits them."""
    max_gap_steps: int = 3
    """A track is never split where this many steps (of ``dt_s``, or of the aircraft's
    reporting interval where longer) or fewer are missing."""
    bridge_gap_s: float = 20.0
    """Gaps between reports up to this long, s, are bridged (interpolated rows, marked in
    the ``interpolated`` column) rather than split. 20 s: at 1 Hz the shipped samples'
    gaps are 2–15 s (stale reports, dropped messages), and across 20 s of a standard-rate
    turn the Hermite bridge stays within 4 m of the arc, below ADS-B's own position
    error. 0: no bridging, the import of earlier versions."""
    min_duration_s: float = DEFAULT_WINDOW.span_s
    """Pieces shorter than this are dropped (30 s: one default window, history and horizon)."""
    max_speed_mps: float = 400.0
    """Horizontal speed no aircraft in ADS-B airspace reaches (about 780 kt)."""
    max_vertical_speed_mps: float = 120.0
    """Vertical speed beyond any airliner or GA aircraft (about 23 600 ft/min)."""
    jump_confirm_samples: int = 5
    """Consistent samples after a jump that make it a real discontinuity (split, not drop)."""
    altitude: Altitude = "barometric"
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
        if not (math.isfinite(self.bridge_gap_s) and self.bridge_gap_s >= 0):
            raise MuasInputError(
                f"bridge_gap_s must be a number of seconds >= 0, got {self.bridge_gap_s}"
            )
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
    bridged_gaps: int = 0
    """Gaps interpolated across (and marked) instead of split."""
    interpolated_rows: int = 0
    """Written rows inside bridged gaps (``interpolated`` is true)."""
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
            "bridged_gaps": self.bridged_gaps,
            "interpolated_rows": self.interpolated_rows,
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
        if self.bridged_gaps:
            out.append(
                f"bridged {self.bridged_gaps} gaps: {self.interpolated_rows} rows interpolated "
                "(marked in column 'interpolated')"
            )
        out.append(
            f"split {self.gap_splits} times at gaps and {self.jump_splits} times at confirmed "
            f"jumps; dropped {self.pieces_too_short} pieces too short"
        )
        out.append(f"wrote {self.trajectories} trajectories, {self.rows_written} rows")
        return out

    def coarse_note(self, dt_s: float) -> str | None:
        """A line saying the rows between reports are interpolated, when reports are
        coarser than the output step ``dt_s``; else None."""
        if not math.isfinite(self.median_input_step_s) or self.median_input_step_s <= 1.5 * dt_s:
            return None
        return (
            f"note: the aircraft report every {self.median_input_step_s:.3g} s (median): the "
            f"{dt_s:g} s rows between reports are linear interpolation, not measurements"
        )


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
    raw, summary.files = read_inputs(inputs, settings.altitude)
    summary.rows_read = len(raw)
    clean = _clean_rows(state_vector_frame(raw, settings.altitude), settings, summary)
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
    if "interpolated" in out.columns:
        summary.interpolated_rows = int(out["interpolated"].sum())
    summary.trajectories = int(out["traj_id"].nunique())
    summary.rows_written = len(out)
    metadata = {
        "source": "adsb",
        "dt_s": settings.dt_s,
        "time_origin_utc_s": time_origin,
        "time_origin_utc": pd.Timestamp(time_origin, unit="s", tz="UTC").isoformat(),
        "altitude": settings.altitude,
        # The reports' own median interval: where it is coarser than dt_s, the rows
        # between reports are linear interpolation (muas train says so per source).
        "report_step_s": (
            summary.median_input_step_s if math.isfinite(summary.median_input_step_s) else None
        ),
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


def _clean_rows(
    frame: pd.DataFrame, settings: AdsbImportSettings, summary: AdsbImportSummary
) -> pd.DataFrame:
    """Steps 1 and 2 on a state-vector frame (:func:`muas.data.adsb_read.state_vector_frame`)."""
    altitude_column = ALTITUDE_COLUMNS[settings.altitude]
    icao = frame["icao24"]
    checks: list[tuple[str, NDArray[np.bool_]]] = [
        ("time stamp missing or unreadable", ~np.isfinite(frame["time_s"].to_numpy())),
        ("icao24 missing", (icao.isna() | (icao == "")).to_numpy(dtype=bool)),
        (
            "latitude missing or beyond ±90°",
            ~(np.abs(frame["latitude"].to_numpy()) <= 90.0),
        ),
        (
            "longitude missing or beyond ±180°",
            ~(np.abs(frame["longitude"].to_numpy()) <= 180.0),
        ),
        (
            f"{altitude_column} missing or outside [{MIN_ALTITUDE_FT:g}, {MAX_ALTITUDE_FT:g}] ft",
            ~(
                (frame["altitude_ft"].to_numpy() >= MIN_ALTITUDE_FT)
                & (frame["altitude_ft"].to_numpy() <= MAX_ALTITUDE_FT)
            ),
        ),
    ]
    if settings.drop_on_ground:
        checks.append(("on ground", frame["on_ground"].to_numpy(dtype=bool)))
    dropped = np.zeros(len(frame), dtype=bool)
    for reason, bad in checks:
        new = bad & ~dropped  # each row counts once, under its first reason
        if new.any():
            summary.dropped[reason] += int(new.sum())
        dropped |= bad
    clean = frame[~dropped].sort_values(["icao24", "time_s"], kind="stable")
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
    max_gap_s = max(
        (settings.max_gap_steps + 1) * max(settings.dt_s, native_step), settings.bridge_gap_s
    )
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
        frame = _resample_piece(icao24, int(k), piece, settings, time_origin)
        if settings.bridge_gap_s > 0:
            summary.bridged_gaps += _bridge_gaps(frame, piece, native_step, time_origin)
        pieces.append(frame)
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


def _bridge_gaps(
    frame: pd.DataFrame, piece: pd.DataFrame, native_step: float, time_origin: float
) -> int:
    """Mark the rows of ``frame`` inside gaps of ``piece`` and lay them on Hermite curves.

    Edits ``frame`` (one resampled piece) in place; returns the number of gaps that
    hold at least one of its rows.
    """
    time_s = piece["time_s"].to_numpy()
    grid = frame["t"].to_numpy() + time_origin
    # The report at or before each row, and whether the row lies strictly inside a gap after it.
    tolerance = 1e-6 * max(native_step, 1e-3)
    before = np.clip(np.searchsorted(time_s, grid + tolerance, "right") - 1, 0, time_s.size - 2)
    is_gap = np.diff(time_s) > GAP_INTERVALS * native_step
    after_start = grid > time_s[before] + tolerance
    inside = is_gap[before] & after_start & (grid < time_s[before + 1] - tolerance)
    frame["interpolated"] = inside
    if not inside.any():
        return 0
    rows, start = np.flatnonzero(inside), before[inside]
    positions = piece[["x", "y", "z"]].to_numpy()
    reported = np.column_stack(list(_reported_velocities(piece).values()))
    v0, v1 = reported[start], reported[start + 1]
    p0, p1 = positions[start], positions[start + 1]
    t0, t1 = time_s[start], time_s[start + 1]
    # Per axis: a curve where both ends report a velocity ...
    curved = np.isfinite(v0) & np.isfinite(v1)
    v0, v1 = np.where(curved, v0, 0.0), np.where(curved, v1, 0.0)
    # ... and the gap's mean velocity agrees with them (else the feed contradicts itself).
    chord = np.where(curved, (p1 - p0) / (t1 - t0)[:, None], 0.0)
    fraction, floor = BRIDGE_SPEED_TOLERANCE
    speed = np.maximum(np.linalg.norm(v0, axis=1), np.linalg.norm(v1, axis=1))
    agrees = np.linalg.norm(chord - (v0 + v1) / 2, axis=1) <= fraction * speed + floor
    curved &= agrees[:, None]
    curve, slope = hermite_bridge(t0, t1, p0, p1, v0, v1, grid[rows])
    for k, (position, velocity) in enumerate((("x", "vx"), ("y", "vy"), ("z", "vz"))):
        use = rows[curved[:, k]]
        frame.loc[frame.index[use], position] = curve[curved[:, k], k]
        frame.loc[frame.index[use], velocity] = slope[curved[:, k], k]
    return int(np.unique(start).size)


def _reported_velocities(piece: pd.DataFrame) -> dict[str, NDArray[np.float64]]:
    """ENU velocity components, m/s, from ground speed, track and vertical rate (NaN if missing)."""
    speed = piece["groundspeed_kt"].to_numpy() * KNOT_MPS
    track = np.radians(piece["track_deg"].to_numpy())
    climb = piece["vertical_rate_fpm"].to_numpy() * FOOT_PER_MINUTE_MPS
    return {"vx": speed * np.sin(track), "vy": speed * np.cos(track), "vz": climb}


def _velocities(
    piece: pd.DataFrame,
    time_s: NDArray[np.float64],
    query: NDArray[np.float64],
    positions: dict[str, NDArray[np.float64]],
) -> dict[str, NDArray[np.float64]]:
    reported = _reported_velocities(piece)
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
