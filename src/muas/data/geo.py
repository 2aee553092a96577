"""Geodetic <-> local East-North-Up conversion about a stated origin.

All conversions go through :mod:`pymap3d` (WGS-84). Inside muas positions are
ENU metres; latitude, longitude and altitude appear only at the edges
(ADS-B import, reports).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

from muas.errors import MuasInputError
from muas.types import FloatArray


@dataclass(frozen=True)
class GeodeticOrigin:
    """The geodetic point at which a local ENU frame is anchored."""

    lat_deg: float
    """Latitude in degrees, WGS-84, in [-90, 90]."""
    lon_deg: float
    """Longitude in degrees, WGS-84, in [-180, 180]."""
    alt_m: float = 0.0
    """Ellipsoidal height of the origin in metres."""

    def __post_init__(self) -> None:
        values = (self.lat_deg, self.lon_deg, self.alt_m)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise MuasInputError(f"geodetic origin must be three finite numbers, got {values}")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise MuasInputError(f"origin latitude {self.lat_deg} is outside [-90, 90] degrees")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise MuasInputError(f"origin longitude {self.lon_deg} is outside [-180, 180] degrees")

    def to_dict(self) -> dict[str, float]:
        """Plain-dict form stored in file metadata."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "metadata") -> GeodeticOrigin:
        """Read the form written by :meth:`to_dict`; ``where`` names the source in errors."""
        try:
            return cls(float(data["lat_deg"]), float(data["lon_deg"]), float(data.get("alt_m", 0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise MuasInputError(
                f"{where}: origin must have lat_deg, lon_deg, alt_m ({exc})"
            ) from exc

    @classmethod
    def parse(cls, text: str) -> GeodeticOrigin:
        """Parse ``"LAT,LON[,ALT]"`` (degrees, degrees, metres), as given on the command line."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (2, 3):
            raise MuasInputError(f"origin {text!r}: expected LAT,LON or LAT,LON,ALT")
        try:
            numbers = [float(p) for p in parts]
        except ValueError as exc:
            raise MuasInputError(f"origin {text!r}: not numbers") from exc
        return cls(*numbers)


def geodetic_to_enu(
    lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, origin: GeodeticOrigin
) -> FloatArray:
    """Convert geodetic points to ENU metres about ``origin``.

    Args:
        lat_deg, lon_deg: shape (n,), degrees.
        alt_m: shape (n,), ellipsoidal height in metres.
        origin: the ENU frame's anchor.

    Returns:
        Array of shape (n, 3): east, north, up in metres.
    """
    east, north, up = pymap3d.geodetic2enu(
        np.asarray(lat_deg, dtype=float),
        np.asarray(lon_deg, dtype=float),
        np.asarray(alt_m, dtype=float),
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m,
    )
    return np.column_stack([np.atleast_1d(east), np.atleast_1d(north), np.atleast_1d(up)])


def enu_to_geodetic(enu_m: ArrayLike, origin: GeodeticOrigin) -> FloatArray:
    """Inverse of :func:`geodetic_to_enu`.

    Args:
        enu_m: shape (n, 3), east, north, up in metres.

    Returns:
        Array of shape (n, 3): latitude (deg), longitude (deg), height (m).
    """
    enu = np.atleast_2d(np.asarray(enu_m, dtype=float))
    lat, lon, alt = pymap3d.enu2geodetic(
        enu[:, 0], enu[:, 1], enu[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt)])
