"""The demo's page laid out from hand-made results: every section, table and figure."""

from __future__ import annotations

import numpy as np
import pandas as pd

from muas.data.table import TrajectoryTable
from muas.reporting.demo_page import DemoPage, PredictionExample, demo_report_html, demo_sections
from muas.risk.tdc import Cones


def _line(n: int, velocity: tuple[float, float, float]) -> np.ndarray:
    return np.asarray(np.arange(n)[:, None] * np.asarray(velocity), dtype=float)


def _page() -> DemoPage:
    t = np.arange(5.0)
    dataset = TrajectoryTable.from_frame(
        pd.DataFrame(
            {
                "traj_id": ["dive-0"] * 5 + ["roll-0"] * 5,
                "t": np.concatenate([t, t]),
                "x": np.concatenate([t, -t]),
                "y": 0.0,
                "z": 100.0,
                "maneuver": ["dive"] * 5 + ["roll"] * 5,
            }
        )
    )
    cone = Cones(
        vertex=np.zeros(3),
        axis=np.array([1.0, 0.0, 0.0]),
        length=np.array(20.0),
        radius=np.array([1.0, 2.0, 3.0]),
        basis=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    )
    own = _line(5, (25.0, 0.0, 0.0))
    intruder = own + np.array([30.0, 5.0, 0.0]) - _line(5, (10.0, 0.0, 0.0))
    track = pd.DataFrame(
        {
            "traj_id": ["uav"] * 5 + ["intruder"] * 5,
            "t": np.concatenate([t, t]),
            "x": np.concatenate([own[:, 0], intruder[:, 0]]),
            "y": np.concatenate([own[:, 1], intruder[:, 1]]),
            "z": np.concatenate([own[:, 2], intruder[:, 2]]),
            "mode": ["nominal", "avoid", "avoid", "nominal", "nominal"] * 2,
            "p_step": np.linspace(0, 0.5, 10),
        }
    )
    example = PredictionExample(
        history=_line(3, (1.0, 0.0, 0.0)),
        truth=_line(4, (1.0, 1.0, 0.0)),
        forecasts={"cv": _line(4, (1.0, 0.0, 0.0)), "ctr": _line(4, (1.0, 0.5, 0.0))},
    )
    table2 = pd.DataFrame(
        {
            "maneuver": ["dive", "average"],
            "metric": ["ADE", "ADE"],
            "model": ["cv", "cv"],
            "value": [5.0, 5.0],
        }
    )
    table3 = pd.DataFrame(
        {
            "noise": [1.0],
            "method": ["vo-mpc"],
            "min_distance_m": [15.0],
            "success_rate_pct": [100.0],
            "mean_collision_prob_pct": [0.5],
            "n": [2],
            "success_ci_low_pct": [34.2],
            "success_ci_high_pct": [100.0],
            "failed_runs": [0],
        }
    )
    return DemoPage(
        dataset=dataset,
        adsb_lines=["2 tracks", "1 gap split"],
        table2=table2,
        predictions={"dive": example, "roll": example},
        history_s=10.0,
        horizon_s=20.0,
        cones={"UAV": (cone, own), "intruder": (cone, intruder)},
        cones_t_s=12.0,
        risk=pd.DataFrame(
            {"t": t, "p_step": 0.1 * t, "p_total": 0.2 * t, "distance_m": 50.0 - 10 * t}
        ),
        alert_threshold=0.1,
        track=track,
        nominal=own,
        avoidance_title="vo-mpc-alert, s_turn intruder",
        collision_distance_m=10.0,
        encounters=2,
        table3=table3,
        paired=pd.DataFrame(columns=["noise", "a", "b", "only_a", "only_b", "both", "neither"]),
        settings={"seed": "0"},
        pngs=["figures/cones.png"],
    )


def test_the_page_has_five_sections_in_order() -> None:
    titles = [section.title for section in demo_sections(_page())]
    assert titles == [
        "1. Data",
        "2. Trajectory prediction — Table 2",
        "3. Collision risk — dispersion cones",
        "4. Avoidance in closed loop",
        "5. Campaign — Table 3",
    ]


def test_the_page_is_self_contained_with_every_table_and_figure() -> None:
    page = demo_report_html(_page())
    assert page.startswith("<!DOCTYPE html>")
    assert "<script src=" not in page
    assert 'id="table2"' in page
    assert 'id="table3"' in page
    assert 'id="paired"' not in page  # no pairs: no paired table
    # samples, one prediction per class, cones, probability, avoidance, separation
    assert page.count('<div class="figure">') == 1 + 2 + 2 + 2
    assert "10 s history, 20 s horizon" in page
    assert "2 near-collision encounters per cell" in page
    assert "ADS-B import of a real OpenSky sample: 2 tracks; 1 gap split" in page
    assert '<a href="figures/cones.png">' in page
