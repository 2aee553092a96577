"""The UAV's nominal path: where it would be at each time without a conflict."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from muas.errors import MuasInputError
from muas.types import FloatArray


class NominalPath(Protocol):
    """Reference states [p, v] (K, 6) at times (K,) seconds."""

    def states(self, t: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class StraightPath:
    """Straight, constant-velocity flight from ``position`` at t = 0."""

    position: FloatArray
    velocity: FloatArray

    def states(self, t: FloatArray) -> FloatArray:
        t = np.asarray(t, dtype=float)
        p = np.asarray(self.position) + t[:, None] * np.asarray(self.velocity)
        return np.column_stack([p, np.tile(self.velocity, (len(t), 1))])


def state_at(path: NominalPath, t: float) -> FloatArray:
    """``path.states`` at one time ``t`` (s): [p, v] (6,). A straight path's is computed
    on the spot with the same arithmetic as its ``states`` (the loop asks for it every
    0.1 s step, and the array version's overhead was most of the nominal steps' tracking
    law); any other path answers through ``states``."""
    if type(path) is StraightPath:  # a subclass may answer ``states`` otherwise
        velocity = np.asarray(path.velocity, dtype=float)
        position = np.asarray(path.position) + float(t) * velocity
        return np.concatenate([position, velocity])
    result: FloatArray = path.states(np.array([t], dtype=float))[0]
    return result


@dataclass(frozen=True)
class WaypointRoute:
    """Waypoints (W, 3) flown at ``speed_mps`` in straight legs (the last leg continues)."""

    waypoints: FloatArray
    speed_mps: float

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or len(w) < 2:
            raise MuasInputError("a route needs at least two waypoints [x, y, z]")
        if not self.speed_mps > 0:
            raise MuasInputError(f"route speed must be > 0, got {self.speed_mps}")
        if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) < 1e-6):
            raise MuasInputError("a route has two identical consecutive waypoints")

    def states(self, t: FloatArray) -> FloatArray:
        w = np.asarray(self.waypoints, dtype=float)
        legs = np.diff(w, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        arrival = np.concatenate([[0.0], np.cumsum(lengths) / self.speed_mps])
        t = np.asarray(t, dtype=float)
        leg = np.clip(np.searchsorted(arrival, t, side="right") - 1, 0, len(legs) - 1)
        velocity = legs[leg] / lengths[leg, None] * self.speed_mps
        position = w[leg] + velocity * (t - arrival[leg])[:, None]
        return np.column_stack([position, velocity])
