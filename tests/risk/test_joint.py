"""The joint risk over k windows: the paper's product against one event over the same trials."""

from __future__ import annotations

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.prediction.kinematic import ConstantTurnRate
from muas.risk import GaussianReference, TdcEstimator, TdcSettings, build_cones
from muas.risk.calibration import EncounterWorld, reliability
from muas.risk.kernels import cone_conflicts
from muas.risk.tdc import _arrays, _candidates, time_columns

from .test_tdc import CASES, OWN, RMSE, estimate, path

RULES = ("any-pair", "time-aligned")


def tdc(rule: str, joint: str, **kwargs: object) -> TdcEstimator:
    return TdcEstimator(TdcSettings(rule=rule, joint=joint, **kwargs))  # type: ignore[arg-type]


def test_the_papers_product_stays_the_default() -> None:
    assert TdcSettings().joint == "product"
    # Counts recorded from the estimator before the event option and the in-kernel
    # generator existed (seed 5, 1000 trials): the same probabilities within
    # Monte Carlo error (4 binomial sigma), and P_total the product.
    head_on = estimate(TdcEstimator(TdcSettings(rule="time-aligned")), CASES["head-on"], seed=5)
    parallel = estimate(TdcEstimator(), CASES["parallel 100 m"], seed=5)
    recorded = {
        "head-on": (head_on, [0, 0, 0, 0, 0, 593, 721, 748, 743, 707]),
        "parallel": (parallel, [17, 59, 78, 180, 272, 366, 453, 563, 653, 710]),
    }
    for result, counts in recorded.values():
        old = np.array(counts) / 1000
        sigma = np.sqrt(np.maximum(old * (1 - old), 1e-3) / 1000)
        assert np.all(np.abs(result.p_by_start[0] - old) <= 4 * sigma + 1e-12)
        assert result.p_total[0] == 1.0 - np.prod(1.0 - result.p_by_start[0])
    assert head_on.p_by_start[0, :5].tolist() == [0.0] * 5  # exactly: cannot conflict


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("case", list(CASES))
def test_event_lies_between_the_largest_window_and_the_product(rule: str, case: str) -> None:
    event = estimate(tdc(rule, "event"), CASES[case], seed=4)
    product = estimate(tdc(rule, "product"), CASES[case], seed=4)
    # Every window's conflicting trials are conflicting trials of the event: exact.
    assert event.p_total[0] >= event.p_by_start[0].max()
    # Overlapping windows are positively dependent: the union is at most the
    # independent product (up to Monte Carlo error of the two estimates).
    bound = 3 * np.hypot(event.se_total[0], product.se_total[0]) + 1e-12
    assert event.p_total[0] <= product.p_total[0] + bound
    np.testing.assert_allclose(event.se_total, np.sqrt(event.p_total * (1 - event.p_total) / 1000))


@pytest.mark.parametrize(("rule", "miss_m"), [("any-pair", 120.0), ("time-aligned", 60.0)])
def test_nearly_the_same_event_in_every_window_is_counted_once(rule: str, miss_m: float) -> None:
    # A head-on pass abeam at t = 15 s: the windows starting 5..9 s ahead all
    # contain it, at the same future times with the same draws.
    intruder = path([1500, miss_m, 300], [-50, 0, 0])
    event = estimate(tdc(rule, "event"), intruder, seed=0)
    product = estimate(tdc(rule, "product"), intruder, seed=0)
    p = event.p_by_start[0]
    assert np.all(p[:5] == 0.0)
    assert p.max() > 0.2  # about 0.28 (20 000 trials)
    # One event: about the largest window's P_c, not 1 − Π(1 − P_c).
    assert event.p_total[0] - p.max() <= 3 * event.se_total[0]
    assert product.p_total[0] > event.p_total[0] + 0.25


def test_a_window_certain_to_conflict_makes_every_trial_conflict() -> None:
    # Side by side at the same speed, the intruder closing 3 m/s from 75 m:
    # early windows are uncertain (sampled), the late ones certain.
    intruder = np.asarray([0.0, 75.0, 300.0]) + np.arange(21.0)[:, None] * [50.0, -3.0, 0.0]
    rmse = np.full(21, 5.0)
    for rule in RULES:
        result = tdc(rule, "event").estimate(OWN, rmse, intruder, rmse, np.random.default_rng(0))
        p = result.p_by_start[0]
        assert np.all((p[:2] > 0) & (p[:2] < 1))
        assert p[-1] == 1.0
        assert result.p_total[0] == 1.0
        assert result.se_total[0] == 0.0


@pytest.mark.parametrize("rule", RULES)
def test_event_same_seed_same_numbers(rule: str) -> None:
    first = estimate(tdc(rule, "event"), CASES["parallel 100 m"], seed=7)
    second = estimate(tdc(rule, "event"), CASES["parallel 100 m"], seed=7)
    np.testing.assert_array_equal(first.p_by_start, second.p_by_start)
    np.testing.assert_array_equal(first.p_total, second.p_total)
    other = estimate(tdc(rule, "event"), CASES["parallel 100 m"], seed=8)
    assert not np.array_equal(first.p_by_start, other.p_by_start)


def test_event_in_a_batch_matches_single_pairs() -> None:
    intruders = np.stack([CASES["far apart"], CASES["head-on"], CASES["parallel 100 m"]])
    own = np.broadcast_to(OWN, intruders.shape)
    rmse = np.broadcast_to(RMSE, intruders.shape[:2])
    estimator = tdc("time-aligned", "event", trials=4000)
    batch = estimator.estimate(own, rmse, intruders, rmse, np.random.default_rng(0))
    assert batch.p_total[0] == 0.0
    for i in (1, 2):
        single = estimator.estimate(OWN, RMSE, intruders[i], RMSE, np.random.default_rng(i))
        assert abs(batch.p_total[i] - single.p_total[0]) <= 4 * np.hypot(
            batch.se_total[i], single.se_total[0]
        )


def test_levels_at_the_same_future_time_share_a_column() -> None:
    settings = TdcSettings(levels=20, cone_steps=10, joint_steps=3)
    columns = time_columns(settings)
    assert columns.shape == (3, 20)
    # Level i of the cone starting s ahead lies at s + i/2 steps: column 2s + i − 1.
    assert columns[0].tolist() == list(range(20))
    assert columns[1, 0] == columns[0, 2]  # 1.5 steps ahead in both
    assert columns[2, -1] == 2 * 2 + 20 - 1
    odd = time_columns(TdcSettings(levels=4, cone_steps=10, joint_steps=2))  # 2.5-step levels
    # Grid of 0.5 steps from 2.5: the second cone's levels at 3.5, 6, 8.5, 11 steps.
    assert odd.tolist() == [[0, 5, 10, 15], [2, 7, 12, 17]]


@pytest.mark.parametrize("case", ["head-on", "parallel 100 m"])
def test_time_aligned_event_agrees_with_the_disk_references_event(case: str) -> None:
    aligned = estimate(tdc("time-aligned", "event"), CASES[case], seed=1)
    reference = estimate(
        GaussianReference(TdcSettings(trials=20_000, joint="event"), distribution="disk"),
        CASES[case],
        seed=2,
    )
    ours, theirs = aligned.p_total[0], reference.p_total[0]
    pooled = (ours * 1000 + theirs * 20_000) / 21_000
    assert abs(ours - theirs) <= 3 * np.sqrt(pooled * (1 - pooled) * (1 / 1000 + 1 / 20_000))
    assert reference.p_total[0] >= reference.p_by_start[0].max()


@pytest.mark.parametrize("distribution", ["gaussian", "disk"])
def test_reference_event_is_far_below_its_product_on_a_single_pass(distribution: str) -> None:
    def run(joint: str):  # type: ignore[no-untyped-def]
        settings = TdcSettings(trials=5000, joint=joint)  # type: ignore[arg-type]
        return estimate(GaussianReference(settings, distribution), CASES["head-on"], seed=3)

    event, product = run("event"), run("product")
    assert event.p_total[0] - event.p_by_start[0].max() <= 3 * event.se_total[0]
    assert product.p_total[0] > 0.99
    assert event.p_total[0] < 0.85


def test_bad_joint() -> None:
    with pytest.raises(MuasInputError, match="unknown TDC joint 'sum' \\(product, event\\)"):
        TdcSettings(joint="sum")  # type: ignore[arg-type]


def test_event_is_better_calibrated_than_the_product_for_the_joint_risk() -> None:
    # P_total scored against its own event: within D_s at the same time
    # during the next k − 1 + Tc = 19 steps, on simulated noisy encounters.
    estimators = {
        joint: TdcEstimator(TdcSettings(rule="time-aligned", joint=joint))  # type: ignore[arg-type]
        for joint in ("product", "event")
    }
    scores, _ = reliability(
        EncounterWorld(), ConstantTurnRate(), estimators, n=150, seed=3, joint_steps=10
    )
    brier = dict(zip(scores["estimator"], scores["brier"], strict=True))
    mean_p = dict(zip(scores["estimator"], scores["mean_p"], strict=True))
    observed = scores["observed"].iloc[0]
    assert brier["event"] < brier["product"] - 0.03
    assert mean_p["product"] > observed + 0.1  # the product overstates the joint risk
    assert abs(mean_p["event"] - observed) < abs(mean_p["product"] - observed)


@pytest.mark.parametrize("rule", RULES)
def test_cone_pairs_given_the_same_draw_row_share_their_draws(rule: str) -> None:
    # The kernel keys every draw by (row, trial, column, aircraft): the same cone
    # pair twice under one row flags the same trials; under two rows, other trials
    # with the same frequency.
    settings = TdcSettings(rule=rule, trials=4000)  # type: ignore[arg-type]
    a = build_cones(np.stack([OWN, OWN]), np.stack([RMSE, RMSE]), 0, settings)
    b = build_cones(np.stack([CASES["crossing"]] * 2), np.stack([RMSE, RMSE]), 0, settings)
    possible, _ = _candidates(a, b, settings)
    columns = np.ascontiguousarray(np.tile(np.arange(settings.levels, dtype=np.int64), (2, 1)))

    def flags(rows: list[int], seed: int = 3) -> np.ndarray:
        return cone_conflicts(
            *_arrays(a),
            *_arrays(b),
            np.array(rows, dtype=np.int64),
            columns,
            possible,
            float(settings.separation_m**2),
            rule == "time-aligned",
            settings.trials,
            seed,
        )

    shared, separate = flags([0, 0]), flags([0, 1])
    np.testing.assert_array_equal(shared[0], shared[1])
    np.testing.assert_array_equal(separate[0], shared[0])
    assert not np.array_equal(separate[0], separate[1])
    assert 0.05 < shared.mean() < 0.95
    assert abs(separate[1].mean() - separate[0].mean()) < 4 * np.sqrt(0.25 / 4000) * 1.5
    np.testing.assert_array_equal(flags([0, 1]), separate)  # same seed, same flags
    assert not np.array_equal(flags([0, 1], seed=4), separate)


# Flags of the scalar kernel that drew and checked one trial at a time (before the
# trials ran in SIMD blocks), seed 11, 1000 trials: (conflicting trials, the first 8).
SCALAR_KERNEL_FLAGS = {
    ("any-pair", "crossing"): (910, [0, 1, 2, 4, 5, 6, 7, 8]),
    ("any-pair", "parallel 100 m"): (16, [52, 198, 372, 376, 464, 496, 526, 644]),
    ("time-aligned", "crossing"): (892, [0, 1, 2, 3, 4, 5, 6, 7]),
    ("time-aligned", "parallel 100 m"): (10, [10, 205, 340, 349, 374, 434, 475, 590]),
}


def _single_pair_flags(rule: str, case: str, trials: int, seed: int = 11) -> np.ndarray:
    settings = TdcSettings(rule=rule, trials=trials)  # type: ignore[arg-type]
    a = build_cones(OWN[None], RMSE[None], 0, settings)
    b = build_cones(CASES[case][None], RMSE[None], 0, settings)
    possible, _ = _candidates(a, b, settings)
    flags: np.ndarray = cone_conflicts(
        *_arrays(a),
        *_arrays(b),
        np.zeros(1, dtype=np.int64),
        np.arange(settings.levels, dtype=np.int64)[None].copy(),
        possible,
        float(settings.separation_m**2),
        rule == "time-aligned",
        trials,
        seed,
    )
    return flags[0]


@pytest.mark.parametrize(("rule", "case"), list(SCALAR_KERNEL_FLAGS))
def test_the_blocked_kernel_flags_the_same_trials_as_the_scalar_one(rule: str, case: str) -> None:
    count, first = SCALAR_KERNEL_FLAGS[(rule, case)]
    flags = _single_pair_flags(rule, case, 1000)
    assert int(flags.sum()) == count
    assert np.flatnonzero(flags)[:8].tolist() == first


@pytest.mark.parametrize("rule", RULES)
def test_a_trial_flags_the_same_whatever_the_number_of_trials(rule: str) -> None:
    # Each trial draws from its own stream: a shorter run is the start of a longer
    # one, across the kernel's block boundaries (64 trials).
    longest = _single_pair_flags(rule, "crossing", 1000)
    for trials in (1, 63, 64, 65, 130):
        np.testing.assert_array_equal(
            _single_pair_flags(rule, "crossing", trials), longest[:trials]
        )
