"""Data commands: ``info`` and ``import-adsb``."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import click

from muas.cli.progress import progress_bar
from muas.data import (
    AdsbImportSettings,
    GeodeticOrigin,
    import_state_vectors,
    read_table,
    summarize,
    write_table,
)
from muas.data.adsb_read import ALTITUDE_COLUMNS, iter_inputs
from muas.data.generate import AIRFRAMES, GenerationSettings, generate_dataset
from muas.data.io import ensure_writable
from muas.data.summary import TableSummary
from muas.data.table import table_format
from muas.reporting.figures import plot_class_samples

log = logging.getLogger("muas")

# The settings' own defaults are the options' defaults (stated once, in the dataclasses).
_IMPORT = AdsbImportSettings()
_GENERATE = GenerationSettings()


def _summary_lines(path: str, summary: TableSummary) -> list[str]:
    low, high = summary.extent_min_m, summary.extent_max_m
    lines = [
        f"{path}",
        f"  trajectories  {summary.trajectories}",
        f"  rows          {summary.rows}",
        f"  step          {summary.step_s:g} s (median)",
        f"  duration      {summary.duration_min_s:g} / {summary.duration_median_s:g} / "
        f"{summary.duration_max_s:g} s (min / median / max)",
        "  extent        "
        + ", ".join(
            f"{a} {lo:.0f}..{hi:.0f} m" for a, lo, hi in zip("xyz", low, high, strict=True)
        ),
        f"  velocities    {'yes' if summary.has_velocities else 'no (derived on use)'}",
    ]
    if summary.maneuvers:
        lines.append(
            "  maneuvers     " + ", ".join(f"{k} {v}" for k, v in summary.maneuvers.items())
        )
    if summary.roles:
        lines.append("  roles         " + ", ".join(f"{k} {v}" for k, v in summary.roles.items()))
    if summary.origin:
        o = summary.origin
        lines.append(f"  origin        {o['lat_deg']:.6f}°, {o['lon_deg']:.6f}°, {o['alt_m']:g} m")
    return lines


@click.command("info")
@click.argument("data", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summaries as JSON.")
def info(data: tuple[Path, ...], as_json: bool) -> None:
    """Validate trajectory tables and summarise them.

    Prints, per file: trajectories, rows, median step, durations, maneuver
    classes and spatial extent. Exits 2 naming the file, trajectory and row of
    the first problem found.

    \b
    Example:
      muas info flights.parquet more.csv
    """
    summaries = {str(path): summarize(read_table(path)) for path in data}
    if as_json:
        click.echo(json.dumps({k: v.to_dict() for k, v in summaries.items()}, indent=2))
        return
    for path, summary in summaries.items():
        click.echo("\n".join(_summary_lines(path, summary)))


@click.command("import-adsb")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--out", required=True, type=click.Path(path_type=Path), help="Output table (.parquet or .csv)."
)
@click.option(
    "--dt", "dt_s", default=_IMPORT.dt_s, show_default=True, type=float, help="Output step, s."
)
@click.option(
    "--max-gap-steps",
    default=_IMPORT.max_gap_steps,
    show_default=True,
    type=int,
    help="Never split a track where this many steps or fewer are missing.",
)
@click.option(
    "--bridge-gap",
    "bridge_gap_s",
    default=_IMPORT.bridge_gap_s,
    show_default=True,
    type=float,
    help="Interpolate across gaps up to this long, s (rows marked 'interpolated'); "
    "0: split at every gap longer than --max-gap-steps.",
)
@click.option(
    "--min-duration",
    "min_duration_s",
    default=_IMPORT.min_duration_s,
    show_default=True,
    type=float,
    help="Drop pieces shorter than this, s.",
)
@click.option(
    "--max-speed",
    "max_speed_mps",
    default=_IMPORT.max_speed_mps,
    show_default=True,
    type=float,
    help="Reject jumps implying a faster horizontal speed, m/s.",
)
@click.option(
    "--altitude",
    type=click.Choice(list(ALTITUDE_COLUMNS)),
    default=_IMPORT.altitude,
    show_default=True,
    help="Altitude column for z: 'altitude' or 'geoaltitude'.",
)
@click.option("--origin", default=None, help="ENU origin LAT,LON[,ALT] (default: median position).")
@click.option("--keep-ground", is_flag=True, help="Keep rows flagged on ground.")
def import_adsb(
    inputs: tuple[Path, ...],
    out: Path,
    dt_s: float,
    max_gap_steps: int,
    bridge_gap_s: float,
    min_duration_s: float,
    max_speed_mps: float,
    altitude: str,
    origin: str | None,
    keep_ground: bool,
) -> None:
    """Import ADS-B state vectors (OpenSky / traffic) into a trajectory table.

    INPUTS are JSON, JSON lines, CSV or Parquet files (optionally .gz), or
    folders of them, with the columns timestamp, icao24, latitude, longitude,
    altitude [ft] and optionally callsign, groundspeed [kt], track [deg],
    vertical_rate [ft/min], geoaltitude [ft], onground. Bad rows are dropped
    and counted; impossible jumps are rejected; gaps up to --bridge-gap s are
    bridged (rows marked interpolated), longer ones split; tracks are
    resampled to --dt. A summary goes to stdout.

    \b
    Example:
      muas import-adsb day1.json.gz day2.csv --out traffic.parquet --dt 1
    """
    table_format(out)  # fail on a bad suffix or an unwritable path before any work
    ensure_writable(out)
    settings = AdsbImportSettings(
        dt_s=dt_s,
        max_gap_steps=max_gap_steps,
        bridge_gap_s=bridge_gap_s,
        min_duration_s=min_duration_s,
        max_speed_mps=max_speed_mps,
        altitude=altitude,  # type: ignore[arg-type]
        drop_on_ground=not keep_ground,
        origin=GeodeticOrigin.parse(origin) if origin else None,
    )
    table, summary = import_state_vectors(iter_inputs(inputs), settings)
    write_table(table, out)
    click.echo("\n".join(summary.lines()))
    note = summary.coarse_note(dt_s)
    if note:
        click.echo(note)
    click.echo(f"wrote {out}")


@click.command("generate")
@click.option(
    "--out", required=True, type=click.Path(path_type=Path), help="Output table (.parquet or .csv)."
)
@click.option(
    "--per-class",
    default=_GENERATE.per_class,
    show_default=True,
    type=int,
    help="Trajectories per class.",
)
@click.option(
    "--seed", default=_GENERATE.seed, show_default=True, type=int, help="Seed of every random draw."
)
@click.option(
    "--dt", "dt_s", default=_GENERATE.dt_s, show_default=True, type=float, help="Output step, s."
)
@click.option(
    "--duration",
    "duration_s",
    default=_GENERATE.duration_s,
    show_default=True,
    type=float,
    help="Length of each trajectory, s.",
)
@click.option(
    "--jobs",
    default=_GENERATE.jobs,
    show_default=True,
    type=int,
    help="Worker processes (0: every core). Does not change the result.",
)
@click.option(
    "--aircraft",
    "aircraft",
    multiple=True,
    default=_GENERATE.aircraft,
    show_default=True,
    help=f"JSBSim model, repeatable ({', '.join(AIRFRAMES)}).",
)
@click.option(
    "--maneuver",
    "maneuvers",
    multiple=True,
    default=_GENERATE.maneuvers,
    show_default=True,
    help="Maneuver class, repeatable.",
)
@click.option("--no-turbulence", is_flag=True, help="Calm air (wind only).")
@click.option(
    "--figures",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write a 3-D sample plot per class into this folder.",
)
def generate(
    out: Path,
    per_class: int,
    seed: int,
    dt_s: float,
    duration_s: float,
    jobs: int,
    aircraft: tuple[str, ...],
    maneuvers: tuple[str, ...],
    no_turbulence: bool,
    figures: Path | None,
) -> None:
    """Generate a six-degree-of-freedom maneuver dataset with JSBSim.

    A Python autopilot flies a manned aircraft (default Cessna 172) through the
    paper's five classes (level, circling, s_turn, dive, roll) with randomised
    entry speed, altitude, heading, bank, timings, dive angle, pull-up load,
    roll rate, wind and turbulence. Every flight is checked (height, airspeed
    and load-factor envelope, the maneuver really happened); failures are
    retried with new parameters and counted, never written. The same --seed
    gives the same file whatever --jobs is.

    \b
    Example:
      muas generate --out maneuvers.parquet --per-class 500 --seed 0
    """
    table_format(out)  # fail on a bad suffix or an unwritable path before any work
    ensure_writable(out)
    settings = GenerationSettings(
        per_class=per_class,
        seed=seed,
        dt_s=dt_s,
        duration_s=duration_s,
        jobs=jobs,
        aircraft=aircraft,
        maneuvers=maneuvers,
        turbulence=not no_turbulence,
    )
    total = per_class * len(maneuvers)
    with progress_bar("flying", total) as advance:
        table, report = generate_dataset(settings, advance)
    write_table(table, out)
    for line in report.lines():
        log.info(line)
    click.echo(f"wrote {report.trajectories} trajectories ({len(table)} rows) to {out}")
    if figures is not None:
        for path in plot_class_samples(table, figures, seed=seed):
            click.echo(f"wrote {path}")
