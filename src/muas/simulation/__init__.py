"""Closed-loop encounters and campaigns (paper §2.4, §3.2; SPEC §7).

Public API::

    from muas.simulation import SafetyMonitor, simulate, run_campaign, EncounterSampler
"""

from muas.simulation.campaign import CampaignSettings, run_campaign
from muas.simulation.encounters import Encounter, EncounterSampler, SuiteSettings, load_scenario
from muas.simulation.monitor import Decision, MonitorSettings, SafetyMonitor
from muas.simulation.paths import StraightPath, WaypointRoute
from muas.simulation.run import RunRecord, SimulationSettings, parse_method, run_metrics, simulate
from muas.simulation.table3 import paired_counts, table3

__all__ = [
    "CampaignSettings",
    "Decision",
    "Encounter",
    "EncounterSampler",
    "MonitorSettings",
    "RunRecord",
    "SafetyMonitor",
    "SimulationSettings",
    "StraightPath",
    "SuiteSettings",
    "WaypointRoute",
    "load_scenario",
    "paired_counts",
    "parse_method",
    "run_campaign",
    "run_metrics",
    "simulate",
    "table3",
]
