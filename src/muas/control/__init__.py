"""Avoidance controllers (paper §2.3; SPEC §6).

Public API::

    from muas.control import make_controller, uav_preset, ControlProblem
    controller = make_controller("vo-mpc", "osqp", uav_preset("default"))
    problem = ControlProblem(state, reference, intruder_positions, W, vo_active=True)
    result = controller.solve(problem)
"""

from __future__ import annotations

from muas.control.base import (
    AvoidanceSettings,
    Controller,
    ControlProblem,
    ControlResult,
    IntruderForecast,
    PlanningController,
    SolverFailure,
    escape_control,
    rollout,
)
from muas.control.kinematics import KinematicIntruder
from muas.control.model import DEFAULT, PAPER, PRESETS, UavModel, step_state, uav_preset
from muas.control.risk_mpc import RiskMpcController, RiskMpcSettings
from muas.errors import MuasInputError

METHODS = ("mpc", "vo-mpc", "risk-mpc")
SOLVERS = ("osqp", "ipopt")


def make_planning_controller(
    method: str,
    solver: str = "osqp",
    model: UavModel = DEFAULT,
    settings: AvoidanceSettings | None = None,
) -> PlanningController:
    """``mpc`` or ``vo-mpc`` as one receding-horizon QP (OSQP) or NLP (IPOPT)."""
    if method not in ("mpc", "vo-mpc"):
        raise MuasInputError(f"unknown planning controller {method!r} (mpc, vo-mpc)")
    vo = method == "vo-mpc"
    if solver == "osqp":
        from muas.control.qp import OsqpController

        return OsqpController(model, settings, vo=vo)
    if solver == "ipopt":
        # CasADi is imported only when the reference solver is asked for.
        from muas.control.nlp import IpoptController

        return IpoptController(model, settings, vo=vo)
    raise MuasInputError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")


def make_controller(
    method: str,
    solver: str = "osqp",
    model: UavModel = DEFAULT,
    settings: AvoidanceSettings | None = None,
) -> PlanningController | RiskMpcController:
    """``mpc``, ``vo-mpc`` or ``risk-mpc`` with ``osqp`` (default, fast) or ``ipopt`` (the
    paper's reference). ``risk-mpc`` (:mod:`muas.control.risk_mpc`) plans over the
    predictor's horizon from the problem's forecast and tracks that plan with VO-MPC."""
    if method not in METHODS:
        raise MuasInputError(f"unknown controller {method!r} (choose from {', '.join(METHODS)})")
    if solver not in SOLVERS:
        raise MuasInputError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    if method == "risk-mpc":
        return RiskMpcController(model, solver, settings)
    return make_planning_controller(method, solver, model, settings)


__all__ = [
    "DEFAULT",
    "METHODS",
    "PAPER",
    "PRESETS",
    "SOLVERS",
    "AvoidanceSettings",
    "ControlProblem",
    "ControlResult",
    "Controller",
    "IntruderForecast",
    "KinematicIntruder",
    "PlanningController",
    "RiskMpcController",
    "RiskMpcSettings",
    "SolverFailure",
    "UavModel",
    "escape_control",
    "make_controller",
    "make_planning_controller",
    "rollout",
    "step_state",
    "uav_preset",
]
