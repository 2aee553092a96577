"""Tables 2 and 3: the Table 2 builder on a hand-made case, and their markdown and HTML."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from muas.data.windows import Windows
from muas.prediction.evaluation import table2
from muas.prediction.registry import PREDICTORS
from muas.reporting.interactive import MODEL_COLOURS
from muas.reporting.paper import PAPER_TABLE2_MODELS
from muas.reporting.report import table2_html, table3_html
from muas.reporting.tables import table2_markdown, table3_markdown


def _windows() -> Windows:
    """Three windows, two of a dive and one of a roll; two future steps each."""
    future = np.zeros((3, 2, 3))
    future[:, 1, 0] = 10.0
    return Windows(
        history=np.zeros((3, 4, 3)),
        future=future,
        traj_ids=np.array(["dive-1", "dive-2", "roll-1"], dtype=object),
        maneuvers=np.array(["dive", "dive", "roll"], dtype=object),
        t0=np.zeros(3),
        step_s=1.0,
    )


def _table2() -> pd.DataFrame:
    windows = _windows()
    # ctr first on purpose: the tables list predictors in registry order, not input order.
    ctr = windows.future.copy()
    ctr[:2, :, 0] += 1.0  # dive: 1 m off along x at every step
    ctr[2, :, 2] += 4.0  # roll: 4 m off vertically
    cv = windows.future + np.array([3.0, 4.0, 0.0])  # 5 m off everywhere
    return table2({"ctr": ctr, "cv": cv}, windows)


def _value(table: pd.DataFrame, maneuver: str, metric: str, model: str) -> float:
    row = table[
        (table["maneuver"] == maneuver) & (table["metric"] == metric) & (table["model"] == model)
    ]
    assert len(row) == 1
    return float(row["value"].iloc[0])


def test_table2_per_class_errors_and_their_unweighted_average() -> None:
    table = _table2()
    assert list(table.columns) == ["maneuver", "metric", "model", "value", "n"]
    assert len(table) == 2 * 3 * 3  # models × (two classes and the average) × metrics
    assert _value(table, "dive", "ADE", "cv") == pytest.approx(5.0)
    assert _value(table, "dive", "FDE", "cv") == pytest.approx(5.0)
    assert _value(table, "dive", "RMSE", "cv") == pytest.approx(math.sqrt(25 / 3))  # per axis
    assert _value(table, "dive", "ADE", "ctr") == pytest.approx(1.0)
    assert _value(table, "roll", "FDE", "ctr") == pytest.approx(4.0)
    assert _value(table, "roll", "RMSE", "ctr") == pytest.approx(4 / math.sqrt(3))
    # The paper's average is the mean of the class values, not of the windows (which gives 2).
    assert _value(table, "average", "ADE", "ctr") == pytest.approx(2.5)
    counts = table.set_index(["maneuver", "metric", "model"])["n"]
    assert counts[("dive", "ADE", "ctr")] == 2
    assert counts[("roll", "ADE", "ctr")] == 1
    assert counts[("average", "ADE", "ctr")] == 3


def test_table2_markdown_lists_ours_in_registry_order_then_the_papers() -> None:
    text = table2_markdown(_table2())
    lines = text.splitlines()
    assert lines[0] == "### Table 2: prediction errors (m)"
    header = [cell.strip() for cell in lines[2].strip("|").split("|")]
    assert header == [
        "maneuver",
        "metric",
        "cv",
        "ctr",
        *[f"paper {m}" for m in PAPER_TABLE2_MODELS],
    ]
    rows = [line for line in lines[4:] if line.startswith("| ")]
    assert [r.split("|")[1].strip() for r in rows] == ["dive"] * 3 + ["roll"] * 3 + ["average"] * 3
    # dive ADE: ours 5.0 (cv) and 1.0 (ctr), then the paper's LSTM, CNN, EKF, EKF-LSTM
    # (295.95 is stored as 295.949...: it prints 295.9).
    assert rows[0] == "| dive | ADE | 5.0 | 1.0 | 69.7 | 295.9 | 277.5 | 65.1 |"


def test_table2_html_has_a_row_per_class_and_metric() -> None:
    page = table2_html(_table2())
    assert page.startswith('<table id="table2">')
    assert page.count("<tr>") == 1 + 3 * 3
    assert "<th>cv</th><th>ctr</th>" in page
    assert '<th class="paper">paper ekf-lstm</th>' in page


def _table3() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "noise": [1.0, 1.0],
            "method": ["mpc", "vo-mpc"],
            "min_distance_m": [11.04, 14.96],
            "success_rate_pct": [80.0, 100.0],
            "mean_collision_prob_pct": [1.234, 0.5],
            "n": [10, 10],
            "success_ci_low_pct": [49.0162, 72.2467],
            "success_ci_high_pct": [94.3318, 100.0],
            "failed_runs": [0, 1],
        }
    )


def _paired() -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "noise": 1.0,
                "a": "mpc",
                "b": "vo-mpc",
                "only_a": 0,
                "only_b": 6,
                "both": 4,
                "neither": 0,
            }
        ]
    )


def test_table3_markdown_rows_paper_values_and_sign_test() -> None:
    text = table3_markdown(_table3(), _paired())
    assert "| 1 | mpc | 11.0 | 80.0 | 49.0–94.3 | 1.23 | 10 | 0 | 10.2 / 88.5 / 0.65 |" in text
    assert "| 1 | vo-mpc | 15.0 | 100.0 | 72.2–100.0 | 0.50 | 10 | 1 | 14.7 / 96.5 / 0.18 |" in text
    assert "| 1 | mpc | vo-mpc | 0 | 6 | 4 | 0 | 0.0312 |" in text


def test_table3_markdown_without_paper_values_or_pairs() -> None:
    text = table3_markdown(_table3().assign(noise=3.0))
    assert "| 3 | mpc | 11.0 |" in text
    assert text.count("| – |") == 2
    assert "Paired outcomes" not in text


def test_table3_html_rows_and_paired_table() -> None:
    page = table3_html(_table3(), _paired())
    table, paired = page.split('<table id="paired">')
    assert table.count("<tr>") == 1 + 2
    assert "<td>49.0–94.3</td>" in table
    assert paired.count("<tr>") == 1 + 1
    assert "<td>0.0312</td>" in paired


def test_every_predictor_has_a_colour() -> None:
    assert set(MODEL_COLOURS) == set(PREDICTORS)
