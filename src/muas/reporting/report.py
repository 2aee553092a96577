"""report.html: one self-contained page with every stage's results.

Everything is inlined — plotly.js, the figures' data, the CSS — so the page
opens offline from any folder. Tables 2 and 3 carry the paper's figures
beside ours, the detect-and-avoid table (daa.csv) its intervals; the settings
and the versions of muas and its main dependencies close the page.
"""

from __future__ import annotations

import datetime as dt
import html
import importlib.metadata
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
import plotly.graph_objects as go
from plotly.offline import get_plotlyjs

from muas.reporting.paper import PAPER_TABLE2, PAPER_TABLE2_MODELS, PAPER_TABLE3
from muas.reporting.tables import TABLE2_METRICS, table2_layout
from muas.simulation.daa import none_method
from muas.simulation.table3 import sign_test_p

DEPENDENCIES = (
    "numpy",
    "pandas",
    "torch",
    "jsbsim",
    "osqp",
    "casadi",
    "numba",
    "plotly",
    "matplotlib",
    "pymap3d",
    "ray",
)

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1200px; padding: 1rem 2rem; color: #222; }
h1 { border-bottom: 2px solid #444; padding-bottom: .3rem; }
h2 { margin-top: 2.2rem; border-bottom: 1px solid #bbb; }
table { border-collapse: collapse; margin: .8rem 0; font-size: .85rem; }
th, td { border: 1px solid #ccc; padding: .25rem .5rem; text-align: right; }
th { background: #f0f0f0; }
td.label, th.label { text-align: left; }
td.paper, th.paper { background: #fff8e6; }
.note { color: #555; font-size: .85rem; max-width: 60rem; }
.figure { margin: 1rem 0; border: 1px solid #eee; }
code { background: #f4f4f4; padding: 0 .2rem; }
"""


@dataclass
class ReportSection:
    """A titled part of the report: paragraphs, tables (HTML) and figures, in order."""

    title: str
    items: list[str | go.Figure] = field(default_factory=list)

    def text(self, paragraph: str) -> ReportSection:
        self.items.append(f'<p class="note">{html.escape(paragraph)}</p>')
        return self

    def raw(self, markup: str) -> ReportSection:
        self.items.append(markup)
        return self

    def figure(self, figure: go.Figure) -> ReportSection:
        self.items.append(figure)
        return self


def versions() -> dict[str, str]:
    """Installed versions of muas and its main dependencies."""
    result = {}
    for name in ("muas", *DEPENDENCIES):
        try:
            result[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            result[name] = "not installed"
    return result


def _cell(value: Any, css: str = "") -> str:
    cls = f' class="{css}"' if css else ""
    if isinstance(value, float):
        text = "–" if value != value else f"{value:.1f}"
    else:
        text = html.escape(str(value))
    return f"<td{cls}>{text}</td>"


def table2_html(table: pd.DataFrame) -> str:
    """Table 2 (rows of table2.csv) with the paper's LSTM, CNN, EKF and EKF-LSTM beside."""
    models, classes = table2_layout(table)
    paper_models = PAPER_TABLE2_MODELS
    values = table.set_index(["maneuver", "metric", "model"])["value"]
    head = "".join(f"<th>{m}</th>" for m in models) + "".join(
        f'<th class="paper">paper {m}</th>' for m in paper_models
    )
    rows = [
        f'<table id="table2"><tr><th class="label">maneuver</th>'
        f'<th class="label">metric</th>{head}</tr>'
    ]
    for maneuver in classes:
        for metric in TABLE2_METRICS:
            ours = "".join(
                _cell(float(values.get((maneuver, metric, m), float("nan")))) for m in models
            )
            paper = PAPER_TABLE2.get(maneuver, {}).get(metric, {})
            theirs = "".join(
                _cell(float(paper[m]) if m in paper else "–", "paper") for m in paper_models
            )
            rows.append(
                f"<tr>{_cell(maneuver, 'label')}{_cell(metric, 'label')}{ours}{theirs}</tr>"
            )
    rows.append("</table>")
    return "\n".join(rows)


def table3_html(table: pd.DataFrame, paired: pd.DataFrame | None = None) -> str:
    """Table 3 (rows of table3.csv) with the paper's values, then the paired outcomes."""
    head = (
        "<tr><th>noise σ (m)</th><th class='label'>method</th><th>min distance (m)</th>"
        "<th>success (%)</th><th>95 % interval</th><th>mean P_c (%)</th><th>n</th>"
        "<th>failed runs</th><th class='paper'>paper min distance (m)</th>"
        "<th class='paper'>paper success (%)</th><th class='paper'>paper P_c (%)</th></tr>"
    )
    rows = [f'<table id="table3">{head}']
    for row in table.to_dict("records"):
        paper = PAPER_TABLE3.get(float(row["noise"]), {}).get(str(row["method"]))
        paper_cells = (
            "".join(_cell(float(v), "paper") for v in paper)
            if paper
            else "".join(_cell("–", "paper") for _ in range(3))
        )
        interval = f"{row['success_ci_low_pct']:.1f}–{row['success_ci_high_pct']:.1f}"
        noise = f"{row['noise']:g}"
        rows.append(
            f"<tr>{_cell(noise)}{_cell(row['method'], 'label')}"
            f"{_cell(float(row['min_distance_m']))}{_cell(float(row['success_rate_pct']))}"
            f"{_cell(interval)}<td>{row['mean_collision_prob_pct']:.2f}</td>"
            f"{_cell(int(row['n']))}{_cell(int(row['failed_runs']))}{paper_cells}</tr>"
        )
    rows.append("</table>")
    if paired is not None and len(paired):
        rows.append(
            '<table id="paired"><tr><th>noise σ (m)</th><th class="label">A</th>'
            '<th class="label">B</th><th>only A succeeds</th><th>only B succeeds</th>'
            "<th>both</th><th>neither</th><th>sign test p</th></tr>"
        )
        for pair in paired.to_dict("records"):
            p = sign_test_p(int(pair["only_a"]), int(pair["only_b"]))
            noise = f"{pair['noise']:g}"
            rows.append(
                f"<tr>{_cell(noise)}{_cell(pair['a'], 'label')}"
                f"{_cell(pair['b'], 'label')}{_cell(int(pair['only_a']))}"
                f"{_cell(int(pair['only_b']))}{_cell(int(pair['both']))}"
                f"{_cell(int(pair['neither']))}<td>{p:.3g}</td></tr>"
            )
        rows.append("</table>")
    return "\n".join(rows)


def _with_interval(value: Any, lo: Any, hi: Any, digits: int = 1) -> str:
    """``value [lo, hi]``, or ``–`` when undefined; an infinite bound reads ``∞``."""
    if not isinstance(value, int | float) or not math.isfinite(value):
        return "–"

    def number(x: Any) -> str:
        x = float(x)
        return "∞" if math.isinf(x) else ("–" if math.isnan(x) else f"{x:.{digits}f}")

    return f"{value:.{digits}f} [{number(lo)}, {number(hi)}]"


def daa_html(table: pd.DataFrame) -> str:
    """The detect-and-avoid table (rows of daa.csv): NMAC and LoWC rates and risk ratios
    against ``none`` with their 95 % intervals, alerting, deviation. One row per
    (noise, method); the ``none`` row is the ratios' reference."""
    reference = none_method(table) if len(table) else None
    head = (
        "<tr><th>noise σ (m)</th><th class='label'>method</th><th>n</th>"
        "<th>NMAC (%)</th><th>LoWC (%)</th><th>risk ratio NMAC</th><th>risk ratio LoWC</th>"
        "<th>alert (%)</th><th>nuisance alert (%)</th><th>median alert lead (s)</th>"
        "<th>mean max deviation (m)</th><th>failed runs</th></tr>"
    )
    rows = [f'<table id="daa">{head}']
    for r in table.to_dict("records"):
        rates = {
            key: _with_interval(r[f"{key}_pct"], r[f"{key}_lo_pct"], r[f"{key}_hi_pct"])
            for key in ("nmac", "lowc", "alert", "nuisance_alert")
        }
        if r["method"] == reference:
            ratios = {key: "1 (reference)" for key in ("nmac", "lowc")}
        else:
            ratios = {
                key: _with_interval(
                    r[f"risk_ratio_{key}"], r[f"risk_ratio_{key}_lo"], r[f"risk_ratio_{key}_hi"], 2
                )
                for key in ("nmac", "lowc")
            }
        nuisance = f"{rates['nuisance_alert']} of {int(r['nuisance_n'])}"
        noise = f"{r['noise']:g}"
        rows.append(
            f"<tr>{_cell(noise)}{_cell(r['method'], 'label')}{_cell(int(r['n']))}"
            f"{_cell(rates['nmac'])}{_cell(rates['lowc'])}{_cell(ratios['nmac'])}"
            f"{_cell(ratios['lowc'])}{_cell(rates['alert'])}{_cell(nuisance)}"
            f"{_cell(float(r['median_alert_lead_s']))}{_cell(float(r['mean_deviation_m']))}"
            f"{_cell(int(r['failed_runs']))}</tr>"
        )
    rows.append("</table>")
    return "\n".join(rows)


def settings_html(settings: Mapping[str, Any]) -> str:
    rows = "".join(
        f'<tr><td class="label">{html.escape(str(k))}</td>'
        f'<td class="label"><code>{html.escape(str(v))}</code></td></tr>'
        for k, v in settings.items()
    )
    return f'<table id="settings">{rows}</table>'


def render_report(
    title: str,
    sections: Sequence[ReportSection],
    settings: Mapping[str, Any],
    pngs: Sequence[str] = (),
) -> str:
    """The whole page as one HTML string (plotly.js inlined once)."""
    body = [
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="note">Written {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC by muas '
        f"{html.escape(versions()['muas'])}. Opens offline: scripts and data are inlined."
        "</p>",
    ]
    figure_count = 0
    for section in sections:
        body.append(f"<h2>{html.escape(section.title)}</h2>")
        for item in section.items:
            if isinstance(item, go.Figure):
                figure_count += 1
                div = item.to_html(
                    full_html=False,
                    include_plotlyjs=False,
                    div_id=f"figure-{figure_count}",
                    config={"displaylogo": False, "responsive": True},
                )
                body.append(f'<div class="figure">{div}</div>')
            else:
                body.append(item)
    if pngs:
        links = "".join(f'<li><a href="{html.escape(p)}">{html.escape(p)}</a></li>' for p in pngs)
        body.append(f"<h2>Static figures (PNG, for papers)</h2><ul>{links}</ul>")
    body.append("<h2>Settings</h2>")
    body.append(settings_html(settings))
    body.append("<h2>Versions</h2>")
    body.append(settings_html(versions()))
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style>"
        f"<script type='text/javascript'>{get_plotlyjs()}</script></head>"
        f"<body>{''.join(body)}</body></html>\n"
    )
