"""Input representations for the networks.

``absolute`` (the paper): positions Min–Max scaled to [0, 1] with bounds
fitted on the training split. A network on it must learn every place and
heading it may meet; outside the training box it extrapolates.

``track`` (translation- and heading-invariant): displacements between
consecutive samples, rotated about the vertical into a frame whose x axis is
the history's least-squares ground track, and divided by per-axis scales
fitted on training displacements. Outputs are per-step displacements in the
same frame; outputs are future positions relative to the last history
sample in that frame, on the same scales. A translated and rotated history
gives the translated and rotated forecast, exactly.

In both, output k is the position k steps ahead, so one network shape serves
one-step (k = 1 only) and direct (all H at once) outputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from muas.data.windows import MinMaxScaler
from muas.prediction.base import FloatArray

RepresentationName = Literal["absolute", "track"]


class Representation(Protocol):
    """Maps windows to network inputs and network outputs back to positions."""

    @property
    def name(self) -> str: ...

    def inputs(self, history: FloatArray) -> FloatArray:
        """Network input (n, L_in, 3) for histories (n, L, 3)."""
        ...

    def targets(self, history: FloatArray, future: FloatArray) -> FloatArray:
        """Training targets (n, H, 3) for the future (n, H, 3)."""
        ...

    def positions(self, history: FloatArray, outputs: FloatArray) -> FloatArray:
        """Positions (n, H, 3) from network outputs (n, H, 3)."""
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

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scaler": self.scaler.to_dict()}


def track_angle(history: FloatArray) -> FloatArray:
    """Angle (rad, from east, anticlockwise) of the least-squares ground track; (n,)."""
    steps = np.arange(history.shape[1], dtype=float)
    centred = steps - steps.mean()
    velocity = np.einsum("l,nld->nd", centred, history[..., :2])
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

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scale": list(self.scale)}


def fit_representation(
    name: RepresentationName, history: FloatArray, future: FloatArray
) -> Representation:
    """Fit the named representation on training windows."""
    if name == "absolute":
        return AbsoluteMinMax.fit(history, future)
    return TrackAligned.fit(history, future)


def representation_from_dict(data: dict[str, Any]) -> Representation:
    """Inverse of ``to_dict``."""
    if data["name"] == "absolute":
        return AbsoluteMinMax(MinMaxScaler.from_dict(data["scaler"]))
    if data["name"] == "track":
        x, y, z = (float(v) for v in data["scale"])
        return TrackAligned((x, y, z))
    raise ValueError(f"unknown representation {data['name']!r}")
