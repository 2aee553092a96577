"""Alert filtering: persistence (M of N), hysteresis and the hold, on hand-checked sequences."""

from __future__ import annotations

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.risk.base import RiskEstimate
from muas.safety.alerting import (
    AlertFilterSettings,
    AlertRule,
    FilteredAlert,
    ThresholdAlert,
    make_alert_rule,
)


def assessment(p_total: float) -> RiskEstimate:
    """A one-pair estimate whose single window has P_c = P_total."""
    return RiskEstimate.from_probabilities(np.array([[p_total]]), 1000, 0.1)


def run(rule: AlertRule, values: list[float]) -> list[int]:
    return [int(rule.update(assessment(p))) for p in values]


def test_defaults_are_stated() -> None:
    s = AlertFilterSettings()
    assert (s.on_threshold, s.off_threshold, s.raise_m, s.raise_n, s.clear_after) == (
        0.1,
        0.05,
        2,
        3,
        3,
    )


def test_persistence_suppresses_a_single_spike() -> None:
    values = [0.0, 0.4, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0]
    assert run(ThresholdAlert(0.1), values) == [0, 1, 0, 0, 1, 0, 0, 0]
    # Spikes 3 assessments apart never make 2 of the last 3.
    assert run(FilteredAlert(), values) == [0, 0, 0, 0, 0, 0, 0, 0]


def test_two_of_three_raise_the_alert_one_assessment_late_at_most() -> None:
    # Above, below, above: 2 of the last 3 at the third assessment.
    assert run(FilteredAlert(), [0.2, 0.0, 0.2, 0.2]) == [0, 0, 1, 1]
    assert run(FilteredAlert(), [0.0, 0.2, 0.2, 0.2]) == [0, 0, 1, 1]
    # Exactly at the on-threshold is not above it.
    assert run(FilteredAlert(), [0.1, 0.1, 0.1]) == [0, 0, 0]


def test_hysteresis_keeps_the_alert_through_a_dip_between_the_thresholds() -> None:
    values = [0.3, 0.3, 0.08, 0.06, 0.07, 0.09, 0.06, 0.3]
    assert run(ThresholdAlert(0.1), values) == [1, 1, 0, 0, 0, 0, 0, 1]
    assert run(FilteredAlert(), values) == [0, 1, 1, 1, 1, 1, 1, 1]


def test_the_alert_clears_after_the_hold_below_the_off_threshold() -> None:
    # Up at the 2nd. A dip of two at or below 0.05 (0.01, 0.05) is too short:
    # 0.2 restarts the count. Three in a row clear it at the third.
    values = [0.3, 0.3, 0.01, 0.05, 0.2, 0.0, 0.0, 0.0, 0.0]
    assert run(FilteredAlert(), values) == [0, 1, 1, 1, 1, 1, 1, 0, 0]


def test_after_clearing_the_old_hits_do_not_raise_it_again() -> None:
    rule = FilteredAlert(AlertFilterSettings(raise_m=2, raise_n=5, clear_after=1))
    # Up at 0.3, 0.3; one assessment at 0 clears it; the next single 0.3 is
    # only 1 of the (fresh) last 5.
    assert run(rule, [0.3, 0.3, 0.0, 0.3, 0.0, 0.3]) == [0, 1, 0, 0, 0, 1]


def test_reset_forgets() -> None:
    rule = FilteredAlert()
    assert run(rule, [0.3, 0.3]) == [0, 1]
    assert rule.up
    rule.reset()
    assert not rule.up
    assert run(rule, [0.0]) == [0]
    # Without the reset, one more hit would make 2 of 3; after it, one hit is 1 of 3.
    rule.reset()
    assert run(rule, [0.3]) == [0]
    assert run(rule, [0.3]) == [1]


def test_degenerate_filter_is_the_papers_threshold() -> None:
    rng = np.random.default_rng(0)
    values = list(rng.choice([0.0, 0.05, 0.1, 0.1000001, 0.5, 1.0], size=200))
    plain = FilteredAlert(AlertFilterSettings(0.1, 0.1, raise_m=1, raise_n=1, clear_after=1))
    assert run(plain, values) == run(ThresholdAlert(0.1), values)


def test_factory() -> None:
    assert isinstance(make_alert_rule(AlertFilterSettings()), FilteredAlert)
    threshold = make_alert_rule(0.2)
    assert isinstance(threshold, ThresholdAlert)
    assert threshold.threshold == 0.2
    with pytest.raises(MuasInputError, match="alert threshold must be a probability"):
        make_alert_rule(1.5)
    with pytest.raises(MuasInputError, match="must be AlertFilterSettings or a threshold"):
        make_alert_rule("2 of 3")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"on_threshold": 1.2}, "alert on-threshold must be a probability in \\[0, 1\\], got 1.2"),
        ({"off_threshold": -0.1}, "alert off-threshold must be a probability"),
        ({"off_threshold": 0.2}, "off-threshold 0.2 is above the on-threshold 0.1"),
        ({"raise_m": 0}, "raise_m must be an integer >= 1, got 0"),
        ({"raise_m": 4}, "persistence 4 of 3: M must be <= N"),
        ({"clear_after": 0.5}, "clear_after must be an integer >= 1"),
    ],
)
def test_bad_settings(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(MuasInputError, match=message):
        AlertFilterSettings(**kwargs)  # type: ignore[arg-type]


def test_an_assessment_above_the_immediate_threshold_raises_at_once() -> None:
    rule = FilteredAlert(AlertFilterSettings(immediate_threshold=0.5))
    # 0.4 is one spike (persistence holds it back); 0.6 raises without a second assessment,
    # and the alert then clears as any other, after three assessments at or below 0.05.
    assert run(rule, [0.0, 0.4, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0]) == [0, 0, 0, 0, 1, 1, 1, 0, 0]
    # Without it the same 0.6 is one spike.
    assert run(FilteredAlert(), [0.0, 0.6, 0.0, 0.0]) == [0, 0, 0, 0]


def test_the_immediate_threshold_is_not_below_the_on_threshold() -> None:
    with pytest.raises(MuasInputError, match=r"threshold 0\.05 is below the on-threshold"):
        AlertFilterSettings(immediate_threshold=0.05)
    with pytest.raises(MuasInputError, match="immediate threshold must be a probability"):
        AlertFilterSettings(immediate_threshold=1.5)
