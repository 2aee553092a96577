"""``muas bench``: time named operations and write bench.json."""

from __future__ import annotations

import json
from pathlib import Path

import click

from muas.benchmarking.cases import all_cases
from muas.benchmarking.harness import BenchResult, machine_facts, run_benchmarks, select_cases
from muas.data.io import atomic_path
from muas.errors import MuasInputError


@click.command("bench")
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Write results as JSON.")
@click.option(
    "--only",
    multiple=True,
    help="Run cases whose names start with PREFIX (repeatable, or comma-separated).",
)
@click.option("--quick", is_flag=True, help="Small sizes and few repeats: a smoke run.")
@click.option("--list", "list_only", is_flag=True, help="List the case names and exit.")
def bench(out: Path | None, only: tuple[str, ...], quick: bool, list_only: bool) -> None:
    """Time muas' operations: median, p95 and max over repeated runs after a warm-up.

    Names are dotted, stage first, and stable across releases, so results of
    two versions can be compared. The JSON is a list with one object per case:
    name, median_s, p95_s, max_s, min_s, n and the case's parameters.

    \b
    Example:
      muas bench --only data. --out bench.json
    """
    only = tuple(p.strip() for item in only for p in item.split(",") if p.strip())
    cases = select_cases(all_cases(), only)
    if list_only:
        click.echo("\n".join(c.name for c in all_cases()))
        return
    if not cases:
        raise MuasInputError(f"no benchmark matches {', '.join(only)} (see 'muas bench --list')")
    facts = machine_facts()

    def show(result: BenchResult) -> None:
        click.echo(
            f"{result.name:45s} median {result.median_s * 1e3:10.3f} ms   "
            f"p95 {result.p95_s * 1e3:10.3f} ms   max {result.max_s * 1e3:10.3f} ms   n={result.n}"
        )

    results = run_benchmarks(cases, quick=quick, on_result=show)
    if out is not None:
        document = [{**r.to_dict(), "quick": quick, "machine": facts} for r in results]
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(document, indent=2) + "\n")
        click.echo(f"wrote {out}")
