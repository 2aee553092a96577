"""Compiled inner loop of the TDC estimate (numba).

Per trial it places one point per level in each cone from the pre-drawn
uniform numbers and checks the candidate level pairs, stopping at the first
pair closer than D_s. Nothing of size trials × N² is ever materialised, which
is what makes the any-pair rule affordable. Random numbers come from the
caller's numpy Generator, so results are tied to its seed. The joint
``event`` of :mod:`muas.risk.tdc` lets the cones starting 0..k−1 steps ahead
of one aircraft pair share one trial's draws (the same draw at the same
future time): :func:`shared_cone_conflicts` looks them up by row and
column. Compiles on first use (cached on disk), not at import.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True, nogil=True)
def _place(
    vertex: NDArray[np.float64],
    axis: NDArray[np.float64],
    length: float,
    radius: NDArray[np.float64],
    basis: NDArray[np.float64],
    xi: NDArray[np.float64],
    needed: NDArray[np.bool_],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    levels = radius.shape[0]
    for i in range(levels):
        if not needed[i]:
            continue  # no candidate pair uses this level: skip its transcendentals
        along = length * (i + 1) / levels
        rho = radius[i] * math.sqrt(xi[i, 0])
        cos = math.cos(2.0 * math.pi * xi[i, 1])
        # sin(2πξ) from cos: one transcendental call instead of two (the hot spot).
        sin = math.sqrt(max(0.0, 1.0 - cos * cos))
        if xi[i, 1] > 0.5:
            sin = -sin
        u = rho * cos
        v = rho * sin
        for k in range(3):
            out[i, k] = vertex[k] + along * axis[k] + u * basis[0, k] + v * basis[1, k]


@numba.njit(cache=True, nogil=True)
def cone_conflicts(
    vertex_a: NDArray[np.float64],
    axis_a: NDArray[np.float64],
    length_a: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    xi_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    axis_b: NDArray[np.float64],
    length_b: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    xi_b: NDArray[np.float64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
    aligned: bool,
) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Conflict flags (B, T) of B cone pairs over T trials.

    Cone arrays as in :class:`muas.risk.tdc.Cones` (batch B, N levels);
    ``xi_*`` (B, T, N, 2) uniform draws; ``candidates`` (B, N, N) level pairs
    to compare; ``limit_sq`` = D_s². With ``aligned``, candidate (i, i) is the
    segment of relative motion from level i-1 (the vertices for i = 0) to
    level i, checked at its closest point.
    """
    n_batch, n_trials, n_levels, _ = xi_a.shape
    out = np.zeros((n_batch, n_trials), dtype=np.bool_)
    pairs_i, pairs_j, counts, needed_a, needed_b = _candidate_pairs(candidates, aligned)
    points_a = np.zeros((n_levels, 3))
    points_b = np.zeros((n_levels, 3))
    for flat in range(n_batch * n_trials):
        b = flat // n_trials
        t = flat % n_trials
        _place(
            vertex_a[b],
            axis_a[b],
            length_a[b],
            radius_a[b],
            basis_a[b],
            xi_a[b, t],
            needed_a[b],
            points_a,
        )
        _place(
            vertex_b[b],
            axis_b[b],
            length_b[b],
            radius_b[b],
            basis_b[b],
            xi_b[b, t],
            needed_b[b],
            points_b,
        )
        if aligned:
            out[b, t] = _segments_conflict(
                vertex_a[b], vertex_b[b], points_a, points_b, candidates[b], limit_sq
            )
        else:
            out[b, t] = _pairs_conflict(
                points_a, points_b, pairs_i[b], pairs_j[b], counts[b], limit_sq
            )
    return out


@numba.njit(cache=True, nogil=True)
def shared_cone_conflicts(
    vertex_a: NDArray[np.float64],
    axis_a: NDArray[np.float64],
    length_a: NDArray[np.float64],
    radius_a: NDArray[np.float64],
    basis_a: NDArray[np.float64],
    xi_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    axis_b: NDArray[np.float64],
    length_b: NDArray[np.float64],
    radius_b: NDArray[np.float64],
    basis_b: NDArray[np.float64],
    xi_b: NDArray[np.float64],
    draw_row: NDArray[np.int64],
    level_column: NDArray[np.int64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
    aligned: bool,
) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """As :func:`cone_conflicts`, with draws that several cone pairs share.

    ``xi_*`` (R, T, M, 2): cone pair b at level i uses
    ``xi_*[draw_row[b], t, level_column[b, i]]`` (``draw_row`` (B,),
    ``level_column`` (B, N)). A separate entry point so that the
    ``product`` path keeps its direct indexing (and its speed).
    """
    n_trials = xi_a.shape[1]
    n_batch, n_levels = level_column.shape
    out = np.zeros((n_batch, n_trials), dtype=np.bool_)
    pairs_i, pairs_j, counts, needed_a, needed_b = _candidate_pairs(candidates, aligned)
    points_a = np.zeros((n_levels, 3))
    points_b = np.zeros((n_levels, 3))
    for flat in range(n_batch * n_trials):
        b = flat // n_trials
        t = flat % n_trials
        row = draw_row[b]
        _place_at(
            vertex_a[b],
            axis_a[b],
            length_a[b],
            radius_a[b],
            basis_a[b],
            xi_a[row, t],
            level_column[b],
            needed_a[b],
            points_a,
        )
        _place_at(
            vertex_b[b],
            axis_b[b],
            length_b[b],
            radius_b[b],
            basis_b[b],
            xi_b[row, t],
            level_column[b],
            needed_b[b],
            points_b,
        )
        if aligned:
            out[b, t] = _segments_conflict(
                vertex_a[b], vertex_b[b], points_a, points_b, candidates[b], limit_sq
            )
        else:
            out[b, t] = _pairs_conflict(
                points_a, points_b, pairs_i[b], pairs_j[b], counts[b], limit_sq
            )
    return out


@numba.njit(cache=True, nogil=True)
def _segments_conflict(
    vertex_a: NDArray[np.float64],
    vertex_b: NDArray[np.float64],
    points_a: NDArray[np.float64],
    points_b: NDArray[np.float64],
    candidates: NDArray[np.bool_],
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    # Scalars only: small temporary arrays would be heap allocations in the loop.
    px = vertex_a[0] - vertex_b[0]
    py = vertex_a[1] - vertex_b[1]
    pz = vertex_a[2] - vertex_b[2]
    for i in range(points_a.shape[0]):
        cx = points_a[i, 0] - points_b[i, 0]
        cy = points_a[i, 1] - points_b[i, 1]
        cz = points_a[i, 2] - points_b[i, 2]
        if candidates[i, i]:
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
def _place_at(
    vertex: NDArray[np.float64],
    axis: NDArray[np.float64],
    length: float,
    radius: NDArray[np.float64],
    basis: NDArray[np.float64],
    xi: NDArray[np.float64],
    columns: NDArray[np.int64],
    needed: NDArray[np.bool_],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    # As _place, with level i's draw in row columns[i] of xi (M, 2).
    levels = radius.shape[0]
    for i in range(levels):
        if not needed[i]:
            continue
        along = length * (i + 1) / levels
        c = columns[i]
        rho = radius[i] * math.sqrt(xi[c, 0])
        cos = math.cos(2.0 * math.pi * xi[c, 1])
        sin = math.sqrt(max(0.0, 1.0 - cos * cos))
        if xi[c, 1] > 0.5:
            sin = -sin
        u = rho * cos
        v = rho * sin
        for k in range(3):
            out[i, k] = vertex[k] + along * axis[k] + u * basis[0, k] + v * basis[1, k]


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


@numba.njit(cache=True, nogil=True)
def _pairs_conflict(
    points_a: NDArray[np.float64],
    points_b: NDArray[np.float64],
    pairs_i: NDArray[np.int64],
    pairs_j: NDArray[np.int64],
    count: int,
    limit_sq: float,
) -> bool:  # pragma: no cover - compiled
    for m in range(count):
        i = pairs_i[m]
        j = pairs_j[m]
        dx = points_a[i, 0] - points_b[j, 0]
        dy = points_a[i, 1] - points_b[j, 1]
        dz = points_a[i, 2] - points_b[j, 2]
        if dx * dx + dy * dy + dz * dz < limit_sq:
            return True
    return False
