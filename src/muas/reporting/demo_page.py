"""The demo's report.html: its five sections drawn from results the pipeline hands over.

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
from muas.reporting.report import ReportSection, render_report, table2_html, table3_html
from muas.risk.tdc import Cones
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


def demo_sections(page: DemoPage) -> list[ReportSection]:
    """The page's sections: data, prediction, risk, avoidance, campaign."""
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
    return [data, prediction, risk_section, control, campaign]


def demo_report_html(page: DemoPage) -> str:
    """The whole self-contained page."""
    return render_report(TITLE, demo_sections(page), page.settings, page.pngs)


__all__ = ["DemoPage", "PredictionExample", "demo_report_html", "demo_sections"]
