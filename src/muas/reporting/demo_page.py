"""The demo's report.html: its sections drawn from results the pipeline hands over.

Nothing here trains, simulates or reads a stage's files: :mod:`muas.pipeline`
loads the results into a :class:`DemoPage` and this module lays them out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from muas.data.table import TrajectoryTable
from muas.reporting import interactive
from muas.reporting.report import (
    ReportSection,
    daa_html,
    render_report,
    table2_html,
    table3_html,
)
from muas.risk.tdc import Cones
from muas.simulation.suites import TrafficSuiteSettings
from muas.types import FloatArray

TITLE = "muas demo report"


@dataclass(frozen=True)
class PredictionExample:
    """One held-out window: what each predictor forecast from its history."""

    history: FloatArray
    """(L, 3) metres ENU."""
    truth: FloatArray
    """(H, 3) metres ENU: what the aircraft flew."""
    forecasts: Mapping[str, FloatArray]
    """Predictor name -> (H, 3) mean forecast."""


@dataclass(frozen=True)
class DaaResults:
    """A short encounter-model campaign: its DAA table and risk-ratio convergence."""

    table: pd.DataFrame
    """Rows of ``daa.csv`` (:func:`muas.simulation.daa.daa_table`)."""
    convergence: pd.DataFrame
    """Rows of ``daa_convergence.csv`` (:func:`muas.simulation.daa.risk_ratio_convergence`)."""
    encounters: int
    """Encounters per (noise, method) cell."""
    suite: TrafficSuiteSettings
    """The suite the encounters were drawn from (model, miss ranges, UAV mission)."""


@dataclass(frozen=True)
class DemoPage:
    """Everything the demo's page shows, already computed."""

    dataset: TrajectoryTable
    """The generated maneuver dataset (a few trajectories per class are drawn)."""
    adsb_lines: Sequence[str]
    """The ADS-B import's summary, one fact per item."""
    table2: pd.DataFrame
    """Rows of ``table2.csv``."""
    predictions: Mapping[str, PredictionExample]
    """Maneuver class -> its representative window, in page order."""
    history_s: float
    """Length of the predictors' input history, seconds."""
    horizon_s: float
    """Length of their forecast, seconds."""
    cones: Mapping[str, tuple[Cones, FloatArray]]
    """Aircraft label -> (its cone at the riskiest step, forecast path (S, 3))."""
    cones_t_s: float
    """Time of the riskiest step, seconds."""
    risk: pd.DataFrame
    """Rows of ``risk.csv``: ``t``, ``p_step``, ``p_total``, ``distance_m``."""
    alert_threshold: float
    """TDC alert threshold on P_total."""
    track: pd.DataFrame
    """The closed-loop run's trajectory table frame (``uav`` and ``intruder`` rows)."""
    nominal: FloatArray
    """(T, 3): the UAV's nominal path at the UAV's times, metres ENU."""
    avoidance_title: str
    collision_distance_m: float
    encounters: int
    """Campaign encounters per (noise, method) cell."""
    table3: pd.DataFrame
    """Rows of ``table3.csv``."""
    paired: pd.DataFrame
    """Paired outcomes of the campaign (:func:`muas.simulation.table3.paired_counts`)."""
    settings: Mapping[str, str]
    """The settings table closing the page."""
    pngs: Sequence[str] = ()
    """Static figures to link, relative to the page."""
    daa: DaaResults | None = None
    """The detect-and-avoid campaign; its section is left out when None."""
    airspace: AirspaceView | None = None
    """The shared-airspace run; its section is left out when None."""


@dataclass(frozen=True)
class AirspaceView:
    """What the airspace section shows: the method table and one run's trajectories."""

    table: pd.DataFrame
    """Rows of the run's ``airspace.csv`` (one per method)."""
    trajectories: pd.DataFrame
    """The ``risk-mpc`` run's trajectory table frame (1 Hz, ``role``)."""
    title: str
    """What was flown (UAVs, manned aircraft, area, duration)."""


def airspace_section(view: AirspaceView) -> ReportSection:
    """Many UAVs and manned aircraft at once: the method table and a top view with a slider."""
    section = ReportSection("7. Shared airspace — many aircraft at once")
    section.text(
        f"{view.title}. Every UAV runs its own monitor on what its own sensors see (its "
        "navigation and every aircraft within 3 km, with independent noise), assesses every "
        "pair it can conflict with (pairs whose cones cannot come within D_s are set aside "
        "exactly, without sampling) and, with risk-mpc, plans one path around every aircraft "
        "that can conflict with it, giving way to manned aircraft. Events are counted per UAV "
        "flight hour; this run is short, so the counts are a demonstration, not a result "
        "(docs/airspace.md has the campaigns and the comparison with BlueSky's MVP and ORCA)."
    )
    rows = []
    for row in view.table.to_dict("records"):
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{value}</td>"
                for value in (
                    row["method"],
                    f"{row['flight_hours']:.2f}",
                    int(row["nmac_manned"]),
                    int(row["nmac_uav"]),
                    int(row["lowc_manned"]) + int(row["lowc_uav"]),
                    int(row["collisions_manned"]) + int(row["collisions_uav"]),
                    f"{row['alerts_per_fh']:.1f}",
                    f"{row['mean_deviation_m']:.1f}",
                )
            )
            + "</tr>"
        )
    header = "".join(
        f"<th>{name}</th>"
        for name in (
            "method",
            "UAV flight hours",
            "NMAC with manned",
            "NMAC UAV–UAV",
            "LoWC",
            "collisions",
            "alerts / FH",
            "mean deviation (m)",
        )
    )
    section.raw(f"<table><thead><tr>{header}</tr></thead><tbody>{''.join(rows)}</tbody></table>")
    section.figure(
        interactive.airspace_top_view(view.trajectories, "risk-mpc: every aircraft, top view")
    )
    return section


def daa_section(daa: DaaResults) -> ReportSection:
    """The DAA table and the convergence of its risk ratios, with what they mean."""
    suite = daa.suite
    lo_h, hi_h = suite.horizontal_miss_ft
    lo_v, hi_v = suite.vertical_miss_ft
    lo_a, hi_a = suite.own_altitude_ft
    well_clear = str(daa.table["well_clear"].iloc[0]) if len(daa.table) else "suas"
    section = ReportSection("6. Detect and avoid — encounter-model suite")
    section.text(
        f"Encounters as detect-and-avoid validation (RTCA DO-365, ASTM F3442) draws them: the "
        f"intruder is a track sampled from the MIT Lincoln Laboratory uncorrelated encounter "
        f"model {suite.model} (trained on OpenSky ADS-B traffic), the UAV flies straight and "
        f"level at {lo_a:g}–{hi_a:g} ft above ground, and the two are placed so that, "
        f"unmitigated, the closest approach has a horizontal miss drawn uniformly in "
        f"{lo_h:g}–{hi_h:g} ft and a vertical one in {lo_v:+g} to {hi_v:+g} ft (the sUAS "
        "well-clear volume). Every method flies the same encounters; the method none flies them "
        "without avoiding. "
        "NMAC: closer than 500 ft horizontally and 100 ft vertically at the same instant; "
        f"LoWC: loss of well clear (definition {well_clear}; sUAS: 2 000 ft, 250 ft); both "
        "measured continuously between samples. A risk ratio "
        "is a method's events over none's on the same encounters (below 1: the method "
        "helps), with a paired-bootstrap 95 % interval; rates carry exact Clopper–Pearson 95 % "
        "intervals; a nuisance alert is an alert in an encounter whose none run had no NMAC. "
        f"The sample is small — {daa.encounters} encounters per method — so the intervals "
        "are wide and nothing here is a validation result; docs/evaluation.md describes the "
        "suite and the larger campaigns."
    )
    section.raw(daa_html(daa.table))
    section.figure(interactive.convergence_2d(daa.convergence))
    section.text(
        "Each ratio over the first n encounters (by index) with its 95 % interval, as DO-365 "
        "practice runs encounters until the estimate settles; interval ends above "
        f"{interactive.RATIO_CAP:g} (or unbounded, when some resample of none has no event) "
        f"are drawn at {interactive.RATIO_CAP:g}, and a ratio is left out while none has had "
        "no event."
    )
    return section


def demo_sections(page: DemoPage) -> list[ReportSection]:
    """The page's sections: data, prediction, risk, avoidance, campaign, detect and avoid."""
    data = ReportSection("1. Data")
    data.text("ADS-B import of a real OpenSky sample: " + "; ".join(page.adsb_lines))
    data.figure(interactive.samples_3d(page.dataset))

    prediction = ReportSection("2. Trajectory prediction — Table 2")
    prediction.text(
        "ADE, FDE and per-axis RMSE (m) on held-out trajectories (split by trajectory: no "
        f"window of a test trajectory was seen in training), {page.history_s:g} s history, "
        f"{page.horizon_s:g} s horizon. The "
        "paper's values come from its own, unpublished data: compare orders and rankings, "
        "not digits. This demo trains on a small set for a few epochs."
    )
    prediction.raw(table2_html(page.table2))
    for label, example in page.predictions.items():
        prediction.figure(
            interactive.prediction_3d(
                example.history,
                example.truth,
                example.forecasts,
                f"{label}: a typical held-out window (median constant-velocity error)",
            )
        )

    risk_section = ReportSection("3. Collision risk — dispersion cones")
    risk_section.figure(
        interactive.cones_3d(
            page.cones,
            {"UAV": "#1f77b4", "intruder": "#d62728"},
            f"Dispersion cones at t = {page.cones_t_s:g} s (like Figure 9)",
        )
    )
    risk = page.risk
    risk_section.figure(
        interactive.probability_2d(
            risk["t"].to_numpy(),
            risk["p_step"].to_numpy(),
            risk["p_total"].to_numpy(),
            page.alert_threshold,
            risk["distance_m"].to_numpy(),
        )
    )

    control = ReportSection("4. Avoidance in closed loop")
    own = page.track[page.track["traj_id"] == "uav"]
    intruder = page.track[page.track["traj_id"] == "intruder"][["x", "y", "z"]].to_numpy()
    own_xyz = own[["x", "y", "z"]].to_numpy()
    control.figure(
        interactive.avoidance_3d(
            own_xyz,
            page.nominal,
            intruder,
            (own["mode"] == "avoid").to_numpy(),
            page.avoidance_title,
        )
    )
    control.figure(
        interactive.separation_2d(
            own["t"].to_numpy(),
            np.linalg.norm(own_xyz - intruder, axis=1),
            page.collision_distance_m,
            own["p_step"].to_numpy(),
        )
    )

    campaign = ReportSection("5. Campaign — Table 3")
    campaign.text(
        f"{page.encounters} near-collision encounters per cell (UAV straight and level; "
        "the intruder flies a dataset maneuver or a steady turn, placed to pass within 3 m "
        "horizontally and 3 m vertically), the same encounters and the same measurement noise "
        "for every method. Success: the 3-D separation never fell below "
        f"{page.collision_distance_m:g} m. The paper's encounter set is not published."
    )
    campaign.raw(table3_html(page.table3, page.paired))
    sections = [data, prediction, risk_section, control, campaign]
    if page.daa is not None:
        sections.append(daa_section(page.daa))
    if page.airspace is not None:
        sections.append(airspace_section(page.airspace))
    return sections


def demo_report_html(page: DemoPage) -> str:
    """The whole self-contained page."""
    return render_report(TITLE, demo_sections(page), page.settings, page.pngs)


__all__ = [
    "AirspaceView",
    "DaaResults",
    "DemoPage",
    "PredictionExample",
    "airspace_section",
    "daa_section",
    "demo_report_html",
    "demo_sections",
]
