"""Trajectory dispersion cones: limits, monotonicity, the reference, bad input."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.risk import GaussianReference, TdcEstimator, TdcSettings, build_cones, sample_cones
from muas.risk.base import joint

STEPS = np.arange(21.0)
RMSE = np.linspace(0.0, 40.0, 21)  # metres, growing along the forecast


def path(start: list[float], velocity: list[float]) -> np.ndarray:
    return np.asarray(start) + STEPS[:, None] * np.asarray(velocity)


OWN = path([0, 0, 300], [50, 0, 0])
CASES = {
    "far apart": path([0, 5000, 300], [50, 0, 0]),
    "coincident": OWN.copy(),
    "head-on": path([1500, 5, 300], [-50, 0, 0]),
    "parallel 50 m": path([0, 50, 300], [50, 0, 0]),
    "parallel 100 m": path([0, 100, 300], [50, 0, 0]),
    "crossing": path([500, -500, 300], [0, 50, 0]),
}


def estimate(estimator, intruder: np.ndarray, seed: int = 0, rmse: np.ndarray = RMSE):
    return estimator.estimate(OWN, rmse, intruder, rmse, np.random.default_rng(seed))


@pytest.mark.parametrize(
    "estimator",
    [
        TdcEstimator(TdcSettings(rule="any-pair")),
        TdcEstimator(TdcSettings(rule="time-aligned")),
        GaussianReference(),
    ],
    ids=lambda e: e.name,
)
def test_zero_far_apart_and_one_when_coincident(estimator) -> None:
    far = estimate(estimator, CASES["far apart"])
    assert far.p_total[0] == 0.0
    assert not far.alert[0]
    same = estimate(estimator, CASES["coincident"])
    assert same.p_step[0] == 1.0
    assert same.p_total[0] == 1.0
    assert same.alert[0]


@pytest.mark.parametrize("rule", ["any-pair", "time-aligned"])
def test_monotone_in_the_separation(rule: str) -> None:
    values = [
        estimate(
            TdcEstimator(TdcSettings(rule=rule, separation_m=d)), CASES["parallel 100 m"]
        ).p_step[0]
        for d in (20.0, 40.0, 60.0, 80.0)
    ]
    assert values == sorted(values)
    assert values[0] < values[-1]


def test_monotone_in_the_radius() -> None:
    values = []
    for scale in (0.5, 1.0, 2.0, 4.0):
        result = estimate(TdcEstimator(TdcSettings(radius_scale=scale)), CASES["parallel 100 m"])
        values.append((result.p_step[0], result.se_step[0]))
    for (low, se_low), (high, se_high) in itertools.pairwise(values):
        assert high >= low - 3 * np.hypot(se_low, se_high)
    assert values[-1][0] > values[0][0] + 0.1


def test_any_pair_grows_with_the_number_of_levels() -> None:
    coarse = estimate(TdcEstimator(TdcSettings(levels=5)), CASES["crossing"]).p_step[0]
    fine = estimate(TdcEstimator(TdcSettings(levels=40)), CASES["crossing"]).p_step[0]
    assert fine > coarse + 0.05


@pytest.mark.parametrize("case", list(CASES))
def test_time_aligned_agrees_with_the_reference_of_its_own_model(case: str) -> None:
    # The disk reference samples the cones' own model across the forecast
    # path with 20x the trials: the estimator must agree within 3 standard
    # errors (two-proportion test) at every cone start.
    aligned = estimate(TdcEstimator(TdcSettings(rule="time-aligned")), CASES[case], seed=1)
    reference = estimate(GaussianReference(distribution="disk"), CASES[case], seed=2)
    ours, theirs = aligned.p_by_start[0], reference.p_by_start[0]
    pooled = (ours * 1000 + theirs * 20000) / 21000
    se = np.sqrt(pooled * (1 - pooled) * (1 / 1000 + 1 / 20000))
    assert np.all(np.abs(ours - theirs) <= 3 * se + 1e-12)


def test_any_pair_overestimates_a_head_on_pass() -> None:
    # The head-on pair passes 5 m apart once, at t = 15 s: the any-pair rule
    # also counts points of the two cones that are close at different times.
    any_pair = estimate(TdcEstimator(TdcSettings(rule="any-pair")), CASES["head-on"])
    gaussian = estimate(GaussianReference(), CASES["head-on"], seed=3)
    assert any_pair.p_by_start[0, -1] > 0.95
    assert gaussian.p_by_start[0, -1] < 0.85


def test_same_seed_same_numbers() -> None:
    estimator = TdcEstimator()
    first = estimate(estimator, CASES["crossing"], seed=7)
    second = estimate(estimator, CASES["crossing"], seed=7)
    np.testing.assert_array_equal(first.p_by_start, second.p_by_start)
    other = estimate(estimator, CASES["crossing"], seed=8)
    assert not np.array_equal(first.p_by_start, other.p_by_start)


def test_batched_pairs_match_single_pairs() -> None:
    intruders = np.stack([CASES["crossing"], CASES["parallel 100 m"], CASES["far apart"]])
    own = np.broadcast_to(OWN, intruders.shape)
    rmse = np.broadcast_to(RMSE, intruders.shape[:2])
    estimator = TdcEstimator(TdcSettings(trials=4000))
    batch = estimator.estimate(own, rmse, intruders, rmse, np.random.default_rng(0))
    for i, intruder in enumerate(intruders):
        single = estimator.estimate(OWN, RMSE, intruder, RMSE, np.random.default_rng(i + 10))
        assert abs(batch.p_step[i] - single.p_step[0]) <= 4 * max(batch.se_step[i], 0.005)


def test_joint_probability_and_its_error() -> None:
    p = np.array([[0.1, 0.2, 0.0]])
    total, se = joint(p, np.array([[0.01, 0.02, 0.0]]))
    assert total[0] == pytest.approx(1 - 0.9 * 0.8)
    assert se[0] == pytest.approx(np.hypot(0.8 * 0.01, 0.9 * 0.02))


def test_disk_sampling_is_uniform_over_the_area() -> None:
    settings = TdcSettings(levels=4, cone_steps=10)
    cones = build_cones(OWN[None], np.full((1, 21), 10.0), 0, settings)
    points = sample_cones(cones, 50_000, np.random.default_rng(0))[0]  # (T, N, 3)
    centre = OWN[None, None, 0] + (np.arange(1, 5) / 4 * 500.0)[None, :, None] * [1, 0, 0]
    radial = np.linalg.norm(points - centre, axis=-1)
    radius = settings.radius_scale * 10.0
    assert radial.max() <= radius + 1e-9
    assert np.mean(radial < radius / 2) == pytest.approx(0.25, abs=0.01)  # area share, not 0.5
    np.testing.assert_allclose(points[..., 0].mean(axis=0), centre[0, :, 0], atol=0.5)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda p, r: (p.copy() * np.nan, r), "NaN or infinite"),
        (lambda p, r: (p, -r - 1), "cannot be negative"),
        (lambda p, r: (p[:5], r[:5]), "a cone of 10 steps"),
        (lambda p, r: (p, r[:10]), "does not match the path"),
    ],
)
def test_bad_forecasts(mutate, message: str) -> None:
    own, rmse = mutate(OWN, RMSE)
    with pytest.raises(MuasInputError, match=message):
        TdcEstimator().estimate(own, rmse, own, rmse, np.random.default_rng(0))


def test_bad_settings() -> None:
    with pytest.raises(MuasInputError, match="trials must be an integer >= 1"):
        TdcSettings(trials=0)
    with pytest.raises(MuasInputError, match="unknown TDC rule"):
        TdcSettings(rule="nearest")  # type: ignore[arg-type]


def _random_pairs(
    seed: int, n: int, extent_m: float, flat: tuple[float, float], growth_mps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n straight-line pairs over 20 s: B starts within ±extent (its height scaled by
    flat[0]), both at ±60 m/s (climb scaled by flat[1]); RMSE growing at growth_mps."""
    rng = np.random.default_rng(seed)
    t = np.arange(21, dtype=float)
    start_b = rng.uniform(-extent_m, extent_m, (n, 3)) * np.array([1, 1, flat[0]])
    velocity_a = rng.uniform(-60, 60, (n, 3)) * np.array([1, 1, flat[1]])
    velocity_b = rng.uniform(-60, 60, (n, 3)) * np.array([1, 1, flat[1]])
    path_a = t[None, :, None] * velocity_a[:, None]
    path_b = start_b[:, None] + t[None, :, None] * velocity_b[:, None]
    return path_a, path_b, np.broadcast_to(growth_mps * t, (n, 21)).copy()


@pytest.mark.parametrize("rule", ["time-aligned", "any-pair"])
@pytest.mark.parametrize("joint_kind", ["event", "product"])
def test_pairs_proved_apart_have_exactly_zero_risk(rule: str, joint_kind: str) -> None:
    # 400 random straight-line pairs at 0.1–3 km: a pair the bound proves apart has P = 0
    # in the Monte Carlo at every trial count; the bound is not vacuous (it keeps pairs
    # that do conflict and proves most far pairs apart).
    n = 400
    path_a, path_b, rmse = _random_pairs(5, n, 3000.0, (0.02, 0.05), 5.0)
    estimator = TdcEstimator(TdcSettings(trials=2000, rule=rule, joint=joint_kind))  # type: ignore[arg-type]
    apart = estimator.impossible(path_a, rmse, path_b, rmse)
    estimate = estimator.estimate(path_a, rmse, path_b, rmse, np.random.default_rng(0))
    assert np.all(estimate.p_total[apart] == 0.0)
    assert np.all(estimate.p_step[apart] == 0.0)
    assert 0.3 * n < apart.sum() < n  # most far pairs proved apart, never all
    assert np.all(~apart[estimate.p_total > 0])
    # The bound is the kernel's own: no level pair (segment) within reach, by brute force.
    possible, _ = _brute_candidates(
        *estimator._cones(path_a, rmse, path_b, rmse), estimator.settings
    )
    np.testing.assert_array_equal(apart, ~possible.reshape(n, -1).any(axis=1))


def _brute_candidates(a, b, settings: TdcSettings) -> tuple[np.ndarray, np.ndarray]:
    """The level pairs worth measuring and the certain pairs, written out plainly
    (``_candidates``' definition): any-pair, centre distance less both reaches; time-aligned,
    the segment of relative motion's distance less the larger reach of its ends."""
    from muas.risk.tdc import level_centres, reach, segment_distance_sq

    ca, cb = level_centres(a), level_centres(b)
    ra, rb = reach(a, settings), reach(b, settings)
    limit, outer = settings.separation_m, settings.reach_limit_m
    n = ra.shape[-1]
    if settings.rule == "any-pair":
        gap = np.sqrt(((ca[:, :, None] - cb[:, None, :]) ** 2).sum(-1))
        both = ra[:, :, None] + rb[:, None, :]
        return gap - both < outer, (gap + both < limit).any(axis=(1, 2))
    relative = np.concatenate([(a.vertex - b.vertex)[:, None], ca - cb], axis=1)
    gap = np.sqrt(segment_distance_sq(relative[:, :-1], relative[:, 1:]))
    level = ra + rb
    segment = np.maximum(level, np.concatenate([np.zeros_like(level[:, :1]), level[:, :-1]], 1))
    possible = np.zeros((len(gap), n, n), dtype=bool)
    possible[:, np.arange(n), np.arange(n)] = gap - segment < outer
    return possible, (gap + segment < limit).any(axis=1)


NMAC = {"separation_m": 152.4, "vertical_separation_m": 30.48}


@pytest.mark.parametrize("rule", ["time-aligned", "any-pair"])
def test_an_ellipsoidal_volume_counts_only_what_lies_inside_it(rule: str) -> None:
    # Tight cones (0.2 m), so that the geometry decides: a pass 60 m above is inside a
    # 152 m sphere but outside the NMAC volume (±30 m); a pass 20 m above and 100 m
    # abeam lies inside both ((100/152)² + (20/30.5)² = 0.86 < 1).
    tight = np.full(21, 0.1)
    sphere = TdcEstimator(TdcSettings(rule=rule, separation_m=152.4))  # type: ignore[arg-type]
    nmac = TdcEstimator(TdcSettings(rule=rule, **NMAC))  # type: ignore[arg-type]
    above = path([1500, 0, 360], [-50, 0, 0])
    abeam = path([1500, 100, 320], [-50, 0, 0])
    assert estimate(sphere, above, rmse=tight).p_total[0] == 1.0
    assert estimate(nmac, above, rmse=tight).p_total[0] == 0.0
    assert estimate(nmac, abeam, rmse=tight).p_total[0] == 1.0
    # Just outside the ellipsoid ((100/152)² + (25/30.5)² = 1.10): nothing.
    outside = path([1500, 100, 325], [-50, 0, 0])
    assert estimate(nmac, outside, rmse=tight).p_total[0] == 0.0


def _agrees_with_the_disk_reference(settings: TdcSettings, intruder: np.ndarray):  # type: ignore[no-untyped-def]
    """The estimate (1 000 trials) against the disk reference's (20 000) with the same
    settings: per window within three standard errors. Returns the estimate."""
    aligned = estimate(TdcEstimator(settings), intruder, seed=1)
    many = replace(settings, trials=20_000)
    reference = estimate(GaussianReference(many, distribution="disk"), intruder, seed=2)
    ours, theirs = aligned.p_by_start[0], reference.p_by_start[0]
    pooled = (ours * 1000 + theirs * 20000) / 21000
    se = np.sqrt(pooled * (1 - pooled) * (1 / 1000 + 1 / 20000))
    assert np.all(np.abs(ours - theirs) <= 3 * se + 1e-12)
    return aligned


@pytest.mark.parametrize("flat", [1.0, 0.3])
@pytest.mark.parametrize("case", ["head-on", "parallel 50 m", "parallel 100 m", "crossing"])
def test_the_ellipsoidal_volume_agrees_with_the_reference(case: str, flat: float) -> None:
    # Wide cones (40 m at the tip; round or flattened discs) against the disk reference
    # stretched the same way, with intruders 20 m above: the stretch keeps the estimate exact.
    intruder = CASES[case] + [0.0, 0.0, 20.0]
    settings = TdcSettings(rule="time-aligned", vertical_spread_scale=flat, **NMAC)  # type: ignore[arg-type]
    aligned = _agrees_with_the_disk_reference(settings, intruder)
    # Not trivial: the flat volume misses draws that a sphere of the same radius counts.
    sphere = estimate(TdcEstimator(replace(settings, vertical_separation_m=None)), intruder, seed=1)
    assert sphere.p_total[0] > aligned.p_total[0] or sphere.p_total[0] == 1.0


@pytest.mark.parametrize("volume", ["ellipsoid", "cylinder"])
@pytest.mark.parametrize("rule", ["time-aligned", "any-pair"])
def test_the_shortcuts_stay_exact_with_a_flat_volume(rule: str, volume: str) -> None:
    n = 300
    path_a, path_b, rmse = _random_pairs(6, n, 1500.0, (0.1, 0.1), 4.0)
    settings = TdcSettings(
        trials=2000,
        rule=rule,  # type: ignore[arg-type]
        joint="event",
        vertical_spread_scale=0.3,
        vertical_volume=volume,  # type: ignore[arg-type]
        **NMAC,  # type: ignore[arg-type]
    )
    estimator = TdcEstimator(settings)
    apart = estimator.impossible(path_a, rmse, path_b, rmse)
    result = estimator.estimate(path_a, rmse, path_b, rmse, np.random.default_rng(0))
    assert np.all(result.p_total[apart] == 0.0)
    assert 0.2 * n < apart.sum() < n
    assert np.all(~apart[result.p_total > 0])


def test_flattened_discs_lower_the_risk_of_a_pass_above() -> None:
    # 40 m above a head-on track, cones 40 m wide at the tip: round discs reach down into
    # the NMAC volume, discs a tenth as high do not.
    intruder = CASES["head-on"] + [0.0, 0.0, 40.0]
    round_discs = estimate(TdcEstimator(TdcSettings(rule="time-aligned", **NMAC)), intruder)  # type: ignore[arg-type]
    flat = TdcSettings(rule="time-aligned", vertical_spread_scale=0.1, **NMAC)  # type: ignore[arg-type]
    assert round_discs.p_total[0] > 0.3
    assert estimate(TdcEstimator(flat), intruder).p_total[0] < 0.05


CYLINDER = {**NMAC, "vertical_volume": "cylinder"}


@pytest.mark.parametrize("rule", ["time-aligned", "any-pair"])
def test_a_cylindrical_volume_counts_the_rim_the_ellipsoid_leaves_out(rule: str) -> None:
    # Tight cones: a pass 141 m abeam and 26 m above (EM 2272 flown without avoidance, an
    # NMAC) is inside the NMAC cylinder and outside its inscribed ellipsoid
    # ((141/152.4)² + (26/30.48)² = 1.58); 160 m abeam or 32 m above is outside both.
    tight = np.full(21, 0.1)
    ellipsoid = TdcEstimator(TdcSettings(rule=rule, **NMAC))  # type: ignore[arg-type]
    cylinder = TdcEstimator(TdcSettings(rule=rule, **CYLINDER))  # type: ignore[arg-type]
    rim = path([1500, 141, 326], [-50, 0, 0])
    assert estimate(ellipsoid, rim, rmse=tight).p_total[0] == 0.0
    assert estimate(cylinder, rim, rmse=tight).p_total[0] == 1.0
    for outside in (path([1500, 160, 300], [-50, 0, 0]), path([1500, 0, 332], [-50, 0, 0])):
        assert estimate(cylinder, outside, rmse=tight).p_total[0] == 0.0
    # A crossing that climbs through the volume's corner between two sampled times: its
    # straight segment enters the cylinder although neither end is in it.
    corner = np.column_stack([1500 - 50 * STEPS, np.zeros(21) + 140.0, 300 + 12.0 * (STEPS - 15)])
    assert estimate(cylinder, corner, rmse=tight).p_total[0] == 1.0


def test_the_kernel_s_segment_test_is_the_numpy_one_and_brute_force() -> None:
    from muas.risk.kernels import _segment_in_cylinder
    from muas.risk.tdc import segment_in_cylinder

    rng = np.random.default_rng(5)
    start = rng.uniform(-3, 3, (4000, 3))
    end = start + rng.normal(0, 2, (4000, 3)) * rng.integers(0, 2, (4000, 1))  # some points
    end[:50, 2] = start[:50, 2]  # some level segments
    ours = segment_in_cylinder(start, end, 1.0)
    kernel = [_segment_in_cylinder(*a, *(b - a), 1.0) for a, b in zip(start, end, strict=True)]
    np.testing.assert_array_equal(ours, kernel)
    u = np.linspace(0, 1, 2001)[None, :, None]
    points = start[:, None] + u * (end - start)[:, None]
    dense = ((np.hypot(points[..., 0], points[..., 1]) < 1) & (np.abs(points[..., 2]) < 1)).any(1)
    # The dense sampling can only miss a grazing pass, never find one the test misses.
    assert not np.any(dense & ~ours)
    assert np.mean(ours != dense) < 0.005
    assert 100 < ours.sum() < 3900  # both kinds, many of each


@pytest.mark.parametrize("case", ["head-on", "parallel 100 m", "crossing"])
def test_the_cylindrical_volume_agrees_with_the_reference(case: str) -> None:
    intruder = CASES[case] + [0.0, 0.0, 20.0]
    settings = TdcSettings(rule="time-aligned", vertical_spread_scale=0.5, **CYLINDER)  # type: ignore[arg-type]
    aligned = _agrees_with_the_disk_reference(settings, intruder)
    inscribed = estimate(TdcEstimator(replace(settings, vertical_volume="ellipsoid")), intruder, 1)
    assert aligned.p_total[0] >= inscribed.p_total[0]


def test_bad_vertical_separation() -> None:
    with pytest.raises(MuasInputError, match="vertical separation must be a positive distance"):
        TdcSettings(vertical_separation_m=0.0)
    with pytest.raises(MuasInputError, match="vertical spread scale must be positive"):
        TdcSettings(vertical_spread_scale=0.0)
    with pytest.raises(MuasInputError, match="needs a vertical separation"):
        TdcSettings(vertical_volume="cylinder")
    with pytest.raises(MuasInputError, match="unknown TDC vertical volume"):
        TdcSettings(vertical_volume="box", **NMAC)  # type: ignore[arg-type]


def test_a_vertical_spread_equal_to_the_horizontal_one_changes_nothing() -> None:
    both = np.stack([RMSE, RMSE], axis=-1)  # (S, 2): horizontal, vertical
    estimator = TdcEstimator(TdcSettings(rule="time-aligned", joint="event"))
    for case in ("crossing", "parallel 50 m"):
        round_ = estimate(estimator, CASES[case], seed=4)
        columns = estimator.estimate(OWN, both, CASES[case], both, np.random.default_rng(4))
        np.testing.assert_array_equal(columns.p_by_start, round_.p_by_start)


@pytest.mark.parametrize("case", ["head-on", "parallel 50 m", "crossing"])
def test_a_separate_vertical_spread_agrees_with_the_reference(case: str) -> None:
    # Elliptical discs: the forecasts' own vertical RMSE (a quarter of the horizontal one),
    # intruders 25 m above, the NMAC volume; the disk reference draws the same ellipses.
    intruder = CASES[case] + [0.0, 0.0, 25.0]
    spread = np.stack([RMSE, RMSE / 4], axis=-1)
    settings = TdcSettings(rule="time-aligned", **NMAC)  # type: ignore[arg-type]
    ours = TdcEstimator(settings).estimate(OWN, spread, intruder, spread, np.random.default_rng(1))
    reference = GaussianReference(replace(settings, trials=20_000), distribution="disk")
    theirs = reference.estimate(OWN, spread, intruder, spread, np.random.default_rng(2))
    p, q = ours.p_by_start[0], theirs.p_by_start[0]
    pooled = (p * 1000 + q * 20000) / 21000
    se = np.sqrt(pooled * (1 - pooled) * (1 / 1000 + 1 / 20000))
    assert np.all(np.abs(p - q) <= 3 * se + 1e-12)
    # The flat discs count fewer of the 25 m-above draws than round ones would.
    round_ = TdcEstimator(settings).estimate(OWN, RMSE, intruder, RMSE, np.random.default_rng(1))
    assert ours.p_total[0] < round_.p_total[0] or round_.p_total[0] in (0.0, 1.0)


def test_a_vertical_spread_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(MuasInputError, match="RMSE shape"):
        TdcEstimator().estimate(OWN, np.stack([RMSE] * 3, -1), OWN, RMSE, np.random.default_rng(0))


@pytest.mark.parametrize("spread", ["round", "elliptical"])
def test_cones_are_built_as_the_forecast_says(spread: str) -> None:
    """Vertex at the start, axis to the point Tc steps on, radius r(t) = scale · RMSE
    interpolated at each level's fractional step, an orthonormal basis whose first vector
    is horizontal (a vertical axis included)."""
    settings = TdcSettings(levels=4, cone_steps=3, radius_scale=2.0)
    climb = np.asarray([0.0, 0.0, 300.0]) + STEPS[:, None] * np.asarray([0.0, 0.0, 5.0])
    paths = np.stack([OWN, CASES["crossing"], climb])
    rmse = np.stack([RMSE, 2 * RMSE, RMSE + 1])
    if spread == "elliptical":
        rmse = np.stack([rmse, rmse / 4], axis=-1)
    starts = np.array([0, 2, 5])
    cones = build_cones(paths, rmse, starts, settings)
    rows = np.arange(3)
    tip = paths[rows, starts + 3]
    np.testing.assert_array_equal(cones.vertex, paths[rows, starts])
    np.testing.assert_allclose(cones.length, np.linalg.norm(tip - cones.vertex, axis=1))
    np.testing.assert_allclose(cones.vertex + cones.length[:, None] * cones.axis, tip)
    levels = starts[:, None] + np.arange(1, 5) / 4 * 3  # fractional steps of the levels
    horizontal = rmse if spread == "round" else rmse[..., 0]
    expected = [2 * np.interp(levels[i], STEPS, horizontal[i]) for i in rows]
    np.testing.assert_allclose(cones.radius, expected)
    if spread == "round":
        assert cones.radius_2 is None
    else:
        np.testing.assert_allclose(cones.radius_2, np.asarray(expected) / 4)
    gram = np.einsum("bik,bjk->bij", cones.basis, cones.basis)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(2), (3, 2, 2)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("bik,bk->bi", cones.basis, cones.axis), 0, atol=1e-12)
    np.testing.assert_allclose(cones.basis[:2, 0, 2], 0, atol=1e-12)  # level axes: e1 level


@pytest.mark.parametrize("round_discs", [True, False])
@pytest.mark.parametrize("vertical", [None, 30.48])
def test_the_estimator_s_cones_are_build_cones_then_stretched(
    vertical: float | None, round_discs: bool
) -> None:
    """The estimator's fused cone builder is :func:`build_cones` per start and
    :func:`stretch_vertical` (a numpy map), to the last bit; its candidate level pairs
    and certain pairs are their definition's (written out in the test)."""
    from muas.risk.tdc import _candidates, stretch_vertical

    settings = TdcSettings(joint_steps=4, separation_m=152.4, vertical_separation_m=vertical)
    paths = np.stack([OWN, CASES["head-on"]])
    rmse = np.stack([RMSE, RMSE * 2])
    if not round_discs:
        rmse = np.stack([np.stack([RMSE, RMSE / 3], -1), np.stack([RMSE * 2, RMSE], -1)])
    own, intruder = TdcEstimator(settings)._cones(paths, rmse, paths[::-1], rmse[::-1])
    starts = np.broadcast_to(np.arange(4), (2, 4))
    for fused, (path_, rmse_) in ((own, (paths, rmse)), (intruder, (paths[::-1], rmse[::-1]))):
        direct = build_cones(
            np.repeat(path_[:, None], 4, axis=1),
            np.repeat(rmse_[:, None], 4, axis=1),
            starts,
            settings,
        )
        if vertical is not None:
            direct = stretch_vertical(direct, 152.4 / vertical)
        assert (fused.radius_2 is None) == (direct.radius_2 is None) == round_discs
        for name in ("vertex", "axis", "length", "radius", "second_radius", "basis"):
            np.testing.assert_array_equal(
                getattr(fused, name), getattr(direct, name).reshape(getattr(fused, name).shape)
            )
    for rule in ("any-pair", "time-aligned"):
        ruled = replace(settings, rule=rule)  # type: ignore[arg-type]
        got, expected = _candidates(own, intruder, ruled), _brute_candidates(own, intruder, ruled)
        np.testing.assert_array_equal(got[0], expected[0])
        np.testing.assert_array_equal(got[1], expected[1])
        assert got[0].any()  # the head-on pair does come near


def test_an_rmse_shared_by_the_batch_broadcasts() -> None:
    settings = TdcSettings(levels=4, cone_steps=3)
    paths = np.stack([OWN, CASES["crossing"]])
    shared = build_cones(paths, RMSE[None], 0, settings)
    each = build_cones(paths, np.stack([RMSE, RMSE]), 0, settings)
    np.testing.assert_array_equal(shared.radius, each.radius)
