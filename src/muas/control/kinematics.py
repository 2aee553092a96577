"""Kinematic motion of an intruder: constant velocity or a steady coordinated turn.

Used wherever a manned aircraft's motion is extrapolated from a state (the
safety loop's short-term prediction for the controller, the encounter
suites' steady-turn intruders, scenario files), and by the controller's own
test bench (:mod:`muas.control.scenarios`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muas.types import FloatArray


@dataclass(frozen=True)
class KinematicIntruder:
    """Constant velocity, or a steady turn at ``turn_rate_dps`` (+ left) about the vertical."""

    position: FloatArray
    """(3,) metres at t = 0."""
    velocity: FloatArray
    """(3,) m/s at t = 0; z is kept as the climb rate."""
    turn_rate_dps: float = 0.0

    def positions(self, t: FloatArray) -> FloatArray:
        """(len(t), 3) positions at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        p0, v = np.asarray(self.position, float), np.asarray(self.velocity, float)
        omega = math.radians(self.turn_rate_dps)
        if abs(omega) < 1e-6:  # rad/s: straight within float precision
            straight: FloatArray = p0 + t[:, None] * v
            return straight
        c, s = np.cos(omega * t), np.sin(omega * t)
        # ∫ R(ωτ) v_h dτ for the horizontal part.
        dx = (v[0] * s - v[1] * (1 - c)) / omega
        dy = (v[1] * s + v[0] * (1 - c)) / omega
        turning: FloatArray = p0 + np.column_stack([dx, dy, v[2] * t])
        return turning
