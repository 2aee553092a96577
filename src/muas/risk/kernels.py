"""Compiled inner loop of the TDC estimate (numba).

Per trial it places one point per level in each cone and checks the
candidate level pairs, stopping at the first pair closer than D_s. Nothing
of size trials × N² is ever materialised, which is what makes the any-pair
rule affordable.

Random numbers are drawn inside the kernel from a counter-based generator
(the splitmix64 finaliser applied to a key), seeded by one integer the
caller draws from its numpy Generator: results are tied to that seed, and no
trials × N array of uniforms is ever built. A point uniform in a cone's
disc comes from rejection sampling in the square (two 32-bit uniforms from
one 64-bit draw, accepted with probability π/4), which needs neither a
cosine nor a square root. The draw of a point depends only on (draw row,
trial, future-time column, aircraft), so the joint ``event`` of
:mod:`muas.risk.tdc` lets the cones starting 0..k−1 steps ahead of one
aircraft pair share one trial's draws (the same draw at the same future
time) by giving them the same row. Compiles on first use (cached on disk),
not at import.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_ATTEMPTS = 64
"""Rejection attempts per point (the chance of needing more is (1 − π/4)^64 ≈ 1e-43);
each point owns this many consecutive counters of its trial's stream."""
_TO_UNIT = 2.0**-31  # a 32-bit integer to [0, 2)


@numba.njit(cache=True, nogil=True)
def _mix(z: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    # splitmix64's output function: a bijection of 64-bit words with full avalanche.
    z = (z ^ (z >> np.uint64(30))) * _MIX_1
    z = (z ^ (z >> np.uint64(27))) * _MIX_2
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True, nogil=True)
def _disc(trial_key: np.uint64, index: int) -> tuple[float, float]:  # pragma: no cover - compiled
    """Point ``index`` of a trial's stream: uniform in the unit disc."""
    base = trial_key + np.uint64(index * _ATTEMPTS) * _GOLDEN
    attempt = 0
    # A while loop: numba compiles a range loop with an early return ~10x slower here.
    while True:
        word = _mix(base + np.uint64(attempt) * _GOLDEN)
        # Through int64 (exact below 2^32): uint64 -> float is the slower conversion.
        high = float(np.int64(word >> np.uint64(32)))
        low = float(np.int64(word & np.uint64(0xFFFFFFFF)))
        attempt += 1
        if attempt == _ATTEMPTS:
            # Unreachable in practice; the polar form of the last word keeps the disc uniform.
            rho = math.sqrt(high * _TO_UNIT * 0.5)
            phi = math.pi * low * _TO_UNIT
            return rho * math.cos(phi), rho * math.sin(phi)
        x = high * _TO_UNIT - 1.0
        y = low * _TO_UNIT - 1.0
        if x * x + y * y < 1.0:
            return x, y


@numba.njit(cache=True, nogil=True)
def cone_conflicts(
    vertex_a: NDArray[np.float64],
    axis_a: NDArray[np.float64],
    length_a: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    axis_b: NDArray[np.float64],
    length_b: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    draw_row: NDArray[np.int64],
    level_column: NDArray[np.int64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
    aligned: bool,
    trials: int,
    seed: int,
) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Conflict flags (B, T) of B cone pairs over T = ``trials`` trials.

    Cone arrays as in :class:`muas.risk.tdc.Cones` (batch B, N levels).
    Cone pair b draws level i of trial t from row ``draw_row[b]`` (B,) and
    column ``level_column[b, i]`` (B, N): pairs given the same row and column
    share that draw. ``candidates`` (B, N, N) level pairs to compare;
    ``limit_sq`` = D_s². With ``aligned``, candidate (i, i) is the segment of
    relative motion from level i-1 (the vertices for i = 0) to level i,
    checked at its closest point. ``seed``: a non-negative integer; the same
    seed gives the same flags.
    """
    n_batch, n_levels = level_column.shape
    out = np.zeros((n_batch, trials), dtype=np.bool_)
    _, _, counts, needed_a, needed_b = _candidate_pairs(candidates, aligned)
    centre_a = np.zeros((n_levels, 3))
    centre_b = np.zeros((n_levels, 3))
    # Any-pair: B's points by coordinate (contiguous in j, so the distance loop
    # vectorises) and a penalty that is 0 for a candidate pair and +inf otherwise.
    points_b = np.zeros((3, n_levels))
    penalty = np.where(candidates, 0.0, np.inf)
    first = np.zeros(n_levels, dtype=np.int64)
    last = np.zeros(n_levels, dtype=np.int64)
    root = _mix(np.uint64(seed))
    for b in range(n_batch):
        if counts[b] == 0:
            continue
        for i in range(n_levels):
            fraction = (i + 1) / n_levels
            for k in range(3):
                centre_a[i, k] = vertex_a[b, k] + length_a[b] * fraction * axis_a[b, k]
                centre_b[i, k] = vertex_b[b, k] + length_b[b] * fraction * axis_b[b, k]
            # The span of candidate columns of row i (candidates form a band).
            first[i], last[i] = n_levels, 0
            for j in range(n_levels):
                if candidates[b, i, j]:
                    first[i] = min(first[i], j)
                    last[i] = j + 1
        row_key = _mix(root + np.uint64(draw_row[b] + 1) * _GOLDEN)
        for t in range(trials):
            trial_key = _mix(row_key + np.uint64(t + 1) * _GOLDEN)
            if aligned:
                out[b, t] = _aligned_trial(
                    b,
                    trial_key,
                    vertex_a,
                    vertex_b,
                    radius_a,
                    radius_b,
                    basis_a,
                    basis_b,
                    centre_a,
                    centre_b,
                    level_column,
                    needed_a,
                    candidates,
                    limit_sq,
                )
            else:
                out[b, t] = _any_pair_trial(
                    b,
                    trial_key,
                    radius_a,
                    radius_b,
                    basis_a,
                    basis_b,
                    centre_a,
                    centre_b,
                    level_column,
                    needed_a,
                    needed_b,
                    penalty,
                    first,
                    last,
                    points_b,
                    limit_sq,
                )
    return out


@numba.njit(cache=True, nogil=True)
def _point(
    b: int,
    i: int,
    trial_key: np.uint64,
    index: int,
    centre: NDArray[np.float64],
    radius: NDArray[np.float64],
    basis: NDArray[np.float64],
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Level i's point of cone b: draw ``index`` of the trial in its disc."""
    x, y = _disc(trial_key, index)
    u = radius[b, i] * x
    v = radius[b, i] * y
    return (
        centre[i, 0] + u * basis[b, 0, 0] + v * basis[b, 1, 0],
        centre[i, 1] + u * basis[b, 0, 1] + v * basis[b, 1, 1],
        centre[i, 2] + u * basis[b, 0, 2] + v * basis[b, 1, 2],
    )


@numba.njit(cache=True, nogil=True)
def _any_pair_trial(
    b: int,
    trial_key: np.uint64,
    radius_a: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    centre_a: NDArray[np.float64],
    centre_b: NDArray[np.float64],
    level_column: NDArray[np.int64],
    needed_a: NDArray[np.bool_],
    needed_b: NDArray[np.bool_],
    penalty: NDArray[np.float64],
    first: NDArray[np.int64],
    last: NDArray[np.int64],
    points_b: NDArray[np.float64],
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    # B's points first, then A's level by level against all of them, stopping at
    # the first level closer than D_s to any candidate of B. A level not needed
    # keeps a stale point, which an infinite penalty hides.
    n_levels = centre_a.shape[0]
    for j in range(n_levels):
        if needed_b[b, j]:
            index = 2 * level_column[b, j] + 1
            x, y, z = _point(b, j, trial_key, index, centre_b, radius_b, basis_b)
            points_b[0, j], points_b[1, j], points_b[2, j] = x, y, z
    for i in range(n_levels):
        if not needed_a[b, i]:
            continue
        ax, ay, az = _point(b, i, trial_key, 2 * level_column[b, i], centre_a, radius_a, basis_a)
        closest = np.inf
        for j in range(first[i], last[i]):
            dx = ax - points_b[0, j]
            dy = ay - points_b[1, j]
            dz = az - points_b[2, j]
            closest = min(closest, dx * dx + dy * dy + dz * dz + penalty[b, i, j])
        if closest < limit_sq:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _aligned_trial(
    b: int,
    trial_key: np.uint64,
    vertex_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    centre_a: NDArray[np.float64],
    centre_b: NDArray[np.float64],
    level_column: NDArray[np.int64],
    needed: NDArray[np.bool_],
    candidates: NDArray[np.bool_],
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    # Level by level, stopping at the first segment closer than D_s; scalars only
    # (small temporary arrays would be heap allocations in the loop). A segment's
    # start level is always placed: _candidate_pairs marks it needed.
    px = vertex_a[b, 0] - vertex_b[b, 0]
    py = vertex_a[b, 1] - vertex_b[b, 1]
    pz = vertex_a[b, 2] - vertex_b[b, 2]
    for i in range(centre_a.shape[0]):
        if not needed[b, i]:
            continue
        column = level_column[b, i]
        xa, ya = _disc(trial_key, 2 * column)
        xb, yb = _disc(trial_key, 2 * column + 1)
        ua, va = radius_a[b, i] * xa, radius_a[b, i] * ya
        ub, vb = radius_b[b, i] * xb, radius_b[b, i] * yb
        cx = (centre_a[i, 0] + ua * basis_a[b, 0, 0] + va * basis_a[b, 1, 0]) - (
            centre_b[i, 0] + ub * basis_b[b, 0, 0] + vb * basis_b[b, 1, 0]
        )
        cy = (centre_a[i, 1] + ua * basis_a[b, 0, 1] + va * basis_a[b, 1, 1]) - (
            centre_b[i, 1] + ub * basis_b[b, 0, 1] + vb * basis_b[b, 1, 1]
        )
        cz = (centre_a[i, 2] + ua * basis_a[b, 0, 2] + va * basis_a[b, 1, 2]) - (
            centre_b[i, 2] + ub * basis_b[b, 0, 2] + vb * basis_b[b, 1, 2]
        )
        if candidates[b, i, i]:
            sx, sy, sz = cx - px, cy - py, cz - pz
            length_sq = sx * sx + sy * sy + sz * sz
            along = 0.0
            if length_sq > 0.0:
                along = min(max(-(px * sx + py * sy + pz * sz) / length_sq, 0.0), 1.0)
            qx, qy, qz = px + along * sx, py + along * sy, pz + along * sz
            if qx * qx + qy * qy + qz * qz < limit_sq:
                return True
        px, py, pz = cx, cy, cz
    return False


@numba.njit(cache=True, nogil=True)
def _candidate_pairs(
    candidates: NDArray[np.bool_], aligned: bool
) -> tuple[
    NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_]
]:  # pragma: no cover - compiled
    """Per cone pair: the candidate level pairs (i, j) as lists, their count, the levels needed."""
    n_batch, n_levels, _ = candidates.shape
    pairs_i = np.empty((n_batch, n_levels * n_levels), dtype=np.int64)
    pairs_j = np.empty((n_batch, n_levels * n_levels), dtype=np.int64)
    counts = np.zeros(n_batch, dtype=np.int64)
    needed_a = np.zeros((n_batch, n_levels), dtype=np.bool_)
    needed_b = np.zeros((n_batch, n_levels), dtype=np.bool_)
    for b in range(n_batch):
        for i in range(n_levels):
            for j in range(n_levels):
                if candidates[b, i, j]:
                    pairs_i[b, counts[b]] = i
                    pairs_j[b, counts[b]] = j
                    counts[b] += 1
                    needed_a[b, i] = True
                    needed_b[b, j] = True
        if aligned:
            # A segment ending at level i also starts at level i - 1.
            for i in range(n_levels - 1, 0, -1):
                if needed_a[b, i]:
                    needed_a[b, i - 1] = True
                    needed_b[b, i - 1] = True
    return pairs_i, pairs_j, counts, needed_a, needed_b
