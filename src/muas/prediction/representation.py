"""Input representations for the networks, and the Min–Max scaler of the first.

``absolute`` (the paper): positions Min–Max scaled to [0, 1] per axis with
bounds fitted on the training split (:class:`MinMaxScaler`). A network on it
must learn every place and heading it may meet; outside the training box it
extrapolates. Its outputs are future positions on the same scale.

``track`` (translation- and heading-invariant): the inputs are displacements
between consecutive samples, rotated about the vertical into a frame whose x
axis is the history's least-squares ground track, and divided by per-axis
scales fitted on training displacements. The outputs are future positions
relative to the last history sample, in that frame and on those scales. A
translated and rotated history gives the translated and rotated forecast,
exactly.

``speed`` (also speed-invariant): as ``track``, but every window's
displacements are divided by its own ground speed per step (the history's
least-squares ground velocity, at least 0.5 m per step), so a coordinated
turn of one rate looks the same to the network at 25, 60 or 130 m/s; the
speed itself is a fourth input channel, log-scaled and standardised on the
training split (gliders, GA and airliners behave differently). A history
scaled by c about its last sample gives the forecast scaled by c (the fourth
channel aside), exactly.

``ctr-residual`` (the network corrects a physical forecast): the inputs of
``speed``; the outputs are the differences between the future and the
constant-turn-rate forecast (:class:`muas.prediction.kinematic.ConstantTurnRate`)
from the same history, in the same frame and units. A network that outputs
zero is CTR exactly, so the network only has to learn where real flight
departs from a steady turn (CTR is the strongest baseline on real ADS-B).

In all of them, output k is the position k steps ahead, so one network shape serves
one-step (k = 1 only) and direct (all H at once) outputs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal, Protocol

import numpy as np

from muas.errors import MuasInputError
from muas.prediction.kinematic import ConstantTurnRate
from muas.types import FloatArray

RepresentationName = Literal["absolute", "track", "speed", "ctr-residual"]
REPRESENTATIONS: tuple[RepresentationName, ...] = ("absolute", "track", "speed", "ctr-residual")


@dataclass(frozen=True)
class MinMaxScaler:
    """Per-axis Min–Max scaling to [0, 1] (the paper's preprocessing, §3.1.1)."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    @classmethod
    def fit(cls, values: FloatArray) -> MinMaxScaler:
        """Fit on ``values`` of shape (..., 3): training data only."""
        flat = np.asarray(values, dtype=float).reshape(-1, 3)
        if flat.size == 0:
            raise MuasInputError("cannot fit a scaler on no data")
        low, high = flat.min(axis=0), flat.max(axis=0)
        high = np.where(high - low < 1e-9, low + 1.0, high)  # a flat axis scales by 1
        return cls(tuple(map(float, low)), tuple(map(float, high)))  # type: ignore[arg-type]

    def transform(self, values: FloatArray) -> FloatArray:
        low, high = np.asarray(self.low), np.asarray(self.high)
        scaled: FloatArray = (np.asarray(values, dtype=float) - low) / (high - low)
        return scaled

    def inverse(self, values: FloatArray) -> FloatArray:
        low, high = np.asarray(self.low), np.asarray(self.high)
        restored: FloatArray = np.asarray(values, dtype=float) * (high - low) + low
        return restored

    def to_dict(self) -> dict[str, list[float]]:
        return {"low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Sequence[float]]) -> MinMaxScaler:
        return cls(tuple(data["low"]), tuple(data["high"]))  # type: ignore[arg-type]


class Representation(Protocol):
    """Maps windows to network inputs and network outputs back to positions."""

    @property
    def name(self) -> str: ...

    def inputs(self, history: FloatArray) -> FloatArray:
        """Network input (n, L_in, C) for histories (n, L, 3); C = 3 or 4 channels."""
        ...

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        """Training targets (n, H, 3) for the future (n, H, 3)."""
        ...

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        """Positions (n, H, 3) from network outputs (n, H, 3)."""
        ...

    def metres(self, history: FloatArray) -> FloatArray:
        """Metres per output unit (n, 1, 3): an output error e is a position error of
        e·metres up to a rotation about the vertical (for a displacement loss)."""
        ...

    def to_dict(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class AbsoluteMinMax:
    """The paper's input: absolute positions, Min–Max scaled per axis."""

    scaler: MinMaxScaler
    name: str = "absolute"

    @classmethod
    def fit(cls, history: FloatArray, future: FloatArray) -> AbsoluteMinMax:
        return cls(MinMaxScaler.fit(np.concatenate([history, future], axis=1)))

    def inputs(self, history: FloatArray) -> FloatArray:
        return self.scaler.transform(history)

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        return self.scaler.transform(future)

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        return self.scaler.inverse(outputs)

    def metres(self, history: FloatArray) -> FloatArray:
        span = np.asarray(self.scaler.high) - np.asarray(self.scaler.low)
        return np.broadcast_to(span, (len(history), 1, 3)).copy()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scaler": self.scaler.to_dict()}


@lru_cache(maxsize=8)
def _slope_weights(length: int) -> FloatArray:
    """Weights (L,) whose dot product with L equally spaced samples is their
    least-squares slope per step (read-only, cached)."""
    steps = np.arange(length, dtype=float)
    centred = steps - steps.mean()
    weights: FloatArray = centred / np.sum(centred**2)
    weights.flags.writeable = False
    return weights


def ground_velocity(history: FloatArray) -> FloatArray:
    """Least-squares horizontal velocity (n, 2) of histories (n, L, 3), metres per step."""
    velocity: FloatArray = _slope_weights(history.shape[1]) @ history[..., :2]
    return velocity


def track_angle(history: FloatArray) -> FloatArray:
    """Angle (rad, from east, anticlockwise) of the least-squares ground track; (n,)."""
    velocity = ground_velocity(history)
    angle: FloatArray = np.arctan2(velocity[:, 1], velocity[:, 0])
    return angle


def rotate(vectors: FloatArray, angle: FloatArray) -> FloatArray:
    """Rotate (n, k, 3) vectors about the vertical by ``angle`` (n,) radians."""
    cos, sin = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos * x - sin * y, sin * x + cos * y, vectors[..., 2]], axis=-1)


@dataclass(frozen=True)
class TrackAligned:
    """Displacements in the history's track frame, scaled per axis."""

    scale: tuple[float, float, float]
    name: str = "track"

    @classmethod
    def fit(cls, history: FloatArray, future: FloatArray) -> TrackAligned:
        path = np.concatenate([history, future], axis=1)
        steps = rotate(np.diff(path, axis=1), -track_angle(history))
        spread = np.sqrt(np.mean(steps**2, axis=(0, 1)))
        scale = np.maximum(spread, 1e-3)
        return cls((float(scale[0]), float(scale[1]), float(scale[2])))

    def _scaled(self, vectors: FloatArray, angle: FloatArray) -> FloatArray:
        scaled: FloatArray = rotate(vectors, -angle) / np.asarray(self.scale)
        return scaled

    def inputs(self, history: FloatArray) -> FloatArray:
        return self._scaled(np.diff(history, axis=1), track_angle(history))

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        # Positions relative to the last history sample, so that the training
        # loss weighs errors as the displacement metrics do (a step error
        # early in the horizon counts at every later step).
        return self._scaled(future - history[:, -1:], track_angle(history))

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        relative = rotate(outputs * np.asarray(self.scale), track_angle(history))
        result: FloatArray = history[:, -1:] + relative
        return result

    def metres(self, history: FloatArray) -> FloatArray:
        return np.broadcast_to(np.asarray(self.scale), (len(history), 1, 3)).copy()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scale": list(self.scale)}


MIN_SPEED_M_PER_STEP = 0.5
"""Floor of the speed a ``speed`` window is divided by (hover, a stopped target)."""


@dataclass(frozen=True)
class SpeedNormalised:
    """Track-frame displacements in units of the window's own speed, and the speed."""

    log_speed_mean: float
    log_speed_std: float
    name: str = "speed"

    @classmethod
    def fit(cls, history: FloatArray, future: FloatArray) -> SpeedNormalised:
        log_speed = np.log(cls._speed(history))
        return cls(float(np.mean(log_speed)), max(float(np.std(log_speed)), 1e-3))

    @staticmethod
    def frame(history: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Track angle (n,) and floored ground speed (n,) of each history, from one fit."""
        velocity = ground_velocity(history)
        angle: FloatArray = np.arctan2(velocity[:, 1], velocity[:, 0])
        speed: FloatArray = np.maximum(
            np.hypot(velocity[:, 0], velocity[:, 1]), MIN_SPEED_M_PER_STEP
        )
        return angle, speed

    @classmethod
    def _speed(cls, history: FloatArray) -> FloatArray:
        return cls.frame(history)[1]

    def scaled(self, vectors: FloatArray, history: FloatArray) -> FloatArray:
        """Vectors (n, k, 3) in each history's track frame, in units of its speed."""
        angle, speed = self.frame(history)
        scaled: FloatArray = rotate(vectors, -angle) / speed[:, None, None]
        return scaled

    def inputs(self, history: FloatArray) -> FloatArray:
        angle, speed = self.frame(history)
        steps = rotate(np.diff(history, axis=1), -angle) / speed[:, None, None]
        level = (np.log(speed) - self.log_speed_mean) / self.log_speed_std
        channel = np.broadcast_to(level[:, None, None], (*steps.shape[:2], 1))
        return np.concatenate([steps, channel], axis=-1)

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        return self.scaled(future - history[:, -1:], history)

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        angle, speed = self.frame(history)
        relative = rotate(outputs * speed[:, None, None], angle)
        result: FloatArray = history[:, -1:] + relative
        return result

    def metres(self, history: FloatArray) -> FloatArray:
        return np.repeat(self._speed(history)[:, None, None], 3, axis=2)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "log_speed_mean": self.log_speed_mean,
            "log_speed_std": self.log_speed_std,
        }


@dataclass(frozen=True)
class CtrResidual:
    """The ``speed`` input; outputs are corrections to the CTR forecast, in its units."""

    speed: SpeedNormalised
    name: str = "ctr-residual"

    @classmethod
    def fit(cls, history: FloatArray, future: FloatArray) -> CtrResidual:
        return cls(SpeedNormalised.fit(history, future))

    @staticmethod
    def _ctr(history: FloatArray, steps: int) -> FloatArray:
        mean: FloatArray = ConstantTurnRate(history.shape[1], steps, 1.0).forecast(history).mean
        return mean

    def inputs(self, history: FloatArray) -> FloatArray:
        return self.speed.inputs(history)

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        return self.speed.scaled(future - self._ctr(history, future.shape[1]), history)

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        angle, speed = self.speed.frame(history)
        correction = rotate(outputs * speed[:, None, None], angle)
        result: FloatArray = self._ctr(history, outputs.shape[1]) + correction
        return result

    def metres(self, history: FloatArray) -> FloatArray:
        return self.speed.metres(history)

    def to_dict(self) -> dict[str, Any]:
        return {**self.speed.to_dict(), "name": self.name}


def fit_representation(
    name: RepresentationName, history: FloatArray, future: FloatArray
) -> Representation:
    """Fit the named representation on training windows."""
    if name == "absolute":
        return AbsoluteMinMax.fit(history, future)
    if name == "speed":
        return SpeedNormalised.fit(history, future)
    if name == "ctr-residual":
        return CtrResidual.fit(history, future)
    if name != "track":
        raise MuasInputError(f"unknown representation {name!r} ({', '.join(REPRESENTATIONS)})")
    return TrackAligned.fit(history, future)


def representation_from_dict(data: dict[str, Any]) -> Representation:
    """Inverse of ``to_dict``."""
    if data["name"] == "absolute":
        return AbsoluteMinMax(MinMaxScaler.from_dict(data["scaler"]))
    if data["name"] == "track":
        x, y, z = (float(v) for v in data["scale"])
        return TrackAligned((x, y, z))
    if data["name"] in ("speed", "ctr-residual"):
        speed = SpeedNormalised(float(data["log_speed_mean"]), float(data["log_speed_std"]))
        return speed if data["name"] == "speed" else CtrResidual(speed)
    raise ValueError(f"unknown representation {data['name']!r}")
