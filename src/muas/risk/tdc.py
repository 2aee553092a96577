"""Trajectory dispersion cones (TDC) and their Monte Carlo collision probability (paper §2.2).

A cone per aircraft: vertex at the (predicted) start position, axis toward
the predicted position ``cone_steps`` ahead, length L = |d|, radius
r(t) = ``radius_scale`` · RMSE(t) of the predictor. Axially stratified
sampling: N levels t_i = i·L/N, one point per level drawn uniformly in the
disk of radius r(t_i) (ρ = r·√ξ1, the square root makes it uniform; the
paper's typesetting drops it).

Two conflict rules:

- ``any-pair`` (the paper): a trial is a conflict when *any* pair of points,
  one per cone, is closer than D_s. With N points per cone it compares N²
  pairs across different times, so the estimate grows with N.
- ``time-aligned``: points at the same level (the same future time) are
  compared, and between consecutive levels the relative position is taken as
  moving on a straight segment (so that at 100 m/s closing speed two aircraft
  cannot jump past each other between samples); it estimates the probability
  that the aircraft come within D_s of each other *at the same time*, the
  event that matters.

P_c = conflicts / trials, with standard error √(p(1−p)/n). The joint risk
over the next k steps combines the cones starting at the predicted positions
0..k−1 steps ahead, in one of two ways (``TdcSettings.joint``):

- ``product`` (the paper): P_total = 1 − Π(1 − P_c), as if the k windows
  were independent. They overlap by most of their length, so nearly the
  same event is counted k times (ten windows at 5 % each read as 40 %).
- ``event``: P_total is the probability of one event, "a conflict in any of
  the k windows". Each Monte Carlo trial is one realisation of both
  aircraft's positions, drawn once per pair: the uniform draws ξ belong to a
  future *time* (level i of the cone starting s steps ahead lies at
  s + i·Tc/N steps), and every window that reaches that time uses the same
  ξ. A trial conflicts if any of its windows does; P_total is the share of
  conflicting trials, with the binomial standard error. A window certain to
  conflict makes every trial conflict (P_total = 1).

Either way the per-window P_c (``p_by_start``) keep their meaning.
Everything is vectorised over pairs, start steps, trials and points.

The default radius scale, 2, gives the disk the per-axis variance of a
Gaussian of standard deviation RMSE(t) (a uniform disk of radius r has
in-plane variance r²/4 per axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from muas.errors import MuasInputError
from muas.risk.base import RiskEstimate, check_pair
from muas.risk.kernels import candidate_levels, cone_arrays, cone_conflicts, disc_reach
from muas.types import FloatArray

Rule = Literal["any-pair", "time-aligned"]
Joint = Literal["product", "event"]
Volume = Literal["ellipsoid", "cylinder"]


@dataclass(frozen=True)
class TdcSettings:
    """Settings of the TDC estimator (paper values by default)."""

    trials: int = 1000
    """Monte Carlo trials per probability (paper: 1000)."""
    levels: int = 20
    """N: sampled points per cone, one per axial level."""
    cone_steps: int = 10
    """Tc: cone length in predictor steps."""
    joint_steps: int = 10
    """k: cones starting 0..k−1 steps ahead are combined into P_total."""
    separation_m: float = 40.0
    """D_s: points closer than this are a conflict (paper: 40 m)."""
    vertical_separation_m: float | None = None
    """Vertical half-height of the conflict volume, m. ``None`` (the paper): a sphere
    of radius D_s. A value: an ellipsoid D_s in radius horizontally and this high
    above and below, so that the estimate can ask about the volume a safety case
    counts, e.g. the NMAC volume (500 ft across and ±100 ft high: D_s = 152.4 m,
    this 30.48 m; the ellipsoid lies inside that cylinder, touching it at the
    middle and at the top and bottom). Computed exactly by stretching the vertical
    axis by D_s / this, where the volume is a sphere of radius D_s."""
    vertical_volume: Volume = "ellipsoid"
    """The conflict volume's shape with ``vertical_separation_m``: ``ellipsoid`` (inside
    the cylinder; misses its rims: a pass 141 m across and 26 m above is in the NMAC
    cylinder, outside the ellipsoid) or ``cylinder`` (D_s across and the vertical
    separation above and below, exactly the NMAC volume's shape). Both computed exactly
    in the stretched frame (the cylinder: max(horizontal, vertical) distance below D_s)."""
    vertical_spread_scale: float = 1.0
    """The discs' second semi-axis (the one out of the horizontal plane: vertical for a
    level cone) times this: relative to the horizontal one where the forecast's spread
    is one per-axis RMSE, or to the forecast's own vertical RMSE where it has one (1:
    the paper's round discs, or the vertical spread as given). Forecast errors of
    aircraft are mostly horizontal (encounter-model traffic, per axis: vertical 12 m
    against horizontal 45 m at 10 s for ``blend``), and a flat conflict volume
    (``vertical_separation_m``) makes the vertical spread count D_s / that many times
    over."""
    alert_threshold: float = 0.1
    """Alert when P_total exceeds this (paper: 0.1)."""
    radius_scale: float = 2.0
    """r(t) = radius_scale · RMSE(t)."""
    rule: Rule = "any-pair"
    """Conflict rule: ``any-pair`` (the paper) or ``time-aligned``."""
    joint: Joint = "product"
    """How the k windows combine into P_total: ``product`` (the paper,
    1 − Π(1 − P_c), windows taken as independent) or ``event`` (the share of
    trials with a conflict in any window, one realisation per trial shared by
    all windows; see the module docstring)."""

    def __post_init__(self) -> None:
        for name in ("trials", "levels", "cone_steps", "joint_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise MuasInputError(f"TDC {name} must be an integer >= 1, got {value!r}")
        if not (self.separation_m > 0 and math.isfinite(self.separation_m)):
            raise MuasInputError(f"separation must be a positive distance, got {self.separation_m}")
        scale = self.vertical_spread_scale
        if not (scale > 0 and math.isfinite(scale)):
            raise MuasInputError(f"vertical spread scale must be positive, got {scale}")
        vertical = self.vertical_separation_m
        if vertical is not None and not (vertical > 0 and math.isfinite(vertical)):
            raise MuasInputError(f"vertical separation must be a positive distance, got {vertical}")
        if not 0 <= self.alert_threshold <= 1:
            raise MuasInputError(f"alert threshold must be in [0, 1], got {self.alert_threshold}")
        if not self.radius_scale >= 0:
            raise MuasInputError(f"radius scale must be >= 0, got {self.radius_scale}")
        if self.rule not in ("any-pair", "time-aligned"):
            raise MuasInputError(f"unknown TDC rule {self.rule!r} (any-pair, time-aligned)")
        if self.joint not in ("product", "event"):
            raise MuasInputError(f"unknown TDC joint {self.joint!r} (product, event)")
        if self.vertical_volume not in ("ellipsoid", "cylinder"):
            raise MuasInputError(
                f"unknown TDC vertical volume {self.vertical_volume!r} (ellipsoid, cylinder)"
            )
        if self.vertical_volume == "cylinder" and self.vertical_separation_m is None:
            raise MuasInputError("a cylindrical conflict volume needs a vertical separation")

    @property
    def cylinder(self) -> bool:
        """Whether the conflict volume is a cylinder (else a sphere or an ellipsoid)."""
        return self.vertical_volume == "cylinder" and self.vertical_separation_m is not None

    @property
    def reach_limit_m(self) -> float:
        """Distance (in the stretched frame) beyond which no point is in the conflict
        volume: D_s, or D_s·√2 for the cylinder (its rim), the bound of the impossible
        shortcut; the certain one keeps D_s (the sphere inside the volume)."""
        return self.separation_m * (math.sqrt(2.0) if self.cylinder else 1.0)

    @property
    def vertical_stretch(self) -> float | None:
        """D_s / vertical separation: the factor that makes the conflict volume a
        sphere of radius D_s (``None`` for the paper's sphere)."""
        if self.vertical_separation_m is None:
            return None
        return self.separation_m / self.vertical_separation_m

    @property
    def steps_needed(self) -> int:
        """Forecast steps the joint estimate needs: k − 1 + Tc."""
        return self.joint_steps - 1 + self.cone_steps


@dataclass(frozen=True)
class Cones:
    """A batch of cones; leading shape (...,) is any batch shape."""

    vertex: FloatArray
    """(..., 3) metres."""
    axis: FloatArray
    """(..., 3) unit vectors (x if the cone has no length)."""
    length: FloatArray
    """(...,) metres."""
    radius: FloatArray
    """(..., N) radius at each level t_i = i·L/N, metres (along the first basis vector,
    horizontal)."""
    basis: FloatArray
    """(..., 2, 3): two unit vectors orthogonal to the axis and to each other."""
    radius_2: FloatArray | None = None
    """(..., N) the discs' semi-axis along the second basis vector (out of the horizontal
    plane), metres; None: ``radius`` (round discs)."""

    @property
    def second_radius(self) -> FloatArray:
        """The semi-axis along the second basis vector, (..., N)."""
        return self.radius if self.radius_2 is None else self.radius_2


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    # np.cross costs more in argument handling than in arithmetic at these sizes.
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def orthonormal_basis(axis: FloatArray) -> FloatArray:
    # First vector horizontal (axis × up); a vertical axis has none, so take axis × east.
    horizontal = np.stack([axis[..., 1], -axis[..., 0], np.zeros_like(axis[..., 0])], axis=-1)
    norm = np.sqrt(horizontal[..., 0] ** 2 + horizontal[..., 1] ** 2)[..., None]
    east_normal = np.stack([np.zeros_like(axis[..., 0]), axis[..., 2], -axis[..., 1]], axis=-1)
    first = np.where(norm > 1e-9, horizontal, east_normal)
    first = first / np.sqrt(np.sum(first**2, axis=-1, keepdims=True))
    return np.stack([first, _cross(axis, first)], axis=-2)


def stretch_vertical(cones: Cones, factor: float) -> Cones:
    """The cones with every vertical coordinate multiplied by ``factor``.

    A linear map, so a point of a cone maps to the same point of the stretched
    cone: vertices and axes (through the tip) are stretched, the basis vectors
    too (they stop being unit vectors; the radius keeps its meaning as the
    scale of the disc draw). An ellipsoidal conflict volume D_s across and
    D_s / ``factor`` high becomes the sphere of radius D_s."""
    scale = np.array([1.0, 1.0, factor])
    vertex = cones.vertex * scale
    d = cones.axis * cones.length[..., None] * scale
    length = np.linalg.norm(d, axis=-1)
    axis = np.where(length[..., None] > 1e-9, d / np.maximum(length, 1e-12)[..., None], [1.0, 0, 0])
    return Cones(vertex, axis, length, cones.radius, cones.basis * scale, cones.radius_2)


def reach(cones: Cones, settings: TdcSettings) -> FloatArray:
    """(..., N): how far a disc point of each level can lie from the level's centre.

    The radius for round discs of an orthonormal basis; else the largest singular value
    of the level's [r₁·e₁, r₂·e₂] (elliptical discs, or a basis stretched by
    :func:`stretch_vertical`): the bound that the certain and impossible shortcuts need
    to stay exact."""
    if cones.radius_2 is None and settings.vertical_stretch is None:
        return cones.radius
    shape = cones.radius.shape
    c = np.ascontiguousarray
    result: FloatArray = disc_reach(
        c(cones.radius.reshape(-1, shape[-1])),
        c(cones.second_radius.reshape(-1, shape[-1])),
        c(cones.basis.reshape(-1, 2, 3)),
    ).reshape(shape)
    return result


def build_cones(
    path: FloatArray, rmse: FloatArray, start: NDArray[np.int_] | int, settings: TdcSettings
) -> Cones:
    """Cones from forecast paths.

    Args:
        path: (..., S, 3): position now (index 0) and at each forecast step.
        rmse: (..., S): per-axis RMSE at each index (0 now); or (..., S, 2): the
            horizontal per-axis RMSE and the vertical one (elliptical discs).
        start: start index of each cone (the vertex), scalar or (...,).
        settings: Tc, N, the radius scale and the vertical spread scale.

    Returns:
        Cones with vertex ``path[start]`` and axis toward ``path[start + Tc]``, in
        float64 (:func:`muas.risk.kernels.cone_arrays`).
    """
    steps = path.shape[-2]
    batch = path.shape[:-2]
    start = np.broadcast_to(np.asarray(start, dtype=np.int64), batch)
    end = start + settings.cone_steps
    if (end > steps - 1).any():
        raise MuasInputError(
            f"the forecast has {steps - 1} steps; a cone of {settings.cone_steps} steps "
            f"starting {int(start.max())} ahead needs {int(end.max())}"
        )
    anisotropic = rmse.ndim == path.ndim
    flat_path = np.ascontiguousarray(path, dtype=np.float64).reshape(-1, steps, 3)
    count = flat_path.shape[0]
    # An RMSE shared by the batch broadcasts to it (as the numpy indexing before did).
    spread_shape = rmse.shape[path.ndim - 1 :]
    rmse = np.broadcast_to(rmse, (*batch, steps, *spread_shape))
    vertex, axis, length, radius, second, basis = cone_arrays(
        flat_path,
        _spread_pairs(rmse.reshape(count, steps, *spread_shape)),
        np.arange(count, dtype=np.int64),
        np.ascontiguousarray(start.reshape(count)),
        settings.cone_steps,
        settings.levels,
        settings.radius_scale,
        settings.vertical_spread_scale,
        1.0,
    )
    round_discs = not anisotropic and settings.vertical_spread_scale == 1.0
    n = settings.levels
    return Cones(
        vertex.reshape(*batch, 3),
        axis.reshape(*batch, 3),
        length.reshape(batch),
        radius.reshape(*batch, n),
        basis.reshape(*batch, 2, 3),
        None if round_discs else second.reshape(*batch, n),
    )


def _spread_pairs(rmse: FloatArray) -> FloatArray:
    """(P, S, 2) contiguous: the horizontal and vertical RMSE, from (P, S) (the same RMSE
    for both: round discs) or (P, S, 2)."""
    if rmse.ndim == 2:
        rmse = np.stack([rmse, rmse], axis=-1)
    return np.ascontiguousarray(rmse, dtype=np.float64)


def sample_cones(cones: Cones, trials: int, rng: np.random.Generator) -> FloatArray:
    """Axially stratified samples: (..., trials, N, 3), one point per level per trial."""
    shape = (*cones.length.shape, trials, cones.radius.shape[-1])
    xi1 = rng.random(shape)
    xi2 = rng.random(shape)
    rho = np.sqrt(xi1)
    phi = 2.0 * np.pi * xi2
    centre = level_centres(cones)[..., None, :, :]  # (..., 1, N, 3)
    e1 = cones.basis[..., None, None, 0, :]
    e2 = cones.basis[..., None, None, 1, :]
    r1, r2 = cones.radius[..., None, :], cones.second_radius[..., None, :]
    points: FloatArray = (
        centre + (r1 * rho * np.cos(phi))[..., None] * e1 + (r2 * rho * np.sin(phi))[..., None] * e2
    )
    return points


def level_centres(cones: Cones) -> FloatArray:
    """Axis point of every level, (..., N, 3)."""
    levels = cones.radius.shape[-1]
    axial = cones.length[..., None] * (np.arange(1, levels + 1) / levels)
    result: FloatArray = cones.vertex[..., None, :] + axial[..., None] * cones.axis[..., None, :]
    return result


def segment_in_cylinder(start: FloatArray, end: FloatArray, radius: float) -> NDArray[np.bool_]:
    """Whether segments start→end (..., 3) enter the open cylinder of ``radius`` and
    half-height ``radius`` about the origin's vertical (the kernel's test, vectorised):
    the stretch of the segment within the radius across and the one within the
    half-height overlap."""
    step = end - start
    across = step[..., 0] ** 2 + step[..., 1] ** 2
    offset = start[..., 0] ** 2 + start[..., 1] ** 2 - radius**2
    half = start[..., 0] * step[..., 0] + start[..., 1] * step[..., 1]
    disc = half**2 - across * offset
    moving = across > 0
    root = np.sqrt(np.maximum(disc, 0.0))
    safe = np.where(moving, across, 1.0)
    low = np.where(moving, np.maximum((-half - root) / safe, 0.0), 0.0)
    high = np.where(moving, np.minimum((-half + root) / safe, 1.0), 1.0)
    inside = np.where(moving, disc > 0, offset < 0)
    climbing = step[..., 2] != 0
    rate = np.where(climbing, step[..., 2], 1.0)
    first, second = (-radius - start[..., 2]) / rate, (radius - start[..., 2]) / rate
    low = np.where(climbing, np.maximum(low, np.minimum(first, second)), low)
    high = np.where(climbing, np.minimum(high, np.maximum(first, second)), high)
    inside &= climbing | (np.abs(start[..., 2]) < radius)
    result: NDArray[np.bool_] = inside & (low < high)
    return result


def segment_distance_sq(start: FloatArray, end: FloatArray) -> FloatArray:
    """Squared distance from the origin to segments start→end, (...,) from (..., 3)."""
    step = end - start
    length_sq = np.sum(step**2, axis=-1)
    along = np.clip(-np.sum(start * step, axis=-1) / np.where(length_sq > 0, length_sq, 1.0), 0, 1)
    closest = start + along[..., None] * step
    result: FloatArray = np.sum(closest**2, axis=-1)
    return result


def _candidates(
    a: Cones, b: Cones, settings: TdcSettings
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Level pairs worth measuring (B, N, N), and entries certain to conflict (B,).

    Any-pair: level pair (i, j) when the level centres are within D_s (the cylinder: its
    rim, ``reach_limit_m``) plus both discs' reach; time-aligned: only the diagonal, the
    segment of relative motion from level i-1 (the vertices before level 0) to level i,
    whose points move by at most the larger reach of its ends. Certain: some level pair
    (segment) within D_s even with both points at the edge of their discs."""
    possible, certain = candidate_levels(
        *_placement(a),
        np.ascontiguousarray(reach(a, settings), dtype=np.float64),
        *_placement(b),
        np.ascontiguousarray(reach(b, settings), dtype=np.float64),
        settings.separation_m,
        settings.reach_limit_m,
        settings.rule == "time-aligned",
    )
    return possible, certain


def _placement(cones: Cones) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Contiguous vertex (B, 3), axis (B, 3) and length (B,): where the levels lie."""
    c = np.ascontiguousarray
    return (
        c(cones.vertex, dtype=np.float64),
        c(cones.axis, dtype=np.float64),
        c(cones.length, dtype=np.float64),
    )


def conflict_probability(
    a: Cones, b: Cones, settings: TdcSettings, rng: np.random.Generator
) -> FloatArray:
    """P_c for each cone pair of a batch (B,), by Monte Carlo where it is needed.

    Level pairs (or, time-aligned, segments) that cannot come within D_s are
    never measured; an entry certain to conflict whatever the draw has
    P_c = 1 exactly, and one where nothing can conflict has P_c = 0: only the
    uncertain entries are sampled, each with its own draws.
    """
    possible, certain = _candidates(a, b, settings)
    p = np.where(certain, 1.0, 0.0)
    todo = possible.any(axis=(1, 2)) & ~certain
    if not todo.any():
        return p
    n_todo, levels = int(todo.sum()), a.radius.shape[-1]
    hit = cone_conflicts(
        *_arrays(_select(a, todo)),
        *_arrays(_select(b, todo)),
        np.arange(n_todo, dtype=np.int64),  # every cone pair its own draws
        np.ascontiguousarray(np.broadcast_to(np.arange(levels, dtype=np.int64), (n_todo, levels))),
        np.ascontiguousarray(possible[todo]),
        float(settings.separation_m**2),
        settings.rule == "time-aligned",
        settings.trials,
        _kernel_seed(rng),
        settings.cylinder,
    )
    p[todo] = hit.mean(axis=-1)
    return p


def time_columns(settings: TdcSettings) -> NDArray[np.int64]:
    """(k, N): the future-time column of level i of the cone starting s steps ahead.

    Level i (1..N) of that cone lies at s + i·Tc/N steps; columns count these
    times on the grid of gcd(N, Tc)/N steps from the first level of the first
    cone, so that equal times share a column (and one trial's draw).
    """
    n, tc = settings.levels, settings.cone_steps
    g = math.gcd(n, tc)
    starts = np.arange(settings.joint_steps)[:, None]
    levels = np.arange(1, n + 1)[None, :]
    result: NDArray[np.int64] = ((starts * n + levels * tc) // g - tc // g).astype(np.int64)
    return result


def event_probability(
    a: Cones, b: Cones, settings: TdcSettings, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Per-window P_c (P, k) and the joint P_total (P,) as one event.

    ``a`` and ``b`` hold P·k cone pairs, pair-major (pair p's cones starting
    0..k−1 steps ahead at rows p·k..p·k+k−1). Each trial draws one ξ per
    future time and aircraft, shared by every window of its pair; a trial
    conflicts when any window does (a window certain to conflict: all
    trials). The same certain / impossible shortcuts as
    :func:`conflict_probability` apply to each window.
    """
    k = settings.joint_steps
    n_pairs = a.length.shape[0] // k
    possible, certain = _candidates(a, b, settings)
    p = np.where(certain, 1.0, 0.0)
    todo = possible.any(axis=(1, 2)) & ~certain
    total = certain.reshape(n_pairs, k).any(axis=1).astype(float)
    if not todo.any():
        return p.reshape(n_pairs, k), total
    pair = np.repeat(np.arange(n_pairs), k)[todo]
    start = np.tile(np.arange(k), n_pairs)[todo]
    hit: NDArray[np.bool_] = cone_conflicts(
        *_arrays(_select(a, todo)),
        *_arrays(_select(b, todo)),
        pair.astype(np.int64),  # the windows of one pair share its draws ...
        np.ascontiguousarray(time_columns(settings)[start]),  # ... by future time
        np.ascontiguousarray(possible[todo]),
        float(settings.separation_m**2),
        settings.rule == "time-aligned",
        settings.trials,
        _kernel_seed(rng),
        settings.cylinder,
    )
    p[todo] = hit.mean(axis=-1)
    by_window = np.zeros((n_pairs * k, settings.trials), dtype=bool)
    by_window[todo] = hit
    any_window = by_window.reshape(n_pairs, k, settings.trials).any(axis=1).mean(axis=-1)
    total = np.where(total == 1.0, 1.0, any_window)
    return p.reshape(n_pairs, k), total


def _kernel_seed(rng: np.random.Generator) -> int:
    """The kernel's seed: one draw from the caller's generator per call."""
    return int(rng.integers(0, 2**63 - 1))


def _arrays(
    cones: Cones,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    def c(values: FloatArray) -> FloatArray:
        return np.ascontiguousarray(values, dtype=np.float64)

    radius = c(cones.radius)
    # Round discs pass the radius itself as the second semi-axis: no copy.
    second = radius if cones.radius_2 is None else c(cones.radius_2)
    return c(cones.vertex), c(cones.axis), c(cones.length), radius, second, c(cones.basis)


def _select(cones: Cones, mask: NDArray[np.bool_]) -> Cones:
    """Entries of ``mask`` (over the leading axes), flattened to one batch axis."""
    if mask.ndim == 1 and cones.length.ndim == 1 and mask.all():
        return cones  # every entry, already one batch axis: no copies
    return Cones(
        cones.vertex[mask],
        cones.axis[mask],
        cones.length[mask],
        cones.radius[mask],
        cones.basis[mask],
        None if cones.radius_2 is None else cones.radius_2[mask],
    )


@dataclass(frozen=True)
class TdcEstimator:
    """The TDC Monte Carlo estimator; implements :class:`muas.risk.base.RiskEstimator`."""

    settings: TdcSettings = field(default_factory=TdcSettings)

    @property
    def name(self) -> str:
        return f"tdc-{self.settings.rule}"

    def estimate(
        self,
        path_a: FloatArray,
        rmse_a: FloatArray,
        path_b: FloatArray,
        rmse_b: FloatArray,
        rng: np.random.Generator,
    ) -> RiskEstimate:
        """Risk for pairs: paths (P, S, 3) now + forecast steps, RMSE (P, S) or (P, S, 2)
        (horizontal, vertical); S ≥ k + Tc."""
        s = self.settings
        path_a, rmse_a, path_b, rmse_b = check_pair(path_a, rmse_a, path_b, rmse_b)
        k, n_pairs = s.joint_steps, path_a.shape[0]
        flat_a, flat_b = self._cones(path_a, rmse_a, path_b, rmse_b)
        if s.joint == "event":
            p, total = event_probability(flat_a, flat_b, s, rng)
            return RiskEstimate.from_probabilities(p, s.trials, s.alert_threshold, p_total=total)
        p = conflict_probability(flat_a, flat_b, s, rng).reshape(n_pairs, k)
        return RiskEstimate.from_probabilities(p, s.trials, s.alert_threshold)

    def _cones(
        self, path_a: FloatArray, rmse_a: FloatArray, path_b: FloatArray, rmse_b: FloatArray
    ) -> tuple[Cones, Cones]:
        """Both aircraft's cones per (pair, start), flattened to (P·k,) pair-major, in the
        stretched frame where the conflict volume has one: :func:`build_cones` and
        :func:`stretch_vertical`, fused in one compiled pass (their per-call numpy
        overhead was most of a one-pair estimate)."""
        s = self.settings
        k, n_pairs, steps = s.joint_steps, path_a.shape[0], path_a.shape[1]
        needed = k - 1 + s.cone_steps
        if needed > steps - 1:
            raise MuasInputError(
                f"the forecast has {steps - 1} steps; a cone of {s.cone_steps} steps "
                f"starting {k - 1} ahead needs {needed}"
            )
        source = np.repeat(np.arange(n_pairs, dtype=np.int64), k)
        start = np.tile(np.arange(k, dtype=np.int64), n_pairs)
        stretch = 1.0 if s.vertical_stretch is None else s.vertical_stretch
        round_discs = rmse_a.ndim == 2 and s.vertical_spread_scale == 1.0

        def cones(path: FloatArray, rmse: FloatArray) -> Cones:
            vertex, axis, length, radius, second, basis = cone_arrays(
                np.ascontiguousarray(path, dtype=np.float64),
                _spread_pairs(rmse),
                source,
                start,
                s.cone_steps,
                s.levels,
                s.radius_scale,
                s.vertical_spread_scale,
                stretch,
            )
            return Cones(vertex, axis, length, radius, basis, None if round_discs else second)

        return cones(path_a, rmse_a), cones(path_b, rmse_b)

    def impossible(
        self, path_a: FloatArray, rmse_a: FloatArray, path_b: FloatArray, rmse_b: FloatArray
    ) -> NDArray[np.bool_]:
        """Pairs (P,) whose cones cannot conflict in any of the k windows, without sampling.

        No level pair of any window comes within D_s even with both points at the edge
        of their disks (the kernel's own bound, ``_candidates``): every trial misses, so
        P_c and P_total are exactly 0. The airspace simulation skips the Monte Carlo of
        such pairs (most pairs of a busy airspace are far apart)."""
        path_a, rmse_a, path_b, rmse_b = check_pair(path_a, rmse_a, path_b, rmse_b)
        n_pairs = path_a.shape[0]
        if n_pairs == 0:
            return np.zeros(0, dtype=bool)
        flat_a, flat_b = self._cones(path_a, rmse_a, path_b, rmse_b)
        possible, _ = _candidates(flat_a, flat_b, self.settings)
        result: NDArray[np.bool_] = np.logical_not(possible.reshape(n_pairs, -1).any(axis=1))
        return result
