"""Traffic commands: ``sample-traffic`` (tracks from an MIT LL encounter model)."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import pandas as pd

from muas.cli.progress import progress_bar
from muas.data import TrajectoryTable, write_table
from muas.data.encounter_model import (
    check_altitude_layer,
    load_encounter_model,
    sample_tracks,
    shipped_model_names,
    tracks_frame,
)
from muas.data.io import ensure_writable
from muas.data.table import table_format
from muas.errors import MuasInputError

CHUNK_TRACKS = 256
"""Tracks sampled together (bounds memory; the result depends on the seed and N only)."""


@click.command("sample-traffic")
@click.option(
    "--model",
    "model_spec",
    required=True,
    help=f"Encounter model: {', '.join(shipped_model_names())}, or a model file (MIT LL format).",
)
@click.option("--tracks", "n_tracks", required=True, type=int, help="Number of tracks.")
@click.option(
    "--duration", "duration_s", required=True, type=float, help="Length of each track, s."
)
@click.option(
    "--out", required=True, type=click.Path(path_type=Path), help="Output table (.parquet or .csv)."
)
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of every random draw.")
@click.option(
    "--altitude-layer",
    "altitude_layer",
    default=None,
    type=int,
    help="Start every track in this layer (1 = lowest); default: the model's distribution.",
)
@click.option("--dt", "dt_s", default=0.1, show_default=True, type=float, help="Output step, s.")
def sample_traffic(
    model_spec: str,
    n_tracks: int,
    duration_s: float,
    out: Path,
    seed: int,
    altitude_layer: int | None,
    dt_s: float,
) -> None:
    """Sample manned-aircraft tracks from an MIT Lincoln Laboratory encounter model.

    Draws each track's initial state from the model's initial Bayesian network
    (conditioned on --altitude-layer if given) and its rates every second from
    the dynamic network, and integrates them at --dt. Writes a trajectory table
    in SI units (x east, y north, z height above ground, metres; velocities
    m/s) with role 'manned', aircraft = the model's name and an altitude_layer
    column. The same --seed gives the same file. See docs/encounter-model.md.

    \b
    Example:
      muas sample-traffic --model rotorcraft --tracks 100 --duration 120 \\
          --out traffic.parquet --seed 1 --altitude-layer 1
    """
    table_format(out)  # fail on a bad suffix or an unwritable path before any work
    if n_tracks < 1:
        raise MuasInputError(f"--tracks must be at least 1, got {n_tracks}")
    if not duration_s > 0:
        raise MuasInputError(f"--duration must be positive, got {duration_s:g} s")
    if not 0 < dt_s <= duration_s:
        raise MuasInputError(f"--dt must be positive and at most --duration, got {dt_s:g} s")
    model = load_encounter_model(model_spec)
    check_altitude_layer(model, altitude_layer)
    ensure_writable(out)
    rng = np.random.default_rng(seed)
    frames = []
    with progress_bar("sampling", n_tracks) as advance:
        for first in range(0, n_tracks, CHUNK_TRACKS):
            count = min(CHUNK_TRACKS, n_tracks - first)
            batch = sample_tracks(
                model, count, duration_s, rng, altitude_layer=altitude_layer, dt_s=dt_s
            )
            frames.append(tracks_frame(batch, model.name, first_index=first))
            advance(count)
    metadata = {
        "encounter_model": {
            "name": model.name,
            "file": model.path.name,
            "tracks": n_tracks,
            "duration_s": duration_s,
            "dt_s": dt_s,
            "seed": seed,
            "altitude_layer": altitude_layer,
        }
    }
    frame = pd.concat(frames, ignore_index=True)
    table = TrajectoryTable.from_frame(frame, metadata=metadata, source=str(out))
    write_table(table, out)
    per_track = table.frame.groupby("traj_id", sort=False)["altitude_layer"].first()
    layers = ", ".join(f"{k}: {v}" for k, v in sorted(per_track.value_counts().items()))
    click.echo(
        f"wrote {n_tracks} tracks of {model.name} ({len(table)} rows; "
        f"tracks per layer {layers}) to {out}"
    )
