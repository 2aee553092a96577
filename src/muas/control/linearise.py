"""The constraint rows both solvers share, computed from the problem and the guess.

It also holds the one piece of state the rows may carry between control
steps: :class:`VoSideMemory`, the side of the velocity obstacle chosen for
the current conflict, kept with hysteresis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muas.control.base import AvoidanceSettings, ControlProblem
from muas.control.geometry import (
    BoolArray,
    distance_rows,
    lean_directions,
    lemma1_margin,
    project_side,
    right_of,
    vo_rows,
)
from muas.control.model import UavModel
from muas.errors import MuasInputError
from muas.types import FloatArray


@dataclass(frozen=True)
class VoSideSettings:
    """When a remembered VO side gives way to the other one.

    The lean is the relative velocity's component perpendicular to the line
    of sight; a lean "clearly" on one side exceeds ``flip_ratio`` times the
    relative speed, i.e. the relative velocity points more than
    asin(``flip_ratio``) off the line of sight (0.1: 5.7°; at a 70 m/s
    closure 7 m/s of lean, where the trackers' velocity noise at σ = 2 m
    gives a lean of median 1.6 m/s, 95th percentile 4.3 m/s, measured
    head-on with no true lean).
    """

    flip_ratio: float = 0.1
    """The lean on the other side must exceed this fraction of the relative speed."""
    flip_steps: int = 5
    """... at this many control steps in a row (0.5 s at 10 Hz) before the side flips;
    also the steps without an approaching horizon step after which the conflict is
    over and the side is forgotten."""

    def __post_init__(self) -> None:
        if not (0 < self.flip_ratio < 1 and math.isfinite(self.flip_ratio)):
            raise MuasInputError(f"VO side flip_ratio must be in (0, 1), got {self.flip_ratio}")
        if isinstance(self.flip_steps, bool) or not isinstance(self.flip_steps, int):
            raise MuasInputError(f"VO side flip_steps must be an integer, got {self.flip_steps!r}")
        if self.flip_steps < 1:
            raise MuasInputError(f"VO side flip_steps must be >= 1, got {self.flip_steps}")


class VoSideMemory:
    """The side of the velocity obstacle, chosen once per conflict and kept (hysteresis).

    A controller holds one and passes it to :func:`constraint_rows` at every
    step; ``reset()`` at every new encounter. The first step of a conflict
    takes the side the relative velocity clearly leans to at the first
    approaching horizon step, and the horizontal right of the line of sight
    where the lean is too small to tell from noise (under ``flip_ratio`` of
    the relative speed; the paper's rule falls back to the right only under
    1 mm/s). Afterwards the side, a unit vector ⟂ the line of sight,
    follows the lean while the lean clearly agrees with it, and flips only
    after the lean has been clearly on the other side for
    ``flip_steps`` steps in a row (:class:`VoSideSettings`). Each horizon
    step's row uses its own lean where that clearly agrees with the side,
    and the remembered side otherwise.
    """

    def __init__(self, settings: VoSideSettings | None = None) -> None:
        self.settings = settings or VoSideSettings()
        self._side: FloatArray | None = None
        self._against = 0
        self._idle = 0
        self.flips = 0  # times the side has flipped since the last reset (for measurements)
        self.level = False
        """Lean to horizontal sides only (set per step by a caller that does not know the
        intruder's altitude well enough to pass above or below it): the lean's horizontal
        part, moved into the plane ⟂ the line of sight."""

    @property
    def side(self) -> FloatArray | None:
        """The remembered side (3,), unit; ``None`` outside a conflict."""
        return None if self._side is None else self._side.copy()

    def reset(self) -> None:
        """Forget the side and the flip count (a new encounter)."""
        self._side = None
        self._against = 0
        self._idle = 0
        self.flips = 0

    def hold(self, side: FloatArray) -> None:
        """Take ``side`` (3,) as the conflict's side now (a planner above this layer chose
        it): the next rows lean to it, projected ⟂ the line of sight, and it flips only as
        a remembered side does (a caller that holds it at every step keeps it throughout)."""
        self._side = np.asarray(side, dtype=float).copy()
        self._against = 0

    def leans(self, relative_position: FloatArray, relative_velocity: FloatArray) -> FloatArray:
        """The sides ŵ (K, 3) for the VO rows of one control step, and update the memory.

        Args:
            relative_position: (K, 3) p_B − p_A over the horizon, metres.
            relative_velocity: (K, 3) v_A − v_B, m/s.
        """
        s = self.settings
        today, lateral = lean_directions(relative_position, relative_velocity)
        if self.level:
            if self._side is not None:
                # A side remembered from before the altitude became unknown: level it too
                # (one straight up or down is chosen again, from the level lean).
                across = float(np.hypot(self._side[0], self._side[1]))
                level_side = self._side * np.array([1.0, 1.0, 0.0]) / max(across, 1e-12)
                self._side = level_side if across > 1e-6 else None
            lateral = lateral * np.array([1.0, 1.0, 0.0])
            level, length = project_side(lateral, relative_position)
            # Along the line of sight or without a horizontal lean: the horizontal right.
            today = np.where((length > 1e-3)[:, None], level, right_of(relative_position))
            lateral = level * length[:, None]
        approaching = np.sum(relative_velocity * relative_position, axis=-1) > 0
        if not approaching.any():
            self._idle += 1
            if self._idle >= s.flip_steps:  # the conflict is over
                self._side, self._against = None, 0
            return today
        self._idle = 0
        k = int(np.argmax(approaching))
        threshold = s.flip_ratio * float(np.linalg.norm(relative_velocity[k]))
        if self._side is None:
            # A lean too small to be told from noise: give way to the right.
            clear = float(np.linalg.norm(lateral[k])) > threshold
            self._side = today[k] if clear else right_of(relative_position[k])
            self._against = 0
        else:
            kept, length = project_side(self._side, relative_position[k])
            toward = float(lateral[k] @ kept)
            if length < 1e-6:
                self._side, self._against = today[k], 0  # the side lies along the line of sight
            elif toward < -threshold:
                self._against += 1
                self._side = kept
                if self._against >= s.flip_steps:
                    self._side, self._against = today[k], 0
                    self.flips += 1
            else:
                self._against = 0
                self._side = today[k] if toward > threshold else kept
        sides, length = project_side(self._side, relative_position)
        sides = np.where((length > 1e-6)[:, None], sides, today)
        speed = np.linalg.norm(relative_velocity, axis=-1)
        agree = np.sum(lateral * sides, axis=-1) > s.flip_ratio * speed
        result: FloatArray = np.where(agree[:, None], today, sides)
        return result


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
    side_memory: VoSideMemory | None = None,
) -> Rows:
    """Linearise the distance, VO and minimum-speed constraints about ``guess_states``.

    ``side_memory``: where given and the VO rows are on (``vo`` and
    ``problem.vo_active``), the VO side comes from it (hysteresis, updated
    here); ``None``: each horizon step takes the side its relative velocity
    leans to, as the paper's VO-MPC.
    """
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
    relative_position, relative_velocity = intruder - own[:, :3], own[:, 3:] - intruder_v
    lean = None
    if side_memory is not None and vo and problem.vo_active:
        lean = side_memory.leans(relative_position, relative_velocity)
    vo_normal, approaching = vo_rows(
        relative_position, relative_velocity, settings.vo_radius_m, lean
    )
    kappa = lemma1_margin(vo_normal, problem.velocity_covariance, settings.delta)
    vo_rhs = np.sum(vo_normal * intruder_v, axis=1) + kappa + settings.solver_margin
    vo_active = approaching & bool(vo and problem.vo_active)
    return Rows(normals, rhs, distance_active, vo_normal, vo_rhs, vo_active, direction)
