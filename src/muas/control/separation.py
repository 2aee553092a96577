"""Caller-chosen separation rows: a planner that decides which side of the intruder to pass.

The solvers linearise ‖p_A,k − p_B,k‖ ≥ d about their guess (the tangent
half-space on the guess's side). A planner that must keep to one side — give
way behind a manned aircraft — passes its own unit normals; the rows become
n_kᵀ p_A,k ≥ d + margin_k + n_kᵀ p_B,k on that side.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from muas.control.base import AvoidanceSettings, ControlProblem
from muas.control.linearise import Rows


def chosen_separation(
    rows: Rows, local: ControlProblem, problem: ControlProblem, settings: AvoidanceSettings
) -> tuple[Rows, np.ndarray]:
    """``rows`` with the problem's own normals (if any), and the separation right-hand
    sides including the chance-constraint margin (N,), in the solver's local frame.

    Args:
        rows: the solver's linearised rows (local frame).
        local: the problem in the solver's local frame (positions relative to the UAV).
        problem: the problem as given (normals and margins are frame-independent).
    """
    if problem.separation_normals is not None and local.intruder_positions is not None:
        normals = np.asarray(problem.separation_normals, dtype=float)
        rhs = (
            settings.d_min_m
            + settings.solver_margin
            + np.sum(normals * local.intruder_positions[1:], axis=1)
        )
        rows = replace(rows, distance_normal=normals, distance_rhs=rhs)
    rhs = rows.distance_rhs
    if problem.separation_margin_m is not None:
        rhs = rhs + np.asarray(problem.separation_margin_m, dtype=float)
    return rows, rhs
