"""Geodetic <-> ENU against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from muas.data import GeodeticOrigin, enu_to_geodetic, geodetic_to_enu
from muas.errors import MuasInputError

WGS84_A = 6_378_137.0


def test_origin_maps_to_zero_and_height_to_up() -> None:
    origin = GeodeticOrigin(47.0, 8.0, 400.0)
    enu = geodetic_to_enu([47.0, 47.0], [8.0, 8.0], [400.0, 500.0], origin)
    np.testing.assert_allclose(enu, [[0, 0, 0], [0, 0, 100]], atol=1e-6)


def test_small_offsets_at_the_equator() -> None:
    origin = GeodeticOrigin(0.0, 0.0, 0.0)
    # 0.001 deg of longitude at the equator is an arc of a * 1e-3 * pi / 180 = 111.3195 m;
    # the point lies below the tangent plane by about e^2 / (2a) = 0.00097 m.
    east = geodetic_to_enu([0.0], [0.001], [0.0], origin)[0]
    arc = WGS84_A * math.radians(0.001)
    assert east[0] == pytest.approx(arc, abs=1e-3)
    assert east[1] == pytest.approx(0.0, abs=1e-9)
    assert east[2] == pytest.approx(-(arc**2) / (2 * WGS84_A), abs=1e-4)
    # Meridian radius of curvature at the equator: a (1 - e^2) = 6 335 439 m.
    north = geodetic_to_enu([0.001], [0.0], [0.0], origin)[0]
    assert north[1] == pytest.approx(6_335_439.327 * math.radians(0.001), abs=1e-3)


def test_round_trip() -> None:
    origin = GeodeticOrigin(52.3, 4.76, -3.0)
    rng = np.random.default_rng(0)
    enu = rng.normal(0, 20_000, (50, 3))
    back = geodetic_to_enu(*enu_to_geodetic(enu, origin).T, origin)
    np.testing.assert_allclose(back, enu, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("91,0", "latitude 91.0 is outside"),
        ("0,200", "longitude 200.0 is outside"),
        ("1", "expected LAT,LON"),
        ("a,b", "not numbers"),
    ],
)
def test_bad_origins(text: str, message: str) -> None:
    with pytest.raises(MuasInputError, match=message):
        GeodeticOrigin.parse(text)
