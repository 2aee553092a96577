"""Constraint geometry of the avoidance controllers: pure, vectorised kernels.

Both constraints are linearised about a *guess* of the plan (the previous
plan shifted by one step), so that the QP stays convex and the NLP gets the
same velocity-obstacle rows as the QP.

Velocity obstacle in 3-D. With relative position r = p_B − p_A and relative
velocity v = v_A − v_B, the collision cone of the combined radius R is the
set of v within the half-angle α = asin(R/‖r‖) of r. In 3-D a circular cone
has a tangent plane along every generator; we take the one on the side the
relative velocity already leans to (its component ŵ perpendicular to r),
so the half-space nᵀv ≥ 0 with n = cos α·ŵ − sin α·r̂ is the cheapest way
out of the cone and a convex inner approximation of the cone's outside.
When v is (nearly) along r — a head-on geometry with no lean — ŵ is the
horizontal right of r̂ (rules of the air: give way to the right). The rows
are refreshed at every horizon step k from the guess's r_k and v_k, and only
where the aircraft approach (vᵀr > 0): diverging steps carry no VO row.

Chosen afresh at every step, the side follows measurement noise wherever the
lean is small (near head-on); :class:`muas.control.linearise.VoSideMemory`
keeps one side per conflict (hysteresis) and hands :func:`vo_rows` the sides
to use.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import erfinv

from muas.types import FloatArray

BoolArray = NDArray[np.bool_]


def _unit(vectors: FloatArray) -> tuple[FloatArray, FloatArray]:
    norm = np.sqrt(np.einsum("...i,...i->...", vectors, vectors))
    return vectors / np.maximum(norm, 1e-12)[..., None], norm


def right_of(direction: FloatArray) -> FloatArray:
    """Unit horizontal vectors (..., 3) to the right of ``direction`` (..., 3).

    For a vertical direction, east is used so that the result is defined.
    """
    # d × up = (d_y, −d_x, 0), written out: np.cross is slow on small arrays.
    dx, dy = direction[..., 0], direction[..., 1]
    norm = np.hypot(dx, dy)
    level = norm > 1e-9
    safe = np.where(level, norm, 1.0)
    right = np.zeros(np.shape(direction))
    right[..., 0] = np.where(level, dy / safe, 1.0)
    right[..., 1] = np.where(level, -dx / safe, 0.0)
    return right


def distance_rows(
    own_guess: FloatArray, intruder: FloatArray, fallback_direction: FloatArray
) -> FloatArray:
    """Unit normals n_k (K, 3) of the linearised distance constraint.

    ‖p_A,k − p_B,k‖ ≥ d is replaced by n_kᵀ(p_A,k − p_B,k) ≥ d with n_k the
    direction from the intruder to the guess: the tangent half-space of the
    d-sphere, inside the true feasible set. Where the guess sits on the
    intruder, n_k is ``fallback_direction`` (K, 3) (unit).
    """
    normals, norm = _unit(own_guess - intruder)
    result: FloatArray = np.where((norm > 1e-6)[..., None], normals, fallback_direction)
    return result


def lean_directions(
    relative_position: FloatArray, relative_velocity: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The side each step's relative velocity leans to: unit ŵ (K, 3) ⟂ r̂, and the lateral
    relative velocity (K, 3), m/s (the component of v perpendicular to r).

    Leaning less than 1 mm/s off the axis there is no preferred side: ŵ is
    the horizontal right of r̂ (give way to the right).
    """
    axis, _ = _unit(relative_position)
    along = np.sum(relative_velocity * axis, axis=-1)
    lateral = relative_velocity - along[..., None] * axis
    lean, lean_norm = _unit(lateral)
    lean = np.where((lean_norm > 1e-3)[..., None], lean, right_of(axis))
    return lean, lateral


def project_side(side: FloatArray, relative_position: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A remembered side (3,) moved into each step's plane ⟂ r (K, 3): unit (K, 3) and its
    length before normalising (K,) (near 0 where the side lies along r)."""
    axis, _ = _unit(relative_position)
    in_plane = side - np.sum(side * axis, axis=-1)[..., None] * axis
    return _unit(in_plane)


def vo_rows(
    relative_position: FloatArray,
    relative_velocity: FloatArray,
    radius_m: float,
    lean: FloatArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Velocity-obstacle half-spaces nᵀ(v_A − v_B) ≥ 0 per horizon step.

    Args:
        relative_position: (K, 3) p_B − p_A, metres.
        relative_velocity: (K, 3) v_A − v_B, m/s.
        radius_m: combined radius r_A + r_B.
        lean: (K, 3) unit sides ŵ ⟂ r̂ to pass on (from a
            :class:`muas.control.linearise.VoSideMemory`); ``None``: the side the
            relative velocity leans to at each step (:func:`lean_directions`).

    Returns:
        normals (K, 3) unit, and ``active`` (K,): the aircraft approach.
        Inside the combined radius the normal points straight away (−r̂).
    """
    axis, distance = _unit(relative_position)
    along = np.sum(relative_velocity * axis, axis=-1)
    if lean is None:
        lean, _ = lean_directions(relative_position, relative_velocity)
    sin_a = np.clip(radius_m / np.maximum(distance, 1e-9), 0.0, 1.0)
    cos_a = np.sqrt(1.0 - sin_a**2)
    normals = cos_a[..., None] * lean - sin_a[..., None] * axis
    active = along > 0
    return normals, active


def lemma1_margin(normals: FloatArray, covariance: FloatArray, delta: float) -> FloatArray:
    """κ = √(2 nᵀWn)·erfinv(1 − 2δ) (paper Lemma 1), per row.

    ``normals`` (K, 3), ``covariance`` W (3, 3) or (K, 3, 3) of the relative
    velocity, m²/s². Pr(nᵀv < 0) ≤ δ when nᵀE[v] ≥ κ for Gaussian v.
    """
    if not 0 < delta < 0.5:
        raise ValueError(f"VO risk delta must be in (0, 0.5), got {delta}")
    quadratic = np.einsum("ki,...ij,kj->k", normals, covariance, normals)
    result: FloatArray = np.sqrt(2.0 * np.maximum(quadratic, 0.0)) * float(erfinv(1 - 2 * delta))
    return result


def outside_cone(
    relative_position: FloatArray, relative_velocity: FloatArray, radius_m: float
) -> BoolArray:
    """True where v (K, 3) lies outside the collision cone of r (K, 3) (exact test)."""
    axis, distance = _unit(relative_position)
    speed = np.linalg.norm(relative_velocity, axis=-1)
    cos_angle = np.sum(relative_velocity * axis, axis=-1) / np.maximum(speed, 1e-12)
    half_angle_cos = np.sqrt(np.clip(1 - (radius_m / np.maximum(distance, 1e-9)) ** 2, 0, 1))
    inside = (distance <= radius_m) | ((speed > 0) & (cos_angle > half_angle_cos))
    result: BoolArray = ~inside
    return result


__all__ = [
    "distance_rows",
    "lean_directions",
    "lemma1_margin",
    "outside_cone",
    "project_side",
    "right_of",
    "vo_rows",
]
