"""Sample aircraft tracks from an encounter model (SI units inside).

The procedure follows the model's README:

1. The initial network gives every variable's bin (optionally conditioned on
   the altitude layer; the layer's ancestors, e.g. geographic domain and
   airspace class, are then drawn from their exact posterior).
2. Bins become values drawn uniformly inside the bin; the bin of a rate that
   straddles zero (lower < 0 < upper) gives exactly 0 (level, straight,
   constant speed).
3. Every model step (1 s) the dynamic network draws the next bin of each
   updated rate given its parents; a rate whose bin changed is drawn again in
   its new bin, one whose bin did not change is drawn again with the file's
   resample probability, else it keeps its value. A parent configuration never
   seen in the data keeps the current bin.
4. The rates are held over each second and integrated at ``dt_s``: speed
   (taken as the horizontal speed, no wind) kept inside the model's speed
   bounds, altitude inside the model's altitude scope, heading free.

Frame: x east, y north, z up (metres, z = height above ground); heading is
clockwise from north, a positive turn rate turns right.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from muas.data.encounter_model.model_file import EncounterModel, load_encounter_model
from muas.data.encounter_model.network import IntArray
from muas.data.table import TrajectoryTable
from muas.data.units import FOOT_M, FOOT_PER_MINUTE_MPS, KNOT_MPS
from muas.errors import MuasInputError
from muas.types import FloatArray

MODEL_STEP_S = 1.0
"""Time step of the dynamic network: the rates change at most once a second."""
RATE_ROLES = ("acceleration", "vertical_rate", "turn_rate")
"""Order of the rate columns in :attr:`Track.rates_si` and :attr:`Track.rate_bins`."""
TO_SI = {
    "layer": FOOT_M,
    "speed": KNOT_MPS,
    "acceleration": KNOT_MPS,
    "vertical_rate": FOOT_PER_MINUTE_MPS,
    "turn_rate": math.pi / 180.0,
}
"""Factor from the file's unit (ft, kt, kt/s, ft/min, deg/s) to SI (m, m/s, m/s², m/s, rad/s)."""
SPEED_LIMITS = ("conditional", "model")
"""How :func:`sample_tracks` bounds the speed (see there)."""
SPEED_PERCENTILES = (0.01, 0.99)
"""Quantiles of the conditional speed distribution used as limits."""
_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class InitialStates:
    """Initial states of ``n`` tracks, in the model's bins and units."""

    bins: IntArray
    """(n, n_variables) 0-based bins of every initial variable."""
    values: FloatArray
    """(n, n_variables) values in the file's units; NaN for categorical variables."""


@dataclass(frozen=True, eq=False)
class Track:
    """One sampled track. ``T`` samples, ``S`` model seconds."""

    times_s: FloatArray
    """(T,) seconds from 0."""
    positions_m: FloatArray
    """(T, 3) metres, x east, y north, z height above ground."""
    velocities_mps: FloatArray
    """(T, 3) m/s, ENU."""
    altitude_layer: int
    """The model's altitude layer the track started in, 1-based (1 = lowest)."""
    rate_bins: IntArray
    """(S, 3) 0-based bins of acceleration, vertical rate, turn rate each second."""
    rates_si: FloatArray
    """(S, 3) acceleration m/s², vertical rate m/s, turn rate rad/s, each second."""


@dataclass(frozen=True, eq=False)
class TrackBatch:
    """``n`` tracks sampled together (same times)."""

    times_s: FloatArray
    """(T,) seconds from 0."""
    positions_m: FloatArray
    """(n, T, 3) metres ENU."""
    velocities_mps: FloatArray
    """(n, T, 3) m/s ENU."""
    altitude_layers: IntArray
    """(n,) 1-based starting altitude layer of each track."""
    initial: InitialStates
    """The sampled initial states."""
    rate_bins: IntArray
    """(n, S, 3) bins of acceleration, vertical rate, turn rate each second."""
    rates_si: FloatArray
    """(n, S, 3) acceleration m/s², vertical rate m/s, turn rate rad/s each second."""

    def __len__(self) -> int:
        return int(self.positions_m.shape[0])

    def track(self, index: int) -> Track:
        return Track(
            times_s=self.times_s,
            positions_m=self.positions_m[index],
            velocities_mps=self.velocities_mps[index],
            altitude_layer=int(self.altitude_layers[index]),
            rate_bins=self.rate_bins[index],
            rates_si=self.rates_si[index],
        )


def as_model(model: EncounterModel | str | Path) -> EncounterModel:
    """An :class:`EncounterModel` from itself, a shipped name or a file path."""
    return model if isinstance(model, EncounterModel) else load_encounter_model(model)


def check_altitude_layer(model: EncounterModel, altitude_layer: int | None) -> int | None:
    """``altitude_layer`` (1-based) if the model has it; :class:`MuasInputError` otherwise."""
    if altitude_layer is None:
        return None
    if isinstance(altitude_layer, bool) or not isinstance(altitude_layer, (int, np.integer)):
        raise MuasInputError(f"altitude layer must be an integer, got {altitude_layer!r}")
    if not 1 <= altitude_layer <= model.n_layers:
        raise MuasInputError(
            f"altitude layer {altitude_layer} is out of range: model {model.name!r} has "
            f"{model.n_layers} layers ({model.layer_description()})"
        )
    return int(altitude_layer)


def sample_initial_states(
    model: EncounterModel | str | Path,
    n: int,
    rng: np.random.Generator,
    altitude_layer: int | None = None,
) -> InitialStates:
    """Draw ``n`` initial states from the initial network.

    ``altitude_layer`` (1-based, 1 = lowest) conditions on that layer; None
    follows the model's own distribution over layers.
    """
    model = as_model(model)
    layer = check_altitude_layer(model, altitude_layer)
    if n < 1:
        raise MuasInputError(f"the number of samples must be at least 1, got {n}")
    evidence = None if layer is None else (model.roles["layer"], layer - 1)
    try:
        bins = model.initial.sample(n, rng, evidence)
    except ValueError as exc:
        raise MuasInputError(
            f"{model.path}: cannot condition on altitude layer {layer}: {exc}"
        ) from exc
    values = np.full(bins.shape, np.nan)
    for variable in range(model.initial.n_variables):
        if model.boundaries[variable] is not None:
            values[:, variable] = values_in_bins(model, variable, bins[:, variable], rng)
    return InitialStates(bins, values)


def values_in_bins(
    model: EncounterModel, variable: int, bins: IntArray, rng: np.random.Generator
) -> FloatArray:
    """Values drawn uniformly inside ``bins`` of ``variable`` (file units).

    For a rate (an updated variable or one of :data:`RATE_ROLES`) the bin that
    straddles zero gives exactly 0.
    """
    edges = model.boundaries[variable]
    if edges is None:
        raise ValueError(f"{model.initial.labels[variable]!r} is categorical")
    low, high = edges[bins], edges[bins + 1]
    values = low + rng.random(bins.shape[0]) * (high - low)
    if variable in _rate_variables(model):
        values[(low < 0.0) & (high > 0.0)] = 0.0
    return values


def _rate_variables(model: EncounterModel) -> set[int]:
    return {i for i, _ in model.temporal_map} | {model.roles[r] for r in RATE_ROLES}


def sample_rates(
    model: EncounterModel,
    initial: InitialStates,
    n_seconds: int,
    rng: np.random.Generator,
) -> tuple[IntArray, FloatArray]:
    """Run the dynamic network for ``n_seconds`` model steps from ``initial``.

    Returns ``(bins, values)`` of shape (n, n_seconds, 3) for
    :data:`RATE_ROLES`, values in the file's units; second 0 is the initial state.
    """
    if initial.bins.shape[0] == 1:
        return _sample_rates_one(model, initial, n_seconds, rng)
    return _sample_rates_batch(model, initial, n_seconds, rng)


def _sample_rates_batch(
    model: EncounterModel,
    initial: InitialStates,
    n_seconds: int,
    rng: np.random.Generator,
) -> tuple[IntArray, FloatArray]:
    """:func:`sample_rates` of any number of tracks, vectorised over them."""
    n_initial = model.initial.n_variables
    bins = initial.bins.copy()
    values = initial.values.copy()
    columns = [model.roles[r] for r in RATE_ROLES]
    n = bins.shape[0]
    out_bins = np.zeros((n, n_seconds, len(columns)), dtype=np.int64)
    out_values = np.zeros((n, n_seconds, len(columns)))
    network = model.transition
    updated_of = dict((k, i) for i, k in model.temporal_map)
    order = [k for k in network.topological_order if k in updated_of]
    for second in range(n_seconds):
        if second > 0:
            states = np.zeros((n, network.n_variables), dtype=np.int64)
            states[:, :n_initial] = bins
            for k in order:
                states[:, k] = network.draw(k, states, rng, unseen=bins[:, updated_of[k]])
            for i, k in model.temporal_map:
                new = states[:, k]
                redraw = (new != bins[:, i]) | (rng.random(n) < model.resample_rates[i])
                if redraw.any():
                    values[redraw, i] = values_in_bins(model, i, new[redraw], rng)
                bins[:, i] = new
        out_bins[:, second] = bins[:, columns]
        out_values[:, second] = values[:, columns]
    return out_bins, out_values


def _sample_rates_one(
    model: EncounterModel,
    initial: InitialStates,
    n_seconds: int,
    rng: np.random.Generator,
) -> tuple[IntArray, FloatArray]:
    """:func:`sample_rates` of one track (every campaign run draws one) on Python numbers:
    the same draws from ``rng`` in the same order and the same comparisons and arithmetic
    as :func:`_sample_rates_batch` with one row, so the same track (tested), without a
    dozen one-element array operations per variable and second."""
    network = model.transition
    n_initial = model.initial.n_variables
    bins: list[int] = initial.bins[0].tolist()
    values: list[float] = initial.values[0].tolist()
    columns = [model.roles[r] for r in RATE_ROLES]
    updated_of = dict((k, i) for i, k in model.temporal_map)
    order = [k for k in network.topological_order if k in updated_of]
    tables = {}
    if n_seconds > 1:  # as the batch form, which reads no table without a transition
        for k in order:
            cumulative, seen = network.cumulative_table(k)
            parents, strides = network.parent_strides(k)
            tables[k] = (parents.tolist(), strides.tolist(), cumulative, seen)
    rates = _rate_variables(model)
    resample = [float(model.resample_rates[i]) for i, _ in model.temporal_map]
    out_bins = np.zeros((1, n_seconds, len(columns)), dtype=np.int64)
    out_values = np.zeros((1, n_seconds, len(columns)))
    for second in range(n_seconds):
        if second > 0:
            states = [0] * network.n_variables
            states[:n_initial] = bins
            for k in order:
                parents, strides, cumulative, seen = tables[k]
                column = sum(states[p] * stride for p, stride in zip(parents, strides, strict=True))
                u = float(rng.random((1,))[0])
                if seen[column]:
                    states[k] = sum(1 for c in cumulative[:, column].tolist() if u >= c)
                else:  # a parent configuration never seen: the bin stays
                    states[k] = bins[updated_of[k]]
            for (i, k), rate in zip(model.temporal_map, resample, strict=True):
                new = states[k]
                # Drawn whether or not the bin changed, as the batch form does.
                redraw = float(rng.random(1)[0]) < rate
                if new != bins[i] or redraw:
                    edges = model.boundaries[i]
                    if edges is None:
                        raise ValueError(f"{model.initial.labels[i]!r} is categorical")
                    low, high = float(edges[new]), float(edges[new + 1])
                    value = low + float(rng.random(1)[0]) * (high - low)
                    values[i] = 0.0 if i in rates and low < 0.0 < high else value
                bins[i] = new
        out_bins[0, second] = [bins[c] for c in columns]
        out_values[0, second] = [values[c] for c in columns]
    return out_bins, out_values


def sample_tracks(
    model: EncounterModel | str | Path,
    n_tracks: int,
    duration_s: float,
    rng: np.random.Generator,
    *,
    altitude_layer: int | None = None,
    dt_s: float = 0.1,
    heading_rad: float | None = None,
    start_east_north_m: tuple[float, float] = (0.0, 0.0),
    speed_limits: str = "conditional",
) -> TrackBatch:
    """Sample ``n_tracks`` tracks of ``duration_s`` seconds at ``dt_s``.

    Samples lie at ``t = 0, dt, ..., duration`` (``floor(duration/dt) + 1`` of them).
    Every track starts at ``start_east_north_m`` (metres) at a height drawn in its
    altitude layer, with heading ``heading_rad`` (clockwise from north) or a
    uniformly random one. ``altitude_layer``: 1-based layer to condition on, None
    for the model's own distribution. ``speed_limits``: ``"conditional"`` keeps
    each track's speed between the 1st and 99th percentile of the model's speed
    distribution given the speed's parents in the initial network (geographic
    domain, airspace class, layer in the shipped files; widened to include the
    initial speed); ``"model"`` only inside the speed variable's outer bin edges.
    Either way speed stays inside the model's speed bounds. The result depends
    on ``n_tracks`` too (draws are vectorised across tracks).
    """
    model = as_model(model)
    if isinstance(n_tracks, bool) or n_tracks < 1:
        raise MuasInputError(f"the number of tracks must be at least 1, got {n_tracks}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise MuasInputError(f"the duration must be a positive number of seconds, got {duration_s}")
    if not (math.isfinite(dt_s) and 0 < dt_s <= duration_s):
        raise MuasInputError(
            f"the step must be positive and at most the duration ({duration_s:g} s), got {dt_s}"
        )
    if speed_limits not in SPEED_LIMITS:
        raise MuasInputError(
            f"speed limits must be one of {', '.join(SPEED_LIMITS)}, got {speed_limits!r}"
        )
    initial = sample_initial_states(model, n_tracks, rng, altitude_layer)
    if heading_rad is None:
        heading0 = rng.uniform(0.0, 2.0 * math.pi, n_tracks)
    else:
        heading0 = np.full(n_tracks, float(heading_rad))
    n_samples = math.floor(duration_s / dt_s + _EPS) + 1
    times: FloatArray = np.arange(n_samples, dtype=np.float64) * dt_s
    n_seconds = math.floor(times[-1] / MODEL_STEP_S + _EPS) + 1
    rate_bins, rate_values = sample_rates(model, initial, n_seconds, rng)
    rates_si = rate_values * np.array([TO_SI[r] for r in RATE_ROLES])

    second = np.minimum(np.floor(times / MODEL_STEP_S + _EPS).astype(np.int64), n_seconds - 1)
    acceleration, vertical_rate, turn_rate = (rates_si[:, second, j] for j in range(3))
    low_v, high_v = (np.full(n_tracks, b * TO_SI["speed"]) for b in model.speed_bounds_kt)
    low_h, high_h = (b * TO_SI["layer"] for b in model.altitude_scope_ft)
    speed0 = np.clip(initial.values[:, model.roles["speed"]] * TO_SI["speed"], low_v, high_v)
    height0 = initial.values[:, model.roles["layer"]] * TO_SI["layer"]

    if speed_limits == "conditional":
        low_v, high_v = _conditional_speed_limits(model, initial)
        low_v, high_v = np.minimum(low_v, speed0), np.maximum(high_v, speed0)
    speed = _integrate_clipped(speed0, acceleration[:, :-1], dt_s, low_v, high_v)
    # One step past the end so that the last sample has a vertical speed too.
    height = _integrate_clipped(height0, vertical_rate, dt_s, low_h, high_h)
    vertical_speed = np.diff(height, axis=1) / dt_s
    heading = heading0[:, None] + np.concatenate(
        [np.zeros((n_tracks, 1)), np.cumsum(turn_rate[:, :-1] * dt_s, axis=1)], axis=1
    )
    velocities = np.stack(
        [speed * np.sin(heading), speed * np.cos(heading), vertical_speed], axis=-1
    )
    steps = 0.5 * dt_s * (velocities[:, 1:, :2] + velocities[:, :-1, :2])
    horizontal = np.concatenate([np.zeros((n_tracks, 1, 2)), np.cumsum(steps, axis=1)], axis=1)
    horizontal += np.asarray(start_east_north_m, dtype=float)
    positions = np.concatenate([horizontal, height[:, :-1, None]], axis=-1)
    layers = initial.bins[:, model.roles["layer"]] + 1
    return TrackBatch(times, positions, velocities, layers, initial, rate_bins, rates_si)


def sample_track(
    model: EncounterModel | str | Path,
    rng: np.random.Generator,
    duration_s: float,
    *,
    altitude_layer: int | None = None,
    dt_s: float = 0.1,
    heading_rad: float | None = None,
    start_east_north_m: tuple[float, float] = (0.0, 0.0),
    speed_limits: str = "conditional",
) -> Track:
    """One track: ``positions_m`` (T, 3) m and ``velocities_mps`` (T, 3) m/s.

    See :func:`sample_tracks` for the arguments; this is the call an encounter
    generator makes once per intruder.
    """
    batch = sample_tracks(
        model,
        1,
        duration_s,
        rng,
        altitude_layer=altitude_layer,
        dt_s=dt_s,
        heading_rad=heading_rad,
        start_east_north_m=start_east_north_m,
        speed_limits=speed_limits,
    )
    return batch.track(0)


def _conditional_speed_limits(
    model: EncounterModel, initial: InitialStates
) -> tuple[FloatArray, FloatArray]:
    """Per track, the speed quantiles :data:`SPEED_PERCENTILES` given the speed's parents, m/s.

    The speed is uniform inside each bin, so its distribution function is
    piecewise linear between the bin edges and is inverted exactly.
    """
    speed = model.roles["speed"]
    probs, seen = model.initial.probabilities(speed)
    columns, inverse = np.unique(
        model.initial.parent_configuration(speed, initial.bins), return_inverse=True
    )
    edges = model.edges("speed")
    cdf = np.concatenate([np.zeros((1, columns.size)), np.cumsum(probs[:, columns], axis=0)])
    limits = []
    for quantile in SPEED_PERCENTILES:
        values = np.array([np.interp(quantile, cdf[:, j], edges) for j in range(columns.size)])
        values[~seen[columns]] = edges[0] if quantile < 0.5 else edges[-1]
        limits.append(values[inverse.ravel()] * TO_SI["speed"])
    return limits[0], limits[1]


def _integrate_clipped(
    start: FloatArray,
    rate: FloatArray,
    dt_s: float,
    low: FloatArray | float,
    high: FloatArray | float,
) -> FloatArray:
    """``x[k+1] = clip(x[k] + rate[k] dt)``: shape (n, rate.shape[1] + 1).

    A cumulative sum where no track reaches a bound, a step-by-step loop for the
    tracks that do (both add exact zeros where the rate is zero).
    """
    free: FloatArray = start[:, None] + np.concatenate(
        [np.zeros((start.shape[0], 1)), np.cumsum(rate * dt_s, axis=1)], axis=1
    )
    low_n = np.broadcast_to(np.asarray(low, dtype=float), start.shape)
    high_n = np.broadcast_to(np.asarray(high, dtype=float), start.shape)
    outside = ((free < low_n[:, None]) | (free > high_n[:, None])).any(axis=1)
    if outside.any():
        for row in np.flatnonzero(outside):
            # On floats, one track at a time (numpy calls on one-element arrays cost
            # ~3 µs a step): np.clip(x + r·dt, low, high) is minimum(maximum(·, low),
            # high), and each of those returns its second argument on a tie (+0.0 for
            # maximum(-0.0, 0.0)) and a NaN first argument as it is: so do these.
            lo, hi = float(low_n[row]), float(high_n[row])
            x = float(start[row])
            path = [x]
            for r in rate[row].tolist():
                x = x + r * dt_s
                if x <= lo:
                    x = lo
                if x >= hi:
                    x = hi
                path.append(x)
            free[row] = path
    return free


def tracks_frame(
    batch: TrackBatch, aircraft: str, *, id_prefix: str | None = None, first_index: int = 0
) -> pd.DataFrame:
    """The rows of a trajectory table for ``batch`` (see :func:`tracks_to_table`)."""
    n, n_samples = batch.positions_m.shape[:2]
    prefix = id_prefix if id_prefix is not None else aircraft
    ids = np.repeat([f"{prefix}-{first_index + i:04d}" for i in range(n)], n_samples)
    return pd.DataFrame(
        {
            "traj_id": ids,
            "t": np.tile(batch.times_s, n),
            "x": batch.positions_m[..., 0].ravel(),
            "y": batch.positions_m[..., 1].ravel(),
            "z": batch.positions_m[..., 2].ravel(),
            "vx": batch.velocities_mps[..., 0].ravel(),
            "vy": batch.velocities_mps[..., 1].ravel(),
            "vz": batch.velocities_mps[..., 2].ravel(),
            "role": "manned",
            "aircraft": aircraft,
            "altitude_layer": np.repeat(batch.altitude_layers, n_samples),
        }
    )


def tracks_to_table(
    batch: TrackBatch,
    aircraft: str,
    *,
    id_prefix: str | None = None,
    first_index: int = 0,
    metadata: Mapping[str, Any] | None = None,
) -> TrajectoryTable:
    """A trajectory table of the tracks: role ``manned``, ``aircraft`` = the model's name.

    Trajectory ids are ``{id_prefix or aircraft}-{index:04d}`` counting from
    ``first_index``; an ``altitude_layer`` column (1-based) is carried along.
    """
    frame = tracks_frame(batch, aircraft, id_prefix=id_prefix, first_index=first_index)
    return TrajectoryTable.from_frame(frame, metadata=metadata, source=f"{aircraft} tracks")
