"""Alerting rules: when a risk assessment raises an alert.

A rule sees each new assessment (a :class:`~muas.risk.base.RiskEstimate` of
one aircraft pair) and says whether the alert is up. The paper's rule is a
plain threshold on P_total (:class:`ThresholdAlert`). Fielded alerters
filter the raw estimate so that one noisy assessment neither raises nor drops
an alert (DAIDALUS, for one, raises on M of the last N alerting checks and
keeps an alert for a hysteresis time): :class:`FilteredAlert` does both, with
:class:`AlertFilterSettings`. A rule may keep state between assessments, so
the monitor resets it at every new encounter. :func:`make_alert_rule` builds
either from its settings.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from muas.errors import MuasInputError
from muas.risk.base import RiskEstimate


class AlertRule(Protocol):
    """Decides the alert from successive risk assessments of one pair."""

    def reset(self) -> None:
        """Forget earlier assessments (a new encounter)."""
        ...

    def update(self, estimate: RiskEstimate) -> bool:
        """The alert after this assessment (index 0 of the estimate's pairs)."""
        ...


def _check_probability(value: float, what: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 <= value <= 1):
        raise MuasInputError(f"{what} must be a probability in [0, 1], got {value!r}")


@dataclass
class ThresholdAlert:
    """Alert while P_total exceeds ``threshold`` (the paper's rule, P_t = 0.1)."""

    threshold: float = 0.1

    def __post_init__(self) -> None:
        if not 0 <= self.threshold <= 1:
            raise MuasInputError(f"alert threshold must be in [0, 1], got {self.threshold}")

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def update(self, estimate: RiskEstimate) -> bool:
        return bool(estimate.p_total[0] > self.threshold)


@dataclass(frozen=True)
class AlertFilterSettings:
    """Persistence (M of N) to raise an alert, hysteresis and a hold to clear it.

    Counts are of *assessments* (the monitor assesses every
    ``MonitorSettings.assess_every`` steps: 1 s by default, so a count of 3
    is 3 s). With ``raise_m = raise_n = 1``, ``off_threshold =
    on_threshold`` and ``clear_after = 1`` the filter is exactly
    :class:`ThresholdAlert` at ``on_threshold``.

    Defaults: the paper's P_t = 0.1 to raise; 2 of the last 3 assessments,
    so that one isolated spike (an estimate off by noise or one bad track
    update) raises nothing while a real alert comes at most one assessment
    (1 s) later than the plain threshold; an off-threshold of half the
    on-threshold, so that an estimate hovering about 0.1 (at 1 000 trials its
    standard error is ≈ 0.01) does not toggle the alert; and 3 assessments
    (3 s) at or below it before the alert clears, so that a short dip in a
    real conflict does not drop the avoidance.
    """

    on_threshold: float = 0.1
    """An assessment with P_total above this counts towards raising the alert."""
    off_threshold: float = 0.05
    """Hysteresis: once up, the alert stays until P_total is at or below this
    (≤ ``on_threshold``); values between the two thresholds keep it up."""
    raise_m: int = 2
    """M: the alert rises when at least M of the last N assessments are above
    ``on_threshold`` (persistence)."""
    raise_n: int = 3
    """N: the window of the M-of-N persistence rule (M ≤ N)."""
    clear_after: int = 3
    """The alert clears after this many consecutive assessments at or below
    ``off_threshold`` (a minimum hold against short dips); ≥ 1."""
    immediate_threshold: float | None = None
    """An assessment with P_total above this raises the alert at once, whatever the
    persistence window holds (≥ ``on_threshold``): persistence guards against a spike
    near the threshold, but a conflict that first shows up this certain is usually one
    that appears late (an intruder that turns onto the UAV 3 s before the closest
    approach), where the second assessment 1 s later costs the escape. None: persistence
    alone."""

    def __post_init__(self) -> None:
        _check_probability(self.on_threshold, "alert on-threshold")
        _check_probability(self.off_threshold, "alert off-threshold")
        if self.off_threshold > self.on_threshold:
            raise MuasInputError(
                f"alert off-threshold {self.off_threshold} is above the on-threshold "
                f"{self.on_threshold} (hysteresis needs off <= on)"
            )
        for name in ("raise_m", "raise_n", "clear_after"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise MuasInputError(f"alert filter {name} must be an integer >= 1, got {value!r}")
        if self.immediate_threshold is not None:
            _check_probability(self.immediate_threshold, "alert immediate threshold")
            if self.immediate_threshold < self.on_threshold:
                raise MuasInputError(
                    f"alert immediate threshold {self.immediate_threshold} is below the "
                    f"on-threshold {self.on_threshold}"
                )
        if self.raise_m > self.raise_n:
            raise MuasInputError(
                f"alert persistence {self.raise_m} of {self.raise_n}: M must be <= N"
            )


@dataclass
class FilteredAlert:
    """The alert of a fielded alerter: M-of-N persistence to raise, hysteresis to clear.

    While down, the alert rises at the assessment that brings the count of
    assessments above the on-threshold among the last N to M, or at once at an
    assessment above the immediate threshold where one is set. While up, it
    stays up until ``clear_after`` consecutive assessments are at or below
    the off-threshold; it then clears and the persistence window starts
    afresh (the assessments that raised the old alert do not raise a new one).
    """

    settings: AlertFilterSettings = field(default_factory=AlertFilterSettings)
    _recent: deque[bool] = field(init=False, repr=False)
    _up: bool = field(init=False, default=False, repr=False)
    _quiet: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        self._recent = deque(maxlen=self.settings.raise_n)

    @property
    def up(self) -> bool:
        """Whether the alert is up after the last assessment."""
        return self._up

    def reset(self) -> None:
        """Forget every assessment: the alert is down and the window empty."""
        self._recent.clear()
        self._up = False
        self._quiet = 0

    def update(self, estimate: RiskEstimate) -> bool:
        s = self.settings
        p = float(estimate.p_total[0])
        self._recent.append(p > s.on_threshold)
        if not self._up:
            urgent = s.immediate_threshold is not None and p > s.immediate_threshold
            if urgent or sum(self._recent) >= s.raise_m:
                self._up = True
                self._quiet = 0
            return self._up
        self._quiet = self._quiet + 1 if p <= s.off_threshold else 0
        if self._quiet >= s.clear_after:
            self.reset()
        return self._up


def make_alert_rule(settings: AlertFilterSettings | float) -> AlertRule:
    """The alerting rule of ``settings``: a filter, or a plain threshold (the paper's) for a number.

    Raises:
        MuasInputError: a threshold outside [0, 1] or another kind of settings.
    """
    if isinstance(settings, AlertFilterSettings):
        return FilteredAlert(settings)
    if isinstance(settings, (int, float)) and not isinstance(settings, bool):
        _check_probability(float(settings), "alert threshold")
        return ThresholdAlert(float(settings))
    raise MuasInputError(
        f"alert rule settings must be AlertFilterSettings or a threshold, got {settings!r}"
    )
