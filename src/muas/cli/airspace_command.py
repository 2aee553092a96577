"""``muas airspace``: many UAVs and manned aircraft at once, muas against the field's methods."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import click
import pandas as pd

from muas.cli.progress import progress_bar
from muas.data.io import atomic_path, check_output_directory
from muas.data.table import write_table
from muas.errors import MuasInputError
from muas.simulation.airspace import AirspaceSettings
from muas.simulation.airspace_campaign import (
    AirspaceTask,
    TrafficSpec,
    check_methods,
    method_markdown,
    method_table,
    run_airspace_campaign,
    trajectory_table,
)
from muas.simulation.airspace_scenario import UAV_RULES, load_airspace_scenario
from muas.simulation.campaign import _json_default, _read_checkpoint

REPORT = "airspace.md"

MARKER = "airspace.json"
"""Claims the folder for one campaign (its settings); the same command resumes it."""
CHECKPOINT = "runs.checkpoint.jsonl"


@click.command("airspace")
@click.option(
    "--scenario",
    type=click.Path(path_type=Path),
    default=None,
    help="A scenario file (TOML, docs/airspace.md); else traffic drawn from the options below.",
)
@click.option("--uavs", type=int, default=20, show_default=True, help="UAVs on missions.")
@click.option("--manned", type=int, default=10, show_default=True, help="Manned aircraft.")
@click.option("--area", type=float, default=10.0, show_default=True, help="Side of the area, km.")
@click.option("--duration", type=float, default=1800.0, show_default=True, help="Seconds.")
@click.option(
    "--encounter-model",
    default="fwse-1200exclude",
    show_default=True,
    help="Manned traffic model (a shipped name or a file).",
)
@click.option(
    "--manned-table",
    type=click.Path(path_type=Path),
    default=None,
    help="Replay this trajectory table's aircraft as the manned traffic (real ADS-B).",
)
@click.option(
    "--methods",
    default="none,risk-mpc,mvp,orca",
    show_default=True,
    help="none, risk-mpc, mvp (BlueSky), orca (RVO2).",
)
@click.option("--runs", "n_runs", type=int, default=1, show_default=True, help="Scenarios drawn.")
@click.option("--seed", type=int, default=0, show_default=True, help="First scenario's seed.")
@click.option("--noise", type=float, default=2.0, show_default=True, help="Sensor σ, m.")
@click.option(
    "--rule",
    default="cooperative",
    show_default=True,
    help=f"Between UAVs: {', '.join(UAV_RULES)}.",
)
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--address", default=None, help="Ray cluster address (default: start a local one).")
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Report folder.")
@click.option("--fresh", is_flag=True, help="Discard finished runs in OUT and start again.")
def airspace(
    scenario: Path | None,
    uavs: int,
    manned: int,
    area: float,
    duration: float,
    encounter_model: str,
    manned_table: Path | None,
    methods: str,
    n_runs: int,
    seed: int,
    noise: float,
    rule: str,
    jobs: int | None,
    executor: str,
    address: str | None,
    out: Path,
    fresh: bool,
) -> None:
    """Fly many UAVs and manned aircraft at once; compare muas with MVP and ORCA.

    Every UAV runs its own safety logic on what its sensors see; every method
    flies the same scenarios. Writes airspace.md / airspace.csv (the method
    table), runs.csv (one row per scenario and method), pairs.parquet (every
    UAV's closest approach to every aircraft) and trajectories-METHOD.parquet
    (the first scenario at 1 Hz). Runs are checkpointed as they finish; the same
    command on the same OUT resumes without redoing finished runs.

    \b
    Example:
      muas airspace --uavs 20 --manned 10 --area 10 --duration 1800 --out air/
      muas airspace --scenario corridor.toml --methods none,risk-mpc --out corridor/
      muas airspace --uavs 10 --manned-table adsb.parquet --duration 600 --out replay/
    """
    check_output_directory(out, MARKER)
    method_list = check_methods(methods)
    if not (math.isfinite(noise) and 0 <= noise <= 100):
        raise MuasInputError(f"--noise must be in [0, 100] m, got {noise}")
    if n_runs < 1:
        raise MuasInputError(f"--runs must be >= 1, got {n_runs}")
    settings = AirspaceSettings(noise_sigma_m=noise, uav_rule=rule.strip())  # type: ignore[arg-type]
    given = None
    traffic = None
    if scenario is not None:
        given, _ = load_airspace_scenario(scenario)
        if n_runs != 1:
            raise MuasInputError("--runs draws scenarios; a --scenario file is one scenario")
        title = f"scenario {scenario.name}"
    else:
        replayed = None if manned_table is None else str(manned_table)
        traffic = TrafficSpec(uavs, manned, area, duration, encounter_model, replayed)
        traffic.draw(seed)  # bad traffic options fail here, once, before any run
        who = f"{manned} manned" if manned_table is None else f"manned from {manned_table.name}"
        title = (
            f"{uavs} UAVs, {who}, {area:g} km × {area:g} km, {duration:g} s, "
            f"σ = {noise:g} m, UAV rule {rule}"
        )
    # Not the number of scenarios: the same command with a larger --runs adds scenarios.
    fingerprint = json.loads(
        json.dumps(
            {
                "title": title,
                "first_seed": seed,
                "methods": list(method_list),
                "settings": asdict(settings),
                "traffic": None if traffic is None else asdict(traffic),
                "scenario": None if scenario is None else _digest(scenario),
            },
            default=str,
        )
    )
    _prepare(out, fingerprint, fresh)
    wanted = {(seed + k, m) for k in range(n_runs) for m in method_list}
    done = {
        (row["seed"], row["method"]): row
        for row in _read_checkpoint(out / CHECKPOINT)
        if (row["seed"], row["method"]) in wanted
    }
    tasks = [
        AirspaceTask(seed + k, m, settings, traffic, given, keep=k == 0)
        for k in range(n_runs)
        for m in method_list
        if (seed + k, m) not in done
    ]
    if done:
        click.echo(f"resuming: {len(done)} run(s) already done, {len(tasks)} to fly", err=True)
    workers = jobs or max(1, len(os.sched_getaffinity(0)))
    with (
        progress_bar("airspace", len(tasks)) as advance,
        (out / CHECKPOINT).open("a", encoding="utf-8") as sink,
    ):

        def on_row(row: dict[str, Any]) -> None:
            result = row.pop("result", None)
            if result is not None:  # the first scenario's trajectories, written at once
                write_table(trajectory_table(result), out / f"trajectories-{row['method']}.parquet")
            sink.write(json.dumps(row, default=_json_default) + "\n")
            sink.flush()
            os.fsync(sink.fileno())
            done[(row["seed"], row["method"])] = row
            advance(1, status=row["method"])

        if tasks:
            run_airspace_campaign(tasks, min(workers, len(tasks)), on_row, executor, address)
    rows = [dict(row) for row in done.values()]
    pairs = [
        {"seed": row["seed"], "method": row["method"], **pair}
        for row in rows
        for pair in row.pop("pairs", None) or []
    ]
    order = {m: k for k, m in enumerate(method_list)}
    frame = pd.DataFrame(rows)
    frame = frame.assign(_order=frame["method"].map(order)).sort_values(["_order", "seed"])
    frame = frame.drop(columns="_order").reset_index(drop=True)
    table = method_table(frame)
    with atomic_path(out / "runs.csv") as tmp:
        frame.to_csv(tmp, index=False)
    with atomic_path(out / "airspace.csv") as tmp:
        table.to_csv(tmp, index=False)
    with atomic_path(out / "pairs.parquet") as tmp:
        pd.DataFrame(pairs).to_parquet(tmp, index=False)
    with atomic_path(out / REPORT) as tmp:
        scenarios = f"{n_runs} scenario(s) from seed {seed}" if scenario is None else "1 scenario"
        tmp.write_text(method_markdown(table, f"{title}, {scenarios}"), encoding="utf-8")
    for record in table.to_dict("records"):
        if not record.get("runs"):
            click.echo(f"{record['method']:<9} every run failed")
            continue
        collisions = int(record["collisions_manned"]) + int(record["collisions_uav"])
        click.echo(
            f"{record['method']:<9} NMAC manned {record['nmac_manned_per_fh']:6.2f}/FH "
            f"({record['nmac_manned']})  UAV–UAV {record['nmac_uav_per_fh']:6.2f}/FH "
            f"({record['nmac_uav']})  collisions {collisions}  "
            f"alerts {record['alerts_per_fh']:6.1f}/FH  "
            f"mean dev. {record['mean_deviation_m']:5.1f} m"
        )
    failed = int(frame["error"].notna().sum())
    if failed:
        click.echo(f"{failed} run(s) failed with an error; see the error column of runs.csv")
    click.echo(f"wrote {out / REPORT}")


def _digest(path: Path) -> str:
    """The scenario file's content (a changed file is a different campaign)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prepare(out: Path, fingerprint: dict[str, Any], fresh: bool) -> None:
    """Claim ``out`` for this campaign, or check that it already is (else exit 2)."""
    marker = out / MARKER
    if fresh and marker.exists():
        shutil.rmtree(out)
    if marker.exists():
        previous = json.loads(marker.read_text(encoding="utf-8"))
        if previous != fingerprint:
            raise MuasInputError(
                f"{out} holds an airspace campaign with other settings; give a new --out or --fresh"
            )
        return
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(marker) as tmp:
        tmp.write_text(json.dumps(fingerprint, indent=2) + "\n", encoding="utf-8")


__all__ = ["airspace"]
