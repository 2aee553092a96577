"""Markdown renderings of the result tables, with the paper's figures beside ours."""

from __future__ import annotations

import pandas as pd

from muas.prediction.base import MODEL_NAMES
from muas.reporting.paper import PAPER_TABLE2

CLASS_ORDER = ("level", "circling", "s_turn", "dive", "roll")


def table2_markdown(table: pd.DataFrame, title: str = "Table 2: prediction errors (m)") -> str:
    """``table2.csv`` rows as markdown: one row per (class, metric), our models then the paper's."""
    models = [m for m in MODEL_NAMES if m in set(table["model"])]
    present = list(dict.fromkeys(table["maneuver"]))
    classes = (
        [c for c in CLASS_ORDER if c in present]
        + [c for c in present if c not in CLASS_ORDER and c != "average"]
        + (["average"] if "average" in present else [])
    )
    paper_models = ["lstm", "cnn", "ekf", "ekf-lstm"]
    header = ["maneuver", "metric", *models, *[f"paper {m}" for m in paper_models]]
    lines = [f"### {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    values = table.set_index(["maneuver", "metric", "model"])["value"]
    for maneuver in classes:
        for metric in ("ADE", "FDE", "RMSE"):
            ours = [f"{values.get((maneuver, metric, m), float('nan')):.1f}" for m in models]
            paper_row = PAPER_TABLE2.get(maneuver, {}).get(metric, {})
            theirs = [f"{paper_row[m]:.1f}" if m in paper_row else "–" for m in paper_models]
            lines.append("| " + " | ".join([maneuver, metric, *ours, *theirs]) + " |")
    lines.append("")
    lines.append(
        "Ours: held-out test trajectories (split by trajectory). Paper: its Table 2, on its "
        "own data (not public); its RMSE is per axis, as ours."
    )
    return "\n".join(lines) + "\n"
