"""Faults injected into a run (``--faults``): surveillance, solver and predictor failures.

With :class:`FaultSettings` a run draws at most one :class:`Fault` from its own
random stream (spawned from the run's seed, so every method of an encounter
meets the same fault). With probability ``probability`` (0.75) there is one, of
a kind chosen uniformly from ``kinds``, starting uniformly between 15 s and 1 s
before the unmitigated closest approach (clipped to the run):

=============  ==========================================================================
kind           what happens
=============  ==========================================================================
track-lost     no intruder reports for 1–10 s (uniform)
outlier        1–3 consecutive delivered reports moved 200–800 m horizontally (one
               direction, uniform), as spoofing or a decoding error makes
frozen         for 2–8 s every delivered report repeats the last one before the fault
nan            1–5 consecutive delivered reports are NaN
solver         every avoidance solve fails for 1–5 s (the controller's ``force_failure``)
predictor      the in-loop predictor returns NaN forecasts for 1–10 s
=============  ==========================================================================

Report counts are in reports of the run's sensor: 1–3 reports are 0.1–0.3 s with
the white sensor (10 Hz) and 1–3 s with ADS-B (1 Hz). With faults on, the
intruder's tracker gates its measurements (``innovation_gate``) whatever the sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from muas.errors import MuasInputError
from muas.prediction.base import Forecast, Predictor, Wrapper
from muas.safety.tracking import CHI2_GATE_3DOF
from muas.simulation.sensors import IntruderReports
from muas.types import FloatArray

FaultKind = Literal["track-lost", "outlier", "frozen", "nan", "solver", "predictor"]
FAULT_KINDS: tuple[FaultKind, ...] = (
    "track-lost",
    "outlier",
    "frozen",
    "nan",
    "solver",
    "predictor",
)
NO_FAULT = "none"
"""The ``fault`` of a run that drew none."""


@dataclass(frozen=True)
class FaultSettings:
    """Which faults a run may draw, how often and for how long (module docstring)."""

    probability: float = 0.75
    """Probability that a run has a fault; the kinds share it equally."""
    kinds: tuple[FaultKind, ...] = field(default=FAULT_KINDS)
    """The kinds drawn from."""
    earliest_lead_s: float = 15.0
    """The fault starts at most this long before the unmitigated closest approach, s."""
    latest_lead_s: float = 1.0
    """... and at least this long before it, s (uniform in between)."""
    track_lost_s: tuple[float, float] = (1.0, 10.0)
    """Duration of a lost track (no reports), s."""
    outlier_reports: tuple[int, int] = (1, 3)
    """Consecutive delivered reports an outlier fault moves."""
    outlier_offset_m: tuple[float, float] = (200.0, 800.0)
    """Horizontal offset of the outliers, m."""
    frozen_s: tuple[float, float] = (2.0, 8.0)
    """Duration of frozen reports, s."""
    nan_reports: tuple[int, int] = (1, 5)
    """Consecutive delivered reports made NaN."""
    solver_s: tuple[float, float] = (1.0, 5.0)
    """Duration of the solver failure, s."""
    predictor_s: tuple[float, float] = (1.0, 10.0)
    """Duration of the non-finite forecasts, s."""
    innovation_gate: float = CHI2_GATE_3DOF
    """The intruder tracker's chi-square gate (3 dof) when the sensor sets none."""

    def __post_init__(self) -> None:
        if not 0 <= self.probability <= 1:
            raise MuasInputError(f"fault probability must be in [0, 1], got {self.probability}")
        if not self.kinds or any(k not in FAULT_KINDS for k in self.kinds):
            raise MuasInputError(
                f"fault kinds must be among {', '.join(FAULT_KINDS)}, got {self.kinds!r}"
            )
        if not 0 <= self.latest_lead_s <= self.earliest_lead_s:
            raise MuasInputError("fault leads must satisfy 0 <= latest <= earliest")
        for name in (
            "track_lost_s",
            "outlier_reports",
            "outlier_offset_m",
            "frozen_s",
            "nan_reports",
            "solver_s",
            "predictor_s",
        ):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise MuasInputError(f"fault {name} must satisfy 0 < low <= high, got {low, high}")


@dataclass(frozen=True)
class Fault:
    """The fault of one run."""

    kind: FaultKind
    start_s: float
    """First affected time, s (for report faults: the first affected report's arrival)."""
    end_s: float
    """Last affected time, s."""
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The outliers' offset, m."""

    def active(self, t: float) -> bool:
        """Whether time ``t`` (s) is inside the fault's window."""
        return self.start_s - 1e-9 <= t <= self.end_s + 1e-9


def draw_fault(
    settings: FaultSettings,
    t: FloatArray,
    closest_approach_s: float,
    reports: IntruderReports,
    rng: np.random.Generator,
) -> Fault | None:
    """The run's fault (or None): kind, then start, then its length and offset."""
    u = float(rng.random())
    if u >= settings.probability:
        return None
    kinds = settings.kinds
    kind = kinds[min(int(u / settings.probability * len(kinds)), len(kinds) - 1)]
    first, last = float(t[0]), float(t[-1])
    start = float(
        rng.uniform(
            closest_approach_s - settings.earliest_lead_s,
            closest_approach_s - settings.latest_lead_s,
        )
    )
    start = min(max(start, first), last)
    if kind in ("outlier", "nan"):
        low, high = settings.outlier_reports if kind == "outlier" else settings.nan_reports
        count = int(rng.integers(low, high + 1))
        offset = (0.0, 0.0, 0.0)
        if kind == "outlier":
            heading = float(rng.uniform(0.0, 2 * math.pi))
            size = float(rng.uniform(*settings.outlier_offset_m))
            offset = (size * math.cos(heading), size * math.sin(heading), 0.0)
        chosen = np.flatnonzero(reports.delivered & (t >= start - 1e-9))[:count]
        if len(chosen) == 0:
            return Fault(kind, start, start, offset)
        return Fault(kind, float(t[chosen[0]]), float(t[chosen[-1]]), offset)
    span = {
        "track-lost": settings.track_lost_s,
        "frozen": settings.frozen_s,
        "solver": settings.solver_s,
        "predictor": settings.predictor_s,
    }[kind]
    return Fault(kind, start, min(start + float(rng.uniform(*span)), last))


def apply_fault(fault: Fault | None, reports: IntruderReports, t: FloatArray) -> IntruderReports:
    """The reports with a surveillance fault applied (unchanged for the others)."""
    if fault is None or fault.kind in ("solver", "predictor"):
        return reports
    window = (t >= fault.start_s - 1e-9) & (t <= fault.end_s + 1e-9)
    hit = window & reports.delivered
    position = reports.position.copy()
    delivered = reports.delivered.copy()
    if fault.kind == "track-lost":
        delivered[window] = False
        position[window] = np.nan
    elif fault.kind == "outlier":
        position[hit] += np.asarray(fault.offset_m)
    elif fault.kind == "nan":
        position[hit] = np.nan
    elif fault.kind == "frozen":
        before = np.flatnonzero(reports.delivered & (t < fault.start_s - 1e-9))
        source = before[-1] if len(before) else (np.flatnonzero(hit)[:1] if hit.any() else None)
        if source is not None:
            position[hit] = reports.position[source]
    return replace(reports, position=position, delivered=delivered)


class FailingPredictor(Wrapper):
    """A predictor whose forecasts are NaN while ``failing`` is set (the run sets it)."""

    def __init__(self, predictor: Predictor) -> None:
        self.inner = predictor
        self.failing = False
        """Return NaN forecasts now."""

    def forecast(self, history: FloatArray) -> Forecast:
        result = self.inner.forecast(history)
        if not self.failing:
            return result
        return Forecast(np.full_like(result.mean, np.nan), np.full_like(result.rmse, np.nan))


__all__ = [
    "FAULT_KINDS",
    "NO_FAULT",
    "FailingPredictor",
    "Fault",
    "FaultKind",
    "FaultSettings",
    "apply_fault",
    "draw_fault",
]
