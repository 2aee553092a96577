"""Compiled inner loop of the TDC estimate (numba).

Per trial it places one point per level in each cone and checks the
candidate level pairs, stopping at the first pair closer than D_s. Nothing
of size trials × N² is ever materialised, which is what makes the any-pair
rule affordable.

Random numbers are drawn inside the kernel, seeded by one integer the caller
draws from its numpy Generator, so results are tied to that seed and no
trials × N array of uniforms is ever built. Cone pairs are grouped by draw
row: per (row, trial) one xoroshiro128++ stream (seeded from the row, the
trial and the seed through splitmix64) draws a unit-disc point for every
future-time column and aircraft the row's pairs need, and every pair of the
row reads its levels' points from that table. So the joint ``event`` of
:mod:`muas.risk.tdc` lets the cones starting 0..k−1 steps ahead of one
aircraft pair share one trial's draws (the same draw at the same future
time) by giving them one row, and draws them once instead of once per
window. A disc point comes from rejection sampling in the square (two 32-bit
uniforms from one 64-bit draw, accepted with probability π/4): neither a
cosine nor a square root. Compiles on first use (cached on disk), not at
import.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 2.0**-31  # a 32-bit integer to [0, 2)


@numba.njit(cache=True, nogil=True)
def _mix(z: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    # splitmix64's output function: a bijection of 64-bit words with full avalanche.
    z = (z ^ (z >> np.uint64(30))) * _MIX_1
    z = (z ^ (z >> np.uint64(27))) * _MIX_2
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True, nogil=True)
def _rotl(x: np.uint64, k: int) -> np.uint64:  # pragma: no cover - compiled
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@numba.njit(cache=True, nogil=True)
def _fill_discs(
    state: NDArray[np.uint64], need: NDArray[np.bool_], out: NDArray[np.float64]
) -> None:  # pragma: no cover - compiled
    """Unit-disc points (M, 2 aircraft, 2) where ``need`` (M, 2), from one stream.

    xoroshiro128++ (Blackman & Vigna) on ``state`` (2,), advanced in place;
    rejection in the square [-1, 1)².
    """
    s0, s1 = state[0], state[1]
    for c in range(need.shape[0]):
        for side in range(2):
            if not need[c, side]:
                continue
            while True:
                word = _rotl(s0 + s1, 17) + s0
                s1 ^= s0
                s0 = _rotl(s0, 49) ^ s1 ^ (s1 << np.uint64(21))
                s1 = _rotl(s1, 28)
                # Through int64 (exact below 2^32): uint64 -> float is the slower conversion.
                x = float(np.int64(word >> np.uint64(32))) * _TO_UNIT - 1.0
                y = float(np.int64(word & np.uint64(0xFFFFFFFF))) * _TO_UNIT - 1.0
                if x * x + y * y < 1.0:
                    out[c, side, 0] = x
                    out[c, side, 1] = y
                    break
    state[0], state[1] = s0, s1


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
    column ``level_column[b, i]`` (B, N), both ≥ 0: pairs given the same row
    and column share that draw. ``candidates`` (B, N, N) level pairs to
    compare; ``limit_sq`` = D_s². With ``aligned``, candidate (i, i) is the
    segment of relative motion from level i-1 (the vertices for i = 0) to
    level i, checked at its closest point. ``seed``: a non-negative integer;
    the same seed gives the same flags.
    """
    n_batch, n_levels = level_column.shape
    out = np.zeros((n_batch, trials), dtype=np.bool_)
    if n_batch == 0:
        return out
    counts, needed_a, needed_b = _needed_levels(candidates, aligned)
    n_rows = draw_row.max() + 1
    n_columns = level_column.max() + 1
    # Level centres of every cone pair, once.
    centre_a = np.empty((n_batch, n_levels, 3))
    centre_b = np.empty((n_batch, n_levels, 3))
    for b in range(n_batch):
        for i in range(n_levels):
            fraction = (i + 1) / n_levels
            for k in range(3):
                centre_a[b, i, k] = vertex_a[b, k] + length_a[b] * fraction * axis_a[b, k]
                centre_b[b, i, k] = vertex_b[b, k] + length_b[b] * fraction * axis_b[b, k]
    # The pairs of each row (a counting sort), and the draws the row needs.
    row_start = np.zeros(n_rows + 1, dtype=np.int64)
    for b in range(n_batch):
        row_start[draw_row[b] + 1] += 1
    for r in range(n_rows):
        row_start[r + 1] += row_start[r]
    members = np.empty(n_batch, dtype=np.int64)
    fill = row_start[:-1].copy()
    for b in range(n_batch):
        members[fill[draw_row[b]]] = b
        fill[draw_row[b]] += 1
    need = np.zeros((n_columns, 2), dtype=np.bool_)
    discs = np.zeros((n_columns, 2, 2))
    points_a = np.zeros((n_levels, 3))
    points_b = np.zeros((n_levels, 3))
    state = np.zeros(2, dtype=np.uint64)
    root = _mix(np.uint64(seed))
    for r in range(n_rows):
        if row_start[r] == row_start[r + 1]:
            continue
        need[:] = False
        for slot in range(row_start[r], row_start[r + 1]):
            b = members[slot]
            if counts[b] == 0:
                continue
            for i in range(n_levels):
                need[level_column[b, i], 0] |= needed_a[b, i]
                need[level_column[b, i], 1] |= needed_b[b, i]
        row_key = _mix(root + np.uint64(r + 1) * _GOLDEN)
        for t in range(trials):
            trial_key = row_key + np.uint64(t + 1) * _GOLDEN * _GOLDEN
            state[0] = _mix(trial_key)
            state[1] = _mix(trial_key + _GOLDEN) | np.uint64(1)  # never the all-zero state
            _fill_discs(state, need, discs)
            for slot in range(row_start[r], row_start[r + 1]):
                b = members[slot]
                if counts[b] == 0:
                    continue
                if aligned:
                    out[b, t] = _aligned_trial(
                        b,
                        vertex_a,
                        vertex_b,
                        radius_a,
                        radius_b,
                        basis_a,
                        basis_b,
                        centre_a,
                        centre_b,
                        level_column,
                        discs,
                        needed_a,
                        candidates,
                        limit_sq,
                    )
                else:
                    _place(
                        b, 0, centre_a, radius_a, basis_a, level_column, discs, needed_a, points_a
                    )
                    _place(
                        b, 1, centre_b, radius_b, basis_b, level_column, discs, needed_b, points_b
                    )
                    out[b, t] = _pairs_conflict(points_a, points_b, candidates[b], limit_sq)
    return out


@numba.njit(cache=True, nogil=True)
def _place(
    b: int,
    side: int,
    centre: NDArray[np.float64],
    radius: NDArray[np.float64],
    basis: NDArray[np.float64],
    level_column: NDArray[np.int64],
    discs: NDArray[np.float64],
    needed: NDArray[np.bool_],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """Cone b's point at each needed level: its disc draw scaled into the level's disc."""
    for i in range(centre.shape[1]):
        if not needed[b, i]:
            continue
        c = level_column[b, i]
        u = radius[b, i] * discs[c, side, 0]
        v = radius[b, i] * discs[c, side, 1]
        for k in range(3):
            out[i, k] = centre[b, i, k] + u * basis[b, 0, k] + v * basis[b, 1, k]


@numba.njit(cache=True, nogil=True)
def _pairs_conflict(
    points_a: NDArray[np.float64],
    points_b: NDArray[np.float64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    n_levels = points_a.shape[0]
    for i in range(n_levels):
        for j in range(n_levels):
            if candidates[i, j]:
                dx = points_a[i, 0] - points_b[j, 0]
                dy = points_a[i, 1] - points_b[j, 1]
                dz = points_a[i, 2] - points_b[j, 2]
                if dx * dx + dy * dy + dz * dz < limit_sq:
                    return True
    return False


@numba.njit(cache=True, nogil=True)
def _aligned_trial(
    b: int,
    vertex_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    centre_a: NDArray[np.float64],
    centre_b: NDArray[np.float64],
    level_column: NDArray[np.int64],
    discs: NDArray[np.float64],
    needed: NDArray[np.bool_],
    candidates: NDArray[np.bool_],
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    # Level by level, stopping at the first segment closer than D_s; scalars only
    # (small temporary arrays would be heap allocations in the loop). A segment's
    # start level is always placed: _needed_levels marks it needed.
    px = vertex_a[b, 0] - vertex_b[b, 0]
    py = vertex_a[b, 1] - vertex_b[b, 1]
    pz = vertex_a[b, 2] - vertex_b[b, 2]
    for i in range(centre_a.shape[1]):
        if not needed[b, i]:
            continue
        c = level_column[b, i]
        ua, va = radius_a[b, i] * discs[c, 0, 0], radius_a[b, i] * discs[c, 0, 1]
        ub, vb = radius_b[b, i] * discs[c, 1, 0], radius_b[b, i] * discs[c, 1, 1]
        cx = (centre_a[b, i, 0] + ua * basis_a[b, 0, 0] + va * basis_a[b, 1, 0]) - (
            centre_b[b, i, 0] + ub * basis_b[b, 0, 0] + vb * basis_b[b, 1, 0]
        )
        cy = (centre_a[b, i, 1] + ua * basis_a[b, 0, 1] + va * basis_a[b, 1, 1]) - (
            centre_b[b, i, 1] + ub * basis_b[b, 0, 1] + vb * basis_b[b, 1, 1]
        )
        cz = (centre_a[b, i, 2] + ua * basis_a[b, 0, 2] + va * basis_a[b, 1, 2]) - (
            centre_b[b, i, 2] + ub * basis_b[b, 0, 2] + vb * basis_b[b, 1, 2]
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
def _needed_levels(
    candidates: NDArray[np.bool_], aligned: bool
) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_]]:  # pragma: no cover - compiled
    """Per cone pair: the number of candidate level pairs and the levels each cone needs."""
    n_batch, n_levels, _ = candidates.shape
    counts = np.zeros(n_batch, dtype=np.int64)
    needed_a = np.zeros((n_batch, n_levels), dtype=np.bool_)
    needed_b = np.zeros((n_batch, n_levels), dtype=np.bool_)
    for b in range(n_batch):
        for i in range(n_levels):
            for j in range(n_levels):
                if candidates[b, i, j]:
                    counts[b] += 1
                    needed_a[b, i] = True
                    needed_b[b, j] = True
        if aligned:
            # A segment ending at level i also starts at level i - 1.
            for i in range(n_levels - 1, 0, -1):
                if needed_a[b, i]:
                    needed_a[b, i - 1] = True
                    needed_b[b, i - 1] = True
    return counts, needed_a, needed_b
