"""``muas simulate`` and ``muas campaign``: closed-loop encounters."""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
from pathlib import Path

import click
import numpy as np
import pandas as pd

from muas.cli.progress import progress_bar
from muas.data import read_table, write_table
from muas.data.io import atomic_directory, atomic_path, check_output_directory
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.store import load_bundle
from muas.reporting.figures import avoidance_figure, save_figure
from muas.reporting.tables import table3_markdown
from muas.risk import TdcSettings
from muas.safety import NOISE_SIGMA_M
from muas.simulation import (
    BASE_METHODS,
    NOISE_LEVELS_M,
    CampaignSettings,
    SimulationSettings,
    load_scenario,
    paired_counts,
    parse_method,
    resolve_method,
    run_campaign,
    table3,
)
from muas.simulation import simulate as simulate_run
from muas.simulation.campaign import CHECKPOINT, MARKER, prepare_folder
from muas.simulation.encounters import Encounter
from muas.simulation.methods import in_loop_predictor
from muas.simulation.run import record_table
from muas.simulation.scenario_file import Scenario
from muas.simulation.table3 import TABLE3_COLUMNS
from muas.simulation.wiring import with_tdc

_CAMPAIGN = CampaignSettings()

log = logging.getLogger("muas")


def default_scenario() -> Scenario:
    """SPEC §7's example: a head-on at 70 m/s closing, 5 m miss, 40 s, the default σ."""
    t = np.arange(401)[:, None] * 0.1
    intruder = np.array([1500.0, 5.0, 300.0]) + t * np.array([-50.0, 0.0, 0.0])
    own = (np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]))
    return Scenario(Encounter("head-on", *own, intruder, 0.1), noise_sigma_m=NOISE_SIGMA_M, seed=0)


@click.command("simulate")
@click.option(
    "--scenario",
    type=click.Path(path_type=Path),
    default=None,
    help="Encounter TOML file (SPEC §7); default: a head-on at 70 m/s closing.",
)
@click.option(
    "--method",
    default="vo-mpc-alert",
    show_default=True,
    help=f"One of {', '.join(BASE_METHODS)} (vo-mpc is the paper's, vo-mpc-alert the best "
    "measured), optionally :PREDICTOR.",
)
@click.option("--noise", type=float, default=None, help="Measurement σ (m); overrides the file.")
@click.option("--seed", type=int, default=None, help="Noise seed; overrides the file.")
@click.option("--solver", type=click.Choice(["osqp", "ipopt"]), default="osqp", show_default=True)
@click.option("--model-dir", type=click.Path(path_type=Path), default=None, help="From muas train.")
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Run folder.")
def simulate(
    scenario: Path | None,
    method: str,
    noise: float | None,
    seed: int | None,
    solver: str,
    model_dir: Path | None,
    out: Path,
) -> None:
    """Fly one encounter closed-loop and draw the avoidance (like the paper's Figure 12).

    Writes metrics.json, trajectory.parquet (both aircraft with the per-step
    risk and mode) and avoidance.png.

    \b
    Example:
      muas simulate --scenario head-on.toml --method vo-mpc-alert --noise 2 --out run/
    """
    check_output_directory(out, "metrics.json")
    parsed = resolve_method(parse_method(method), model_dir)
    chosen = default_scenario() if scenario is None else load_scenario(scenario)
    sigma = chosen.noise_sigma_m if noise is None else noise
    if not (math.isfinite(sigma) and 0 <= sigma <= 100):
        raise MuasInputError(f"--noise must be in [0, 100] m, got {sigma}")
    run_seed = chosen.seed if seed is None else seed
    predictor = in_loop_predictor(parsed, model_dir)
    settings = SimulationSettings()
    record = simulate_run(chosen.encounter, parsed, predictor, sigma, run_seed, settings, solver)
    metrics = {
        "scenario": str(scenario) if scenario else "default head-on",
        "method": method,
        "predictor": predictor.name,
        "solver": solver,
        "noise_sigma_m": sigma,
        "seed": run_seed,
        "collision_distance_m": settings.collision_distance_m,
        "d_min_m": settings.avoidance.d_min_m,
        "separation_threshold_m": settings.monitor.tdc.separation_m,
        "unmitigated_miss_m": chosen.encounter.unmitigated_miss()[1],
        **record.metrics,
    }
    with atomic_directory(out, "metrics.json") as tmp:
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        write_table(record_table(record), tmp / "trajectory.parquet")
        figure = avoidance_figure(
            record.t,
            record.own[:, :3],
            record.intruder,
            record.nominal,
            np.array([m == "avoid" for m in record.mode]),
            record.p_step,
            settings.monitor.tdc.alert_threshold,
            settings.collision_distance_m,
            f"{method} · σ = {sigma:g} m · min 3-D separation "
            f"{record.metrics['min_distance_3d_m']:.1f} m",
        )
        save_figure(figure, tmp / "avoidance.png")
    verdict = "resolved" if record.metrics["success"] else "NOT resolved"
    click.echo(
        f"{verdict}: min separation {record.metrics['min_distance_3d_m']:.1f} m (3-D), "
        f"alert at {record.metrics['alert_time_s']} s, {record.metrics['fallbacks']} fallbacks; "
        f"wrote {out}"
    )


def _floats(text: str, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as error:
        raise MuasInputError(f"{what} must be comma-separated numbers, got {text!r}") from error


def write_campaign_outputs(runs: pd.DataFrame, out: Path) -> pd.DataFrame:
    """table3.csv, table3.md and runs.parquet, each written atomically."""
    table = table3(runs)
    paired = paired_counts(runs)
    with atomic_path(out / "table3.csv") as tmp:
        columns = list(TABLE3_COLUMNS) + [c for c in table.columns if c not in TABLE3_COLUMNS]
        table[columns].to_csv(tmp, index=False)
    with atomic_path(out / "table3.md") as tmp:
        tmp.write_text(table3_markdown(table, paired), encoding="utf-8")
    with atomic_path(out / "runs.parquet") as tmp:
        runs.to_parquet(tmp, index=False)
    return table


@click.command("campaign")
@click.option(
    "--encounters",
    type=int,
    default=_CAMPAIGN.encounters,
    show_default=True,
    help="Encounters per cell.",
)
@click.option(
    "--noise",
    default=",".join(f"{v:g}" for v in NOISE_LEVELS_M),
    show_default=True,
    help="Noise levels σ (m).",
)
@click.option(
    "--methods", default=",".join(_CAMPAIGN.methods), show_default=True, help="Methods (SPEC §8)."
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Report folder.")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("--address", default=None, help="Ray cluster address (default: start a local one).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    default=None,
    help="Intruder trajectories (default: generate a small JSBSim set into OUT).",
)
@click.option("--model-dir", type=click.Path(path_type=Path), default=None, help="From muas train.")
@click.option("--solver", type=click.Choice(["osqp", "ipopt"]), default="osqp", show_default=True)
@click.option(
    "--trials",
    type=int,
    default=TdcSettings().trials,
    show_default=True,
    help="TDC Monte Carlo trials.",
)
@click.option("--fresh", is_flag=True, help="Discard finished runs in OUT and start again.")
def campaign(
    encounters: int,
    noise: str,
    methods: str,
    out: Path,
    executor: str,
    jobs: int | None,
    address: str | None,
    seed: int,
    data: Path | None,
    model_dir: Path | None,
    solver: str,
    trials: int,
    fresh: bool,
) -> None:
    """Run many randomised encounters per (noise, method) cell: Table 3.

    Runs are checkpointed as they finish; the same command on the same OUT
    resumes without redoing finished runs. Writes table3.csv, table3.md and
    runs.parquet (one row per run, with its geometry and metrics).

    \b
    Example:
      muas campaign --encounters 200 --noise 0.5,1,2 --methods mpc,vo-mpc,vo-mpc-alert \\
          --out table3/ --jobs 2
    """
    check_output_directory(out, MARKER)
    if jobs is not None and jobs < 1:
        raise MuasInputError(f"--jobs must be >= 1, got {jobs}")
    method_list = tuple(m.strip() for m in methods.split(",") if m.strip())
    simulation = with_tdc(SimulationSettings(), trials=trials)
    settings = CampaignSettings(
        encounters=encounters,
        noise_levels=_floats(noise, "--noise"),
        methods=method_list,
        seed=seed,
        solver=solver,
        model_dir=None if model_dir is None else str(model_dir.resolve()),
        simulation=simulation,
    )
    if model_dir is not None:
        load_bundle(model_dir)  # a bad --model-dir fails now, with its message
    if fresh and (out / MARKER).exists():
        shutil.rmtree(out)
    prepare_folder(settings, out)
    dataset = _intruder_dataset(data, out, seed)
    workers = jobs or max(1, len(os.sched_getaffinity(0)))
    total = encounters * len(settings.noise_levels) * len(method_list)
    with progress_bar("campaign", total) as advance:
        seen = [0]

        def progress(done: int, _total: int) -> None:
            advance(done - seen[0])
            seen[0] = done

        runs = run_campaign(settings, out, dataset, executor, workers, address, progress)  # type: ignore[arg-type]
    table = write_campaign_outputs(runs, out)
    failed = int(runs["error"].notna().sum())
    for row in table.itertuples(index=False):
        click.echo(
            f"σ={row.noise:g} m  {row.method:<16} success {row.success_rate_pct:5.1f} % "
            f"[{row.success_ci_low_pct:.1f}–{row.success_ci_high_pct:.1f}]  "
            f"min distance {row.min_distance_m:6.1f} m  "
            f"mean P_c {row.mean_collision_prob_pct:.2f} %"
            f"  n={row.n}"
        )
    if failed:
        click.echo(f"{failed} run(s) failed with an error; see the error column of runs.parquet")
    click.echo(f"wrote {out / 'table3.md'}")


def _intruder_dataset(data: Path | None, out: Path, seed: int) -> TrajectoryTable:
    if data is not None:
        return read_table(data)
    cached = out / "intruders.parquet"
    if cached.exists():
        return read_table(cached)
    from muas.data.generate import GenerationSettings, generate_dataset

    log.info("generating intruder trajectories (4 per class) into %s", cached)
    out.mkdir(parents=True, exist_ok=True)
    table, _ = generate_dataset(GenerationSettings(per_class=4, seed=seed))
    write_table(table, cached)
    return table


__all__ = ["CHECKPOINT", "campaign", "simulate"]
