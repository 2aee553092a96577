"""What the UAV's surveillance sees of the intruder: the paper's white noise or ADS-B.

A sensor turns the intruder's true positions at the control steps (T+1, 3)
into :class:`IntruderReports`: per step, whether a report arrives, its position
and its age (how long ago it was valid). The UAV's own navigation is not a
sensor here: it stays the run's 10 Hz white noise σ whichever the intruder's
sensor is.

* :class:`WhiteSensor` (``--sensor white``, the paper's): a measurement at every
  0.1 s step, N(0, σ²) per axis with σ the run's noise level, no latency.
* :class:`AdsbSensor` (``--sensor adsb``): one report per ``report_period_s``
  (1 s, phase drawn per encounter), valid at its own time and delivered
  ``latency_s`` later (drawn per encounter, uniform in [0.5, 1.5] s; arrival at
  the next control step); reports dropped independently (5 %) and in bursts
  (a burst starts at a report with probability 0.5 % and drops 3–10 reports in
  a row); position error a first-order Gauss–Markov process per axis
  (time constant 60 s), horizontal σ from the NACp's 95 % bound
  (EPU / 2.448 per axis: the 95 % radius of a circular Gaussian), vertical σ
  from the geometric vertical accuracy's 95 % bound (GVA 2: 45 m, /1.96).

Every random number comes from the generator the run gives (spawned from the
run's seed), and the reports depend only on the intruder's true path, which
no method changes: every method meets the same sensor realisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.signal import lfilter

from muas.errors import MuasInputError
from muas.safety.tracking import CHI2_GATE_3DOF
from muas.types import FloatArray

NACP_EPU_M = {11: 3.0, 10: 10.0, 9: 30.0, 8: 92.6, 7: 185.2, 6: 555.6, 5: 926.0}
"""Estimated position uncertainty (95 % horizontal radius, metres) of each NACp
category (DO-260B; NACp 8: EPU < 0.05 NM)."""
RAYLEIGH_95 = math.sqrt(-2.0 * math.log(0.05))
"""The 95 % radius of a circular Gaussian in units of its per-axis σ (2.448)."""
GAUSSIAN_95 = 1.959964
"""The two-sided 95 % bound of a Gaussian in units of its σ."""
SENSOR_NAMES = ("white", "adsb")


@dataclass(frozen=True)
class WhiteSensor:
    """The paper's: N(0, σ²) per axis at every control step, σ the run's noise level."""

    name: Literal["white"] = "white"
    """The sensor's name (``--sensor white``)."""
    innovation_gate: float | None = None
    """The intruder tracker's chi-square gate with this sensor: none (the paper's)."""


@dataclass(frozen=True)
class AdsbSensor:
    """ADS-B reports of the intruder (module docstring); the defaults are ``--sensor adsb``."""

    name: Literal["adsb"] = "adsb"
    """The sensor's name (``--sensor adsb``)."""
    report_period_s: float = 1.0
    """Time between the reports' times of validity, s (ADS-B position: about 1 Hz here)."""
    latency_min_s: float = 0.5
    """Shortest latency (report valid → delivered), s; drawn per encounter, uniform."""
    latency_max_s: float = 1.5
    """Longest latency, s."""
    dropout_probability: float = 0.05
    """Probability that a single report is lost (independently of the others)."""
    burst_probability: float = 0.005
    """Probability that a burst of lost reports starts at a report."""
    burst_min_reports: int = 3
    """Shortest burst, reports (lost in a row, the first included)."""
    burst_max_reports: int = 10
    """Longest burst, reports (uniform between the two)."""
    nacp: int = 8
    """Navigation accuracy category for position: horizontal σ = EPU(NACp) / 2.448 per
    axis (NACp 8: EPU < 92.6 m, σ = 37.8 m; the category's bound, not a typical fix)."""
    vertical_95_m: float = 45.0
    """95 % bound of the geometric-altitude error (GVA 2: ≤ 45 m), m; σ = bound / 1.96."""
    correlation_time_s: float = 60.0
    """Time constant τ of the first-order Gauss–Markov error per axis, s."""
    innovation_gate: float | None = CHI2_GATE_3DOF
    """The intruder tracker's chi-square gate (3 dof) with this sensor."""

    def __post_init__(self) -> None:
        if self.nacp not in NACP_EPU_M:
            raise MuasInputError(
                f"ADS-B NACp must be one of {sorted(NACP_EPU_M)}, got {self.nacp!r}"
            )
        if not self.report_period_s > 0:
            raise MuasInputError(f"report period must be > 0 s, got {self.report_period_s}")
        if not 0 <= self.latency_min_s <= self.latency_max_s:
            raise MuasInputError(
                f"latency must satisfy 0 <= min <= max, got {self.latency_min_s}, "
                f"{self.latency_max_s}"
            )
        for name in ("dropout_probability", "burst_probability"):
            if not 0 <= getattr(self, name) < 1:
                raise MuasInputError(f"ADS-B {name} must be in [0, 1), got {getattr(self, name)}")
        if not 1 <= self.burst_min_reports <= self.burst_max_reports:
            raise MuasInputError(
                f"burst length must satisfy 1 <= min <= max, got {self.burst_min_reports}, "
                f"{self.burst_max_reports}"
            )
        if not (self.vertical_95_m > 0 and self.correlation_time_s > 0):
            raise MuasInputError("ADS-B vertical bound and correlation time must be > 0")

    @property
    def horizontal_sigma_m(self) -> float:
        """Per-axis σ of the horizontal position error, m."""
        return NACP_EPU_M[self.nacp] / RAYLEIGH_95

    @property
    def vertical_sigma_m(self) -> float:
        """σ of the vertical position error, m."""
        return self.vertical_95_m / GAUSSIAN_95

    @property
    def sigmas_m(self) -> tuple[float, float, float]:
        """Per-axis σ (x, y, z), m: the intruder tracker's R."""
        h = self.horizontal_sigma_m
        return (h, h, self.vertical_sigma_m)

    @property
    def expected_dropout_share(self) -> float:
        """The long-run share of lost reports: at a report outside a burst, a burst of mean
        length B̄ starts with probability b, else the report is lost with probability d;
        share = (b B̄ + (1 − b) d) / (b B̄ + 1 − b)."""
        b, d = self.burst_probability, self.dropout_probability
        mean_burst = (self.burst_min_reports + self.burst_max_reports) / 2
        return (b * mean_burst + (1 - b) * d) / (b * mean_burst + 1 - b)


Sensor = WhiteSensor | AdsbSensor


def sensor_from_name(name: str) -> Sensor:
    """``white`` or ``adsb`` (its default settings); anything else is refused."""
    if name == "white":
        return WhiteSensor()
    if name == "adsb":
        return AdsbSensor()
    raise MuasInputError(f"unknown --sensor {name!r} (choose from {', '.join(SENSOR_NAMES)})")


@dataclass(frozen=True)
class IntruderReports:
    """What reaches the monitor of the intruder at each control step (T+1 of them)."""

    position: FloatArray
    """(T+1, 3) reported position, m (NaN where nothing arrives)."""
    age_s: FloatArray
    """(T+1,) how long before the step the report was valid, s (0 for white noise)."""
    delivered: np.ndarray
    """(T+1,) bool: a report arrives at this step."""
    due: np.ndarray
    """(T+1,) bool: a report was due at this step (delivered or lost)."""
    latency_s: float
    """This encounter's latency, s."""


def gauss_markov(
    steps: int, step_s: float, sigmas: tuple[float, ...], tau_s: float, rng: np.random.Generator
) -> FloatArray:
    """A stationary first-order Gauss–Markov sequence (steps, len(sigmas)):
    e_{k+1} = φ e_k + σ √(1 − φ²) w_k with φ = exp(−step/τ), e_0 ~ N(0, σ²); its
    autocorrelation at lag τ is e⁻¹."""
    sigma = np.asarray(sigmas, dtype=float)
    phi = math.exp(-step_s / tau_s)
    white = rng.standard_normal((max(steps, 0), len(sigma)))
    if steps <= 0:
        return white
    drive = white * (sigma * math.sqrt(1.0 - phi * phi))
    drive[0] = white[0] * sigma
    result: FloatArray = lfilter([1.0], [1.0, -phi], drive, axis=0)
    return result


def dropout_mask(count: int, sensor: AdsbSensor, rng: np.random.Generator) -> np.ndarray:
    """(count,) bool: which reports are lost (single dropouts and bursts)."""
    starts = rng.random(count) < sensor.burst_probability
    singles = rng.random(count) < sensor.dropout_probability
    lengths = rng.integers(sensor.burst_min_reports, sensor.burst_max_reports + 1, count)
    lost = np.zeros(count, dtype=bool)
    remaining = 0
    for k in range(count):
        if remaining == 0 and starts[k]:
            remaining = int(lengths[k])
        if remaining > 0:
            lost[k] = True
            remaining -= 1
        else:
            lost[k] = bool(singles[k])
    return lost


def white_reports(intruder: FloatArray, noise: FloatArray) -> IntruderReports:
    """The paper's measurements: the true positions (T+1, 3) plus the run's noise (T+1, 3)."""
    steps = len(intruder)
    every = np.ones(steps, dtype=bool)
    return IntruderReports(intruder + noise, np.zeros(steps), every, every.copy(), 0.0)


def adsb_reports(
    sensor: AdsbSensor, t: FloatArray, intruder: FloatArray, rng: np.random.Generator
) -> IntruderReports:
    """ADS-B reports of the intruder's true positions ``intruder`` (T+1, 3) at ``t`` (T+1,).

    Draws, in this order: the latency, the phase of the reports, their Gauss–Markov
    error, the lost reports. A report valid at time v arrives at the first control step
    at or after v + latency; its age is that step's time minus v."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.1
    if sensor.report_period_s < dt - 1e-9:
        raise MuasInputError(
            f"ADS-B report period {sensor.report_period_s} s is shorter than the control "
            f"step {dt} s"
        )
    latency = float(rng.uniform(sensor.latency_min_s, sensor.latency_max_s))
    phase = float(rng.uniform(0.0, sensor.report_period_s))
    last = float(t[-1]) - latency
    count = max(math.floor((last - phase) / sensor.report_period_s + 1e-9) + 1, 0)
    valid = phase + sensor.report_period_s * np.arange(count)
    error = gauss_markov(
        count, sensor.report_period_s, sensor.sigmas_m, sensor.correlation_time_s, rng
    )
    lost = dropout_mask(count, sensor, rng)
    truth = np.column_stack([np.interp(valid, t, intruder[:, i]) for i in range(3)])
    arrival = np.minimum(np.ceil((valid + latency - t[0]) / dt - 1e-9).astype(int), len(t) - 1)
    steps = len(t)
    position = np.full((steps, 3), np.nan)
    age = np.zeros(steps)
    delivered = np.zeros(steps, dtype=bool)
    due = np.zeros(steps, dtype=bool)
    due[arrival] = True
    kept = arrival[~lost]
    position[kept] = (truth + error)[~lost]
    age[kept] = t[kept] - valid[~lost]
    delivered[kept] = True
    return IntruderReports(position, age, delivered, due, latency)


def intruder_reports(
    sensor: Sensor,
    t: FloatArray,
    intruder: FloatArray,
    white_noise: FloatArray,
    rng: np.random.Generator,
) -> IntruderReports:
    """The intruder's reports under ``sensor``; ``white_noise`` (T+1, 3) is the run's
    measurement noise of the intruder (used by the white sensor only)."""
    if isinstance(sensor, AdsbSensor):
        return adsb_reports(sensor, t, intruder, rng)
    return white_reports(intruder, white_noise)


__all__ = [
    "NACP_EPU_M",
    "SENSOR_NAMES",
    "AdsbSensor",
    "IntruderReports",
    "Sensor",
    "WhiteSensor",
    "adsb_reports",
    "dropout_mask",
    "gauss_markov",
    "intruder_reports",
    "sensor_from_name",
    "white_reports",
]
