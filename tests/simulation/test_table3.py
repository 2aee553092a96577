"""Table 3 statistics on known values, and the Table 3 builders on a hand-made campaign."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from muas.simulation.table3 import (
    TABLE3_COLUMNS,
    paired_counts,
    sign_test_p,
    table3,
    wilson_interval,
)


def test_wilson_interval_on_known_values() -> None:
    # 8/10 at 95 %: the textbook Wilson score interval [0.4902, 0.9433].
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=5e-5)
    assert high == pytest.approx(0.9433, abs=5e-5)
    # 0/10 and 10/10 keep inside [0, 1] and are mirror images.
    assert wilson_interval(0, 10)[0] == 0.0
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=5e-5)
    assert wilson_interval(10, 10)[0] == pytest.approx(1 - wilson_interval(0, 10)[1])
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_wilson_interval_of_no_runs_is_undefined() -> None:
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


@pytest.mark.parametrize(
    ("only_a", "only_b", "p"),
    [
        (0, 6, 0.03125),  # 2 / 2**6
        (6, 0, 0.03125),  # two-sided: symmetric
        (1, 9, 0.021484375),  # 2 * (1 + 10) / 2**10
        (5, 5, 1.0),
        (0, 1, 1.0),
        (0, 0, 1.0),  # no discordant pair: no evidence either way
    ],
)
def test_sign_test_on_known_values(only_a: int, only_b: int, p: float) -> None:
    assert sign_test_p(only_a, only_b) == pytest.approx(p, rel=1e-12)


def _runs() -> pd.DataFrame:
    """Two methods on three encounters at one noise level; B's third run failed to complete."""
    rows = []
    outcomes = {"a": [True, True, False], "b": [False, True, True]}
    for method, successes in outcomes.items():
        for encounter, success in enumerate(successes):
            failed = method == "b" and encounter == 2
            rows.append(
                {
                    "noise": 1.0,
                    "method": method,
                    "encounter": encounter,
                    "error": "RuntimeError: solver" if failed else None,
                    "success": success,
                    "min_distance_m": 10.0 + encounter,
                    "min_distance_3d_m": 12.0 + encounter,
                    "mean_collision_prob": 0.01 * (encounter + 1),
                    "alert_time_s": 20.0 if encounter != 1 else np.nan,
                    "max_deviation_m": 5.0,
                    "extra_distance_m": 2.0,
                    "mean_solve_ms": 1.0,
                    "max_solve_ms": 3.0 + encounter,
                    "fallbacks": 1,
                }
            )
    return pd.DataFrame(rows)


def test_table3_one_row_per_cell_over_completed_runs() -> None:
    table = table3(_runs())
    assert list(table.columns[: len(TABLE3_COLUMNS)]) == list(TABLE3_COLUMNS)
    assert list(table["method"]) == ["a", "b"]  # campaign order, not alphabetical by chance
    a, b = table.to_dict("records")
    assert (a["n"], a["failed_runs"]) == (3, 0)
    assert (b["n"], b["failed_runs"]) == (2, 1)
    assert a["success_rate_pct"] == pytest.approx(200 / 3)
    assert b["success_rate_pct"] == pytest.approx(50.0)
    assert a["min_distance_m"] == pytest.approx(11.0)
    assert b["min_distance_m"] == pytest.approx(10.5)
    assert a["worst_distance_3d_m"] == pytest.approx(12.0)
    assert a["mean_collision_prob_pct"] == pytest.approx(2.0)
    assert a["alert_rate_pct"] == pytest.approx(200 / 3)
    assert a["max_solve_ms"] == pytest.approx(5.0)
    assert a["fallbacks"] == 3
    low, high = wilson_interval(2, 3)
    assert (a["success_ci_low_pct"], a["success_ci_high_pct"]) == pytest.approx(
        (100 * low, 100 * high)
    )


def test_table3_sorts_by_noise_then_campaign_method_order() -> None:
    runs = pd.concat([_runs().assign(noise=2.0), _runs().assign(noise=0.5)], ignore_index=True)
    table = table3(runs.iloc[::-1].reset_index(drop=True))
    assert list(zip(table["noise"], table["method"], strict=True)) == [
        (0.5, "b"),
        (0.5, "a"),
        (2.0, "b"),
        (2.0, "a"),
    ]


def test_paired_counts_over_encounters_both_completed() -> None:
    paired = paired_counts(_runs())
    assert paired.to_dict("records") == [
        {"noise": 1.0, "a": "a", "b": "b", "only_a": 1, "only_b": 0, "both": 1, "neither": 0}
    ]


def test_paired_counts_of_one_method_are_empty() -> None:
    runs = _runs()
    paired = paired_counts(runs[runs["method"] == "a"])
    assert paired.empty
    assert list(paired.columns) == ["noise", "a", "b", "only_a", "only_b", "both", "neither"]


def test_a_campaign_whose_runs_all_failed_still_gets_its_table() -> None:
    runs = pd.DataFrame(
        {
            "encounter": ["E0", "E1"],
            "noise": [1.0, 1.0],
            "method": ["mpc", "mpc"],
            "error": ["RuntimeError: x", "RuntimeError: y"],
        }
    )
    table = table3(runs)
    assert table.loc[0, "n"] == 0
    assert table.loc[0, "failed_runs"] == 2
    assert math.isnan(table.loc[0, "success_rate_pct"])
