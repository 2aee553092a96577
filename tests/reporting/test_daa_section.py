"""The report's detect-and-avoid section on a hand-made daa frame: table rows, figure, text."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import pandas as pd
from plotly.offline import get_plotlyjs

from muas.reporting.demo_page import DaaResults, daa_section, demo_report_html, demo_sections
from muas.reporting.interactive import METHOD_COLOURS, RATIO_CAP, convergence_2d
from muas.reporting.report import daa_html
from muas.simulation import BASE_METHODS
from muas.simulation.suites import TrafficSuiteSettings
from tests.reporting.test_demo_page import _page


def _daa() -> pd.DataFrame:
    """Three methods at σ = 2 m: none (the reference), one better, one unbounded above."""
    rows: list[dict[str, object]] = []
    for method, nmac, ratio, alert in (
        ("none", 20.0, 1.0, 100.0),
        ("vo-mpc-alert", 10.0, 0.5, 95.0),
        ("risk-mpc", 5.0, 0.25, 90.0),
    ):
        rows.append(
            {
                "noise": 2.0,
                "method": method,
                "n": 20,
                "failed_runs": 0,
                "well_clear": "suas",
                "nuisance_n": 16,
                "nmac_pct": nmac,
                "nmac_lo_pct": nmac / 4,
                "nmac_hi_pct": nmac * 2,
                "lowc_pct": 100.0,
                "lowc_lo_pct": 83.2,
                "lowc_hi_pct": 100.0,
                "risk_ratio_nmac": ratio,
                "risk_ratio_nmac_lo": ratio / 5,
                "risk_ratio_nmac_hi": math.inf if method == "risk-mpc" else 1.0,
                "risk_ratio_lowc": 1.0,
                "risk_ratio_lowc_lo": 1.0,
                "risk_ratio_lowc_hi": 1.0,
                "alert_pct": alert,
                "alert_lo_pct": alert - 20,
                "alert_hi_pct": 100.0,
                "nuisance_alert_pct": 87.5,
                "nuisance_alert_lo_pct": 61.7,
                "nuisance_alert_hi_pct": 98.4,
                "median_alert_lead_s": 18.5,
                "mean_deviation_m": 7.25,
            }
        )
    return pd.DataFrame(rows)


def _convergence() -> pd.DataFrame:
    rows = []
    for method in ("vo-mpc-alert", "risk-mpc"):
        for event in ("nmac", "lowc"):
            for n, ratio, hi in ((5, math.nan, math.nan), (10, 0.5, math.inf), (20, 0.5, 1.0)):
                rows.append([2.0, method, event, n, ratio, 0.1, hi])
    return pd.DataFrame(
        rows, columns=["noise", "method", "event", "encounters", "ratio", "lo", "hi"]
    )


def _results() -> DaaResults:
    return DaaResults(
        table=_daa(), convergence=_convergence(), encounters=20, suite=TrafficSuiteSettings()
    )


def _cells(markup: str) -> list[list[str]]:
    rows = re.findall(r"<tr>(.*?)</tr>", markup)
    return [re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row) for row in rows]


def test_the_daa_table_has_a_row_per_method_with_its_intervals() -> None:
    cells = _cells(daa_html(_daa()))
    header, rows = cells[0], cells[1:]
    assert [r[1] for r in rows] == ["none", "vo-mpc-alert", "risk-mpc"]
    column = {name: k for k, name in enumerate(header)}
    none, vo, risk = rows
    assert none[column["risk ratio NMAC"]] == "1 (reference)"
    assert vo[column["risk ratio NMAC"]] == "0.50 [0.10, 1.00]"
    assert risk[column["risk ratio NMAC"]] == "0.25 [0.05, ∞]"  # an unbounded interval
    assert vo[column["NMAC (%)"]] == "10.0 [2.5, 20.0]"
    assert vo[column["LoWC (%)"]] == "100.0 [83.2, 100.0]"
    assert vo[column["alert (%)"]] == "95.0 [75.0, 100.0]"
    assert vo[column["nuisance alert (%)"]] == "87.5 [61.7, 98.4] of 16"
    assert vo[column["median alert lead (s)"]] == "18.5"
    assert vo[column["mean max deviation (m)"]] == "7.2"
    assert vo[column["n"]] == "20"


def test_an_undefined_risk_ratio_reads_as_a_dash() -> None:
    table = _daa()
    table.loc[1, ["risk_ratio_nmac", "risk_ratio_nmac_lo", "risk_ratio_nmac_hi"]] = math.nan
    header, _, vo, _ = _cells(daa_html(table))
    assert vo[header.index("risk ratio NMAC")] == "–"
    assert vo[header.index("risk ratio LoWC")] == "1.00 [1.00, 1.00]"


def test_the_convergence_figure_draws_each_ratio_with_its_interval() -> None:
    figure = convergence_2d(_convergence())
    lines = [t for t in figure.data if t.mode == "lines+markers"]
    # two methods × two events; the point whose ratio is undefined is left out
    assert sorted((t.name, t.xaxis) for t in lines) == [
        ("risk-mpc", "x"),
        ("risk-mpc", "x2"),
        ("vo-mpc-alert", "x"),
        ("vo-mpc-alert", "x2"),
    ]
    for t in lines:
        assert list(t.x) == [10.0, 20.0]
        assert list(t.y) == [0.5, 0.5]
    bands = [t for t in figure.data if t.fill == "toself"]
    assert len(bands) == 4
    assert max(bands[0].y) == RATIO_CAP  # +inf is drawn at the cap
    assert min(bands[0].y) == 0.1
    reference = [t for t in figure.data if t.name == "none (ratio 1)"]
    assert len(reference) == 2
    assert all(list(t.y) == [1.0, 1.0] for t in reference)


def test_the_convergence_figure_of_no_ratios_still_has_its_panels() -> None:
    empty = _convergence().iloc[:0]
    figure = convergence_2d(empty)
    assert [t.name for t in figure.data] == ["none (ratio 1)", "none (ratio 1)"]


def test_every_method_has_a_colour() -> None:
    assert set(METHOD_COLOURS) == set(BASE_METHODS)
    assert len(set(METHOD_COLOURS.values())) == len(METHOD_COLOURS)


def test_the_page_gains_the_daa_section_and_stays_self_contained() -> None:
    page = replace(_page(), daa=_results())
    titles = [s.title for s in demo_sections(page)]
    assert titles[-1] == "6. Detect and avoid — encounter-model suite"
    assert len(titles) == 6
    html = demo_report_html(page)
    assert html.count('<div class="figure">') == 1 + 2 + 2 + 2 + 1
    assert 'id="daa"' in html
    assert len(_cells(html.split('id="daa">')[1].split("</table>")[0])) == 1 + 3
    assert "20 encounters per method" in html
    assert "The sample is small" in html
    assert "fwse-1200exclude" in html
    assert "0–2000 ft" in html
    # Nothing to fetch: no external script, link or image outside the inlined plotly.js
    # (whose source quotes attribution links as strings).
    rest = html.replace(get_plotlyjs(), "")
    assert "<script src=" not in rest
    assert re.search(r"(?:src|href)=[\"']?(?:https?:)?//", rest) is None


def test_the_daa_section_names_its_suites_draws() -> None:
    suite = TrafficSuiteSettings(horizontal_miss_ft=(500.0, 3000.0), own_altitude_ft=(100, 200))
    section = daa_section(replace(_results(), suite=suite, encounters=7))
    text = section.items[0]
    assert isinstance(text, str)
    assert "500–3000 ft" in text
    assert "100–200 ft above ground" in text
    assert "7 encounters per method" in text


def test_a_page_without_a_daa_campaign_has_no_daa_section() -> None:
    html = demo_report_html(_page())
    assert 'id="daa"' not in html
    assert html.count('<div class="figure">') == 7
