"""``muas demo``: the pipeline end to end on embedded defaults.

Stages run in order and each writes under the output folder. Stages that
later issues add (dataset generation, training, evaluation, risk, campaign,
report) slot in here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from muas.data import import_state_vectors, summarize, write_table
from muas.data.samples import sample_path

log = logging.getLogger("muas")


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs."""

    out_dir: Path = Path("muas-demo")
    """Where every stage writes."""
    seed: int = 0
    """Seed of every random stage."""


@dataclass(frozen=True)
class DemoResult:
    """Paths the demo wrote."""

    out_dir: Path
    adsb_table: Path
    report: Path | None


def run_demo(settings: DemoSettings) -> DemoResult:
    """Run every available stage; returns what was written."""
    out = settings.out_dir
    out.mkdir(parents=True, exist_ok=True)
    log.info("stage 1: import a real ADS-B sample (%s)", sample_path().name)
    table, summary = import_state_vectors([sample_path()])
    adsb_path = write_table(table, out / "adsb_sample.parquet")
    for line in summary.lines():
        log.info("  %s", line)
    facts = summarize(table)
    log.info("  %d trajectory, %d rows at %g s", facts.trajectories, facts.rows, facts.step_s)
    return DemoResult(out_dir=out, adsb_table=adsb_path, report=None)
