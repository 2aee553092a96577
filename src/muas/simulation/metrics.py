"""Separation and detect-and-avoid event metrics of a flown run (SPEC §9): pure kernels.

Between two samples (0.1 s apart in a run) both aircraft are taken to move in
a straight line at constant speed, so their *relative* motion is linear in
each interval: ``r(s) = r_k + s (r_{k+1} − r_k)``, ``s ∈ [0, 1]``. The closest
approach, and whether an event volume (a cylinder: horizontal radius and half
height) was entered, are computed exactly on that piecewise-linear relative
motion, not only at the samples: at 100 m/s closing a true 9 m miss can lie
between two samples that are each more than 10 m apart.

Event volumes (SPEC §9, distances in metres):

* collision: 3-D separation below the collision distance (10 m);
* NMAC: horizontal < 500 ft **and** vertical < 100 ft *at the same instant*;
* loss of well clear ``suas``: horizontal < 2 000 ft and vertical < 250 ft;
  ``do365-noncoop``: 2 200 ft and 450 ft;
* ``do365`` (RTCA DO-365 DWC): |vertical| < ZTHR = 450 ft and either the
  horizontal range is below DMOD = 4 000 ft, or the aircraft close
  horizontally with modified tau ≤ 35 s and a projected horizontal miss
  distance ≤ HMD = 4 000 ft (see :func:`do365_first_loss_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from muas.data.units import FOOT_M
from muas.types import FloatArray

WellClear = Literal["suas", "do365", "do365-noncoop"]
WELL_CLEAR_NAMES: tuple[WellClear, ...] = ("suas", "do365", "do365-noncoop")
"""The ``--well-clear`` definitions (SPEC §9)."""

NMAC_HORIZONTAL_M = 500.0 * FOOT_M
NMAC_VERTICAL_M = 100.0 * FOOT_M
SUAS_HORIZONTAL_M = 2000.0 * FOOT_M
SUAS_VERTICAL_M = 250.0 * FOOT_M
DO365_DMOD_M = 4000.0 * FOOT_M
DO365_HMD_M = 4000.0 * FOOT_M
DO365_ZTHR_M = 450.0 * FOOT_M
DO365_TAU_MOD_S = 35.0
NONCOOP_HORIZONTAL_M = 2200.0 * FOOT_M
NONCOOP_VERTICAL_M = 450.0 * FOOT_M


@dataclass(frozen=True)
class Separation:
    """Closest approach of a run, on the piecewise-linear relative motion."""

    distance_3d_m: float
    time_3d_s: float
    horizontal_m: float
    time_horizontal_s: float


def interval_closest_approach(relative: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Smallest distance within each interval of a piecewise-linear relative motion.

    Args:
        relative: (T, D) relative positions at the samples (D = 3 for 3-D, 2 for
            horizontal), metres; T ≥ 2.

    Returns:
        ``(distance, fraction)``, each (T−1,): the smallest |r(s)| over
        ``s ∈ [0, 1]`` of interval k (metres) and the ``s`` where it occurs.
    """
    return _segment_closest(relative[:-1], relative[1:])


def closest_approach(t: FloatArray, relative: FloatArray) -> Separation:
    """3-D and horizontal closest approach of ``relative`` (T, 3) m at times ``t`` (T,) s."""
    if len(t) < 2:
        d = float(np.linalg.norm(relative[0]))
        h = float(np.hypot(relative[0, 0], relative[0, 1]))
        return Separation(d, float(t[0]), h, float(t[0]))
    dt = np.diff(t)
    d3, s3 = interval_closest_approach(relative)
    dh, sh = interval_closest_approach(relative[:, :2])
    i3, ih = int(np.argmin(d3)), int(np.argmin(dh))
    return Separation(
        float(d3[i3]),
        float(t[i3] + s3[i3] * dt[i3]),
        float(dh[ih]),
        float(t[ih] + sh[ih] * dt[ih]),
    )


def _quadratic_below(a: FloatArray, b: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Open interval (lo, hi) of s where a s² + b s + c < 0 (a ≥ 0); empty as lo > hi."""
    lo = np.full(a.shape, np.inf)
    hi = np.full(a.shape, -np.inf)
    flat = a <= 0
    whole = flat & (c < 0)
    lo[whole], hi[whole] = -np.inf, np.inf
    disc = b * b - 4 * a * c
    real = ~flat & (disc > 0)
    root = np.sqrt(np.where(real, disc, 0.0))
    denominator = np.where(real, 2 * a, 1.0)
    lo[real] = ((-b - root) / denominator)[real]
    hi[real] = ((-b + root) / denominator)[real]
    return lo, hi


def cylinder_intervals(
    relative: FloatArray, horizontal_m: float, vertical_m: float
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Where the linear relative motion of each interval is inside a cylinder.

    Inside means horizontal range < ``horizontal_m`` **and** |vertical| < ``vertical_m``
    at the same instant.

    Args:
        relative: (T, 3) relative positions at the samples, metres; T ≥ 2.

    Returns:
        ``(inside, entry)``, each (T−1,): whether interval k enters the cylinder
        (a bool array) and the first fraction ``s ∈ [0, 1]`` inside it (NaN where not).
    """
    start, delta = relative[:-1], np.diff(relative, axis=0)
    rh, dh = start[:, :2], delta[:, :2]
    h_lo, h_hi = _quadratic_below(
        np.einsum("ij,ij->i", dh, dh),
        2 * np.einsum("ij,ij->i", rh, dh),
        np.einsum("ij,ij->i", rh, rh) - horizontal_m**2,
    )
    z, dz = start[:, 2], delta[:, 2]
    # |z + s dz| < V  ⇔  (z + s dz)² − V² < 0
    v_lo, v_hi = _quadratic_below(dz * dz, 2 * z * dz, z * z - vertical_m**2)
    lo = np.maximum(np.maximum(h_lo, v_lo), 0.0)
    hi = np.minimum(np.minimum(h_hi, v_hi), 1.0)
    # Open intervals: a non-empty intersection holds its midpoint strictly inside both.
    overlap = lo <= hi
    mid = np.zeros(len(lo))
    mid[overlap] = 0.5 * (lo[overlap] + hi[overlap])
    point = start + mid[:, None] * delta
    strictly = (np.hypot(point[:, 0], point[:, 1]) < horizontal_m) & (
        np.abs(point[:, 2]) < vertical_m
    )
    inside = overlap & strictly
    entry: FloatArray = np.where(inside, lo, np.nan)
    return inside, entry


def first_time_inside(
    t: FloatArray, relative: FloatArray, horizontal_m: float, vertical_m: float
) -> float | None:
    """First time (s) the relative motion (T, 3) m at ``t`` (T,) s is inside the cylinder
    (horizontal < ``horizontal_m`` and |vertical| < ``vertical_m`` at once); None if never."""
    if len(t) < 2:
        inside = bool(
            math.hypot(relative[0, 0], relative[0, 1]) < horizontal_m
            and abs(relative[0, 2]) < vertical_m
        )
        return float(t[0]) if inside else None
    hit, entry = cylinder_intervals(relative, horizontal_m, vertical_m)
    k = np.flatnonzero(hit)
    if len(k) == 0:
        return None
    first = int(k[0])
    return float(t[first] + entry[first] * (t[first + 1] - t[first]))


def horizontal_miss_distance_m(relative_h: FloatArray, velocity_h: FloatArray) -> FloatArray:
    """Projected horizontal miss distance (N,) m of relative positions (N, 2) m and
    velocities (N, 2) m/s: the range at the linear closest approach, not before now
    (t_cpa = max(0, −r·v / |v|²))."""
    speed2 = np.einsum("ij,ij->i", velocity_h, velocity_h)
    closing = -np.einsum("ij,ij->i", relative_h, velocity_h)
    t_cpa = np.where(speed2 > 0, np.maximum(closing, 0.0) / np.where(speed2 > 0, speed2, 1.0), 0.0)
    miss: FloatArray = np.linalg.norm(relative_h + t_cpa[:, None] * velocity_h, axis=1)
    return miss


def modified_tau_s(
    relative_h: FloatArray, velocity_h: FloatArray, dmod_m: float = DO365_DMOD_M
) -> FloatArray:
    """DO-365 modified tau (N,) s: τ_mod = −(r² − DMOD²) / (r ṙ) while closing (r ṙ < 0)
    and outside DMOD; 0 inside DMOD; +inf when not closing outside DMOD.

    ``r ṙ`` is the dot product of the horizontal relative position (N, 2) m and
    velocity (N, 2) m/s.
    """
    r2 = np.einsum("ij,ij->i", relative_h, relative_h)
    r_rdot = np.einsum("ij,ij->i", relative_h, velocity_h)
    tau = np.full(len(r2), np.inf)
    inside = r2 <= dmod_m**2
    tau[inside] = 0.0
    closing = ~inside & (r_rdot < 0)
    tau[closing] = -(r2[closing] - dmod_m**2) / r_rdot[closing]
    return tau


def do365_first_loss_s(
    t: FloatArray,
    relative: FloatArray,
    velocity: FloatArray | None = None,
    dmod_m: float = DO365_DMOD_M,
    hmd_m: float = DO365_HMD_M,
    zthr_m: float = DO365_ZTHR_M,
    tau_mod_s: float = DO365_TAU_MOD_S,
) -> float | None:
    """First loss of DO-365 DAA well clear (s), None if none.

    Well clear is lost when |vertical| < ZTHR and (range < DMOD, or τ_mod ≤ τ* and
    HMD ≤ HMD*). Inside DMOD τ_mod is 0 and HMD ≤ range < DMOD ≤ HMD*, so that part
    is the cylinder (DMOD, ZTHR), tested continuously; the tau part (outside DMOD,
    closing) is tested at the samples, with the relative velocity (T, 3) m/s given or
    from the samples (``np.gradient``).

    Args:
        t: (T,) seconds.
        relative: (T, 3) intruder minus own positions, metres.
        velocity: (T, 3) relative velocities, m/s (default: from ``relative``).
    """
    inside = first_time_inside(t, relative, dmod_m, zthr_m)
    if velocity is None:
        velocity = np.gradient(relative, t, axis=0) if len(t) > 1 else np.zeros_like(relative)
    tau = modified_tau_s(relative[:, :2], velocity[:, :2], dmod_m)
    hmd = horizontal_miss_distance_m(relative[:, :2], velocity[:, :2])
    hit = (np.abs(relative[:, 2]) < zthr_m) & (tau <= tau_mod_s) & (hmd <= hmd_m)
    k = np.flatnonzero(hit)
    by_tau = float(t[k[0]]) if len(k) else None
    times = [x for x in (inside, by_tau) if x is not None]
    return min(times) if times else None


def first_loss_of_well_clear_s(
    definition: WellClear, t: FloatArray, relative: FloatArray, velocity: FloatArray | None = None
) -> float | None:
    """First loss of well clear (s) under ``definition`` (SPEC §9), None if none."""
    if definition == "suas":
        return first_time_inside(t, relative, SUAS_HORIZONTAL_M, SUAS_VERTICAL_M)
    if definition == "do365-noncoop":
        return first_time_inside(t, relative, NONCOOP_HORIZONTAL_M, NONCOOP_VERTICAL_M)
    if definition == "do365":
        return do365_first_loss_s(t, relative, velocity)
    raise ValueError(f"unknown well-clear definition {definition!r}")


def window_minimum_m(
    t: FloatArray, relative: FloatArray, starts_s: FloatArray, window_s: float
) -> FloatArray:
    """Smallest 3-D separation (M,) m over ``[start, start + window_s]`` for each start (M,) s,
    on the piecewise-linear relative motion (T, 3) m at ``t`` (T,) s (clipped to the run)."""
    starts = np.asarray(starts_s, dtype=float)
    # Contiguous rows, so that the segment kernel's sums are those of any other layout.
    relative = np.ascontiguousarray(relative, dtype=float)
    if len(t) < 2:
        return np.full(len(starts), float(np.linalg.norm(relative[0])))
    if len(starts) == 0:
        return np.full(0, np.nan)
    # Interval k covers [t_k, t_{k+1}]; a window uses the intervals it overlaps, with the
    # partial first and last intervals cut at the window's ends: the whole intervals'
    # minima are computed once for the run, the two cut ones per window (the same
    # segments, so the same numbers, as one polyline per window).
    last = len(t) - 2
    ends = starts + window_s
    first = np.clip(np.searchsorted(t, starts, side="right") - 1, 0, last)
    after = np.clip(np.searchsorted(t, ends, side="left"), first + 1, last + 1)
    p = _interpolate_many(t, relative, starts)
    q = _interpolate_many(t, relative, np.minimum(ends, float(t[-1])))
    whole, _ = interval_closest_approach(relative)
    inner = after > first + 1  # a sample strictly inside: p → r_{a+1} ... r_{b−1} → q
    head, _ = _segment_closest(p, np.where(inner[:, None], relative[first + 1], q))
    tail, _ = _segment_closest(relative[after - 1], q)
    out = np.where(inner, np.minimum(head, tail), head)
    for j in np.flatnonzero(after > first + 2):  # whole intervals a+1 .. b−2
        out[j] = np.minimum(out[j], whole[first[j] + 1 : after[j] - 1].min())  # NaN stays NaN
    return out


def _segment_closest(start: FloatArray, end: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Smallest |r(s)| over s ∈ [0, 1] of each segment ``start`` → ``end`` (M, D), and that
    s: (M,) each (:func:`interval_closest_approach` of consecutive samples)."""
    delta = end - start
    length2 = np.einsum("ij,ij->i", delta, delta)
    moving = length2 > 0
    s = np.zeros(len(delta))
    s[moving] = np.clip(
        -np.einsum("ij,ij->i", start[moving], delta[moving]) / length2[moving], 0.0, 1.0
    )
    closest = start + s[:, None] * delta
    distance: FloatArray = np.linalg.norm(closest, axis=1)
    return distance, s


def _interpolate_many(t: FloatArray, relative: FloatArray, times: FloatArray) -> FloatArray:
    """``relative`` (T, D) interpolated at ``times`` (M,): (M, D)."""
    return np.column_stack([np.interp(times, t, relative[:, i]) for i in range(relative.shape[1])])


__all__ = [
    "WELL_CLEAR_NAMES",
    "Separation",
    "WellClear",
    "closest_approach",
    "cylinder_intervals",
    "do365_first_loss_s",
    "first_loss_of_well_clear_s",
    "first_time_inside",
    "horizontal_miss_distance_m",
    "interval_closest_approach",
    "modified_tau_s",
    "window_minimum_m",
]
