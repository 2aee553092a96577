"""The constraint rows both solvers share, computed from the problem and the guess."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muas.control.base import AvoidanceSettings, ControlProblem
from muas.control.geometry import (
    BoolArray,
    distance_rows,
    lemma1_margin,
    right_of,
    vo_rows,
)
from muas.control.model import UavModel
from muas.types import FloatArray


@dataclass(frozen=True)
class Rows:
    """Per horizon step k = 1..N (arrays of length N)."""

    distance_normal: FloatArray
    """(N, 3): n_k of n_kᵀ p_A,k ≥ distance_rhs_k."""
    distance_rhs: FloatArray
    """(N,): d_min + n_kᵀ p_B,k."""
    distance_active: BoolArray
    vo_normal: FloatArray
    """(N, 3): m_k of m_kᵀ v_A,k ≥ vo_rhs_k."""
    vo_rhs: FloatArray
    """(N,): m_kᵀ v_B,k + κ_k (Lemma 1)."""
    vo_active: BoolArray
    speed_direction: FloatArray
    """(N, 3): horizontal unit ĥ_k of the guess, for the linearised minimum speed."""

    def violation(self, states: FloatArray) -> tuple[float, float]:
        """Largest violation of the active distance (m) and VO (m/s) rows by ``states`` (N+1, 6)."""
        dist = self.distance_rhs - np.sum(self.distance_normal * states[1:, :3], axis=1)
        vo = self.vo_rhs - np.sum(self.vo_normal * states[1:, 3:], axis=1)
        worst_d = float(np.max(dist[self.distance_active], initial=0.0))
        worst_v = float(np.max(vo[self.vo_active], initial=0.0))
        return max(worst_d, 0.0), max(worst_v, 0.0)


def localise(
    problem: ControlProblem, guess_states: FloatArray
) -> tuple[ControlProblem, FloatArray, FloatArray]:
    """The problem and guess with positions relative to the UAV's current position.

    Returns (local problem, local guess (N+1, 6), origin (6,) to add back to states):
    both solvers work in this frame, which keeps them well scaled anywhere.
    """
    origin = np.concatenate([problem.state[:3], np.zeros(3)])
    intruder = None
    if problem.intruder_positions is not None:
        intruder = problem.intruder_positions - problem.state[:3]
    local = ControlProblem(
        problem.state - origin,
        problem.reference - origin,
        intruder,
        problem.velocity_covariance,
        problem.vo_active,
    )
    return local, guess_states - origin, origin


def intruder_velocities(positions: FloatArray, dt_s: float) -> FloatArray:
    """Velocities (K, 3) of predicted positions (K, 3) by central differences."""
    velocity = np.empty_like(positions)
    velocity[1:-1] = (positions[2:] - positions[:-2]) / (2 * dt_s)
    velocity[0] = (positions[1] - positions[0]) / dt_s
    velocity[-1] = (positions[-1] - positions[-2]) / dt_s
    return velocity


def constraint_rows(
    problem: ControlProblem,
    guess_states: FloatArray,
    model: UavModel,
    settings: AvoidanceSettings,
    vo: bool,
) -> Rows:
    """Linearise the distance, VO and minimum-speed constraints about ``guess_states``."""
    n = model.horizon
    own = guess_states[1:]
    horizontal = own[:, 3:].copy()
    horizontal[:, 2] = 0.0
    speed = np.linalg.norm(horizontal, axis=1)
    reference_heading = problem.reference[1:, 3:].copy()
    reference_heading[:, 2] = 0.0
    direction = np.where((speed > 1e-6)[:, None], horizontal, reference_heading)
    direction /= np.maximum(np.linalg.norm(direction, axis=1), 1e-12)[:, None]
    if problem.intruder_positions is None:
        zeros = np.zeros((n, 3))
        off = np.zeros(n, dtype=bool)
        return Rows(zeros, np.zeros(n), off, zeros, np.zeros(n), off, direction)
    intruder = problem.intruder_positions[1:]
    intruder_v = intruder_velocities(problem.intruder_positions, model.dt_s)[1:]
    normals = distance_rows(own[:, :3], intruder, right_of(intruder_v - own[:, 3:]))
    rhs = settings.d_min_m + settings.solver_margin + np.sum(normals * intruder, axis=1)
    distance_active = np.ones(n, dtype=bool)
    vo_normal, approaching = vo_rows(
        intruder - own[:, :3], own[:, 3:] - intruder_v, settings.vo_radius_m
    )
    kappa = lemma1_margin(vo_normal, problem.velocity_covariance, settings.delta)
    vo_rhs = np.sum(vo_normal * intruder_v, axis=1) + kappa + settings.solver_margin
    vo_active = approaching & bool(vo and problem.vo_active)
    return Rows(normals, rhs, distance_active, vo_normal, vo_rhs, vo_active, direction)
