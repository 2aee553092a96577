"""Campaigns of airspace runs: every method over the same scenarios, and the method table.

One task is one (scenario seed, method) run; the scenarios are drawn in the
worker from their seed (the same seed, the same traffic for every method, so
the methods are compared on the same flights), and the tasks run through the
encounter campaigns' process pool (:func:`~muas.simulation.campaign.run_local`).
The table gives, per method and summed over the scenarios, the events per UAV
flight hour with exact Poisson 95 % intervals, the rate ratio of NMACs (with
manned aircraft, and between UAVs) against ``none`` on the same scenarios (exact
conditional binomial interval: with equal exposure, k_method / (k_method + k_none)
is binomial), the alerts and the deviation from the routes.
"""

from __future__ import annotations

import logging
import math
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import beta, chi2

from muas.data.table import TrajectoryTable, read_table
from muas.errors import MuasInputError
from muas.simulation.airspace import AirspaceResult, AirspaceSettings, check_method, fly_airspace
from muas.simulation.airspace_scenario import AirspaceScenario, generate_scenario, replay_manned
from muas.simulation.campaign import run_local, run_ray

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrafficSpec:
    """How each scenario of a campaign is drawn (:func:`generate_scenario`)."""

    n_uavs: int = 20
    n_manned: int = 10
    area_km: float = 10.0
    duration_s: float = 1800.0
    model: str = "fwse-1200exclude"
    manned_table: str | None = None
    """A trajectory table whose aircraft are replayed as the manned traffic (instead of
    ``n_manned`` encounter-model aircraft; :func:`replay_manned`)."""
    entry_lead_m: float = 3000.0
    """How far outside the area's edge an arriving manned aircraft starts, m
    (:func:`generate_scenario`)."""

    def draw(self, seed: int) -> AirspaceScenario:
        if self.manned_table is None:
            return generate_scenario(
                self.n_uavs,
                self.n_manned,
                self.area_km,
                self.duration_s,
                seed,
                self.model,
                entry_lead_m=self.entry_lead_m,
            )
        drawn = generate_scenario(self.n_uavs, 0, self.area_km, self.duration_s, seed)
        flights = replay_manned(
            read_table(self.manned_table),
            drawn.area_m,
            drawn.steps,
            drawn.dt_s,
            self.manned_table,
        )
        scenario = replace(drawn, manned=tuple(flights), source=self.manned_table)
        scenario.check()
        return scenario


@dataclass(frozen=True)
class AirspaceTask:
    """One run: a scenario (or how to draw it) and a method."""

    seed: int
    method: str
    settings: AirspaceSettings
    traffic: TrafficSpec | None = None
    scenario: AirspaceScenario | None = None
    """A given scenario (a scenario file); None: drawn from ``traffic`` and ``seed``."""
    keep: bool = False
    """Return the run itself (its trajectories) with its row."""

    def drawn(self) -> AirspaceScenario:
        if self.scenario is not None:
            return self.scenario
        assert self.traffic is not None
        return self.traffic.draw(self.seed)


def fly_task(task: AirspaceTask) -> dict[str, Any]:
    """Fly one task; any exception becomes a failed row, never a crash."""
    row: dict[str, Any] = {"seed": task.seed, "method": task.method}
    try:
        result = fly_airspace(task.drawn(), task.method, task.settings)
    except MuasInputError:
        raise
    except Exception as error:  # recorded, counted and reported; the campaign goes on
        log.debug("airspace run %s failed:\n%s", row, traceback.format_exc())
        return {**row, "error": f"{type(error).__name__}: {error}"}
    row.update(result.summary())
    row["error"] = None
    row["pairs"] = [
        {"uav": uav, "other": other, **_pair_fields(events)}
        for (uav, other), events in result.pairs.items()
    ]
    if task.keep:
        row["result"] = result
    return row


def _pair_fields(events: Any) -> dict[str, Any]:
    return {
        "min_distance_m": events.min_distance_m,
        "min_horizontal_m": events.min_horizontal_m,
        "nmac": events.nmac,
        "lowc": events.lowc,
        "collisions": events.collisions,
    }


def _failed(task: AirspaceTask, error: str) -> dict[str, Any]:
    return {"seed": task.seed, "method": task.method, "error": error}


def run_airspace_campaign(
    tasks: Sequence[AirspaceTask],
    jobs: int,
    on_row: Callable[[dict[str, Any]], None],
    executor: str = "local",
    address: str | None = None,
) -> None:
    """Fly the tasks on ``jobs`` worker processes (1: in this process), or as Ray tasks on
    the cluster at ``address`` (the encounter campaigns' executors)."""
    if executor == "ray":
        run_ray(tasks, jobs, address, on_row, fly_task, failed=_failed)  # type: ignore[arg-type]
    elif executor == "local":
        run_local(tasks, jobs, on_row, fly_task, failed=_failed)  # type: ignore[arg-type]
    else:
        raise MuasInputError(f"unknown executor {executor!r} (local, ray)")


def poisson_interval(count: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) interval of a Poisson rate: ``count`` events over ``exposure``."""
    alpha = 1.0 - level
    low = 0.0 if count == 0 else chi2.ppf(alpha / 2, 2 * count) / 2
    high = chi2.ppf(1 - alpha / 2, 2 * count + 2) / 2
    return float(low / exposure), float(high / exposure)


def rate_ratio(count: int, reference: int, level: float = 0.95) -> tuple[float, float, float]:
    """Ratio of two Poisson counts over the same exposure, with its exact conditional
    interval (Clopper–Pearson on count / (count + reference)); NaN without events."""
    total = count + reference
    if total == 0 or reference == 0:
        ratio = math.nan if total == 0 else math.inf
    else:
        ratio = count / reference
    if total == 0:
        return ratio, math.nan, math.nan
    alpha = 1.0 - level
    low = 0.0 if count == 0 else float(beta.ppf(alpha / 2, count, total - count + 1))
    high = 1.0 if count == total else float(beta.ppf(1 - alpha / 2, count + 1, total - count))
    return ratio, _odds(low), _odds(high)


def _odds(p: float) -> float:
    return p / (1 - p) if p < 1 else math.inf


def method_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per method, summed over the scenarios: events per flight hour with intervals,
    NMAC rate ratios against ``none``, alerts and deviations."""
    ok = rows[rows["error"].isna()]
    out = []
    totals = ok.groupby("method").sum(numeric_only=True)
    for method in rows["method"].unique():
        sub = ok[ok["method"] == method]
        if sub.empty:
            out.append(
                {"method": method, "runs": 0, "failed": int((rows["method"] == method).sum())}
            )
            continue
        hours = float(sub["flight_hours"].sum())
        record: dict[str, Any] = {"method": method, "runs": len(sub), "flight_hours": hours}
        for column in (
            "nmac_manned",
            "nmac_uav",
            "lowc_manned",
            "lowc_uav",
            "collisions_manned",
            "collisions_uav",
        ):
            count = int(sub[column].sum())
            low, high = poisson_interval(count, hours)
            record[column] = count
            record[f"{column}_per_fh"] = count / hours
            record[f"{column}_per_fh_low"], record[f"{column}_per_fh_high"] = low, high
        for column in ("nmac_manned", "nmac_uav"):
            if "none" in totals.index:
                ratio, low, high = rate_ratio(
                    int(sub[column].sum()), int(totals[column].get("none", 0))
                )
            else:
                ratio = low = high = math.nan
            record[f"rr_{column}"], record[f"rr_{column}_low"], record[f"rr_{column}_high"] = (
                ratio,
                low,
                high,
            )
        record["alerts_per_fh"] = float(sub["alerts"].sum()) / hours
        record["mean_deviation_m"] = float(sub["mean_deviation_m"].mean())
        record["max_deviation_m"] = float(sub["max_deviation_m"].max())
        record["avoid_share"] = float(sub["avoid_share"].mean())
        record["min_distance_manned_m"] = float(sub["min_distance_manned_m"].min())
        record["min_distance_uav_m"] = float(sub["min_distance_uav_m"].min())
        record["real_time_factor"] = float(np.median(sub["real_time_factor"]))
        record["failed"] = int((rows["method"] == method).sum() - len(sub))
        out.append(record)
    return pd.DataFrame(out)


def _interval(row: pd.Series, column: str) -> str:
    return (
        f"{row[f'{column}_per_fh']:.2f} [{row[f'{column}_per_fh_low']:.2f}, "
        f"{row[f'{column}_per_fh_high']:.2f}] ({int(row[column])})"
    )


def _ratio(row: pd.Series, column: str) -> str:
    if row["method"] == "none":
        return "1"  # the reference itself
    ratio, low, high = row[f"rr_{column}"], row[f"rr_{column}_low"], row[f"rr_{column}_high"]
    if not math.isfinite(low):
        return "–"
    return f"{ratio:.2f} [{low:.2f}, {high:.2f}]"


def method_markdown(table: pd.DataFrame, title: str) -> str:
    """The method table as Markdown."""
    lines = [
        f"# Airspace method table ({title})",
        "",
        "Events per UAV flight hour, summed over the scenarios, exact Poisson 95 % "
        "intervals (count in brackets); rate ratios against `none` on the same scenarios "
        "with exact conditional 95 % intervals. NMAC: 500 ft / 100 ft; LoWC: sUAS well "
        "clear 2000 ft / 250 ft; collision: 3-D distance under 10 m. Alerts: `none` and "
        "`risk-mpc` count the monitor's alerts (a pair's alert rising); `mvp` and `orca` "
        "count resolution episodes (a UAV entering resolution). docs/airspace.md.",
        "",
        "| method | runs | flight h | NMAC manned /FH | RR | NMAC UAV–UAV /FH | RR | "
        "LoWC manned /FH | collisions /FH | alerts /FH | mean dev. (m) | min dist. manned / "
        "UAV (m) | real time × | failed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, row in table.iterrows():
        collisions = int(row["collisions_manned"] + row["collisions_uav"])
        lines.append(
            f"| {row['method']} | {row['runs']} | {row['flight_hours']:.1f} | "
            f"{_interval(row, 'nmac_manned')} | {_ratio(row, 'nmac_manned')} | "
            f"{_interval(row, 'nmac_uav')} | {_ratio(row, 'nmac_uav')} | "
            f"{_interval(row, 'lowc_manned')} | {collisions / row['flight_hours']:.2f} "
            f"({collisions}) | {row['alerts_per_fh']:.1f} | {row['mean_deviation_m']:.1f} | "
            f"{row['min_distance_manned_m']:.0f} / {row['min_distance_uav_m']:.0f} | "
            f"{row['real_time_factor']:.1f} | {row['failed']} |"
        )
    return "\n".join(lines) + "\n"


def trajectory_table(result: AirspaceResult, every: int = 10) -> TrajectoryTable:
    """A run's UAVs and manned aircraft as a trajectory table, every ``every`` steps (1 Hz)."""
    sc = result.scenario
    t = np.arange(sc.steps + 1) * sc.dt_s
    frames = []
    positions = result.uav_positions
    velocity = np.gradient(positions, t, axis=0)
    for i in range(len(sc.uavs)):
        frames.append(
            pd.DataFrame(
                {
                    "traj_id": f"uav-{i:03d}",
                    "t": t[::every],
                    **dict(zip(("x", "y", "z"), positions[::every, i].T, strict=True)),
                    **dict(zip(("vx", "vy", "vz"), velocity[::every, i].T, strict=True)),
                    "role": "unmanned",
                }
            )
        )
    for flight in sc.manned:
        steps = np.arange(flight.start_step, flight.end_step)
        keep = steps % every == 0
        if not keep.any():
            continue
        frames.append(
            pd.DataFrame(
                {
                    "traj_id": flight.name,
                    "t": steps[keep] * sc.dt_s,
                    **dict(zip(("x", "y", "z"), flight.positions[keep].T, strict=True)),
                    **dict(zip(("vx", "vy", "vz"), flight.velocities[keep].T, strict=True)),
                    "role": "manned",
                }
            )
        )
    return TrajectoryTable.from_frame(pd.concat(frames, ignore_index=True))


def check_methods(text: str) -> tuple[str, ...]:
    methods = tuple(m.strip() for m in text.split(",") if m.strip())
    if not methods:
        raise MuasInputError("--methods needs at least one method")
    for method in methods:
        check_method(method)
    if len(set(methods)) != len(methods):
        raise MuasInputError("--methods lists a method twice")
    return methods


__all__ = [
    "AirspaceTask",
    "TrafficSpec",
    "check_methods",
    "fly_task",
    "method_markdown",
    "method_table",
    "poisson_interval",
    "rate_ratio",
    "run_airspace_campaign",
    "trajectory_table",
]
