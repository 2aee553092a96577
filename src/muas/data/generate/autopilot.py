"""A small autopilot for JSBSim general-aviation models.

Cascaded loops, all in SI inside (rad, rad/s, m, m/s):

- lateral: bank command (rate-limited to the airframe's roll rate) or a
  heading hold that commands bank -> roll-rate command -> aileron (PI);
- longitudinal: altitude hold (-> vertical-speed command -> pitch command),
  pitch hold, or load-factor command -> pitch-rate command -> elevator (PI),
  with the kinematic pitch rate of a level turn fed forward;
- speed: PI on calibrated airspeed -> throttle, or a fixed throttle;
- rudder: sideslip to zero (turn coordination).

Surface gains are scheduled with dynamic pressure so that one set of gains
flies types from the J-3 Cub to the T-6. Scalar Python arithmetic on
purpose: this runs at 30 Hz inside JSBSim's loop, where numpy calls on
scalars would cost more than the flight model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from muas.data.generate.aircraft import Airframe
from muas.data.units import STANDARD_GRAVITY_MPS2

VerticalMode = Literal["altitude", "pitch", "load"]


def _clip(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def wrap_angle(angle_rad: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


@dataclass
class Command:
    """What the maneuver asks of the autopilot at one control step."""

    bank_rad: float | None = None
    """Bank target; ``None`` holds ``heading_rad`` instead."""
    heading_rad: float = 0.0
    """Heading target when ``bank_rad`` is ``None`` (true, from north, clockwise)."""
    vertical: VerticalMode = "altitude"
    altitude_m: float = 0.0
    pitch_rad: float = 0.0
    load_factor: float = 1.0
    speed_mps: float = 50.0
    """Calibrated airspeed target."""
    throttle: float | None = None
    """Fixed throttle in [0, 1]; ``None`` holds ``speed_mps``."""
    roll_rate_rps: float | None = None
    """Roll-rate limit for this command; ``None`` takes the airframe's."""


@dataclass(frozen=True)
class AircraftState:
    """What the autopilot reads each step (SI, body rates in rad/s)."""

    bank_rad: float
    pitch_rad: float
    heading_rad: float
    roll_rate_rps: float
    pitch_rate_rps: float
    altitude_m: float
    climb_rate_mps: float
    airspeed_mps: float
    """Calibrated airspeed."""
    true_airspeed_mps: float
    sideslip_rad: float
    dynamic_pressure_pa: float
    load_factor: float


@dataclass(frozen=True)
class Controls:
    """Normalised surface and throttle commands for JSBSim."""

    aileron: float
    elevator: float
    rudder: float
    throttle: float


@dataclass(frozen=True)
class AutopilotGains:
    """Loop gains; the defaults fly every airframe in :mod:`aircraft`."""

    roll_rate_per_bank_error: float = 2.5
    """Roll-rate command per radian of bank error, 1/s."""
    aileron_per_roll_rate: float = 0.35
    aileron_integral: float = 0.25
    bank_per_heading_error: float = 1.2
    max_heading_hold_bank_rad: float = math.radians(25)
    climb_per_altitude_error: float = 0.25
    """Vertical-speed command per metre of altitude error, 1/s."""
    max_climb_mps: float = 6.0
    pitch_per_climb_error: float = 0.03
    """Pitch command per m/s of vertical-speed error, rad s/m."""
    pitch_integral_per_climb_error: float = 0.015
    pitch_rate_per_pitch_error: float = 1.2
    max_pitch_rate_rps: float = math.radians(15)
    elevator_per_pitch_rate: float = 2.0
    elevator_integral: float = 2.0
    throttle_per_speed_error: float = 0.06
    throttle_integral: float = 0.02
    rudder_per_sideslip: float = 2.0
    load_margin: float = 0.8
    """Pitch-rate commands keep the load factor within this share of the airframe's limits."""
    reference_dynamic_pressure_pa: float = 1600.0
    """Dynamic pressure at which the surface gains hold (about 100 kt at 1 km)."""


class Autopilot:
    """Stateful controller: call :meth:`update` once per control step."""

    def __init__(
        self,
        airframe: Airframe,
        trim_pitch_rad: float,
        trim_throttle: float,
        gains: AutopilotGains | None = None,
    ) -> None:
        self.airframe = airframe
        self.gains = gains or AutopilotGains()
        self.trim_pitch_rad = trim_pitch_rad
        self.trim_throttle = trim_throttle
        self._bank_command = 0.0
        self._aileron_integral = 0.0
        self._climb_integral = 0.0
        self._elevator_integral = 0.0
        self._throttle_integral = 0.0
        self._started = False

    def update(self, state: AircraftState, command: Command, dt_s: float) -> Controls:
        """Controls for the next ``dt_s`` seconds."""
        g = self.gains
        if not self._started:
            self._bank_command = state.bank_rad
            self._started = True
        surface_gain = _clip(
            g.reference_dynamic_pressure_pa / max(state.dynamic_pressure_pa, 1.0), 0.25, 3.0
        )
        aileron = self._lateral(state, command, dt_s, surface_gain)
        elevator = self._longitudinal(state, command, dt_s, surface_gain)
        throttle = self._throttle(state, command, dt_s)
        rudder = _clip(g.rudder_per_sideslip * surface_gain * state.sideslip_rad, -1.0, 1.0)
        return Controls(aileron, elevator, rudder, throttle)

    def _lateral(self, s: AircraftState, c: Command, dt: float, gain: float) -> float:
        g = self.gains
        max_bank = math.radians(self.airframe.max_bank_deg)
        if c.bank_rad is None:
            target = _clip(
                g.bank_per_heading_error * wrap_angle(c.heading_rad - s.heading_rad),
                -g.max_heading_hold_bank_rad,
                g.max_heading_hold_bank_rad,
            )
        else:
            target = _clip(c.bank_rad, -max_bank, max_bank)
        max_rate = (
            c.roll_rate_rps
            if c.roll_rate_rps is not None
            else math.radians(self.airframe.max_roll_rate_dps)
        )
        step = _clip(target - self._bank_command, -max_rate * dt, max_rate * dt)
        self._bank_command += step
        rate_command = step / dt + g.roll_rate_per_bank_error * (self._bank_command - s.bank_rad)
        error = rate_command - s.roll_rate_rps
        self._aileron_integral = _clip(self._aileron_integral + error * dt, -1.0, 1.0)
        return _clip(
            gain * (g.aileron_per_roll_rate * error + g.aileron_integral * self._aileron_integral),
            -1.0,
            1.0,
        )

    def _longitudinal(self, s: AircraftState, c: Command, dt: float, gain: float) -> float:
        g = self.gains
        speed = max(s.true_airspeed_mps, 10.0)
        # Pitch rate of a coordinated level turn at this bank: (g / V) sin(phi) tan(phi).
        cos_bank = max(math.cos(s.bank_rad), 0.2)
        turn_pitch_rate = STANDARD_GRAVITY_MPS2 / speed * math.sin(s.bank_rad) ** 2 / cos_bank
        if c.vertical == "load":
            # Pitch rate that gives load factor n on a path of angle gamma ~ pitch.
            normal = c.load_factor - math.cos(s.pitch_rad) * math.cos(s.bank_rad)
            pitch_rate = STANDARD_GRAVITY_MPS2 * normal / speed
        else:
            if c.vertical == "altitude":
                climb = _clip(
                    g.climb_per_altitude_error * (c.altitude_m - s.altitude_m),
                    -g.max_climb_mps,
                    g.max_climb_mps,
                )
                error = climb - s.climb_rate_mps
                self._climb_integral = _clip(self._climb_integral + error * dt, -15.0, 15.0)
                pitch = (
                    self.trim_pitch_rad
                    + g.pitch_per_climb_error * error
                    + g.pitch_integral_per_climb_error * self._climb_integral
                )
            else:
                pitch = c.pitch_rad
            pitch_rate = turn_pitch_rate + _clip(
                g.pitch_rate_per_pitch_error * (pitch - s.pitch_rad),
                -g.max_pitch_rate_rps,
                g.max_pitch_rate_rps,
            )
        # Load limiter: the normal load factor is about cos(theta) cos(phi) + V q / g.
        level_load = math.cos(s.pitch_rad) * math.cos(s.bank_rad)
        pitch_rate = _clip(
            pitch_rate,
            STANDARD_GRAVITY_MPS2
            * (g.load_margin * self.airframe.min_load_factor - level_load)
            / speed,
            STANDARD_GRAVITY_MPS2
            * (g.load_margin * self.airframe.max_load_factor - level_load)
            / speed,
        )
        error = pitch_rate - s.pitch_rate_rps
        self._elevator_integral = _clip(self._elevator_integral + error * dt, -0.5, 0.5)
        # JSBSim: positive elevator command is nose down.
        return _clip(
            -gain
            * (g.elevator_per_pitch_rate * error + g.elevator_integral * self._elevator_integral),
            -1.0,
            1.0,
        )

    def _throttle(self, s: AircraftState, c: Command, dt: float) -> float:
        g = self.gains
        if c.throttle is not None:
            return _clip(c.throttle, 0.0, 1.0)
        error = c.speed_mps - s.airspeed_mps
        self._throttle_integral = _clip(self._throttle_integral + error * dt, -30.0, 30.0)
        return _clip(
            self.trim_throttle
            + g.throttle_per_speed_error * error
            + g.throttle_integral * self._throttle_integral,
            0.0,
            1.0,
        )
