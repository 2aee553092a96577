"""Named unit conversions used at the edges (ADS-B, reports). SI inside."""

from __future__ import annotations

FOOT_M = 0.3048
"""One international foot in metres."""
KNOT_MPS = 1852.0 / 3600.0
"""One knot in metres per second."""
FOOT_PER_MINUTE_MPS = FOOT_M / 60.0
"""One foot per minute in metres per second."""
STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard gravity in m/s², for load factors."""
