"""Generate a maneuver dataset in parallel: ``muas generate``.

Every trajectory is a task ``(class, index)`` whose parameters come from a
generator seeded with ``(seed, class, index, attempt)``: the dataset is the
same whatever the number of worker processes. A rejected flight (envelope
left, maneuver not performed, trim failure) is retried with new parameters,
up to ``max_attempts`` times, and counted.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_all_start_methods, get_context
from typing import Any

import numpy as np
import pandas as pd

from muas.data.generate.aircraft import airframe
from muas.data.generate.flight import FlightRecord, FlightRejected, FlightSpec, fly
from muas.data.generate.maneuvers import MANEUVERS, draw_entry
from muas.data.geo import GeodeticOrigin, geodetic_to_enu
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError

Advance = Callable[[int], None]


@dataclass(frozen=True)
class GenerationSettings:
    """What ``muas generate`` builds."""

    per_class: int = 100
    """Trajectories per maneuver class (the paper: 500)."""
    seed: int = 0
    """Seed of every random draw; same seed, same dataset."""
    dt_s: float = 0.1
    """Sample step of the output, seconds."""
    duration_s: float = 60.0
    """Length of each trajectory, seconds."""
    aircraft: tuple[str, ...] = ("c172x",)
    """JSBSim models to draw from, uniformly per trajectory."""
    maneuvers: tuple[str, ...] = tuple(MANEUVERS)
    """Maneuver classes to generate."""
    jobs: int = 0
    """Worker processes; 0 takes every core."""
    max_attempts: int = 8
    """Flights tried per trajectory before giving it up."""
    max_wind_mps: float = 10.0
    """Steady wind speed drawn uniformly in [0, this], from any direction."""
    turbulence: bool = True
    """Draw turbulence (none, light or moderate, equally likely)."""
    origin: GeodeticOrigin = field(default_factory=lambda: GeodeticOrigin(47.0, 8.0, 0.0))
    """ENU origin of the dataset; flights start within ``area_deg`` of it."""
    area_deg: float = 0.1
    """Start positions are drawn within ± this many degrees of the origin."""

    def __post_init__(self) -> None:
        if not isinstance(self.per_class, int) or self.per_class <= 0:
            raise MuasInputError(f"--per-class must be a positive integer, got {self.per_class}")
        if not (math.isfinite(self.dt_s) and 0 < self.dt_s <= 10):
            raise MuasInputError(f"--dt must be in (0, 10] seconds, got {self.dt_s}")
        if self.dt_s < 1.0 / 30.0 - 1e-12:
            raise MuasInputError(f"--dt {self.dt_s} is finer than the 30 Hz recording rate")
        if not (math.isfinite(self.duration_s) and self.duration_s >= 10 * self.dt_s):
            raise MuasInputError(f"duration must be at least 10 steps, got {self.duration_s} s")
        for model in self.aircraft:
            airframe(model)
        unknown = [m for m in self.maneuvers if m not in MANEUVERS]
        if unknown or not self.maneuvers:
            raise MuasInputError(
                f"unknown maneuver {', '.join(unknown) or '(none given)'} "
                f"(choose from {', '.join(MANEUVERS)})"
            )
        if self.jobs < 0:
            raise MuasInputError(f"--jobs must be >= 0, got {self.jobs}")
        if self.max_attempts < 1:
            raise MuasInputError(f"max_attempts must be >= 1, got {self.max_attempts}")

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["origin"] = self.origin.to_dict()
        out.pop("jobs")  # does not change the result
        return out


@dataclass
class GenerationReport:
    """What a generation run did."""

    trajectories: int = 0
    attempts: int = 0
    given_up: int = 0
    """Trajectories that failed every attempt (not written)."""
    rejected: Counter[str] = field(default_factory=Counter)
    """Rejected flights by reason (numbers stripped, so reasons group)."""
    examples: dict[str, str] = field(default_factory=dict)
    """The first rejection seen of each reason, with its numbers."""
    wall_s: float = 0.0
    per_class: dict[str, dict[str, float]] = field(default_factory=dict)
    """Median facts per class: speed, altitude change, heading change, bank, load."""

    def lines(self) -> list[str]:
        out = [
            f"flew {self.attempts} flights for {self.trajectories} trajectories "
            f"in {self.wall_s:.1f} s ({self.given_up} given up)"
        ]
        for reason, count in self.rejected.most_common():
            example = self.examples.get(reason, reason)
            label = f"rejected {count}:" if count == 1 else f"rejected {count}, e.g."
            out.append(f"{label} {example}")
        return out

    def reject(self, reason: str) -> None:
        """Count a rejected flight under its reason (numbers stripped), keeping an example."""
        key = _reason_key(reason)
        self.rejected[key] += 1
        self.examples.setdefault(key, reason)


@dataclass(frozen=True)
class _Task:
    maneuver_index: int
    maneuver: str
    index: int


def _spec(settings: GenerationSettings, task: _Task, attempt: int) -> FlightSpec:
    rng = np.random.default_rng([settings.seed, task.maneuver_index, task.index, attempt])
    model = settings.aircraft[int(rng.integers(len(settings.aircraft)))]
    frame = airframe(model)
    entry = draw_entry(rng, frame)
    params = MANEUVERS[task.maneuver].draw(rng, frame, settings.duration_s)
    wind_speed = rng.uniform(0, settings.max_wind_mps)
    wind_from = rng.uniform(0, 2 * math.pi)
    return FlightSpec(
        aircraft=model,
        maneuver=task.maneuver,
        params=params,
        entry=entry,
        lat_deg=settings.origin.lat_deg + float(rng.uniform(-settings.area_deg, settings.area_deg)),
        lon_deg=settings.origin.lon_deg + float(rng.uniform(-settings.area_deg, settings.area_deg)),
        wind_north_mps=float(wind_speed * math.cos(wind_from)),
        wind_east_mps=float(wind_speed * math.sin(wind_from)),
        turbulence_severity=int(rng.integers(0, 3)) if settings.turbulence else 0,
        random_seed=int(rng.integers(1, 2**31 - 1)),
        duration_s=settings.duration_s,
        dt_s=settings.dt_s,
    )


def _reason_key(reason: str) -> str:
    # "airspeed 36 kt left the envelope at t=5.0 s" -> "airspeed # kt left the envelope at t=# s"
    words = []
    for word in reason.split():
        stripped = word.strip("°%,:()")
        numeric = stripped.replace(".", "", 1).replace("-", "", 1).removeprefix("t=")
        words.append("#" if numeric.isdigit() else word)
    return " ".join(words)


def _run_task(args: tuple[GenerationSettings, _Task]) -> tuple[FlightRecord | None, str, list[str]]:
    settings, task = args
    reasons: list[str] = []
    for attempt in range(settings.max_attempts):
        spec = _spec(settings, task, attempt)
        try:
            return fly(spec), spec.aircraft, reasons
        except FlightRejected as exc:
            reasons.append(str(exc))
        except Exception as exc:  # a JSBSim failure must not stop the dataset
            reasons.append(f"error: {type(exc).__name__}: {exc}")
    return None, "", reasons


def _init_worker() -> None:
    # Each worker flies in its own folder (some models write logs there) and
    # with its stdout on /dev/null: JSBSim's C++ side prints trim messages there.
    os.environ["JSBSIM_DEBUG"] = "0"
    os.chdir(tempfile.mkdtemp(prefix="muas-jsbsim-"))
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the worker


def generate_dataset(
    settings: GenerationSettings, advance: Advance | None = None
) -> tuple[TrajectoryTable, GenerationReport]:
    """Fly ``settings.per_class`` trajectories of every class.

    Args:
        settings: what to generate.
        advance: called with 1 after each finished trajectory (for progress bars).

    Returns:
        The trajectory table (ENU about ``settings.origin``; columns ``traj_id``,
        ``t``, ``x..vz``, ``maneuver``, ``role``, ``aircraft``) and a report.
    """
    start = time.perf_counter()
    tasks = [
        _Task(k, name, i)
        for k, name in enumerate(settings.maneuvers)
        for i in range(settings.per_class)
    ]
    jobs = settings.jobs or os.cpu_count() or 1
    report = GenerationReport()
    frames: list[pd.DataFrame] = []
    facts: dict[str, list[dict[str, Any]]] = {name: [] for name in settings.maneuvers}
    chunk = max(1, min(8, len(tasks) // (4 * jobs)))
    # fork: workers start in milliseconds and user scripts need no __main__ guard;
    # they run only JSBSim and numpy, none of the parent's threads.
    method = "fork" if "fork" in get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)), mp_context=get_context(method), initializer=_init_worker
    ) as pool:
        results = pool.map(_run_task, [(settings, t) for t in tasks], chunksize=chunk)
        for task, (record, model, reasons) in zip(tasks, results, strict=True):
            report.attempts += len(reasons) + (record is not None)
            for reason in reasons:
                report.reject(reason)
            if record is None:
                report.given_up += 1
            else:
                frames.append(_to_frame(record, task, model, settings.origin))
                facts[task.maneuver].append(record.facts)
            if advance is not None:
                advance(1)
    if not frames:
        raise MuasInputError("every flight was rejected; see the reasons with -v")
    report.trajectories = len(frames)
    report.per_class = {name: _median_facts(items) for name, items in facts.items() if items}
    report.wall_s = time.perf_counter() - start
    metadata = {
        "source": "jsbsim",
        "dt_s": settings.dt_s,
        "generator": settings.to_dict(),
    }
    table = TrajectoryTable.from_frame(
        pd.concat(frames, ignore_index=True), settings.origin, metadata, source="generated"
    )
    return table, report


def _to_frame(
    record: FlightRecord, task: _Task, model: str, origin: GeodeticOrigin
) -> pd.DataFrame:
    enu = geodetic_to_enu(record.lat_deg, record.lon_deg, record.height_m, origin)
    velocity = record.velocity_enu_mps
    return pd.DataFrame(
        {
            "traj_id": f"{task.maneuver}-{task.index:05d}",
            "t": record.t,
            "x": enu[:, 0],
            "y": enu[:, 1],
            "z": enu[:, 2],
            "vx": velocity[:, 0],
            "vy": velocity[:, 1],
            "vz": velocity[:, 2],
            "maneuver": task.maneuver,
            "role": "manned",
            "aircraft": model,
        }
    )


def _median_facts(items: list[dict[str, Any]]) -> dict[str, float]:
    return {
        "speed_min_mps": float(np.median([f["speed_range_mps"][0] for f in items])),
        "speed_max_mps": float(np.median([f["speed_range_mps"][1] for f in items])),
        "altitude_change_m": float(np.median([f["altitude_change_m"] for f in items])),
        "abs_heading_change_deg": float(np.median([abs(f["heading_change_deg"]) for f in items])),
        "max_bank_deg": float(np.median([f["max_bank_deg"] for f in items])),
        "max_load_factor": float(np.median([f["max_load_factor"] for f in items])),
    }
