"""The controller contract (SPEC §6): one problem in, one control out, never an exception.

A :class:`ControlProblem` is what the loop knows at a control step: the
UAV's estimated state, its reference over the horizon, the intruder's
predicted positions and the covariance of the relative velocity. A
:class:`Controller` answers with a :class:`ControlResult` whose ``accel`` is
always usable: when the optimiser fails, is infeasible or late, the
controller falls back to its previous plan shifted by one step, and when no
plan is left, to the escape manoeuvre. Every fallback is counted.
"""

from __future__ import annotations

import logging
import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

import numpy as np

from muas.control.geometry import right_of
from muas.control.model import CONTROL_SIZE, STATE_SIZE, UavModel, saturate_control, transition
from muas.errors import MuasError, MuasInputError
from muas.types import FloatArray

if TYPE_CHECKING:  # linearise imports this module
    from muas.control.linearise import VoSideMemory

log = logging.getLogger(__name__)

Status = Literal["optimal", "shifted", "escape"]


class SolverFailure(MuasError):
    """The optimiser itself failed (an error inside OSQP or IPOPT, not a bug of ours).

    :meth:`PlanningController.solve` turns it into a fallback; any other
    exception is a programming error and propagates (a campaign still records
    the run as failed, with its error).
    """


@dataclass(frozen=True)
class AvoidanceSettings:
    """What the avoidance constraints keep, shared by every controller."""

    d_min_m: float = 25.0
    """Minimum planned 3-D distance to the intruder's predicted positions."""
    vo_radius_m: float = 25.0
    """r_A + r_B: combined radius of the velocity obstacle."""
    delta: float = 0.1
    """Allowed violation probability of the VO chance constraint (paper: 0.1)."""
    slack_linear: float = 1e3
    """L1 penalty per metre (or m/s) of violated separation, relative to Q_pos = 1.
    Larger values (1e5) set OSQP's relative dual tolerance (eps_rel·‖q‖∞) so loose
    that it stopped on plans far from optimal (measured: 0.45 instead of 4.6 m/s²)."""
    slack_quadratic: float = 1e4
    """Quadratic slack weight: with the L1 term, a violation only where no plan meets
    the constraint (then about (λ − slack_linear) / (2·slack_quadratic))."""
    solver_margin: float = 0.05
    """Separation and VO rows are tightened by this (m, m/s): OSQP's tolerance
    (eps_rel 1e-3) leaves residuals up to 0.047 in closed loop (measured), which
    must not eat into d_min or Lemma 1's margin."""
    deadline_s: float = math.inf
    """A solve slower than this is late and its plan is not used. Infinite by
    default, so that campaigns give the same result on any machine; a flight
    stack sets it to its control period (0.1 s)."""

    def __post_init__(self) -> None:
        for name in ("d_min_m", "vo_radius_m", "slack_linear", "slack_quadratic"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise MuasInputError(f"avoidance {name} must be a positive number, got {value}")
        if not self.deadline_s > 0:
            raise MuasInputError(f"solver deadline must be > 0 s, got {self.deadline_s}")
        if not 0 < self.delta < 0.5:
            raise MuasInputError(f"VO delta must be in (0, 0.5), got {self.delta}")


@dataclass(frozen=True)
class IntruderForecast:
    """The in-loop predictor's latest forecast of the intruder, for planners that look
    past the controller's own horizon (``risk-mpc``). Controllers that do not plan
    that far ignore it."""

    age_s: float
    """How long ago the forecast was made, s (0 at an assessment step)."""
    step_s: float
    """The predictor's step, s."""
    positions: FloatArray
    """(H+1, 3) the intruder's forecast positions at k·step_s after it was made, m."""
    spread_m: FloatArray
    """(H+1,) per-axis standard deviation of those positions (the forecast's RMSE(t)), m."""
    reference: FloatArray
    """(H+1, 6) the UAV's nominal states at k·step_s from *now*, m and m/s."""
    vertical_spread_m: FloatArray | None = None
    """(H+1,) standard deviation of the positions' vertical component, m, where the
    forecast has its own (``per-window-hv``); None: ``spread_m`` stands for every axis."""
    position_sigma_m: float = 0.0
    """σ of the intruder's measured position, m, as it is part of ``spread_m`` (in
    quadrature; the monitor's: the root mean square over the three axes, 33.6 m for ADS-B
    NACp 8 / GVA 2, whose horizontal per-axis σ is 37.8 m): a surveillance error every step
    of the forecast shares and that a later forecast does not shrink (ADS-B's, correlated
    over a minute); 0: none (the white noise, averaged out by the tracker)."""
    made_s: float | None = None
    """When the forecast was made, s on the monitor's clock: how a planner that remembers
    earlier forecasts (``RiskMpcSettings.forecast_memory_s``) tells their ages also across
    steps it was not called in (the UAV back on its path). None: unknown (the planner then
    counts the steps it was called in)."""

    def check(self) -> None:
        """Refuse inconsistent shapes or non-finite values, naming the field."""
        h = np.asarray(self.positions).shape[0]
        shapes = {"positions": (h, 3), "spread_m": (h,), "reference": (h, STATE_SIZE)}
        if self.vertical_spread_m is not None:
            shapes["vertical_spread_m"] = (h,)
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape or h < 2:
                raise MuasInputError(
                    f"intruder forecast {name} must have shape {shape}, got {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise MuasInputError(f"intruder forecast {name} has NaN or infinite values")
        if not (math.isfinite(self.position_sigma_m) and self.position_sigma_m >= 0):
            raise MuasInputError(
                f"intruder forecast position_sigma_m must be >= 0, got {self.position_sigma_m}"
            )
        if self.made_s is not None and not math.isfinite(self.made_s):
            raise MuasInputError(f"intruder forecast made_s must be finite, got {self.made_s}")
        if not (self.step_s > 0 and self.age_s >= 0):
            raise MuasInputError(
                f"intruder forecast needs step > 0 and age >= 0, got {self.step_s}, {self.age_s}"
            )


@dataclass(frozen=True)
class ControlProblem:
    """One control step. N is the controller's horizon.

    ``intruder_positions`` None means no intruder is known: the controller
    only tracks its reference.
    """

    state: FloatArray
    """(6,) estimated UAV state now, m and m/s."""
    reference: FloatArray
    """(N+1, 6) reference states at steps 0..N."""
    intruder_positions: FloatArray | None = None
    """(N+1, 3) predicted intruder positions at steps 0..N, metres."""
    velocity_covariance: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))
    """(3, 3) W: covariance of the relative velocity estimate, m²/s² (Lemma 1)."""
    vo_active: bool = False
    """Whether the velocity-obstacle constraint applies this step (VO-MPC only)."""
    separation_margin_m: FloatArray | None = None
    """(N,) extra separation at steps 1..N on top of d_min, metres: the tightening of a
    chance constraint on the distance (None: none)."""
    separation_normals: FloatArray | None = None
    """(N, 3) unit normals of the linearised separation rows at steps 1..N, chosen by the
    caller (which side of the intruder to pass); None: from the guess, as usual."""
    forecast: IntruderForecast | None = None
    """The predictor's latest forecast (used by ``risk-mpc``; others ignore it)."""

    def check(self, horizon: int) -> None:
        """Refuse arrays of the wrong shape or with NaNs, naming the field."""
        shapes = {"state": (STATE_SIZE,), "reference": (horizon + 1, STATE_SIZE)}
        if self.intruder_positions is not None:
            shapes["intruder_positions"] = (horizon + 1, 3)
        if self.separation_margin_m is not None:
            shapes["separation_margin_m"] = (horizon,)
        if self.separation_normals is not None:
            shapes["separation_normals"] = (horizon, 3)
        if self.forecast is not None:
            self.forecast.check()
        shapes["velocity_covariance"] = (3, 3)
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise MuasInputError(
                    f"control problem {name} must have shape {shape}, got {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise MuasInputError(f"control problem {name} has NaN or infinite values")


@dataclass(frozen=True)
class ControlResult:
    """The control to apply now and how it was obtained."""

    accel: FloatArray
    """(3,) acceleration to apply now, m/s² (within the model's bounds)."""
    plan_states: FloatArray
    """(N+1, 6) planned states 0..N."""
    plan_controls: FloatArray
    """(N, 3) planned controls 0..N−1."""
    status: Status
    """``optimal`` (this step's solve), ``shifted`` (previous plan), ``escape``."""
    solver_status: str
    """The solver's own word for this step (``solved``, ``max_iter``, ``exception: ...``)."""
    solve_time_s: float
    iterations: int
    fallbacks: int
    """Fallbacks of this controller since its last :meth:`Controller.reset`."""
    min_planned_distance_m: float = math.inf
    """Smallest planned distance to the predicted intruder (inf when none)."""
    distance_violation_m: float = 0.0
    """Largest violation of the planned (linearised) distance rows, metres."""
    vo_violation_mps: float = 0.0
    """Largest violation of the planned VO half-spaces (after Lemma 1's margin), m/s."""

    @property
    def fallback(self) -> bool:
        return self.status != "optimal"


@runtime_checkable
class Controller(Protocol):
    """An avoidance controller (SPEC §6)."""

    @property
    def name(self) -> str:
        """``mpc`` or ``vo-mpc`` plus the solver, e.g. ``vo-mpc/osqp``."""
        ...

    @property
    def model(self) -> UavModel: ...

    def solve(self, problem: ControlProblem) -> ControlResult:
        """The control for ``problem``; never raises on solver trouble."""
        ...

    def reset(self) -> None:
        """Forget the previous plan and the fallback count (a new encounter)."""
        ...


@lru_cache(maxsize=64)
def prediction_matrices(model: UavModel, steps: int) -> tuple[FloatArray, FloatArray]:
    """Φ (K+1, 6, 6) and Γ (K+1, 6, K, 3) with x_k = Φ_k x_0 + Σ_j Γ_kj u_j (read-only,
    cached: a pure function of a frozen model, asked for by every controller a run
    builds)."""
    a_mat, b_mat = transition(model.dt_s)
    phi = np.empty((steps + 1, STATE_SIZE, STATE_SIZE))
    gamma = np.zeros((steps + 1, STATE_SIZE, steps, CONTROL_SIZE))
    phi[0] = np.eye(STATE_SIZE)
    for k in range(1, steps + 1):
        phi[k] = a_mat @ phi[k - 1]
        gamma[k] = np.einsum("ij,jkl->ikl", a_mat, gamma[k - 1])
        gamma[k, :, k - 1] = b_mat
    phi.flags.writeable = False
    gamma.flags.writeable = False
    return phi, gamma


def rollout(state: FloatArray, controls: FloatArray, model: UavModel) -> FloatArray:
    """States (K+1, 6) from ``state`` under ``controls`` (K, 3), without saturation."""
    phi, gamma = prediction_matrices(model, len(controls))
    result: FloatArray = phi @ state + np.einsum("aikl,kl->ai", gamma, controls)
    return result


def escape_control(state: FloatArray, intruder: FloatArray | None, model: UavModel) -> FloatArray:
    """The defined safe action: full horizontal acceleration away from the intruder's line.

    Turns right of the line of sight when the intruder is ahead, else away
    from it, and climbs or descends away from it; with no intruder, holds
    the velocity (zero acceleration).
    """
    if intruder is None:
        return np.zeros(CONTROL_SIZE)
    away = state[:3] - intruder
    horizontal = np.array([away[0], away[1], 0.0])
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = right_of(np.array([state[3], state[4], 0.0]))
    else:
        heading = np.array([state[3], state[4], 0.0])
        # Intruder ahead: steer to the right of the line of sight rather than braking.
        if heading @ (-horizontal) > 0:
            horizontal = right_of(-horizontal) + horizontal / np.linalg.norm(horizontal)
    direction = horizontal / max(float(np.linalg.norm(horizontal)), 1e-12)
    accel = model.horizontal_accel_limit * direction
    accel[2] = math.copysign(model.max_accel_vertical_mps2, away[2]) if abs(away[2]) > 1e-6 else 0.0
    result: FloatArray = saturate_control(accel, model)
    return result


class PlanningController(ABC):
    """Shared receding-horizon logic: guess, solve, check, fall back."""

    solver: str

    def __init__(self, model: UavModel, settings: AvoidanceSettings, vo: bool) -> None:
        self._model = model
        self.settings = settings
        self.vo = vo
        self._plan_states: FloatArray | None = None
        self._plan_controls: FloatArray | None = None
        self._plan_age = 0
        self._fallbacks = 0
        self.force_failure = False
        """Testing hook: treat every solve as failed (exercises the fallbacks)."""
        self.last_violation = (0.0, 0.0)
        self.side_memory: VoSideMemory | None = None
        """The VO side kept per conflict (hysteresis); None: the paper's per-step lean."""
        self._phi, self._gamma = prediction_matrices(model, model.horizon)

    @property
    def name(self) -> str:
        return f"{'vo-mpc' if self.vo else 'mpc'}/{self.solver}"

    @property
    def model(self) -> UavModel:
        return self._model

    def reset(self) -> None:
        self._plan_states = None
        self._plan_controls = None
        self._plan_age = 0
        self._fallbacks = 0
        if self.side_memory is not None:
            self.side_memory.reset()

    def memory(self) -> tuple[object, ...]:
        """What a solve changes in this controller (its plan, the plan's age, the fallback
        count), for :meth:`restore`: a caller that tries an alternative problem and keeps
        the earlier result puts the controller back as that result left it. A solver's
        own warm start (OSQP's duals) is not part of it."""
        return (self._plan_states, self._plan_controls, self._plan_age, self._fallbacks)

    def restore(self, memory: tuple[object, ...]) -> None:
        """Back to a state saved by :meth:`memory`."""
        self._plan_states, self._plan_controls, self._plan_age, self._fallbacks = memory  # type: ignore[assignment]

    def guess(self, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The previous plan shifted by one step (last control repeated), else hold velocity."""
        n = self._model.horizon
        if self._plan_controls is None:
            controls = np.zeros((n, CONTROL_SIZE))
        else:
            controls = np.vstack([self._plan_controls[1:], self._plan_controls[-1:]])
        states = self._phi @ state + np.einsum("aikl,kl->ai", self._gamma, controls)
        return states, controls

    @abstractmethod
    def _optimise(
        self, problem: ControlProblem, guess_states: FloatArray, guess_controls: FloatArray
    ) -> tuple[FloatArray, FloatArray, str, int, bool]:
        """Solve; returns (states (N+1,6), controls (N,3), solver status, iterations, ok)."""

    def solve(self, problem: ControlProblem) -> ControlResult:
        problem.check(self._model.horizon)
        guess_states, guess_controls = self.guess(problem.state)
        started = time.perf_counter()
        self.last_violation = (0.0, 0.0)
        try:
            if self.force_failure:
                raise SolverFailure("forced failure (testing hook)")
            states, controls, solver_status, iterations, ok = self._optimise(
                problem, guess_states, guess_controls
            )
        except SolverFailure as error:  # a solver failure must never stop a simulation
            log.debug("controller %s failed: %s", self.name, error)
            states, controls = guess_states, guess_controls
            solver_status, iterations, ok = f"exception: {error}", 0, False
        elapsed = time.perf_counter() - started
        if ok and elapsed > self.settings.deadline_s:
            solver_status, ok = f"late ({elapsed * 1e3:.0f} ms)", False
        if ok and not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
            solver_status, ok = "non-finite solution", False
        status: Status = "optimal"
        if ok:
            self._plan_states, self._plan_controls, self._plan_age = states, controls, 0
            accel = saturate_control(controls[0], self._model)
        else:
            self._fallbacks += 1
            self._plan_age += 1
            if self._plan_controls is not None and self._plan_age < self._model.horizon:
                status = "shifted"
                controls = guess_controls
                states = guess_states
                self._plan_controls, self._plan_states = controls, states
                accel = saturate_control(controls[0], self._model)
            else:
                status = "escape"
                intruder = (
                    None if problem.intruder_positions is None else problem.intruder_positions[0]
                )
                accel = escape_control(problem.state, intruder, self._model)
                controls = np.tile(accel, (self._model.horizon, 1))
                states = rollout(problem.state, controls, self._model)
                self._plan_controls = self._plan_states = None
        return ControlResult(
            accel=accel,
            plan_states=states,
            plan_controls=controls,
            status=status,
            solver_status=solver_status,
            solve_time_s=elapsed,
            iterations=iterations,
            fallbacks=self._fallbacks,
            min_planned_distance_m=_min_distance(states, problem.intruder_positions),
            distance_violation_m=self.last_violation[0] if status == "optimal" else 0.0,
            vo_violation_mps=self.last_violation[1] if status == "optimal" else 0.0,
        )


def _min_distance(states: FloatArray, intruder: FloatArray | None) -> float:
    if intruder is None:
        return math.inf
    return float(np.min(np.linalg.norm(states[:, :3] - intruder, axis=1)))
