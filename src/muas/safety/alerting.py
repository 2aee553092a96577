"""Alerting rules: when a risk assessment raises an alert.

A rule sees each new assessment (a :class:`~muas.risk.base.RiskEstimate` of
one aircraft pair) and says whether the alert is up. The paper's rule is a
plain threshold on P_total; a rule may keep state between assessments (a
fielded alerter filters with persistence or hysteresis), so the monitor
resets it at every new encounter.
"""

from __future__ import annotations

from dataclasses import dataclass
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
