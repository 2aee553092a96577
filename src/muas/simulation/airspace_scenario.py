"""Airspace scenarios: N UAVs on their missions and M manned aircraft in one area.

A scenario is an area (a square of side ``area_m``, x east and y north from its
south-west corner, z height above ground), a duration, the UAVs' routes
(waypoints flown at a constant speed, :class:`~muas.safety.paths.WaypointRoute`)
and the manned flights (positions and velocities at the simulation step from
their first sample on). It is drawn by :func:`generate_scenario` or read from
a TOML file by :func:`load_airspace_scenario`.

Drawn traffic (:func:`generate_scenario`):

- **UAVs**: start at least ``min_start_spacing_m`` apart inside the area, at a
  height drawn in 100–400 ft (the sUAS band below 400 ft AGL), a speed drawn in
  18–30 m/s (the encounter-model suite's), and fly random waypoints inside the
  area at that height (legs of 500 m or more, turns of at most 90°), enough of
  them for the whole duration.
- **Manned aircraft**: ``n_manned`` slots of the MIT Lincoln Laboratory
  uncorrelated encounter model (default ``fwse-1200exclude``, lowest altitude
  layer, 50–500 ft AGL, where the UAVs fly). At the start every slot's aircraft is
  inside the area at a uniform position and heading; when an aircraft leaves the
  area (by ``exit_margin_m``) its slot draws a new one on the area's edge, headed
  inwards, so that ``n_manned`` aircraft are in the area at all times (flights
  arrive as the area's boundary traffic would). An arrival flies a straight, level
  lead-in of ``entry_lead_m`` to the edge at its track's first velocity before it
  (overlapping the previous aircraft of its slot): it is seen by a UAV near the edge
  from its sensor's range, not appearing beside it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from muas.data.encounter_model import sample_tracks
from muas.data.encounter_model.model_file import load_encounter_model
from muas.data.table import TrajectoryTable, read_table
from muas.data.units import FOOT_M
from muas.errors import MuasInputError
from muas.simulation.metrics import NMAC_HORIZONTAL_M
from muas.types import FloatArray

UavRule = Literal["cooperative", "right-hand"]
UAV_RULES: tuple[str, ...] = ("cooperative", "right-hand")
"""How two UAVs resolve a conflict between them (docs/airspace.md)."""
UAV_ALTITUDE_FT = (100.0, 400.0)
UAV_SPEED_MPS = (18.0, 30.0)
POOL_DURATION_S = 1500.0
"""Length of the drawn manned tracks, s: one that has not left the area by then (a
circling aircraft) ends there and its slot draws the next."""


@dataclass(frozen=True)
class UavMission:
    """One UAV: waypoints (W, 3) m flown in straight legs at ``speed_mps``."""

    waypoints: FloatArray
    speed_mps: float


@dataclass(frozen=True)
class MannedFlight:
    """One manned flight: present from step ``start_step`` for ``len(positions)`` steps."""

    name: str
    start_step: int
    positions: FloatArray
    """(K, 3) m at the simulation step."""
    velocities: FloatArray
    """(K, 3) m/s."""

    @property
    def end_step(self) -> int:
        """The first step after the flight (exclusive)."""
        return self.start_step + len(self.positions)


@dataclass(frozen=True)
class AirspaceScenario:
    """What one airspace run flies."""

    area_m: float
    duration_s: float
    uavs: tuple[UavMission, ...]
    manned: tuple[MannedFlight, ...]
    dt_s: float = 0.1
    seed: int = 0
    """The run's random numbers (sensor noise, the risk's Monte Carlo) derive from it."""
    source: str = "generated"
    """Where the traffic comes from (``generated`` or the scenario file)."""

    @property
    def steps(self) -> int:
        return round(self.duration_s / self.dt_s)

    def check(self) -> None:
        """Refuse routes outside the area and aircraft that start on top of each other."""
        where = self.source
        if not (self.area_m > 0 and math.isfinite(self.area_m)):
            raise MuasInputError(f"{where}: the area must be > 0 m, got {self.area_m}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise MuasInputError(f"{where}: the duration must be > 0 s, got {self.duration_s}")
        if not self.uavs:
            raise MuasInputError(f"{where}: an airspace needs at least one UAV")
        for i, uav in enumerate(self.uavs):
            w = np.asarray(uav.waypoints, dtype=float)
            if w.ndim != 2 or w.shape[1] != 3 or len(w) < 2:
                raise MuasInputError(f"{where}: UAV {i}: a route needs two or more [x, y, z]")
            outside = (w[:, :2] < 0).any(axis=1) | (w[:, :2] > self.area_m).any(axis=1)
            if outside.any():
                k = int(np.flatnonzero(outside)[0])
                raise MuasInputError(
                    f"{where}: UAV {i}: waypoint {k} {w[k].tolist()} is outside the "
                    f"{self.area_m:g} m area"
                )
            if not (w[:, 2] > 0).all():
                raise MuasInputError(f"{where}: UAV {i}: a waypoint is at or below the ground")
            if not UAV_SPEED_MPS[0] * 0.25 <= uav.speed_mps <= 35.0:
                raise MuasInputError(
                    f"{where}: UAV {i}: speed {uav.speed_mps} m/s is outside the UAV's 5–35 m/s"
                )
        starts = [(f"UAV {i}", np.asarray(u.waypoints[0], float)) for i, u in enumerate(self.uavs)]
        starts += [(f.name, f.positions[0]) for f in self.manned if f.start_step == 0]
        points = np.array([p for _, p in starts])
        gap = np.linalg.norm(points[:, None, :2] - points[None, :, :2], axis=-1)
        gap[np.arange(len(points)), np.arange(len(points))] = np.inf
        vertical = np.abs(points[:, None, 2] - points[None, :, 2])
        close = (gap < NMAC_HORIZONTAL_M) & (vertical < 100 * FOOT_M)
        if close.any():
            a, b = (int(v) for v in np.argwhere(close)[0])
            raise MuasInputError(
                f"{where}: {starts[a][0]} and {starts[b][0]} start {gap[a, b]:.0f} m apart "
                "(inside each other's NMAC volume)"
            )


def _random_route(
    rng: np.random.Generator, start: FloatArray, area_m: float, length_m: float
) -> FloatArray:
    """Waypoints from ``start`` to random points in the area until the route is long enough."""
    points = [start]
    total = 0.0
    tries = 0
    while total < length_m:
        nxt = np.array([*rng.uniform(0.0, area_m, 2), start[2]])
        leg = nxt - points[-1]
        length = float(np.linalg.norm(leg))
        tries += 1
        if length < min(500.0, 0.25 * area_m):
            continue
        # Turns of at most 90° (a sharper one leaves a 0.5 g UAV far off its route), unless
        # a waypoint in a corner leaves no room ahead (then any direction, after 200 tries).
        if len(points) > 1 and tries < 200 and float((points[-1] - points[-2]) @ leg) < 0.0:
            continue
        points.append(nxt)
        total += length
        tries = 0
    return np.array(points)


def _edge_start(rng: np.random.Generator, area_m: float) -> tuple[tuple[float, float], float]:
    """A point on the area's edge and a heading (clockwise from north) into the area."""
    side = int(rng.integers(4))
    u = float(rng.uniform(0.0, area_m))
    point = [(u, 0.0), (area_m, u), (u, area_m), (0.0, u)][side]
    target = rng.uniform(0.2 * area_m, 0.8 * area_m, 2)
    heading = math.atan2(target[0] - point[0], target[1] - point[1])
    return point, heading


def _lead_in(
    start: FloatArray, velocity: FloatArray, step: int, length_m: float, dt_s: float
) -> tuple[int, FloatArray, FloatArray]:
    """The straight, level lead-in (L, 3) positions and velocities before a track that
    starts at ``start`` with ``velocity`` at ``step``, and the step it begins at
    (``length_m`` of flight, cut at step 0; none for the aircraft there at the start)."""
    level = np.array([velocity[0], velocity[1], 0.0])
    speed = float(np.hypot(level[0], level[1]))
    if step == 0 or length_m <= 0 or speed < 1e-6:
        return step, np.zeros((0, 3)), np.zeros((0, 3))
    begin = max(step - round(length_m / speed / dt_s), 0)
    before = (step - np.arange(begin, step))[:, None] * dt_s  # (L, 1) s ahead of the start
    positions: FloatArray = start[None, :] - before * level[None, :]
    return begin, positions, np.tile(level, (step - begin, 1))


def draw_manned(
    rng: np.random.Generator,
    model: str,
    n_manned: int,
    area: float,
    steps: int,
    dt_s: float,
    starts: list[FloatArray],
    exit_margin_m: float = 500.0,
    entry_lead_m: float = 3000.0,
) -> list[MannedFlight]:
    """The manned flights of ``n_manned`` slots over ``steps`` (module docstring); the
    aircraft in the area at the start are placed 500 m or more from ``starts`` (m) and
    from each other; later arrivals fly an ``entry_lead_m`` lead-in to the edge."""
    encounter_model = load_encounter_model(model)
    pool_s = min(steps * dt_s, POOL_DURATION_S)
    pool: list[tuple[FloatArray, FloatArray]] = []

    def next_track() -> tuple[FloatArray, FloatArray]:
        # Tracks are drawn in batches (the model's sampling is vectorised across tracks)
        # from the origin heading north, then rotated and moved to their start.
        if not pool:
            batch = sample_tracks(
                encounter_model,
                4 * n_manned + 4,
                pool_s,
                rng,
                altitude_layer=1,
                dt_s=dt_s,
                heading_rad=0.0,
            )
            pool.extend(zip(batch.positions_m, batch.velocities_mps, strict=True))
        return pool.pop(0)

    flights: list[MannedFlight] = []
    placed: list[FloatArray] = []  # the aircraft in the area at the start: 500 m apart too
    for slot in range(n_manned):
        step = 0
        while step < steps:
            if step == 0:
                for _ in range(10_000):
                    point = rng.uniform(0.0, area, 2)
                    if all(np.linalg.norm(point - s[:2]) >= 500 for s in [*starts, *placed]):
                        break
                placed.append(point)
                heading = float(rng.uniform(0.0, 2 * math.pi))
            else:
                edge, heading = _edge_start(rng, area)
                point = np.asarray(edge, dtype=float)
            positions, velocities = next_track()
            # Heading is clockwise from north: rotate the east/north plane by −heading.
            c, s_ = math.cos(heading), math.sin(heading)
            rotation = np.array([[c, -s_], [s_, c]])
            positions = positions.copy()
            velocities = velocities.copy()
            positions[:, :2] = positions[:, :2] @ rotation + np.asarray(point)
            velocities[:, :2] = velocities[:, :2] @ rotation
            xy = positions[:, :2]
            out = ((xy < -exit_margin_m) | (xy > area + exit_margin_m)).any(axis=1)
            end = int(np.argmax(out)) if out.any() else len(positions)
            end = max(min(end, steps - step), 1)
            name = f"manned-{slot:02d}-{len(flights):04d}"
            begin, lead_p, lead_v = _lead_in(positions[0], velocities[0], step, entry_lead_m, dt_s)
            flights.append(
                MannedFlight(
                    name,
                    begin,
                    np.concatenate([lead_p, positions[:end]]),
                    np.concatenate([lead_v, velocities[:end]]),
                )
            )
            step += end
    return flights


def generate_scenario(
    n_uavs: int,
    n_manned: int,
    area_km: float = 10.0,
    duration_s: float = 1800.0,
    seed: int = 0,
    model: str = "fwse-1200exclude",
    *,
    dt_s: float = 0.1,
    min_start_spacing_m: float = 500.0,
    exit_margin_m: float = 500.0,
    entry_lead_m: float = 3000.0,
) -> AirspaceScenario:
    """Draw an airspace (see the module docstring); the same arguments, the same scenario."""
    for name, value in (("--uavs", n_uavs), ("--manned", n_manned)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise MuasInputError(f"{name} must be an integer >= 0, got {value!r}")
    if n_uavs < 1:
        raise MuasInputError("--uavs must be at least 1")
    if not (area_km > 0 and math.isfinite(area_km)):
        raise MuasInputError(f"--area must be > 0 km, got {area_km}")
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise MuasInputError(f"--duration must be > 0 s, got {duration_s}")
    if not (entry_lead_m >= 0 and math.isfinite(entry_lead_m)):
        raise MuasInputError(f"the entry lead-in must be >= 0 m, got {entry_lead_m}")
    area = area_km * 1000.0
    rng = np.random.default_rng([seed, 17])
    uavs: list[UavMission] = []
    starts: list[FloatArray] = []
    for i in range(n_uavs):
        for _ in range(10_000):
            height = rng.uniform(*UAV_ALTITUDE_FT) * FOOT_M
            start = np.array([*rng.uniform(0.0, area, 2), height])
            if all(np.linalg.norm(start[:2] - s[:2]) >= min_start_spacing_m for s in starts):
                break
        else:
            raise MuasInputError(
                f"cannot place {n_uavs} UAVs {min_start_spacing_m:g} m apart in a "
                f"{area_km:g} km area (UAV {i} has no room)"
            )
        starts.append(start)
        speed = float(rng.uniform(*UAV_SPEED_MPS))
        route = _random_route(rng, start, area, speed * duration_s + 2000.0)
        uavs.append(UavMission(route, speed))
    flights = draw_manned(
        rng,
        model,
        n_manned,
        area,
        round(duration_s / dt_s),
        dt_s,
        starts,
        exit_margin_m,
        entry_lead_m,
    )
    scenario = AirspaceScenario(area, duration_s, tuple(uavs), tuple(flights), dt_s, seed)
    scenario.check()
    return scenario


def replay_manned(
    table: TrajectoryTable, area_m: float, steps: int, dt_s: float = 0.1, source: str = "table"
) -> list[MannedFlight]:
    """Manned flights replayed from a trajectory table (real ADS-B, logs, simulations).

    Every trajectory is resampled to ``dt_s`` by linear interpolation (a gap in it is
    bridged on the straight line between its samples) and the whole traffic is moved so
    that the centre of the positions it has during the run (the middle of their extent,
    east and north) is the area's centre; heights are kept. Times count from the table's
    first sample; a flight starts at its first sample and ends at its last (or at the
    run's end). Velocities are the resampled positions' (central) differences.

    Raises:
        MuasInputError: a table without a trajectory inside the run's duration.
    """
    frame = table.frame
    t0 = float(frame["t"].min())
    flown = frame[frame["t"] - t0 <= steps * dt_s]
    low = flown[["x", "y"]].min().to_numpy()
    high = flown[["x", "y"]].max().to_numpy()
    shift = np.array([area_m / 2.0, area_m / 2.0]) - (low + high) / 2.0
    flights: list[MannedFlight] = []
    for traj_id, track in table.groups():
        times = track["t"].to_numpy(dtype=float) - t0
        first = math.ceil(times[0] / dt_s - 1e-9)
        last = min(math.floor(times[-1] / dt_s + 1e-9), steps)
        if last - first < 2:
            continue
        grid = np.arange(first, last + 1) * dt_s
        positions = np.column_stack(
            [np.interp(grid, times, track[c].to_numpy(dtype=float)) for c in ("x", "y", "z")]
        )
        positions[:, :2] += shift
        velocities = np.gradient(positions, dt_s, axis=0)
        flights.append(MannedFlight(f"manned-{traj_id}", first, positions, velocities))
    if not flights:
        raise MuasInputError(f"{source}: no trajectory of two or more samples within the run")
    return flights


def _number(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MuasInputError(f"{where}: {key} must be a number, got {value!r}")
    return float(value)


def load_airspace_scenario(path: str | Path) -> tuple[AirspaceScenario, dict[str, Any]]:
    """Read a scenario file (docs/airspace.md); returns the scenario and its ``[run]`` table.

    ``[airspace]`` area_km, duration_s, seed; ``[[uav]]`` waypoints (metres in the
    area's frame) and speed_mps; ``[manned]`` count and model (encounter-model traffic
    drawn as :func:`generate_scenario` draws it), or ``table`` (a trajectory table
    replayed, :func:`replay_manned`; relative to the file), or none for UAVs only.
    """
    path = Path(path)
    where = str(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MuasInputError(f"{where}: no such scenario file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise MuasInputError(f"{where}: not a TOML file ({error})") from None
    known = {"airspace", "uav", "manned", "run"}
    unknown = sorted(set(document) - known)
    if unknown:
        raise MuasInputError(f"{where}: unknown section [{unknown[0]}]")
    air = document.get("airspace")
    if not isinstance(air, dict):
        raise MuasInputError(f"{where}: needs an [airspace] table with area_km and duration_s")
    area = _number(air, "area_km", f"{where} [airspace]") * 1000.0
    duration = _number(air, "duration_s", f"{where} [airspace]")
    seed = int(_number(air, "seed", f"{where} [airspace]", 0))
    uav_tables = document.get("uav", [])
    if not isinstance(uav_tables, list) or not uav_tables:
        raise MuasInputError(f"{where}: needs at least one [[uav]] with waypoints and speed_mps")
    uavs = []
    for i, table in enumerate(uav_tables):
        try:
            w = np.asarray(table.get("waypoints", []), dtype=float)
        except (TypeError, ValueError):
            raise MuasInputError(
                f"{where}: [[uav]] {i}: waypoints must be [x, y, z] numbers"
            ) from None
        if w.ndim != 2 or w.shape[1] != 3:
            raise MuasInputError(
                f"{where}: [[uav]] {i}: waypoints must be a list of [x, y, z], got shape {w.shape}"
            )
        uavs.append(UavMission(w, _number(table, "speed_mps", f"{where} [[uav]] {i}")))
    manned_table = document.get("manned", {"count": 0})
    steps = round(duration / 0.1)
    if "table" in manned_table:
        replay = Path(str(manned_table["table"]))
        if not replay.is_absolute():
            replay = path.parent / replay
        flights = replay_manned(read_table(replay), area, steps, 0.1, str(replay))
    else:
        count = int(_number(manned_table, "count", f"{where} [manned]", 0))
        model = str(manned_table.get("model", "fwse-1200exclude"))
        starts = [np.asarray(u.waypoints[0], dtype=float) for u in uavs]
        rng = np.random.default_rng([seed, 18])
        flights = draw_manned(rng, model, count, area, steps, 0.1, starts)
    scenario = AirspaceScenario(area, duration, tuple(uavs), tuple(flights), 0.1, seed, where)
    scenario.check()
    run = document.get("run", {})
    if not isinstance(run, dict):
        raise MuasInputError(f"{where}: [run] must be a table")
    return scenario, run


__all__ = [
    "UAV_RULES",
    "AirspaceScenario",
    "MannedFlight",
    "UavMission",
    "UavRule",
    "generate_scenario",
    "load_airspace_scenario",
    "replay_manned",
]
