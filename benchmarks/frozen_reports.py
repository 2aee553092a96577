"""Frozen reports fused or set aside: the same frozen-only faulted campaign, twice.

    python benchmarks/frozen_reports.py OUT N REPEAT [JOBS]

Flies ``none`` and ``risk-mpc`` on N encounter-model encounters (σ = 2 m, white
sensor, seed 0, ``--trials 1000``), every run with a frozen-report fault
(``FaultSettings(probability=1, kinds=("frozen",))``: 2–8 s of the last report
repeated, starting 15–1 s before the unmitigated closest approach). REPEAT is
the intruder tracker's ``MonitorSettings.repeat_motion_m`` in metres (``1`` is
the default: exact repeats set aside as missing) or ``none`` (every report
fused, as before the check). The encounters, faults and noise are the same for
either REPEAT. Writes the same folder as ``muas campaign`` (daa.md, runs.parquet).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from muas.cli.simulation_commands import write_campaign_outputs
from muas.simulation.campaign import CampaignSettings, prepare_folder, run_campaign
from muas.simulation.faults import FaultSettings
from muas.simulation.suites import traffic_suite
from muas.simulation.wiring import SimulationSettings, with_tdc


def main() -> None:
    out, n, repeat = sys.argv[1:4]
    jobs = int(sys.argv[4]) if len(sys.argv) > 4 else 2
    simulation = SimulationSettings()
    monitor = replace(
        simulation.monitor, repeat_motion_m=None if repeat == "none" else float(repeat)
    )
    settings = CampaignSettings(
        encounters=int(n),
        noise_levels=(2.0,),
        methods=("none", "risk-mpc"),
        seed=0,
        simulation=with_tdc(replace(simulation, monitor=monitor), trials=1000),
        suite=traffic_suite("encounter-model", None),
        risk_ratios=True,
        faults=FaultSettings(probability=1.0, kinds=("frozen",)),
    )
    prepare_folder(settings, Path(out))
    runs = run_campaign(settings, Path(out), None, "local", jobs)
    write_campaign_outputs(runs, Path(out), settings, ())
    print("wrote", out)


if __name__ == "__main__":  # the campaign's spawned workers import this module
    main()
