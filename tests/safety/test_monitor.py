"""The monitor takes its parts: another estimator, alerting rule or tracker runs in the loop."""

from __future__ import annotations

import numpy as np
import pytest

from muas.control import DEFAULT, IntruderForecast, make_controller
from muas.errors import MuasInputError
from muas.prediction.priors import physical_predictor
from muas.risk import GaussianReference, TdcSettings
from muas.risk.base import RiskEstimate
from muas.safety import KalmanTracker, SafetyMonitor, StraightPath, Tracker

CTR = physical_predictor("ctr")
PATH = StraightPath(np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]))


def _head_on(monitor: SafetyMonitor, steps: int = 250, miss_m: float = 2.0) -> list:  # type: ignore[type-arg]
    rng = np.random.default_rng(0)
    own = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    decisions = []
    for i in range(steps):
        intruder = np.array([1500.0 - 50.0 * 0.1 * i, miss_m, 300.0])
        measured = (own[:3] + rng.normal(0, 1, 3), intruder + rng.normal(0, 1, 3))
        decision = monitor.step(i * 0.1, *measured)
        decisions.append(decision)
        own = np.concatenate(
            [own[:3] + own[3:] * 0.1 + 0.005 * decision.accel, own[3:] + 0.1 * decision.accel]
        )
    return decisions


class NeverAlert:
    """An alerting rule that never alerts; counts what it saw."""

    def __init__(self) -> None:
        self.seen = 0
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def update(self, estimate: RiskEstimate) -> bool:
        self.seen += 1
        return False


def test_the_reference_estimator_runs_in_the_loop() -> None:
    settings = TdcSettings(trials=2000)
    monitor = SafetyMonitor(
        DEFAULT,
        PATH,
        CTR,
        make_controller("vo-mpc", "osqp", DEFAULT),
        estimator=GaussianReference(settings),
    )
    decisions = _head_on(monitor)
    assessed = [d for d in decisions if d.assessed]
    assert assessed
    assert all(0.0 <= d.p_total <= 1.0 for d in assessed)
    # A 2 m miss head-on: the brute-force probability rises to an alert.
    assert any(d.alert for d in decisions)


def test_an_injected_alerting_rule_decides_the_alert() -> None:
    rule = NeverAlert()
    monitor = SafetyMonitor(
        DEFAULT, PATH, CTR, make_controller("vo-mpc", "osqp", DEFAULT), alerting=rule
    )
    assert rule.resets == 1  # reset with the monitor
    decisions = _head_on(monitor)
    assert rule.seen == sum(d.assessed for d in decisions) > 0
    assert not any(d.alert for d in decisions)
    # Without alerts only the 75 m VO range switches to avoidance, and only late.
    first_avoid = next(d for d in decisions if d.mode == "avoid")
    gap = np.linalg.norm(first_avoid.intruder_estimate[:3] - first_avoid.own_estimate[:3])
    assert gap < 80.0


def test_an_injected_tracker_factory_is_used_for_both_aircraft() -> None:
    made: list[Tracker] = []

    def factory() -> Tracker:
        tracker = KalmanTracker(0.1, 1.0, jerk_sigma=1.0)
        made.append(tracker)
        return tracker

    monitor = SafetyMonitor(DEFAULT, PATH, CTR, None, trackers=factory)
    assert len(made) == 2
    _head_on(monitor, steps=20)
    assert all(t.started for t in made)
    monitor.reset()
    assert len(made) == 4  # a new encounter gets new trackers


# -- missing measurements and a failing predictor -------------------------------------------

from muas.prediction.base import Forecast  # noqa: E402
from muas.safety import MonitorSettings  # noqa: E402
from muas.safety.tracking import CHI2_GATE_3DOF  # noqa: E402


class NanPredictor:
    """The CTR predictor, with NaN forecasts while ``failing``."""

    name, history, horizon, step_s = CTR.name, CTR.history, CTR.horizon, CTR.step_s

    def __init__(self) -> None:
        self.failing = False

    def forecast(self, history: np.ndarray) -> Forecast:
        result = CTR.forecast(history)
        if self.failing:
            return Forecast(np.full_like(result.mean, np.nan), result.rmse)
        return result


def _intruder(i: int, miss_m: float = 2.0) -> np.ndarray:
    return np.array([1500.0 - 50.0 * 0.1 * i, miss_m, 300.0])


def test_before_the_first_intruder_measurement_the_uav_flies_its_path() -> None:
    monitor = SafetyMonitor(DEFAULT, PATH, CTR, make_controller("vo-mpc", "osqp", DEFAULT))
    own = np.array([0.0, 0.0, 300.0])
    quiet = [monitor.step(0.1 * i, own + np.array([2.0 * i, 0, 0]), None) for i in range(20)]
    assert all(d.mode == "nominal" and not d.assessed and not d.alert for d in quiet)
    assert all(np.isnan(d.intruder_estimate).all() for d in quiet)
    decision = monitor.step(2.0, own + np.array([40.0, 0, 0]), _intruder(20))
    np.testing.assert_allclose(decision.intruder_estimate[:3], _intruder(20))


def test_missing_and_nan_intruder_measurements_coast_the_track() -> None:
    monitor = SafetyMonitor(DEFAULT, PATH, CTR, None)
    own = np.array([0.0, 0.0, 300.0])
    for i in range(100):
        monitor.step(0.1 * i, own + np.array([2.0 * i, 0, 0]), _intruder(i))
    for i in range(100, 130):  # 3 s: nothing, then NaN
        measurement = None if i < 115 else np.full(3, np.nan)
        decision = monitor.step(0.1 * i, own + np.array([2.0 * i, 0, 0]), measurement)
        assert np.all(np.isfinite(decision.intruder_estimate))
    assert np.linalg.norm(decision.intruder_estimate[:3] - _intruder(129)) < 1.0
    assert monitor.track_counts.coasted == 30
    assert monitor.track_counts.nonfinite == 15


def test_a_non_finite_forecast_raises_the_alert_and_is_counted() -> None:
    predictor = NanPredictor()
    monitor = SafetyMonitor(DEFAULT, PATH, predictor, None)
    own = np.array([0.0, 0.0, 300.0])
    # A miss of 3 km: no alert while the predictor works.
    decisions = [
        monitor.step(0.1 * i, own + np.array([2.0 * i, 0, 0]), _intruder(i, 3000.0))
        for i in range(150)
    ]
    assert not any(d.alert for d in decisions)
    last_p = decisions[-1].p_total
    predictor.failing = True
    failed = [
        monitor.step(0.1 * i, own + np.array([2.0 * i, 0, 0]), _intruder(i, 3000.0))
        for i in range(150, 180)
    ]
    assert all(d.alert for d in failed[1:])  # fail-safe: the alert is up
    assert not any(d.assessed for d in failed)
    assert all(d.p_total == last_p for d in failed)  # the last P is kept
    assert monitor.nonfinite_forecasts == 3


def test_the_intruder_tracker_takes_the_sensor_s_noise_and_gate() -> None:
    paper = SafetyMonitor(DEFAULT, PATH, CTR, None)
    assert paper._intruder.gate is None  # type: ignore[attr-defined]
    settings = MonitorSettings(intruder_sigma_m=(37.8, 37.8, 23.0), innovation_gate=CHI2_GATE_3DOF)
    monitor = SafetyMonitor(DEFAULT, PATH, CTR, None, settings)
    tracker = monitor._intruder
    assert tracker.gate == CHI2_GATE_3DOF  # type: ignore[attr-defined]
    np.testing.assert_allclose(np.diag(tracker._r), [37.8**2, 37.8**2, 23.0**2])  # type: ignore[attr-defined]
    assert monitor._own.gate is None  # type: ignore[attr-defined]


class RecordingEstimator:
    """The TDC estimator, keeping the intruder spreads it was given."""

    def __init__(self) -> None:
        from muas.risk import TdcEstimator

        self.inner = TdcEstimator()
        self.name = self.inner.name
        self.spreads: list[np.ndarray] = []

    def estimate(self, path_a, rmse_a, path_b, rmse_b, rng):  # type: ignore[no-untyped-def]
        self.spreads.append(np.array(rmse_b[0]))
        return self.inner.estimate(path_a, rmse_a, path_b, rmse_b, rng)


MISS_M = 300.0


def test_a_correlated_sensor_error_widens_the_intruder_cones() -> None:
    # ADS-B's error does not average out in the track: its per-axis RMS is added in
    # quadrature to the predictor's spread at every step; the same measurements and
    # tracker without the term give the predictor's spread alone.
    sigma = (37.8, 37.8, 23.0)
    spreads, risks = {}, {}
    for flag in (True, False):
        estimator = RecordingEstimator()
        settings = MonitorSettings(intruder_sigma_m=sigma, sensor_error_in_risk=flag)
        monitor = SafetyMonitor(DEFAULT, PATH, CTR, None, settings, estimator=estimator)
        decisions = _head_on(monitor, steps=200, miss_m=MISS_M)
        spreads[flag] = np.stack(estimator.spreads)
        risks[flag] = float(np.mean([d.p_total for d in decisions if d.assessed]))
    np.testing.assert_allclose(
        spreads[True] ** 2, spreads[False] ** 2 + np.mean(np.square(sigma)), rtol=1e-9
    )
    assert risks[True] > risks[False], risks  # wider cones: more risk at a 300 m miss
    # The paper's white sensor: nothing added (its noise is in the predictor's RMSE(t)).
    white = RecordingEstimator()
    _head_on(SafetyMonitor(DEFAULT, PATH, CTR, None, estimator=white), steps=200, miss_m=MISS_M)
    np.testing.assert_allclose(np.stack(white.spreads)[:, 0], 0.0, atol=1e-12)


class PathRecorder(RecordingEstimator):
    """The TDC estimator, keeping the intruder's forecast path at each assessment."""

    def __init__(self) -> None:
        super().__init__()
        self.paths: list[np.ndarray] = []

    def estimate(self, path_a, rmse_a, path_b, rmse_b, rng):  # type: ignore[no-untyped-def]
        self.paths.append(np.array(path_b[0]))
        return super().estimate(path_a, rmse_a, path_b, rmse_b, rng)


def _turning_intruder(t: np.ndarray) -> np.ndarray:
    """A 50 m/s intruder circling at 10 °/s (radius 286 m), positions (T, 3)."""
    omega = np.radians(10.0)
    radius = 50.0 / omega
    angle = omega * np.asarray(t)
    return np.column_stack(
        [800.0 + radius * np.sin(angle), 900.0 - radius * np.cos(angle), np.full(len(t), 300.0)]
    )


def test_the_near_term_comes_from_the_trackers_then_fades_into_the_predictor() -> None:
    # A CV forecast fitted to 10 s of a turn points along the window's average heading;
    # the tracker's coordinated-turn extrapolation follows the turn. With a 5 s near term
    # the first seconds of the forecast are the tracker's and from 5 s on the predictor's.
    cv = physical_predictor("cv")
    paths: dict[float, np.ndarray] = {}
    for near in (0.0, 5.0):
        recorder = PathRecorder()
        monitor = SafetyMonitor(
            DEFAULT, PATH, cv, None, MonitorSettings(near_term_s=near), estimator=recorder
        )
        rng = np.random.default_rng(1)
        truth = _turning_intruder(np.arange(300) * 0.1)
        for i in range(300):
            own = np.array([20.0 * 0.1 * i, 0.0, 300.0])
            monitor.step(i * 0.1, own + rng.normal(0, 1, 3), truth[i] + rng.normal(0, 1, 3))
        paths[near] = np.stack(recorder.paths)  # (assessments, H+1, 3)
    # The last assessment is at t = 29 s; its forecast's samples are 0, 1, ... 20 s ahead.
    ahead = _turning_intruder(29.0 + np.arange(paths[0.0].shape[1]))
    error = {near: np.linalg.norm(p[-1] - ahead, axis=1) for near, p in paths.items()}
    assert error[5.0][1] < 0.25 * error[0.0][1], (error[5.0][1], error[0.0][1])
    assert error[5.0][3] < 0.7 * error[0.0][3], (error[5.0][3], error[0.0][3])  # weight 0.4
    # From the near term on the path is the predictor's (the same measurements and tracks).
    np.testing.assert_allclose(paths[5.0][:, 5:], paths[0.0][:, 5:], atol=1e-9)
    with pytest.raises(MuasInputError, match="near term must be >= 0 s, got -1"):
        MonitorSettings(near_term_s=-1.0)


class ForecastSpy:
    """risk-mpc's planner, recording the forecasts the monitor hands it."""

    uses_forecast = True

    def __init__(self) -> None:
        self.inner = make_controller("risk-mpc", "osqp", DEFAULT)
        self.forecasts: list = []  # type: ignore[type-arg]

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, problem):  # type: ignore[no-untyped-def]
        if problem.forecast is not None:
            self.forecasts.append(problem.forecast)
        return self.inner.solve(problem)


@pytest.mark.parametrize(("spread", "vertical"), [("per-window", False), ("per-window-hv", True)])
def test_the_planner_gets_the_forecast_s_vertical_spread_where_it_has_one(
    spread: str, vertical: bool
) -> None:
    spy = ForecastSpy()
    predictor = physical_predictor("blend", spread)  # type: ignore[arg-type]
    _head_on(SafetyMonitor(DEFAULT, PATH, predictor, spy), steps=200, miss_m=2.0)  # type: ignore[arg-type]
    assert spy.forecasts
    last = spy.forecasts[-1]
    if vertical:
        assert last.vertical_spread_m is not None
        assert last.vertical_spread_m.shape == last.spread_m.shape
        # Altitude is known far better than position across (a quarter or so, 10 s ahead).
        assert np.all(last.vertical_spread_m[5:] < last.spread_m[5:])
    else:
        assert last.vertical_spread_m is None


def test_the_planner_s_forecasts_carry_the_time_they_were_made() -> None:
    # made_s is the assessment's time on the monitor's clock: made_s + age_s is the time of
    # the step the planner is called at (0.1 s apart), made_s moves in whole assessments.
    spy = ForecastSpy()
    decisions = _head_on(SafetyMonitor(DEFAULT, PATH, CTR, spy), steps=200, miss_m=2.0)  # type: ignore[arg-type]
    avoiding = [d.t for d in decisions if d.mode == "avoid"]
    assert len(spy.forecasts) == len(avoiding) > 20
    made = np.array([f.made_s for f in spy.forecasts])
    ages = np.array([f.age_s for f in spy.forecasts])
    np.testing.assert_allclose(made + ages, avoiding, atol=1e-9)
    assert np.all(ages < 1.0 - 1e-9)
    steps = np.diff(made)
    assert set(np.round(steps[steps > 0], 9)) == {1.0}


def test_the_planner_is_told_which_part_of_the_spread_is_the_surveillance_error() -> None:
    def last_forecast(sigma: tuple[float, float, float] | None) -> IntruderForecast:
        spy = ForecastSpy()
        settings = MonitorSettings(intruder_sigma_m=sigma)
        monitor = SafetyMonitor(DEFAULT, PATH, CTR, spy, settings)  # type: ignore[arg-type]
        _head_on(monitor, steps=200, miss_m=2.0)
        return spy.forecasts[-1]

    white, adsb = last_forecast(None), last_forecast((37.8, 37.8, 23.0))
    assert white.position_sigma_m == 0.0
    shared = float(np.sqrt(np.mean(np.square([37.8, 37.8, 23.0]))))
    assert adsb.position_sigma_m == pytest.approx(shared)  # 33.6 m, in the spread too:
    assert adsb.spread_m[0] == pytest.approx(shared)  # now, only the sensor's error
    assert white.spread_m[0] == 0.0
    assert np.all(adsb.spread_m >= white.spread_m)


def test_avoidance_goes_on_while_the_intruder_is_beside() -> None:
    # Head-on 2 m apart: past the closest approach, diverging and without an alert, the
    # UAV goes back to its path after 3 s — unless the intruder is still within
    # release_horizontal_m across.
    def modes(release_m: float) -> list[str]:
        settings = MonitorSettings(release_horizontal_m=release_m)
        controller = make_controller("vo-mpc", "osqp", DEFAULT)
        monitor = SafetyMonitor(DEFAULT, PATH, CTR, controller, settings)
        return [d.mode for d in _head_on(monitor, steps=400)]

    plain, held = modes(0.0), modes(1000.0)
    assert "avoid" in plain
    assert plain[-1] == "nominal"
    assert held[: plain.index("avoid")] == plain[: plain.index("avoid")]
    first_release = len(plain) - plain[::-1].index("avoid")
    assert all(mode == "avoid" for mode in held[plain.index("avoid") : first_release + 50])
    with pytest.raises(MuasInputError, match="release_horizontal_m"):
        MonitorSettings(release_horizontal_m=-1.0)


def test_state_at_is_the_path_at_that_time() -> None:
    from muas.safety import WaypointRoute
    from muas.safety.paths import state_at

    straight = StraightPath(np.array([10.0, -3.0, 300.0]), np.array([19.7, 3.1, -0.4]))
    route = WaypointRoute(
        np.array([[0.0, 0.0, 300.0], [800.0, 0.0, 300.0], [800.0, 900.0, 320.0]]), 20.0
    )
    for path in (straight, route):
        for t in (0.0, 0.1, 3.3, 41.7, 87.25):
            # Bitwise: the loop's nominal steps use it instead of ``states``.
            assert np.array_equal(state_at(path, t), path.states(np.array([t]))[0])
