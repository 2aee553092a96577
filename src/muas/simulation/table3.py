"""Table 3 from a campaign's runs: per (noise, method) cell, with intervals and paired counts."""

from __future__ import annotations

import math
from itertools import combinations

import pandas as pd
from scipy.stats import binomtest

TABLE3_COLUMNS = (
    "noise",
    "method",
    "min_distance_m",
    "success_rate_pct",
    "mean_collision_prob_pct",
    "n",
)
"""SPEC §8's columns, first; more follow."""


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, in [0, 1] (NaN, NaN when ``n`` is 0)."""
    if n == 0:
        return math.nan, math.nan
    interval = binomtest(successes, n).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


def table3(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (noise, method): means over completed runs; failed runs counted apart.

    ``min_distance_m`` is the mean over runs of each run's minimum horizontal
    separation (the paper's "minimum distance"); ``mean_collision_prob_pct`` the
    mean over runs of each run's mean P_c, in percent.
    """
    # A campaign whose runs all failed has error rows only: its metric columns are absent.
    metrics = (
        "success", "min_distance_m", "min_distance_3d_m", "mean_collision_prob", "alert_time_s",
        "max_deviation_m", "extra_distance_m", "mean_solve_ms", "max_solve_ms", "fallbacks",
    )  # fmt: skip
    runs = runs.assign(**{name: math.nan for name in metrics if name not in runs.columns})
    rows = []
    order = list(dict.fromkeys(runs["method"]))
    for (noise, method), cell in runs.groupby(["noise", "method"], sort=False):
        ok = cell[cell["error"].isna()]
        n = len(ok)
        wins = int(ok["success"].astype(bool).sum()) if n else 0
        low, high = wilson_interval(wins, n)
        prob = pd.to_numeric(ok["mean_collision_prob"], errors="coerce")
        rows.append(
            {
                "noise": float(noise),  # type: ignore[arg-type]
                "method": method,
                "min_distance_m": float(ok["min_distance_m"].mean()) if n else math.nan,
                "success_rate_pct": 100.0 * wins / n if n else math.nan,
                "mean_collision_prob_pct": 100.0 * float(prob.mean()) if n else math.nan,
                "n": n,
                "success_ci_low_pct": 100.0 * low,
                "success_ci_high_pct": 100.0 * high,
                "min_distance_3d_m": float(ok["min_distance_3d_m"].mean()) if n else math.nan,
                "worst_distance_3d_m": float(ok["min_distance_3d_m"].min()) if n else math.nan,
                "alert_rate_pct": 100.0 * float(ok["alert_time_s"].notna().mean())
                if n
                else math.nan,
                "max_deviation_m": float(ok["max_deviation_m"].mean()) if n else math.nan,
                "extra_distance_m": float(ok["extra_distance_m"].mean()) if n else math.nan,
                "mean_solve_ms": float(pd.to_numeric(ok["mean_solve_ms"]).mean())
                if n
                else math.nan,
                "max_solve_ms": float(pd.to_numeric(ok["max_solve_ms"]).max()) if n else math.nan,
                "fallbacks": int(ok["fallbacks"].sum()) if n else 0,
                "failed_runs": int(len(cell) - n),
            }
        )
    table = pd.DataFrame(rows)
    table["method"] = pd.Categorical(table["method"], categories=order, ordered=True)
    table = table.sort_values(["noise", "method"]).reset_index(drop=True)
    table["method"] = table["method"].astype(str)
    return table


def paired_counts(runs: pd.DataFrame) -> pd.DataFrame:
    """For each noise and each pair of methods (A, B): encounters A resolves and B does not,
    and the reverse, over encounters both completed."""
    ok = runs[runs["error"].isna()]
    methods = list(dict.fromkeys(runs["method"]))
    rows = []
    for noise, group in ok.groupby("noise"):
        wide = group.pivot_table(
            index="encounter", columns="method", values="success", aggfunc="first"
        )
        for a, b in combinations(methods, 2):
            if a not in wide or b not in wide:
                continue
            both = wide[[a, b]].dropna().astype(bool)
            rows.append(
                {
                    "noise": float(noise),  # type: ignore[arg-type]
                    "a": a,
                    "b": b,
                    "only_a": int((both[a] & ~both[b]).sum()),
                    "only_b": int((~both[a] & both[b]).sum()),
                    "both": int((both[a] & both[b]).sum()),
                    "neither": int((~both[a] & ~both[b]).sum()),
                }
            )
    return pd.DataFrame(rows, columns=["noise", "a", "b", "only_a", "only_b", "both", "neither"])


def sign_test_p(only_a: int, only_b: int) -> float:
    """Two-sided exact sign (McNemar) test on the discordant pairs (1 when there are none)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    return float(binomtest(only_a, n, 0.5).pvalue)


__all__ = ["TABLE3_COLUMNS", "paired_counts", "sign_test_p", "table3", "wilson_interval"]
