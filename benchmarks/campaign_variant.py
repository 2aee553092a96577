"""Fly none and risk-mpc with one loop setting changed (the Python API, no CLI flag).

    python benchmarks/campaign_variant.py OUT SUITE N SPREAD SEPARATION [JOBS]

SUITE is ``encounter-model`` or ``nuisance``; N encounters at σ = 2 m, seed 0,
``--trials 1000``, the shipped default encounter model; SPREAD ``averaged`` or
``per-window`` (``SimulationSettings.prior_spread``); SEPARATION ``none`` (the
monitor's D_s = 40 m) or risk-mpc's D_s in metres
(``SimulationSettings.risk_mpc_separation_m``). Writes the same folder as
``muas campaign`` (daa.md, runs.parquet, ...). With ``none`` and ``averaged`` it
flies exactly what ``muas campaign --suite SUITE --encounters N --noise 2
--methods none,risk-mpc`` flies.
"""

from __future__ import annotations

import sys
from pathlib import Path

from muas.cli.simulation_commands import write_campaign_outputs
from muas.prediction.priors import check_spread_kind
from muas.simulation.campaign import CampaignSettings, prepare_folder, run_campaign
from muas.simulation.suites import traffic_suite
from muas.simulation.wiring import SimulationSettings, with_tdc


def main() -> None:
    out, suite, n, spread, separation = sys.argv[1:6]
    jobs = int(sys.argv[6]) if len(sys.argv) > 6 else 2
    simulation = SimulationSettings(
        prior_spread=check_spread_kind(spread),
        risk_mpc_separation_m=None if separation == "none" else float(separation),
    )
    settings = CampaignSettings(
        encounters=int(n),
        noise_levels=(2.0,),
        methods=("none", "risk-mpc"),
        seed=0,
        simulation=with_tdc(simulation, trials=1000),
        suite=traffic_suite(suite, None),
        risk_ratios=True,
    )
    prepare_folder(settings, Path(out))
    runs = run_campaign(settings, Path(out), None, "local", jobs)
    write_campaign_outputs(runs, Path(out), settings, ())
    print("wrote", out)


if __name__ == "__main__":  # the campaign's spawned workers import this module
    main()
