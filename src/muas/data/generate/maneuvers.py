"""The five maneuver classes of the paper (§3.1.1), as autopilot schedules.

Each class draws its parameters from a seeded generator, turns time and
aircraft state into autopilot commands, and checks afterwards that the
maneuver really happened. Ranges (every class also draws entry speed from
the airframe's cruise range, altitude 2 500–7 500 ft and heading 0–360°):

``level``
    Straight and level with mild changes: one speed change of ±(3–12) kt at
    10–40 s, one heading change of ±(2–10)° at 5–45 s, one altitude change
    of ±(0–30) m. Bank stays under 20°, altitude within 80 m. Speeds are the
    cruise range; the path is nearly straight.
``circling``
    A steady turn from 2–8 s to the end at 20–45° bank (capped by the
    airframe), either direction. Turn rate g·tan(φ)/V: at 100 kt and 30°
    about 6°/s (radius ≈ 470 m), so 60 s turn through 180–600°. Checked: the
    heading turns through at least 70 % of the commanded angle and ≥ 90°.
``s_turn``
    Alternating turns at 20–45° bank, first reversal at 2–6 s, half period
    8–18 s, each segment's length jittered ±20 %. Checked: at least two
    reversals of the turn direction.
``dive``
    Level entry for 3–10 s, then a dive at a flight-path angle of −8 to −25°
    (−35° for aerobatic types) with the throttle at 0.1–0.4, until the speed
    reaches entry +15–40 kt (at most 92 % of Vne) or 5–15 s have passed; then
    a pull-up at 2.0–3.5 g (at most 75 % of the limit load) to level flight,
    and altitude hold. Altitude drops 85–230 m (10th–90th percentile). Checked: ≥ 60 m lost, the
    pitch reached the dive angle within 4°, load factor ≥ 1.5 g in the pull.
``roll``
    Rapid bank reversals (GA types are not cleared for full aileron rolls):
    2–5 reversals between ±(45–75)° bank (capped by the airframe) at
    60–100 % of the airframe's roll rate, holding each bank 0.5–3 s, starting
    at 3–15 s; then wings level on the current heading. Checked: the bank
    reached 80 % of the amplitude on alternating sides as often as commanded.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from muas.data.generate.aircraft import Airframe
from muas.data.generate.autopilot import AircraftState, Command
from muas.data.units import FOOT_M, KNOT_MPS


@dataclass(frozen=True)
class Entry:
    """Trimmed state the trajectory starts from."""

    speed_mps: float
    altitude_m: float
    heading_rad: float


@dataclass(frozen=True)
class FlightHistory:
    """Recorded arrays of one flight at the control rate, for the checks."""

    t: NDArray[np.float64]
    bank_rad: NDArray[np.float64]
    pitch_rad: NDArray[np.float64]
    heading_rad: NDArray[np.float64]
    """Unwrapped (continuous) heading."""
    altitude_m: NDArray[np.float64]
    airspeed_mps: NDArray[np.float64]
    load_factor: NDArray[np.float64]


class Maneuver(ABC):
    """A maneuver class: parameters, commands, and a check that it happened."""

    name: ClassVar[str]

    def __init__(self, params: Mapping[str, float], entry: Entry, airframe: Airframe) -> None:
        self.params = dict(params)
        self.entry = entry
        self.airframe = airframe

    @classmethod
    @abstractmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        """Random parameters for one trajectory."""

    @abstractmethod
    def command(self, t: float, state: AircraftState) -> Command:
        """Autopilot command at time ``t`` (s since the start)."""

    @abstractmethod
    def check(self, history: FlightHistory) -> str | None:
        """``None`` if the maneuver happened, else why not."""

    def level(self, altitude_m: float | None = None, heading: float | None = None) -> Command:
        """Straight and level at entry speed."""
        return Command(
            heading_rad=self.entry.heading_rad if heading is None else heading,
            altitude_m=self.entry.altitude_m if altitude_m is None else altitude_m,
            speed_mps=self.entry.speed_mps,
        )


class Level(Maneuver):
    name = "level"

    @classmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        return {
            "speed_change_kts": float(rng.choice([-1, 1]) * rng.uniform(3, 12)),
            "speed_change_s": float(rng.uniform(10, min(40, duration_s * 0.7))),
            "heading_change_deg": float(rng.choice([-1, 1]) * rng.uniform(2, 10)),
            "heading_change_s": float(rng.uniform(5, min(45, duration_s * 0.75))),
            "altitude_change_m": float(rng.uniform(-30, 30)),
            "altitude_change_s": float(rng.uniform(5, min(45, duration_s * 0.75))),
        }

    def command(self, t: float, state: AircraftState) -> Command:
        p = self.params
        heading = self.entry.heading_rad + (
            math.radians(p["heading_change_deg"]) if t >= p["heading_change_s"] else 0.0
        )
        altitude = self.entry.altitude_m + (
            p["altitude_change_m"] if t >= p["altitude_change_s"] else 0.0
        )
        command = self.level(altitude, heading)
        if t >= p["speed_change_s"]:
            command.speed_mps = self.entry.speed_mps + p["speed_change_kts"] * KNOT_MPS
        return command

    def check(self, history: FlightHistory) -> str | None:
        if np.abs(history.bank_rad).max() > math.radians(20):
            return "level: bank above 20°"
        if np.ptp(history.altitude_m) > 80:
            return "level: altitude varied more than 80 m"
        return None


class Circling(Maneuver):
    name = "circling"

    @classmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        return {
            "start_s": float(rng.uniform(2, 8)),
            "bank_deg": float(
                rng.choice([-1, 1]) * rng.uniform(20, min(45, airframe.max_bank_deg))
            ),
        }

    def command(self, t: float, state: AircraftState) -> Command:
        command = self.level()
        if t >= self.params["start_s"]:
            command.bank_rad = math.radians(self.params["bank_deg"])
        return command

    def check(self, history: FlightHistory) -> str | None:
        bank = math.radians(abs(self.params["bank_deg"]))
        turning = history.t >= self.params["start_s"]
        rate = 9.80665 * math.tan(bank) / self.entry.speed_mps
        expected = rate * float(np.ptp(history.t[turning]))
        turned = abs(history.heading_rad[-1] - history.heading_rad[turning][0])
        if turned < max(0.7 * expected, math.pi / 2):
            return (
                f"circling: turned {math.degrees(turned):.0f}° of {math.degrees(expected):.0f}° "
                "commanded"
            )
        return None


class STurn(Maneuver):
    name = "s_turn"

    @classmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        params = {
            "bank_deg": float(rng.uniform(20, min(45, airframe.max_bank_deg))),
            "direction": float(rng.choice([-1, 1])),
            "first_s": float(rng.uniform(2, 6)),
        }
        half_period = rng.uniform(8, 18)
        t, k = params["first_s"], 0
        while t < duration_s and k < 20:
            t += half_period * rng.uniform(0.8, 1.2)
            params[f"reversal_{k}_s"] = float(t)
            k += 1
        return params

    def __init__(self, params: Mapping[str, float], entry: Entry, airframe: Airframe) -> None:
        super().__init__(params, entry, airframe)
        self._reversals = sorted(v for k, v in self.params.items() if k.startswith("reversal_"))

    def command(self, t: float, state: AircraftState) -> Command:
        command = self.level()
        if t >= self.params["first_s"]:
            flips = sum(1 for r in self._reversals if t >= r)
            sign = self.params["direction"] * (-1.0) ** flips
            command.bank_rad = sign * math.radians(self.params["bank_deg"])
        return command

    def check(self, history: FlightHistory) -> str | None:
        bank = history.bank_rad
        threshold = 0.6 * math.radians(self.params["bank_deg"])
        sides = np.sign(bank[np.abs(bank) > threshold])
        reversals = int(np.count_nonzero(np.diff(sides)))
        if reversals < 2:
            return f"s_turn: {reversals} turn reversals, at least 2 needed"
        return None


class Dive(Maneuver):
    name = "dive"

    @classmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        steepest = 35.0 if airframe.max_load_factor >= 6 else 25.0
        max_load = min(3.5, 0.75 * airframe.max_load_factor)
        return {
            "entry_s": float(rng.uniform(3, 10)),
            "dive_deg": float(-rng.uniform(8, steepest)),
            "throttle": float(rng.uniform(0.1, 0.4)),
            "speed_gain_kts": float(rng.uniform(15, 40)),
            "max_dive_s": float(rng.uniform(5, 15)),
            "pull_up_g": float(rng.uniform(2.0, max(2.0, max_load))),
        }

    def __init__(self, params: Mapping[str, float], entry: Entry, airframe: Airframe) -> None:
        super().__init__(params, entry, airframe)
        self._phase = "entry"
        self._dive_start = 0.0
        self._level_altitude = entry.altitude_m

    def command(self, t: float, state: AircraftState) -> Command:
        p = self.params
        if self._phase == "entry" and t >= p["entry_s"]:
            self._phase, self._dive_start = "dive", t
        if self._phase == "dive":
            pull_speed = min(
                self.entry.speed_mps + p["speed_gain_kts"] * KNOT_MPS,
                0.92 * self.airframe.vne_kts * KNOT_MPS,
            )
            if state.airspeed_mps >= pull_speed or t - self._dive_start >= p["max_dive_s"]:
                self._phase = "pull"
        if self._phase == "pull" and state.climb_rate_mps >= 0.0:
            self._phase, self._level_altitude = "recover", state.altitude_m
        if self._phase == "dive":
            return Command(
                heading_rad=self.entry.heading_rad,
                vertical="pitch",
                pitch_rad=math.radians(p["dive_deg"]),
                throttle=p["throttle"],
            )
        if self._phase == "pull":
            return Command(
                heading_rad=self.entry.heading_rad,
                vertical="load",
                load_factor=p["pull_up_g"],
                throttle=p["throttle"],
            )
        return self.level(self._level_altitude)

    def check(self, history: FlightHistory) -> str | None:
        lost = self.entry.altitude_m - float(history.altitude_m.min())
        if lost < 60:
            return f"dive: lost {lost:.0f} m, at least 60 m needed"
        if math.degrees(history.pitch_rad.min()) > self.params["dive_deg"] + 4:
            return "dive: pitch did not reach the dive angle"
        if history.load_factor.max() < 1.5:
            return "dive: no pull-up above 1.5 g"
        return None


class Roll(Maneuver):
    name = "roll"

    @classmethod
    def draw(
        cls, rng: np.random.Generator, airframe: Airframe, duration_s: float
    ) -> dict[str, float]:
        return {
            "start_s": float(rng.uniform(3, 15)),
            "bank_deg": float(rng.uniform(45, max(45.0, min(75.0, airframe.max_bank_deg)))),
            "roll_rate_dps": float(rng.uniform(0.6, 1.0) * airframe.max_roll_rate_dps),
            "hold_s": float(rng.uniform(0.5, 3.0)),
            "reversals": float(rng.integers(2, 6)),
            "direction": float(rng.choice([-1, 1])),
        }

    def command(self, t: float, state: AircraftState) -> Command:
        p = self.params
        command = self.level()
        command.heading_rad = state.heading_rad  # after the reversals: wings level, no turn back
        elapsed = t - p["start_s"]
        if elapsed < 0:
            command.heading_rad = self.entry.heading_rad
            return command
        swing = 2 * p["bank_deg"] / p["roll_rate_dps"] + p["hold_s"]
        index = int(elapsed // swing)
        if index <= int(p["reversals"]):
            sign = p["direction"] * (-1.0) ** index
            command.bank_rad = sign * math.radians(p["bank_deg"])
            command.roll_rate_rps = math.radians(p["roll_rate_dps"])
        else:
            command.bank_rad = 0.0
        return command

    def check(self, history: FlightHistory) -> str | None:
        threshold = 0.8 * math.radians(self.params["bank_deg"])
        bank = history.bank_rad
        sides = np.sign(bank[np.abs(bank) > threshold])
        swings = 1 + int(np.count_nonzero(np.diff(sides))) if sides.size else 0
        needed = int(self.params["reversals"])
        if swings < needed:
            return f"roll: {swings} banks past 80 % on alternating sides, {needed} commanded"
        return None


MANEUVERS: dict[str, type[Maneuver]] = {m.name: m for m in (Level, Circling, STurn, Dive, Roll)}
"""Maneuver classes by name, in the paper's order of Table 2's rows (reordered)."""


def draw_entry(rng: np.random.Generator, airframe: Airframe) -> Entry:
    """Random trimmed entry: speed in the cruise range, 2 500–7 500 ft, any heading."""
    low, high = airframe.cruise_kts
    return Entry(
        speed_mps=float(rng.uniform(low, high)) * KNOT_MPS,
        altitude_m=float(rng.uniform(2_500, 7_500)) * FOOT_M,
        heading_rad=float(rng.uniform(0, 2 * math.pi)),
    )
