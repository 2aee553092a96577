"""``muas demo``: the whole pipeline on embedded defaults, ending in report.html."""

from __future__ import annotations

from pathlib import Path

import click

from muas.cli.progress import progress_bar
from muas.data.io import check_output_directory
from muas.errors import MuasInputError
from muas.pipeline import DemoSettings, run_demo


@click.command("demo")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=DemoSettings.out_dir,
    show_default=True,
    help="Output folder.",
)
@click.option(
    "--seed",
    default=DemoSettings.seed,
    show_default=True,
    type=int,
    help="Seed of every random stage.",
)
@click.option(
    "--encounters",
    default=DemoSettings.encounters,
    show_default=True,
    type=int,
    help="Campaign encounters per cell.",
)
@click.option(
    "--daa-encounters",
    default=DemoSettings.daa_encounters,
    show_default=True,
    type=int,
    help="Encounter-model (DAA) campaign encounters per method.",
)
@click.option("--fresh", is_flag=True, help="Recompute every stage instead of reusing them.")
def demo(out: Path, seed: int, encounters: int, daa_encounters: int, fresh: bool) -> None:
    """Run the pipeline end to end on small embedded defaults; write report.html.

    Imports a real ADS-B sample, generates a small JSBSim dataset, trains and
    evaluates every predictor (Table 2), estimates collision risk over an
    encounter (dispersion cones), flies one avoidance closed-loop and runs a
    small campaign of both of the paper's methods at three noise levels
    (Table 3), then a short encounter-model campaign (MIT LL model, σ = 2 m)
    of none, vo-mpc-alert and risk-mpc: the DAA table with risk ratios
    against none and their convergence. A re-run in the same folder reuses the stages whose settings
    have not changed. The last line names the report.

    \b
    Example:
      muas demo --out muas-demo
    """
    check_output_directory(out, "summary.md")
    if encounters < 1:
        raise MuasInputError(f"--encounters must be >= 1, got {encounters}")
    if daa_encounters < 1:
        raise MuasInputError(f"--daa-encounters must be >= 1, got {daa_encounters}")

    def stage(name: str) -> None:
        click.echo(f"muas demo: {name}", err=True)

    settings = DemoSettings(
        out_dir=out, seed=seed, encounters=encounters, daa_encounters=daa_encounters
    )
    total = encounters * len(settings.noise_levels) * len(settings.methods)
    total += daa_encounters * len(settings.daa_methods)
    with progress_bar("campaign runs", total) as advance:
        seen = [0]

        def progress(done: int, _total: int) -> None:
            advance(done - seen[0])
            seen[0] = done
            if done % max(1, total // 10) == 0:
                click.echo(f"muas demo:   campaigns {done}/{_total} runs", err=True)

        result = run_demo(settings, stage, fresh=fresh, progress=progress)
    click.echo(f"report: {result.report}")
