"""Learning windows: the window shape, trajectory-level splits, sliding windows.

:data:`DEFAULT_WINDOW` is the one statement of the predictors' default shape
(L = 10 past steps, H = 20 future steps, 1 s step). Splits are by trajectory
(default 70/15/15, stratified by maneuver class, seeded), never by window, so
no validation or test window shares a sample with a training trajectory; the
pieces of one imported ADS-B aircraft stay in one part.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from muas.data.resample import median_step, resample_table
from muas.data.table import POSITION_COLUMNS, TableError, TrajectoryTable
from muas.errors import MuasInputError
from muas.types import FloatArray

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class WindowSpec:
    """The shape of a learning window: L past steps, H future steps, at one step."""

    history: int = 10
    """L: past positions a predictor sees, steps (the paper's 10)."""
    horizon: int = 20
    """H: future positions it forecasts, steps (the paper's 20)."""
    step_s: float = 1.0
    """Time between consecutive positions, seconds."""

    @property
    def span_s(self) -> float:
        """Seconds one window covers, history and horizon together."""
        return (self.history + self.horizon) * self.step_s


DEFAULT_WINDOW = WindowSpec()
"""The predictors' default window: L = 10, H = 20 at 1 s."""


@dataclass(frozen=True)
class Split:
    """Trajectory ids of each part."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]

    def part(self, name: str) -> tuple[str, ...]:
        if name not in SPLITS:
            raise MuasInputError(f"unknown split {name!r} (choose from {', '.join(SPLITS)})")
        ids: tuple[str, ...] = getattr(self, name)
        return ids

    def to_dict(self) -> dict[str, list[str]]:
        return {name: list(self.part(name)) for name in SPLITS}

    @classmethod
    def from_dict(cls, data: Mapping[str, Sequence[str]]) -> Split:
        return cls(*(tuple(data[name]) for name in SPLITS))


AIRCRAFT_COLUMN = "icao24"
"""The ADS-B import's aircraft address: the pieces of one aircraft's track (and its
other flights) share it, so a split keeps them in one part."""


def _units(frame: Any) -> dict[str, list[str]]:
    """Trajectory ids grouped into the units a split never cuts, by unit key.

    Each trajectory is its own unit, except where the table names an aircraft
    (:data:`AIRCRAFT_COLUMN`, non-empty): every trajectory of that aircraft in
    the same source (the ``SOURCE/`` prefix of a combined table's ids) is one
    unit. A real track cut into pieces at gaps would otherwise leak between
    train and test: the pieces are minutes apart on the same aircraft.
    """
    ids = [str(i) for i in frame["traj_id"].drop_duplicates()]
    if AIRCRAFT_COLUMN not in frame.columns:
        return {i: [i] for i in ids}
    aircraft = frame.groupby("traj_id", sort=False)[AIRCRAFT_COLUMN].first()
    units: dict[str, list[str]] = {}
    for traj_id in ids:
        address = aircraft.get(traj_id)
        if isinstance(address, str) and address:
            source = traj_id.rsplit("/", 1)[0] + "/" if "/" in traj_id else ""
            key = f"{source}aircraft:{address}"
        else:
            key = traj_id
        units.setdefault(key, []).append(traj_id)
    return units


def split_by_trajectory(
    table: TrajectoryTable,
    fractions: tuple[float, float, float] = (0.7, 0.15, 0.15),
    seed: int = 0,
    stratify: str | None = "maneuver",
) -> Split:
    """Assign whole trajectories to train / val / test.

    Within each class of ``stratify`` (when the table has that column) the
    units are shuffled with ``seed`` and cut at the fractions, so every class
    is split alike. A unit is one trajectory, or every trajectory of one
    aircraft where the table names it (imported ADS-B: the pieces of a track
    cut at gaps stay together; see :func:`_units`). A class with fewer than
    three units goes to train.
    """
    if (
        len(fractions) != 3
        or any(f < 0 for f in fractions)
        or not math.isclose(sum(fractions), 1.0)
    ):
        raise MuasInputError(
            f"split fractions must be three non-negative numbers summing to 1, got {fractions}"
        )
    frame = table.frame
    units = _units(frame)
    if stratify and stratify in frame.columns:
        by_id = frame.groupby("traj_id", sort=False)[stratify].first()
        labels = {key: str(by_id[members[0]]) for key, members in units.items()}
    else:
        labels = dict.fromkeys(units, "all")
    parts: dict[str, list[str]] = {name: [] for name in SPLITS}
    rng = np.random.default_rng(seed)
    for label in sorted(set(labels.values())):
        keys = sorted(key for key, value in labels.items() if value == label)
        order = [keys[i] for i in rng.permutation(len(keys))]
        if len(order) < 3:
            parts["train"].extend(i for key in order for i in units[key])
            continue
        n_val = max(1, round(fractions[1] * len(order))) if fractions[1] > 0 else 0
        n_test = max(1, round(fractions[2] * len(order))) if fractions[2] > 0 else 0
        n_train = len(order) - n_val - n_test
        cuts = {"train": order[:n_train], "val": order[n_train : n_train + n_val]}
        cuts["test"] = order[n_train + n_val :]
        for name, chosen in cuts.items():
            parts[name].extend(i for key in chosen for i in units[key])
    return Split(*(tuple(parts[name]) for name in SPLITS))


@dataclass(frozen=True)
class Windows:
    """Sliding windows cut from trajectories at one step.

    ``history[i]`` are the L positions up to and including time ``t0[i]``;
    ``future[i]`` the H positions after it.
    """

    history: FloatArray
    """Shape (n, L, 3), metres ENU."""
    future: FloatArray
    """Shape (n, H, 3), metres ENU."""
    traj_ids: NDArray[np.object_]
    """Shape (n,): the trajectory each window comes from."""
    maneuvers: NDArray[np.object_]
    """Shape (n,): maneuver label, or ``""``."""
    t0: FloatArray
    """Shape (n,): time of the last history sample, seconds."""
    step_s: float

    def __len__(self) -> int:
        return int(self.history.shape[0])

    @classmethod
    def concatenate(cls, parts: Sequence[Windows]) -> Windows:
        """One set of windows from several at the same step (the first part's)."""
        return cls(
            history=np.concatenate([w.history for w in parts]),
            future=np.concatenate([w.future for w in parts]),
            traj_ids=np.concatenate([w.traj_ids for w in parts]),
            maneuvers=np.concatenate([w.maneuvers for w in parts]),
            t0=np.concatenate([w.t0 for w in parts]),
            step_s=parts[0].step_s,
        )

    def select(self, mask: NDArray[np.bool_]) -> Windows:
        return Windows(
            self.history[mask],
            self.future[mask],
            self.traj_ids[mask],
            self.maneuvers[mask],
            self.t0[mask],
            self.step_s,
        )


def at_step(table: TrajectoryTable, step_s: float, tolerance: float = 0.01) -> TrajectoryTable:
    """The table at ``step_s``: as it is if already there, resampled if finer.

    Raises:
        TableError: the data are coarser than ``step_s`` (upsampling would
            invent motion) or irregular with gaps longer than three steps.
    """
    current = median_step(table)
    if math.isclose(current, step_s, rel_tol=tolerance):
        steps = table.frame.groupby("traj_id", sort=False)["t"].diff().dropna()
        if np.allclose(steps, step_s, rtol=tolerance):
            return table
    if current > step_s * (1 + tolerance):
        raise TableError(
            f"the data's step ({current:g} s) is coarser than the model's step ({step_s:g} s); "
            "use data sampled at least as finely, or a model trained at a coarser step"
        )
    return resample_table(table, step_s, max_gap_s=3 * step_s + current)


def make_windows(
    table: TrajectoryTable,
    history: int = DEFAULT_WINDOW.history,
    horizon: int = DEFAULT_WINDOW.horizon,
    step_s: float = DEFAULT_WINDOW.step_s,
    stride: int = 1,
    ids: Sequence[str] | None = None,
    phases: int = 1,
) -> Windows:
    """Cut every ``L + H`` consecutive samples (every ``stride`` starts) into a window.

    Args:
        table: trajectories at any step no coarser than ``step_s``.
        history, horizon: L and H in steps.
        step_s: the predictor's step; the table is resampled to it.
        stride: start offset between consecutive windows, steps.
        ids: only these trajectories (e.g. one split part).
        phases: when the data are finer than ``step_s``, also resample with the
            grid shifted by k·step/phases (k < phases): more windows from the
            same trajectories (a training-set augmentation; never crosses a split).
    """
    if history < 2 or horizon < 1 or stride < 1 or phases < 1:
        raise MuasInputError(
            "need history >= 2, horizon >= 1, stride >= 1, phases >= 1; "
            f"got {history}, {horizon}, {stride}, {phases}"
        )
    if ids is not None:
        keep = table.frame["traj_id"].isin(set(ids))
        if not keep.any():
            raise TableError("none of the requested trajectories is in the table")
        table = table.replace_frame(table.frame[keep])
    if phases > 1 and median_step(table) < step_s * 0.99:
        parts = [
            make_windows(
                table.replace_frame(table.frame.assign(t=table.frame["t"] - k * step_s / phases)),
                history,
                horizon,
                step_s,
                stride,
            )
            for k in range(phases)
        ]
        return Windows.concatenate(parts)
    table = at_step(table, step_s)
    span = history + horizon
    pieces: dict[str, list[Any]] = {k: [] for k in ("history", "future", "ids", "maneuvers", "t0")}
    for traj_id, rows in table.groups():
        positions = rows[list(POSITION_COLUMNS)].to_numpy(dtype=float)
        if len(positions) < span:
            continue
        starts = np.arange(0, len(positions) - span + 1, stride)
        index = starts[:, None] + np.arange(span)[None, :]
        cut = positions[index]
        pieces["history"].append(cut[:, :history])
        pieces["future"].append(cut[:, history:])
        pieces["ids"].append(np.full(len(starts), traj_id, dtype=object))
        label = str(rows["maneuver"].iloc[0]) if "maneuver" in rows.columns else ""
        pieces["maneuvers"].append(np.full(len(starts), label, dtype=object))
        pieces["t0"].append(rows["t"].to_numpy()[starts + history - 1])
    if not pieces["history"]:
        raise TableError(
            f"no trajectory is long enough for a window of {history} + {horizon} steps "
            f"at {step_s:g} s ({span * step_s:g} s)"
        )
    return Windows(
        history=np.concatenate(pieces["history"]),
        future=np.concatenate(pieces["future"]),
        traj_ids=np.concatenate(pieces["ids"]),
        maneuvers=np.concatenate(pieces["maneuvers"]),
        t0=np.concatenate(pieces["t0"]),
        step_s=step_s,
    )
