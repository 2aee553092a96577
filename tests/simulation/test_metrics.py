"""Separation and DAA event metrics on hand-made geometries (SPEC §9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from muas.simulation.metrics import (
    DO365_DMOD_M,
    NMAC_HORIZONTAL_M,
    NMAC_VERTICAL_M,
    closest_approach,
    do365_first_loss_s,
    first_loss_of_well_clear_s,
    first_time_inside,
    horizontal_miss_distance_m,
    modified_tau_s,
    window_minimum_m,
)
from muas.simulation.run import event_metrics


def _pass(miss_m: float, closing_mps: float, dt: float = 0.1, steps: int = 40) -> np.ndarray:
    """Relative positions of a straight pass whose samples straddle the closest approach."""
    t = np.arange(steps + 1) * dt
    x = closing_mps * (t - (steps / 2 - 0.5) * dt)  # t_cpa half-way between two samples
    return np.column_stack([x, np.full_like(x, miss_m), np.zeros_like(x)])


def test_a_true_9_m_miss_between_samples_is_found() -> None:
    t = np.arange(41) * 0.1
    relative = _pass(9.0, 100.0)
    sampled = np.linalg.norm(relative, axis=1).min()
    assert sampled > 10.0  # what the 0.1 s samples alone say: no collision
    separation = closest_approach(t, relative)
    assert separation.distance_3d_m == pytest.approx(9.0, abs=1e-9)
    assert separation.horizontal_m == pytest.approx(9.0, abs=1e-9)
    assert separation.time_3d_s == pytest.approx(1.95, abs=1e-9)
    own = np.zeros((41, 6))
    metrics = event_metrics(
        t,
        own,
        relative,
        own[:, :3],
        np.zeros(41),
        np.full(41, np.nan),
        np.zeros(41),
        np.full(41, np.nan),
        np.full(41, np.nan),
        collision_distance_m=10.0,
        unmitigated_cpa_s=1.95,
        window_s=10.0,
        reach_s=19.0,
    )
    assert metrics["collision"] is True
    assert metrics["nmac"] is True
    assert metrics["min_separation_3d_m"] == pytest.approx(9.0, abs=1e-9)
    assert metrics["alert_lead_s"] is None
    assert metrics["max_slack_m"] == 0.0
    assert metrics["slack_steps"] == 0


def test_nmac_needs_both_conditions_at_the_same_time() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    # Horizontally close early, vertically close late: each holds at two samples,
    # never both at once on the straight segment between them.
    apart = np.array([[0, 0, 100], [0, 0, 100], [300, 0, 0], [300, 0, 0]], dtype=float)
    horizontal = np.hypot(apart[:, 0], apart[:, 1])
    assert (horizontal < NMAC_HORIZONTAL_M).any()
    assert (np.abs(apart[:, 2]) < NMAC_VERTICAL_M).any()
    assert first_time_inside(t, apart, NMAC_HORIZONTAL_M, NMAC_VERTICAL_M) is None
    # The same with the segment's two windows overlapping (h < 152.4 m for s < 0.762,
    # |v| < 30.48 m for s > 0.695): an NMAC that no sample shows.
    overlapping = apart.copy()
    overlapping[2:, 0] = 200.0
    inside = (np.hypot(overlapping[:, 0], overlapping[:, 1]) < NMAC_HORIZONTAL_M) & (
        np.abs(overlapping[:, 2]) < NMAC_VERTICAL_M
    )
    assert not inside.any()
    entry = first_time_inside(t, overlapping, NMAC_HORIZONTAL_M, NMAC_VERTICAL_M)
    assert entry == pytest.approx(1.0 + (1.0 - NMAC_VERTICAL_M / 100.0), abs=1e-9)


def test_modified_tau_and_projected_miss_on_known_geometries() -> None:
    relative = np.array([[2000.0, 0.0], [2000.0, 0.0], [1000.0, 0.0], [2000.0, 500.0]])
    velocity = np.array([[-100.0, 0.0], [100.0, 0.0], [50.0, 0.0], [-100.0, 0.0]])
    tau = modified_tau_s(relative, velocity)
    expected = (2000.0**2 - DO365_DMOD_M**2) / (2000.0 * 100.0)
    assert tau[0] == pytest.approx(expected)  # 12.57 s
    assert math.isinf(tau[1])  # diverging, outside DMOD
    assert tau[2] == 0.0  # inside DMOD
    assert tau[3] == pytest.approx((2000.0**2 + 500.0**2 - DO365_DMOD_M**2) / 200000.0)
    hmd = horizontal_miss_distance_m(relative, velocity)
    np.testing.assert_allclose(hmd, [0.0, 2000.0, 1000.0, 500.0], atol=1e-9)


def test_do365_well_clear_is_lost_by_tau_before_dmod() -> None:
    dt = 0.1
    t = np.arange(501) * dt
    for lateral_m, lost in ((300.0, True), (1500.0, False)):
        x = 5000.0 - 100.0 * t
        relative = np.column_stack([x, np.full_like(x, lateral_m), np.zeros_like(x)])
        first = do365_first_loss_s(t, relative)
        if not lost:
            assert first is None  # HMD 1 500 m > 4 000 ft: never lost by tau
            assert first_loss_of_well_clear_s("do365", t, relative) is None
            continue
        # τ_mod = 35 s at x² − 3500 x + (300² − DMOD²) = 0
        c = lateral_m**2 - DO365_DMOD_M**2
        x_loss = (3500.0 + math.sqrt(3500.0**2 - 4 * c)) / 2
        assert first == pytest.approx((5000.0 - x_loss) / 100.0, abs=dt)
        assert first < (5000.0 - DO365_DMOD_M) / 100.0  # earlier than the DMOD range
        # The sUAS and non-cooperative volumes have no tau: lost at 2 000 / 2 200 ft.
        suas = first_loss_of_well_clear_s("suas", t, relative)
        assert suas is not None
        assert 5000.0 - 100.0 * suas == pytest.approx(math.sqrt(609.6**2 - lateral_m**2))
        noncoop = first_loss_of_well_clear_s("do365-noncoop", t, relative)
        assert noncoop is not None
        assert noncoop < suas


def test_window_minimum_matches_a_dense_evaluation() -> None:
    t = np.arange(101) * 0.1
    rng = np.random.default_rng(3)
    relative = np.cumsum(rng.normal(0.0, 5.0, (101, 3)), axis=0) + 50.0
    starts = np.array([0.0, 0.35, 4.0, 9.5])
    found = window_minimum_m(t, relative, starts, 2.0)
    fine = np.linspace(0.0, 10.0, 100_001)
    dense = np.column_stack([np.interp(fine, t, relative[:, i]) for i in range(3)])
    distance = np.linalg.norm(dense, axis=1)
    for start, value in zip(starts, found, strict=True):
        window = (fine >= start) & (fine <= min(start + 2.0, 10.0))
        assert value == pytest.approx(distance[window].min(), abs=1e-3)


@pytest.mark.parametrize("window_s", [0.04, 0.1, 0.25, 30.0])
def test_window_minimum_of_short_and_overlong_windows(window_s: float) -> None:
    # Windows inside one interval (no sample within), on a sample, and past the run's end.
    t = np.arange(41) * 0.1
    rng = np.random.default_rng(5)
    relative = np.cumsum(rng.normal(0.0, 8.0, (41, 3)), axis=0) + 30.0
    starts = np.array([0.0, 0.03, 0.1, 1.27, 2.0, 3.95, 4.0])
    found = window_minimum_m(t, relative, starts, window_s)
    fine = np.linspace(0.0, 4.0, 400_001)
    dense = np.column_stack([np.interp(fine, t, relative[:, i]) for i in range(3)])
    distance = np.linalg.norm(dense, axis=1)
    for start, value in zip(starts, found, strict=True):
        window = (fine >= start - 1e-12) & (fine <= min(start + window_s, 4.0) + 1e-12)
        assert value == pytest.approx(distance[window].min(), abs=1e-3)
    assert window_minimum_m(t, relative, np.array([]), window_s).shape == (0,)


def test_window_minimum_is_nan_where_a_sample_in_the_window_is() -> None:
    t = np.arange(21) * 0.1
    relative = np.column_stack([np.linspace(100.0, -100.0, 21), np.full(21, 30.0), np.zeros(21)])
    relative[8] = np.nan
    found = window_minimum_m(t, relative, np.array([0.0, 0.5, 1.0]), 0.35)
    assert np.isnan(found[0]) == False  # noqa: E712 - [0, 0.35] holds no NaN sample
    assert np.isnan(found[1])  # [0.5, 0.85] holds sample 8
    assert found[2] == pytest.approx(30.0, abs=1e-9)  # [1.0, 1.35]: the closest approach
