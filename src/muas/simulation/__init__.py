"""Closed-loop encounters and campaigns (paper §2.4, §3.2; SPEC §7).

The simulator drives the safety monitor (:mod:`muas.safety`) as a flight
stack would, with the truth on its side: the plant, the measurement noise and
the intruder's true path, then scores the run.

Public API::

    from muas.simulation import simulate, run_campaign, EncounterSampler, parse_method
"""

from muas.simulation.campaign import NOISE_LEVELS_M, CampaignSettings, run_campaign
from muas.simulation.encounters import Encounter, EncounterSampler, SuiteSettings
from muas.simulation.methods import BASE_METHODS, Method, parse_method, resolve_method
from muas.simulation.run import RunRecord, run_metrics, simulate
from muas.simulation.scenario_file import Scenario, load_scenario
from muas.simulation.table3 import paired_counts, table3
from muas.simulation.wiring import SimulationSettings, build_monitor, with_tdc

__all__ = [
    "BASE_METHODS",
    "NOISE_LEVELS_M",
    "CampaignSettings",
    "Encounter",
    "EncounterSampler",
    "Method",
    "RunRecord",
    "Scenario",
    "SimulationSettings",
    "SuiteSettings",
    "build_monitor",
    "load_scenario",
    "paired_counts",
    "parse_method",
    "resolve_method",
    "run_campaign",
    "run_metrics",
    "simulate",
    "table3",
    "with_tdc",
]
