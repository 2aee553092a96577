"""The demo's encounter-model (DAA) stage: its files, resume by settings, its summary lines."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from muas.errors import MuasInputError
from muas.pipeline import DemoSettings, StageCache
from muas.pipeline.demo import daa_summary
from muas.pipeline.stages import daa_stage
from muas.reporting.demo_page import DaaResults
from muas.simulation import CampaignSettings
from muas.simulation.daa import DAA_COLUMNS
from muas.simulation.suites import traffic_suite
from muas.simulation.wiring import SimulationSettings, with_tdc


def _campaign(encounters: int = 2, seed: int = 0) -> CampaignSettings:
    return CampaignSettings(
        encounters=encounters,
        noise_levels=(2.0,),
        methods=("none", "vo-mpc-alert"),
        seed=seed,
        simulation=with_tdc(SimulationSettings(), trials=100),
        suite=traffic_suite("encounter-model"),
        risk_ratios=True,
    )


def test_the_daa_stage_writes_its_tables_and_resumes(tmp_path: Path) -> None:
    folder = tmp_path / "daa"
    cache = StageCache(tmp_path)
    campaign = _campaign()
    started = cache.key("daa", campaign.fingerprint())
    seen: list[int] = []
    daa_stage(folder, campaign, cache, started, 1, lambda done, total: seen.append(done))
    assert seen == [1, 2, 3, 4]
    daa = pd.read_csv(folder / "daa.csv")
    assert list(daa.columns[: len(DAA_COLUMNS)]) == list(DAA_COLUMNS)
    assert list(daa["method"]) == ["none", "vo-mpc-alert"]
    assert (daa["n"] == 2).all()
    assert (daa["paired_n"] == 2).all()
    convergence = pd.read_csv(folder / "daa_convergence.csv")
    assert list(convergence.columns) == [
        "noise",
        "method",
        "event",
        "encounters",
        "ratio",
        "lo",
        "hi",
    ]
    assert set(convergence["method"]) <= {"vo-mpc-alert"}
    text = (folder / "daa.md").read_text()
    assert "suite `encounter-model`" in text
    assert "demo size: 2 encounters per method" in text
    assert len(pd.read_parquet(folder / "runs.parquet")) == 4
    # Same settings, one more encounter: only the new runs are flown.
    seen.clear()
    more = _campaign(encounters=3)
    daa_stage(folder, more, cache, started, 1, lambda done, total: seen.append(done))
    assert seen == [5, 6]
    # Other settings: the folder starts again.
    seen.clear()
    other = _campaign(seed=1)
    restarted = cache.key("daa", other.fingerprint())
    daa_stage(folder, other, cache, restarted, 1, lambda done, total: seen.append(done))
    assert seen == [1, 2, 3, 4]


def _table() -> pd.DataFrame:
    row = {
        "noise": 2.0,
        "n": 20,
        "nmac_pct": 10.0,
        "nmac_lo_pct": 1.2,
        "nmac_hi_pct": 31.7,
        "lowc_pct": 100.0,
        "lowc_lo_pct": 83.2,
        "lowc_hi_pct": 100.0,
        "risk_ratio_nmac": 0.5,
        "risk_ratio_nmac_lo": 0.0,
        "risk_ratio_nmac_hi": 1.0,
        "risk_ratio_lowc": 1.0,
        "risk_ratio_lowc_lo": 1.0,
        "risk_ratio_lowc_hi": 1.0,
        "alert_pct": 95.0,
        "nuisance_alert_pct": 93.75,
        "nuisance_n": 16,
        "median_alert_lead_s": 18.5,
        "mean_deviation_m": 7.25,
    }
    return pd.DataFrame([{**row, "method": "none"}, {**row, "method": "risk-mpc"}])


def test_the_summary_has_a_line_per_method_with_risk_ratios_but_for_none() -> None:
    results = DaaResults(_table(), pd.DataFrame(), 20, traffic_suite("encounter-model"))
    lines = daa_summary(results)
    assert lines[0].startswith("## Detect and avoid (encounter-model suite")
    assert "20 encounters per method" in lines[0]
    none, risk = lines[-2:]
    assert none.startswith("- σ = 2 m, none (n = 20): NMAC 10.0 [1.2, 31.7] %")
    assert "RR" not in none
    assert "RR NMAC 0.50 [0.00, 1.00], RR LoWC 1.00 [1.00, 1.00]" in risk
    assert "nuisance alert 94 % (of 16)" in risk
    assert "median alert lead 18.5 s" in risk


def test_the_demo_settings_refuse_a_daa_campaign_without_none() -> None:
    with pytest.raises(MuasInputError, match="must include none"):
        DemoSettings(daa_methods=("vo-mpc-alert", "risk-mpc"))
    with pytest.raises(MuasInputError, match="DAA encounters must be >= 1"):
        DemoSettings(daa_encounters=0)
    assert DemoSettings().daa_methods == ("none", "vo-mpc-alert", "risk-mpc")
    assert DemoSettings().daa_noise == 2.0
