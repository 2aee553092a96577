"""Manned aircraft types the generator flies, with their operating limits.

The numbers are the published figures of each type (pilot's operating
handbooks, type certificates) rounded to the safe side; the generator draws
entry speeds from ``cruise_kts`` and rejects any trajectory that leaves
[``stall_kts`` · 1.1, ``vne_kts``] or the load-factor envelope.

JSBSim 1.3.3's ``pa28`` and ``c310`` models do not trim out of the box
(their engines do not start through ``propulsion/set-running``); ``c182`` and
``J3Cub`` trim but the shared autopilot gains do not fly them within their
envelope (pitch oscillation, speed decay), nor ``DHC6`` through a dive
(load-factor overshoot at the push-over). The selectable types are those the
autopilot flies through all five classes.
"""

from __future__ import annotations

from dataclasses import dataclass

from muas.errors import MuasInputError


@dataclass(frozen=True)
class Airframe:
    """One JSBSim aircraft model and its envelope."""

    model: str
    """JSBSim model name (folder under ``aircraft/``)."""
    description: str
    cruise_kts: tuple[float, float]
    """Range of entry calibrated airspeeds drawn for a trajectory, knots."""
    stall_kts: float
    """Clean stall speed, knots calibrated."""
    vne_kts: float
    """Never-exceed speed, knots calibrated."""
    max_load_factor: float
    """Positive limit load factor, g."""
    min_load_factor: float
    """Negative limit load factor, g."""
    max_bank_deg: float
    """Steepest bank the autopilot commands, degrees."""
    max_roll_rate_dps: float
    """Highest roll rate the autopilot commands, degrees per second."""


AIRFRAMES: dict[str, Airframe] = {
    a.model: a
    for a in (
        Airframe("c172x", "Cessna 172 Skyhawk", (80, 105), 48, 163, 3.8, -1.52, 60, 45),
        Airframe("t6texan2", "Beechcraft T-6 Texan II", (140, 190), 80, 316, 7.0, -3.5, 75, 90),
    )
}


def airframe(model: str) -> Airframe:
    """The airframe called ``model``; :class:`MuasInputError` naming the choices otherwise."""
    try:
        return AIRFRAMES[model]
    except KeyError:
        raise MuasInputError(
            f"unknown aircraft {model!r} (choose from {', '.join(AIRFRAMES)})"
        ) from None
