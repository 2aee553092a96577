"""Markdown renderings of the result tables, with the paper's figures beside ours."""

from __future__ import annotations

import pandas as pd

from muas.prediction.registry import PREDICTORS
from muas.reporting.paper import PAPER_TABLE2, PAPER_TABLE2_MODELS, PAPER_TABLE3
from muas.simulation.table3 import sign_test_p

CLASS_ORDER = ("level", "circling", "s_turn", "dive", "roll")
"""Row order of Table 2 (the paper's classes; others follow, then ``average``)."""
TABLE2_METRICS = ("ADE", "FDE", "RMSE")


def table2_layout(table: pd.DataFrame) -> tuple[list[str], list[str]]:
    """Columns (our predictors present, in registry order) and row classes of a Table 2 frame."""
    models = [m for m in PREDICTORS if m in set(table["model"])]
    present = list(dict.fromkeys(table["maneuver"]))
    classes = (
        [c for c in CLASS_ORDER if c in present]
        + [c for c in present if c not in CLASS_ORDER and c != "average"]
        + (["average"] if "average" in present else [])
    )
    return models, classes


def table2_markdown(table: pd.DataFrame, title: str = "Table 2: prediction errors (m)") -> str:
    """``table2.csv`` rows as markdown: one row per (class, metric), our models then the paper's."""
    models, classes = table2_layout(table)
    paper_models = PAPER_TABLE2_MODELS
    header = ["maneuver", "metric", *models, *[f"paper {m}" for m in paper_models]]
    lines = [f"### {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    values = table.set_index(["maneuver", "metric", "model"])["value"]
    for maneuver in classes:
        for metric in TABLE2_METRICS:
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


def table3_markdown(
    table: pd.DataFrame, paired: pd.DataFrame | None = None, title: str = "Table 3: avoidance"
) -> str:
    """``table3.csv`` as markdown with the paper's Table 3 beside, then paired outcomes."""
    header = [
        "noise σ (m)",
        "method",
        "min distance (m)",
        "success (%)",
        "95 % interval",
        "mean P_c (%)",
        "n",
        "failed runs",
        "paper: min distance / success / P_c",
    ]
    lines = [f"### {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.itertuples(index=False):
        paper = PAPER_TABLE3.get(float(row.noise), {}).get(str(row.method))  # type: ignore[arg-type]
        paper_text = f"{paper[0]:.1f} / {paper[1]:.1f} / {paper[2]:.2f}" if paper else "–"
        lines.append(
            "| "
            + " | ".join(
                [
                    f"{row.noise:g}",
                    str(row.method),
                    f"{row.min_distance_m:.1f}",
                    f"{row.success_rate_pct:.1f}",
                    f"{row.success_ci_low_pct:.1f}–{row.success_ci_high_pct:.1f}",
                    f"{row.mean_collision_prob_pct:.2f}",
                    str(row.n),
                    str(row.failed_runs),
                    paper_text,
                ]
            )
            + " |"
        )
    lines += [
        "",
        "Success: the 3-D separation never fell below the collision distance. Min distance: "
        "mean over runs of each run's smallest horizontal separation. Mean P_c: mean over "
        "runs of the run's mean TDC probability. Interval: Wilson 95 %. Paper: its Table 3 "
        "(its encounter set is not published).",
    ]
    if paired is not None and len(paired):
        lines += [
            "",
            "#### Paired outcomes (same encounters, same noise)",
            "",
            "| noise σ (m) | A | B | only A succeeds | only B succeeds | both | neither "
            "| sign test p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for pair in paired.to_dict("records"):
            p = sign_test_p(int(pair["only_a"]), int(pair["only_b"]))
            lines.append(
                f"| {pair['noise']:g} | {pair['a']} | {pair['b']} | {pair['only_a']} | "
                f"{pair['only_b']} | {pair['both']} | {pair['neither']} | {p:.3g} |"
            )
    return "\n".join(lines) + "\n"
