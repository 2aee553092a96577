"""The monitor takes its parts: another estimator, alerting rule or tracker runs in the loop."""

from __future__ import annotations

import numpy as np

from muas.control import DEFAULT, make_controller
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
