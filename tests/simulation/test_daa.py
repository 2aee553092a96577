"""The per-cell DAA table on a hand-made runs frame: rates, risk ratios, nuisance alerts."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest

from muas.errors import MuasInputError
from muas.simulation import CampaignSettings
from muas.simulation.daa import (
    DAA_COLUMNS,
    daa_markdown,
    daa_table,
    paired_risk_ratio,
    risk_ratio_convergence,
    risk_reliability,
)


def _run(encounter: int, method: str, nmac: bool, alert: bool, **extra: Any) -> dict[str, Any]:
    row: dict[str, Any] = {
        "encounter": f"E{encounter:05d}",
        "index": encounter,
        "noise": 1.0,
        "method": method,
        "error": None,
        "collision": False,
        "nmac": nmac,
        "lowc_suas": nmac or encounter < 8,
        "lowc_do365": True,
        "lowc_do365_noncoop": True,
        "alert_time_s": 10.0 if alert else None,
        "alert_lead_s": 30.0 + encounter if alert else None,
        "max_deviation_m": 2.0 if method == "none" else 20.0,
        "extra_distance_m": 1.0,
        "max_slack_m": 0.0 if method == "none" else 0.5 * encounter,
        "slack_steps": 0 if method == "none" else int(encounter > 0),
        "assessment_p_total": [0.9, 0.05] if method == "none" else [0.5],
        "assessment_min_separation_m": [10.0, 500.0] if method == "none" else [100.0],
        "assessment_min_separation_reach_m": [10.0, 30.0] if method == "none" else [100.0],
    }
    row.update(extra)
    return row


@pytest.fixture
def runs() -> pd.DataFrame:
    rows = []
    for i in range(10):
        rows.append(_run(i, "none", nmac=i < 6, alert=False))
        rows.append(_run(i, "vo-mpc-alert", nmac=i < 2, alert=i < 8))
    rows.append({**_run(10, "vo-mpc-alert", False, False), "error": "SolverFailure: boom"})
    rows.append(_run(10, "none", False, False))
    return pd.DataFrame(rows)


def test_rates_risk_ratios_and_nuisance_alerts(runs: pd.DataFrame) -> None:
    table = daa_table(runs)
    assert list(table.columns[: len(DAA_COLUMNS)]) == list(DAA_COLUMNS)
    none, avoid = (table[table["method"] == m].iloc[0] for m in ("none", "vo-mpc-alert"))
    assert avoid["n"] == 10
    assert avoid["failed_runs"] == 1
    assert none["n"] == 11
    assert avoid["nmac_pct"] == pytest.approx(20.0)
    exact = binomtest(2, 10).proportion_ci(0.95, method="exact")
    assert avoid["nmac_lo_pct"] == pytest.approx(100 * exact.low)
    assert avoid["nmac_hi_pct"] == pytest.approx(100 * exact.high)
    # Paired over the 10 encounters both completed: 2 NMACs against none's 6.
    assert avoid["paired_n"] == 10
    assert avoid["risk_ratio_nmac"] == pytest.approx(2 / 6)
    assert avoid["risk_ratio_nmac_lo"] <= avoid["risk_ratio_nmac"] <= avoid["risk_ratio_nmac_hi"]
    assert avoid["risk_ratio_nmac_hi"] < 1.0  # 2 of 6 in the same encounters: clearly fewer
    assert avoid["risk_ratio_lowc"] == pytest.approx(1.0)  # lowc_suas for encounters 0-7 in both
    assert none["risk_ratio_nmac"] == pytest.approx(1.0)
    # Nuisance: encounters 6-9 had no NMAC unmitigated; the method alerted in 6 and 7.
    assert avoid["nuisance_n"] == 4
    assert avoid["nuisance_alert_pct"] == pytest.approx(50.0)
    assert avoid["alert_pct"] == pytest.approx(80.0)
    assert avoid["median_alert_lead_s"] == pytest.approx(np.median(30.0 + np.arange(8)))
    assert avoid["mean_deviation_m"] == pytest.approx(20.0)
    assert avoid["max_slack_m"] == pytest.approx(4.5)
    assert avoid["slack_runs"] == 9
    markdown = daa_markdown(table, *risk_reliability(runs, 40.0), "encounter-model")
    assert "0.33 [" in markdown
    assert "vo-mpc-alert" in markdown


def test_the_well_clear_definition_picks_the_lowc_column(runs: pd.DataFrame) -> None:
    table = daa_table(runs, "do365")
    assert (table["lowc_pct"] == 100.0).all()
    assert (table["well_clear"] == "do365").all()


def test_risk_ratios_need_none() -> None:
    rows = pd.DataFrame([_run(i, "mpc", nmac=i < 2, alert=True) for i in range(4)])
    table = daa_table(rows)
    assert math.isnan(table["risk_ratio_nmac"].iloc[0])
    with pytest.raises(MuasInputError, match="need completed runs of none"):
        daa_table(rows, require_none=True)
    with pytest.raises(MuasInputError, match="add none to --methods"):
        CampaignSettings(methods=("mpc", "vo-mpc"), risk_ratios=True)


def test_paired_bootstrap_is_fixed_and_contains_the_estimate() -> None:
    rng = np.random.default_rng(0)
    base = rng.random(200) < 0.4
    method = base & (rng.random(200) < 0.3)
    a = paired_risk_ratio(method, base)
    assert a == paired_risk_ratio(method, base)  # fixed seed: same interval
    assert a[1] <= a[0] <= a[2]
    assert a[0] == pytest.approx(method.sum() / base.sum())
    assert all(math.isnan(v) for v in paired_risk_ratio(method, np.zeros(200, bool)))


def test_convergence_ends_at_the_full_estimate(runs: pd.DataFrame) -> None:
    convergence = risk_ratio_convergence(runs, points=5)
    nmac = convergence[convergence["event"] == "nmac"]
    assert nmac["encounters"].tolist() == [2, 4, 6, 8, 10]
    assert nmac["ratio"].iloc[-1] == pytest.approx(2 / 6)


def test_brier_and_reliability_from_the_none_runs(runs: pd.DataFrame) -> None:
    scores, reliability = risk_reliability(runs, separation_m=40.0)
    s = scores.iloc[0]
    # Every none run: P_total 0.9 with a 10 m pass (came within D_s), 0.05 with 500 m.
    assert s["assessments"] == 22
    assert s["base_rate"] == pytest.approx(0.5)
    assert s["brier"] == pytest.approx((0.1**2 + 0.05**2) / 2)
    # Over the cones' reach the 500 m pass comes within 30 m: both outcomes are 1.
    assert s["brier_reach"] == pytest.approx((0.1**2 + 0.95**2) / 2)
    top = reliability[reliability["bin_lo"] == 0.9].iloc[0]
    assert top["assessments"] == 11
    assert top["observed"] == 1.0


def test_a_method_without_events_gets_an_exact_upper_bound() -> None:
    base = np.zeros(100, bool)
    base[:9] = True  # none: 9 NMACs in 100 encounters
    ratio, lo, hi = paired_risk_ratio(np.zeros(100, bool), base)
    assert ratio == 0.0
    assert lo == 0.0
    # Clopper–Pearson upper bound of 0/100 (3.62 %) over 9 %.
    assert hi == pytest.approx(0.03621669 / 0.09, rel=1e-4)
