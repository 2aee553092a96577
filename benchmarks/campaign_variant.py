"""Fly none and risk-mpc with loop settings changed (the Python API, no CLI flag).

    python benchmarks/campaign_variant.py OUT SUITE N SPREAD SEPARATION [JOBS]
        [--min-margin M] [--vertical-separation M] [--vertical-spread F]
        [--plan-separation M] [--vertical-pass M] [--vertical-rule fallback|cheapest]
        [--replan-shortfall M] [--threshold P]
        [--joint-steps K] [--volume ellipsoid|cylinder]
        [--sensor white|adsb] [--near-term S] [--immediate P|none]
        [--methods none,risk-mpc] [--seed 0] [--noise 2]

SUITE is ``encounter-model``, ``nuisance`` or ``default`` (the JSBSim intruders that
``muas campaign`` generates for the seed); N encounters at σ = 2 m, seed 0,
``--trials 1000``, the shipped default encounter model; SPREAD ``averaged`` or
``per-window`` (``SimulationSettings.prior_spread``); SEPARATION ``none`` (the
monitor's D_s = 40 m) or risk-mpc's D_s in metres
(``SimulationSettings.risk_mpc_separation_m``). The options change risk-mpc's
plan margin floor (``RiskMpcSettings.min_margin_m``), the separation its plan
keeps (``plan_separation_m``), its passes above or below (``vertical_pass_m``,
``vertical_rule``), the vertical half-height of its conflict volume
(``risk_mpc_vertical_separation_m``; with SEPARATION 152.4 and 30.48 the NMAC
volume), its fresh plans from the nominal path when a plan
falls short (``replan_shortfall_m``), its alert filter's on-threshold (the
off-threshold is half of it), the TDC's joint steps k (every method's: the
look-ahead of P_total) and the shape of risk-mpc's conflict volume
(``risk_mpc_vertical_volume``); ``--sensor`` is ``muas campaign --sensor``. Writes the
same folder as ``muas campaign`` (daa.md, runs.parquet, ...). With ``none`` and
``averaged`` and no option it flies exactly what ``muas campaign --suite SUITE
--encounters N --noise 2 --methods none,risk-mpc`` flies.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from muas.cli.simulation_commands import _intruder_dataset, write_campaign_outputs
from muas.prediction.priors import check_spread_kind
from muas.simulation.campaign import CampaignSettings, prepare_folder, run_campaign
from muas.simulation.encounters import SuiteSettings
from muas.simulation.sensors import sensor_from_name
from muas.simulation.suites import traffic_suite
from muas.simulation.wiring import SimulationSettings, with_tdc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("suite")
    parser.add_argument("encounters", type=int)
    parser.add_argument("spread")
    parser.add_argument("separation")
    parser.add_argument("jobs", type=int, nargs="?", default=2)
    parser.add_argument("--min-margin", type=float)
    parser.add_argument("--vertical-separation", type=float)
    parser.add_argument("--vertical-spread", type=float)
    parser.add_argument("--plan-separation", type=float)
    parser.add_argument("--vertical-pass", type=float)
    parser.add_argument("--vertical-rule")
    parser.add_argument(
        "--level-when-unknown", action="store_true", help="risk-mpc avoids across only there"
    )
    parser.add_argument("--replan-shortfall", type=float)
    parser.add_argument("--forecast-memory", type=float, help="risk-mpc forecast memory, s")
    parser.add_argument("--threshold", type=float)
    parser.add_argument("--joint-steps", type=int)
    parser.add_argument("--volume", choices=("ellipsoid", "cylinder"))
    parser.add_argument("--sensor", default="white")
    parser.add_argument("--methods", default="none,risk-mpc", help="comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", default="2", help="comma-separated σ, m")
    parser.add_argument("--near-term", type=float, help="risk-mpc near term, s (0: off)")
    parser.add_argument(
        "--immediate", help="risk-mpc immediate alert threshold ('none': persistence alone)"
    )
    args = parser.parse_args()
    simulation = SimulationSettings(
        prior_spread=check_spread_kind(args.spread),
        risk_mpc_separation_m=None if args.separation == "none" else float(args.separation),
    )
    if args.vertical_separation is not None:
        simulation = replace(simulation, risk_mpc_vertical_separation_m=args.vertical_separation)
    if args.volume is not None:
        simulation = replace(simulation, risk_mpc_vertical_volume=args.volume)
    if args.vertical_spread is not None:
        simulation = replace(simulation, risk_mpc_vertical_spread_scale=args.vertical_spread)
    risk = simulation.risk_mpc
    if args.min_margin is not None:
        risk = replace(risk, min_margin_m=args.min_margin)
    if args.plan_separation is not None:
        risk = replace(risk, plan_separation_m=args.plan_separation)
    if args.replan_shortfall is not None:
        risk = replace(risk, replan_shortfall_m=args.replan_shortfall)
    if args.vertical_pass is not None:
        risk = replace(risk, vertical_pass_m=args.vertical_pass)
    if args.vertical_rule is not None:
        risk = replace(risk, vertical_rule=args.vertical_rule)
    if args.level_when_unknown:
        risk = replace(risk, level_when_unknown=True)
    if args.forecast_memory is not None:
        risk = replace(risk, forecast_memory_s=args.forecast_memory)
    simulation = replace(simulation, risk_mpc=risk)
    if args.threshold is not None:
        alert = replace(
            simulation.risk_mpc_alert,
            on_threshold=args.threshold,
            off_threshold=args.threshold / 2,
        )
        simulation = replace(simulation, risk_mpc_alert=alert)
    if args.near_term is not None:
        simulation = replace(simulation, risk_mpc_near_term_s=args.near_term)
    if args.immediate is not None:
        immediate = None if args.immediate == "none" else float(args.immediate)
        alert = replace(simulation.risk_mpc_alert, immediate_threshold=immediate)
        simulation = replace(simulation, risk_mpc_alert=alert)
    tdc: dict[str, int] = {"trials": 1000}
    if args.joint_steps is not None:
        tdc["joint_steps"] = args.joint_steps
    methods = tuple(args.methods.split(","))
    default = args.suite == "default"
    settings = CampaignSettings(
        encounters=args.encounters,
        noise_levels=tuple(float(v) for v in args.noise.split(",")),
        methods=methods,
        seed=args.seed,
        simulation=with_tdc(simulation, **tdc),
        suite=SuiteSettings() if default else traffic_suite(args.suite, None),
        risk_ratios="none" in methods,
        sensor=sensor_from_name(args.sensor),
    )
    prepare_folder(settings, args.out)
    # The default suite's intruders: the JSBSim set `muas campaign` generates for this seed.
    dataset = _intruder_dataset(None, args.out, args.seed) if default else None
    runs = run_campaign(settings, args.out, dataset, "local", args.jobs)
    write_campaign_outputs(runs, args.out, settings, ())
    print("wrote", args.out)


if __name__ == "__main__":  # the campaign's spawned workers import this module
    main()
