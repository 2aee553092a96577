"""``muas demo``: the whole pipeline on embedded defaults."""

from __future__ import annotations

from pathlib import Path

import click

from muas.reporting.demo import DemoSettings, run_demo


@click.command("demo")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=Path("muas-demo"),
    show_default=True,
    help="Output folder.",
)
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of every random stage.")
def demo(out: Path, seed: int) -> None:
    """Run the pipeline end to end on small embedded defaults.

    Imports a real ADS-B sample, generates a small JSBSim dataset, trains and
    evaluates every predictor (Table 2), and estimates collision risk over an
    encounter; the last line names the summary file.

    \b
    Example:
      muas demo --out muas-demo
    """

    def stage(name: str) -> None:
        click.echo(f"muas demo: {name}", err=True)

    result = run_demo(DemoSettings(out_dir=out, seed=seed), stage)
    click.echo(f"demo output: {result.summary}")
