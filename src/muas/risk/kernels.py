"""Compiled inner loop of the TDC estimate (numba).

Per trial it places one point per level in each cone and checks the
candidate level pairs for one closer than D_s (a block of trials stops
early once every trial of it has one). Nothing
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
cosine nor a square root. Trials run in blocks of 64: a block's trials draw
side by side (each from its own stream, in its own order, so the numbers are
those of one trial at a time), then each candidate level pair is checked for
the whole block in one loop the compiler turns into SIMD instructions (1000
trials × 400 level pairs: ≈ 1.2 ns a check here, against ≈ 4.6 ns one trial
at a time). Compiles on first use (cached on disk), not at import.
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


BLOCK = 64
"""Trials per block: the block's points (levels × 3 × BLOCK per aircraft) stay in the
first-level cache, and the inner loops over its trials are SIMD-vectorised."""


_EXPONENT_52 = np.uint64(0x4330000000000000)
"""The bits of the double 2^52: OR-ed with an integer below 2^32 they give 2^52 + it exactly."""
_TWO_52 = 2.0**52


@numba.njit(cache=True, nogil=True)
def _step(s0: np.uint64, s1: np.uint64) -> tuple[np.uint64, np.uint64, np.uint64]:
    # xoroshiro128++ (Blackman & Vigna): (output word, next state).
    word = _rotl(s0 + s1, 17) + s0
    s1 ^= s0
    return word, _rotl(s0, 49) ^ s1 ^ (s1 << np.uint64(21)), _rotl(s1, 28)


@numba.njit(cache=True, nogil=True)
def _fill_discs(
    s0: NDArray[np.uint64],
    s1: NDArray[np.uint64],
    need: NDArray[np.bool_],
    out: NDArray[np.float64],
    size: int,
    accepted: NDArray[np.bool_],
    retry: NDArray[np.int64],
) -> None:  # pragma: no cover - compiled
    """Unit-disc points where ``need`` (M, 2 aircraft) for ``size`` trials at once, into
    ``out`` (M, 2 aircraft, 2, BLOCK); trial s draws from its own stream (``s0[s]``,
    ``s1[s]``, advanced in place) in the same order as alone: rejection in the square
    [-1, 1)².

    Each disc's first try runs for every trial in one loop (vectorised: the 32-bit halves
    become doubles through their bits, exactly as a conversion would); the trials whose
    point fell outside the disc (21 %) retry in branch-free passes over those still
    outside, each trial's tries in its own order. ``accepted`` (BLOCK,) and ``retry``
    (BLOCK,) are work space.
    """
    for c in range(need.shape[0]):
        for side in range(2):
            if not need[c, side]:
                continue
            xs, ys = out[c, side, 0], out[c, side, 1]
            for s in range(size):
                word, s0[s], s1[s] = _step(s0[s], s1[s])
                high = np.uint64((word >> np.uint64(32)) | _EXPONENT_52)
                low = np.uint64((word & np.uint64(0xFFFFFFFF)) | _EXPONENT_52)
                first_x = (high.view(np.float64) - _TWO_52) * _TO_UNIT - 1.0
                first_y = (low.view(np.float64) - _TWO_52) * _TO_UNIT - 1.0
                xs[s], ys[s] = first_x, first_y
                accepted[s] = first_x * first_x + first_y * first_y < 1.0
            n_retry = 0
            for s in range(size):  # the rejected trials, listed without a branch
                retry[n_retry] = s
                n_retry += not accepted[s]
            while n_retry > 0:
                # One more try for each trial still outside the disc, listed again without a
                # branch (a write at n_next <= m never clobbers an entry not yet read): a
                # rejected point is overwritten by its trial's next try. Per trial the same
                # draws in the same order as a loop until accepted, which mispredicted a
                # branch at every try and cost twice the first pass.
                n_next = 0
                for m in range(n_retry):
                    s = retry[m]
                    word, s0[s], s1[s] = _step(s0[s], s1[s])
                    # Through int64 (exact below 2^32): uint64 -> float is the slower one.
                    x = float(np.int64(word >> np.uint64(32))) * _TO_UNIT - 1.0
                    y = float(np.int64(word & np.uint64(0xFFFFFFFF))) * _TO_UNIT - 1.0
                    xs[s], ys[s] = x, y
                    retry[n_next] = s
                    n_next += not (x * x + y * y < 1.0)
                n_retry = n_next


@numba.njit(cache=True, nogil=True)
def cone_conflicts(
    vertex_a: NDArray[np.float64],
    axis_a: NDArray[np.float64],
    length_a: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    second_a: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    axis_b: NDArray[np.float64],
    length_b: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    second_b: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    draw_row: NDArray[np.int64],
    level_column: NDArray[np.int64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
    aligned: bool,
    trials: int,
    seed: int,
    cylinder: bool = False,
) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Conflict flags (B, T) of B cone pairs over T = ``trials`` trials.

    Cone arrays as in :class:`muas.risk.tdc.Cones` (batch B, N levels): ``radius`` and
    ``second`` (B, N) the discs' semi-axes along the first and the second basis vector
    (the same array for round discs).
    Cone pair b draws level i of trial t from row ``draw_row[b]`` (B,) and
    column ``level_column[b, i]`` (B, N), both ≥ 0: pairs given the same row
    and column share that draw. ``candidates`` (B, N, N) level pairs to
    compare; ``limit_sq`` = D_s². With ``aligned``, candidate (i, i) is the
    segment of relative motion from level i-1 (the vertices for i = 0) to
    level i, checked at its closest point. ``seed``: a non-negative integer;
    the same seed gives the same flags. ``cylinder``: the conflict volume is the
    cylinder of radius and half-height √``limit_sq`` about the vertical axis (the
    NMAC cylinder once the vertical is stretched to make its height its radius)
    instead of the sphere of that radius.

    Trials run in blocks of :data:`BLOCK`: per block the draws of each trial
    (its own stream, in the order of a trial at a time), then per cone pair
    its points for every trial of the block and each candidate checked for the
    whole block at once, so the flags do not depend on the block size.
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
    # Each pair's candidate level pairs as index lists (the any-pair rule's inner loop).
    pair_i = np.empty((n_batch, n_levels * n_levels), dtype=np.int64)
    pair_j = np.empty((n_batch, n_levels * n_levels), dtype=np.int64)
    for b in range(n_batch):
        n = 0
        for i in range(n_levels):
            for j in range(n_levels):
                if candidates[b, i, j]:
                    pair_i[b, n] = i
                    pair_j[b, n] = j
                    n += 1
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
    discs = np.zeros((n_columns, 2, 2, BLOCK))
    points_a = np.zeros((n_levels, 3, BLOCK))
    points_b = np.zeros((n_levels, 3, BLOCK))
    hit = np.zeros(BLOCK, dtype=np.bool_)
    nearest = np.zeros(BLOCK)
    stream_0 = np.zeros(BLOCK, dtype=np.uint64)
    stream_1 = np.zeros(BLOCK, dtype=np.uint64)
    accepted = np.zeros(BLOCK, dtype=np.bool_)
    retry = np.zeros(BLOCK, dtype=np.int64)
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
        for first in range(0, trials, BLOCK):
            size = min(BLOCK, trials - first)
            for s in range(size):
                trial_key = row_key + np.uint64(first + s + 1) * _GOLDEN * _GOLDEN
                stream_0[s] = _mix(trial_key)
                stream_1[s] = _mix(trial_key + _GOLDEN) | np.uint64(1)  # never all-zero
            _fill_discs(stream_0, stream_1, need, discs, size, accepted, retry)
            for slot in range(row_start[r], row_start[r + 1]):
                b = members[slot]
                if counts[b] == 0:
                    continue
                if aligned:
                    _aligned_block(
                        b,
                        size,
                        vertex_a,
                        vertex_b,
                        radius_a,
                        second_a,
                        radius_b,
                        second_b,
                        basis_a,
                        basis_b,
                        centre_a,
                        centre_b,
                        level_column,
                        discs,
                        needed_a,
                        candidates,
                        limit_sq,
                        points_a,
                        hit,
                        cylinder,
                    )
                else:
                    _place(
                        b,
                        0,
                        size,
                        centre_a,
                        radius_a,
                        second_a,
                        basis_a,
                        level_column,
                        discs,
                        needed_a,
                        points_a,
                    )
                    _place(
                        b,
                        1,
                        size,
                        centre_b,
                        radius_b,
                        second_b,
                        basis_b,
                        level_column,
                        discs,
                        needed_b,
                        points_b,
                    )
                    _pairs_block(
                        points_a,
                        points_b,
                        pair_i[b],
                        pair_j[b],
                        counts[b],
                        size,
                        limit_sq,
                        nearest,
                        hit,
                        cylinder,
                    )
                for s in range(size):
                    out[b, first + s] = hit[s]
    return out


@numba.njit(cache=True, nogil=True)
def _place(
    b: int,
    side: int,
    size: int,
    centre: NDArray[np.float64],
    radius: NDArray[np.float64],
    second: NDArray[np.float64],
    basis: NDArray[np.float64],
    level_column: NDArray[np.int64],
    discs: NDArray[np.float64],
    needed: NDArray[np.bool_],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """Cone b's point at each needed level for the block's trials, (N, 3, BLOCK):
    its disc draw scaled into the level's disc (an ellipse of semi-axes ``radius[b, i]``
    and ``second[b, i]``)."""
    for i in range(centre.shape[1]):
        if not needed[b, i]:
            continue
        c = level_column[b, i]
        r1, r2 = radius[b, i], second[b, i]
        for k in range(3):
            origin, e1, e2 = centre[b, i, k], basis[b, 0, k], basis[b, 1, k]
            row = out[i, k]
            dx, dy = discs[c, side, 0], discs[c, side, 1]
            for s in range(size):
                row[s] = origin + (r1 * dx[s]) * e1 + (r2 * dy[s]) * e2


@numba.njit(cache=True, nogil=True)
def _pairs_block(
    points_a: NDArray[np.float64],
    points_b: NDArray[np.float64],
    pair_i: NDArray[np.int64],
    pair_j: NDArray[np.int64],
    count: int,
    size: int,
    limit_sq: float,
    nearest: NDArray[np.float64],
    hit: NDArray[np.bool_],
    cylinder: bool,
) -> None:  # pragma: no cover - compiled
    """Any-pair rule: ``hit[s]`` when some candidate level pair of trial s is closer than D_s.

    ``nearest`` (BLOCK,) is work space: the smallest squared distance so far, a
    min-reduction the compiler vectorises (a flag per candidate would not). With
    ``cylinder`` the distance is max(horizontal, vertical): inside the cylinder of radius
    and half-height D_s when below D_s."""
    nearest[:size] = np.inf
    for n in range(count):
        ax, ay, az = points_a[pair_i[n], 0], points_a[pair_i[n], 1], points_a[pair_i[n], 2]
        bx, by, bz = points_b[pair_j[n], 0], points_b[pair_j[n], 1], points_b[pair_j[n], 2]
        if cylinder:
            for s in range(size):
                dx = ax[s] - bx[s]
                dy = ay[s] - by[s]
                dz = az[s] - bz[s]
                across = dx * dx + dy * dy
                up = dz * dz
                d = across if across > up else up
                nearest[s] = d if d < nearest[s] else nearest[s]
        else:
            for s in range(size):
                dx = ax[s] - bx[s]
                dy = ay[s] - by[s]
                dz = az[s] - bz[s]
                d = dx * dx + dy * dy + dz * dz
                nearest[s] = d if d < nearest[s] else nearest[s]
        # Every trial of the block already conflicts: the rest cannot change a flag.
        if n % 16 == 15 and nearest[:size].max() < limit_sq:
            break
    for s in range(size):
        hit[s] = nearest[s] < limit_sq


@numba.njit(cache=True, nogil=True)
def _aligned_block(
    b: int,
    size: int,
    vertex_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    second_a: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    second_b: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    centre_a: NDArray[np.float64],
    centre_b: NDArray[np.float64],
    level_column: NDArray[np.int64],
    discs: NDArray[np.float64],
    needed: NDArray[np.bool_],
    candidates: NDArray[np.bool_],
    limit_sq: float,
    work: NDArray[np.float64],
    hit: NDArray[np.bool_],
    cylinder: bool,
) -> None:  # pragma: no cover - compiled
    """Time-aligned rule for the block's trials: level by level, the segment of relative
    motion from the previous placed level to this one, at its closest point (with
    ``cylinder``: whether it passes through the cylinder, :func:`_segment_in_cylinder`).
    ``work`` (≥ 2, 3, BLOCK) holds the previous and the current relative position."""
    # A segment's start level is always placed: _needed_levels marks it needed.
    hit[:size] = False
    previous, current = work[0], work[1]
    for k in range(3):
        previous[k, :size] = vertex_a[b, k] - vertex_b[b, k]
    for i in range(centre_a.shape[1]):
        if not needed[b, i]:
            continue
        c = level_column[b, i]
        ra1, ra2 = radius_a[b, i], second_a[b, i]
        rb1, rb2 = radius_b[b, i], second_b[b, i]
        for k in range(3):
            oa, a1, a2 = centre_a[b, i, k], basis_a[b, 0, k], basis_a[b, 1, k]
            ob, b1, b2 = centre_b[b, i, k], basis_b[b, 0, k], basis_b[b, 1, k]
            xa, ya = discs[c, 0, 0], discs[c, 0, 1]
            xb, yb = discs[c, 1, 0], discs[c, 1, 1]
            row = current[k]
            for s in range(size):
                row[s] = (oa + (ra1 * xa[s]) * a1 + (ra2 * ya[s]) * a2) - (
                    ob + (rb1 * xb[s]) * b1 + (rb2 * yb[s]) * b2
                )
        if candidates[b, i, i] and cylinder:
            px, py, pz = previous[0], previous[1], previous[2]
            cx, cy, cz = current[0], current[1], current[2]
            for s in range(size):
                hit[s] |= _segment_in_cylinder(
                    px[s], py[s], pz[s], cx[s] - px[s], cy[s] - py[s], cz[s] - pz[s], limit_sq
                )
            if hit[:size].all():
                return
        elif candidates[b, i, i]:
            px, py, pz = previous[0], previous[1], previous[2]
            cx, cy, cz = current[0], current[1], current[2]
            for s in range(size):
                sx, sy, sz = cx[s] - px[s], cy[s] - py[s], cz[s] - pz[s]
                length_sq = sx * sx + sy * sy + sz * sz
                # No division by zero (numba would raise): a point segment has along = 0.
                positive = length_sq > 0.0
                along = -(px[s] * sx + py[s] * sy + pz[s] * sz) / (length_sq if positive else 1.0)
                along = min(max(along, 0.0), 1.0) if positive else 0.0
                qx, qy, qz = px[s] + along * sx, py[s] + along * sy, pz[s] + along * sz
                hit[s] |= qx * qx + qy * qy + qz * qz < limit_sq
            if hit[:size].all():
                return
        previous, current = current, previous


@numba.njit(cache=True, nogil=True)
def _segment_in_cylinder(
    px: float, py: float, pz: float, sx: float, sy: float, sz: float, limit_sq: float
) -> bool:  # pragma: no cover - compiled
    """Whether p + u·s, u in [0, 1], enters the open cylinder of radius and half-height
    √``limit_sq`` about the origin's vertical: the u where it is within the radius across
    (a quadratic) and within the half-height (linear) overlap inside [0, 1]."""
    low, high = 0.0, 1.0
    across = sx * sx + sy * sy
    offset = px * px + py * py - limit_sq
    if across > 0.0:
        half = px * sx + py * sy
        disc = half * half - across * offset
        if disc <= 0.0:
            return False
        root = np.sqrt(disc)
        low = max(low, (-half - root) / across)
        high = min(high, (-half + root) / across)
    elif offset >= 0.0:
        return False
    height = np.sqrt(limit_sq)
    if sz != 0.0:
        first, second = (-height - pz) / sz, (height - pz) / sz
        low = max(low, min(first, second))
        high = min(high, max(first, second))
    elif abs(pz) >= height:
        return False
    return low < high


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


@numba.njit(cache=True, nogil=True)
def cone_arrays(
    path: NDArray[np.float64],
    rmse: NDArray[np.float64],
    source: NDArray[np.int64],
    start: NDArray[np.int64],
    cone_steps: int,
    levels: int,
    radius_scale: float,
    spread_scale: float,
    stretch: float,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:  # pragma: no cover - compiled
    """The cones of :func:`muas.risk.tdc.build_cones` (then stretched by
    :func:`muas.risk.tdc.stretch_vertical` when ``stretch`` is not 1), computed in one
    pass, with the same arithmetic in the same order (equal to the last bit).

    ``path`` (P, S, 3), ``rmse`` (P, S, 2) (the horizontal and vertical per-axis RMSE;
    give one RMSE twice for round discs), cone m from ``path[source[m]]`` starting at
    ``start[m]`` (M,). Returns vertex, axis (M, 3), length (M,), radius, second radius
    (M, N) and basis (M, 2, 3), as :class:`muas.risk.tdc.Cones` holds them.
    """
    n_cones, steps = source.shape[0], path.shape[1]
    vertex = np.empty((n_cones, 3))
    axis = np.empty((n_cones, 3))
    length = np.empty(n_cones)
    radius = np.empty((n_cones, levels))
    second = np.empty((n_cones, levels))
    basis = np.empty((n_cones, 2, 3))
    d = np.empty(3)
    first = np.empty(3)
    for m in range(n_cones):
        p, s = source[m], start[m]
        for k in range(3):
            vertex[m, k] = path[p, s, k]
            d[k] = path[p, s + cone_steps, k] - vertex[m, k]
        size = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        for k in range(3):
            axis[m, k] = d[k] / max(size, 1e-12) if size > 1e-9 else (1.0 if k == 0 else 0.0)
        length[m] = size
        for i in range(levels):
            at = s + ((i + 1) / levels) * cone_steps
            lower = int(np.floor(at))
            upper = min(lower + 1, steps - 1)
            weight = at - lower
            radius[m, i] = radius_scale * (
                (1 - weight) * rmse[p, lower, 0] + weight * rmse[p, upper, 0]
            )
            second[m, i] = (
                radius_scale * ((1 - weight) * rmse[p, lower, 1] + weight * rmse[p, upper, 1])
            ) * spread_scale
        # orthonormal_basis: the first vector horizontal (axis × up), else axis × east.
        h0, h1 = axis[m, 1], -axis[m, 0]
        if np.sqrt(h0 * h0 + h1 * h1) > 1e-9:
            first[0], first[1], first[2] = h0, h1, 0.0
        else:
            first[0], first[1], first[2] = 0.0, axis[m, 2], -axis[m, 1]
        scale = np.sqrt(first[0] * first[0] + first[1] * first[1] + first[2] * first[2])
        for k in range(3):
            first[k] = first[k] / scale
            basis[m, 0, k] = first[k]
        a0, a1, a2 = axis[m, 0], axis[m, 1], axis[m, 2]
        basis[m, 1, 0] = a1 * first[2] - a2 * first[1]
        basis[m, 1, 1] = a2 * first[0] - a0 * first[2]
        basis[m, 1, 2] = a0 * first[1] - a1 * first[0]
        if stretch != 1.0:
            vertex[m, 2] = vertex[m, 2] * stretch
            for k in range(3):
                d[k] = axis[m, k] * length[m]
            d[2] = d[2] * stretch
            size = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            for k in range(3):
                axis[m, k] = d[k] / max(size, 1e-12) if size > 1e-9 else (1.0 if k == 0 else 0.0)
            length[m] = size
            basis[m, 0, 2] = basis[m, 0, 2] * stretch
            basis[m, 1, 2] = basis[m, 1, 2] * stretch
    return vertex, axis, length, radius, second, basis


@numba.njit(cache=True, nogil=True)
def disc_reach(
    radius: NDArray[np.float64], second: NDArray[np.float64], basis: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """(M, N): :func:`muas.risk.tdc.reach` of elliptical discs or a stretched basis — the
    largest singular value of each level's [r₁·e₁, r₂·e₂], the same arithmetic."""
    n_cones, levels = radius.shape
    out = np.empty((n_cones, levels))
    for m in range(n_cones):
        for i in range(levels):
            r1, r2 = radius[m, i], second[m, i]
            u0, u1, u2 = r1 * basis[m, 0, 0], r1 * basis[m, 0, 1], r1 * basis[m, 0, 2]
            v0, v1, v2 = r2 * basis[m, 1, 0], r2 * basis[m, 1, 1], r2 * basis[m, 1, 2]
            a = u0 * u0 + u1 * u1 + u2 * u2
            b = u0 * v0 + u1 * v1 + u2 * v2
            c = v0 * v0 + v1 * v1 + v2 * v2
            half = (a - c) / 2
            out[m, i] = np.sqrt((a + c) / 2 + np.sqrt(half * half + b * b))
    return out


@numba.njit(cache=True, nogil=True)
def candidate_levels(
    vertex_a: NDArray[np.float64],
    axis_a: NDArray[np.float64],
    length_a: NDArray[np.float64],
    reach_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    axis_b: NDArray[np.float64],
    length_b: NDArray[np.float64],
    reach_b: NDArray[np.float64],
    limit: float,
    outer: float,
    aligned: bool,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:  # pragma: no cover - compiled
    """:func:`muas.risk.tdc._candidates` in one pass (the same arithmetic in the same
    order): the level pairs worth measuring (B, N, N) and the pairs certain to conflict
    (B,), from the cones' vertices, axes (B, 3), lengths (B,) and disc reaches (B, N)."""
    n_batch, levels = reach_a.shape
    possible = np.zeros((n_batch, levels, levels), dtype=np.bool_)
    certain = np.zeros(n_batch, dtype=np.bool_)
    centre_a = np.empty((levels, 3))
    centre_b = np.empty((levels, 3))
    for b in range(n_batch):
        for i in range(levels):
            fraction = (i + 1) / levels
            along_a, along_b = length_a[b] * fraction, length_b[b] * fraction
            for k in range(3):
                centre_a[i, k] = vertex_a[b, k] + along_a * axis_a[b, k]
                centre_b[i, k] = vertex_b[b, k] + along_b * axis_b[b, k]
        if not aligned:
            for i in range(levels):
                for j in range(levels):
                    d0 = centre_a[i, 0] - centre_b[j, 0]
                    d1 = centre_a[i, 1] - centre_b[j, 1]
                    d2 = centre_a[i, 2] - centre_b[j, 2]
                    gap = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    pair_reach = reach_a[b, i] + reach_b[b, j]
                    possible[b, i, j] = gap - pair_reach < outer
                    certain[b] |= gap + pair_reach < limit
            continue
        # Time-aligned: segment i from the relative position at level i-1 (the vertices
        # before level 0) to level i; its points move by at most the larger reach.
        p0 = vertex_a[b, 0] - vertex_b[b, 0]
        p1 = vertex_a[b, 1] - vertex_b[b, 1]
        p2 = vertex_a[b, 2] - vertex_b[b, 2]
        previous_reach = 0.0
        for i in range(levels):
            q0 = centre_a[i, 0] - centre_b[i, 0]
            q1 = centre_a[i, 1] - centre_b[i, 1]
            q2 = centre_a[i, 2] - centre_b[i, 2]
            s0, s1, s2 = q0 - p0, q1 - p1, q2 - p2
            length_sq = s0 * s0 + s1 * s1 + s2 * s2
            along = -(p0 * s0 + p1 * s1 + p2 * s2) / (length_sq if length_sq > 0 else 1.0)
            along = min(max(along, 0.0), 1.0)
            c0, c1, c2 = p0 + along * s0, p1 + along * s1, p2 + along * s2
            gap = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            level_reach = reach_a[b, i] + reach_b[b, i]
            segment_reach = max(level_reach, previous_reach)
            possible[b, i, i] = gap - segment_reach < outer
            certain[b] |= gap + segment_reach < limit
            p0, p1, p2, previous_reach = q0, q1, q2, level_reach
    return possible, certain
