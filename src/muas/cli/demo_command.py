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

    \b
    Example:
      muas demo --out muas-demo
    """
    result = run_demo(DemoSettings(out_dir=out, seed=seed))
    click.echo(f"demo output: {result.report or result.out_dir}")


COMMANDS = [demo]
