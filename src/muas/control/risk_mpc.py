"""``risk-mpc``: avoidance planned over the predictor's horizon, tracked by the fast MPC.

The alert comes up to 20 s before the closest approach, but MPC and VO-MPC
look 2 s ahead at a point extrapolation of the intruder. ``risk-mpc`` acts on
what the loop predicts, in two layers:

1. **Strategic plan** (at each new forecast, 1 Hz): the same double-integrator
   QP at the predictor's step (1 s) over its horizon (20 s). The intruder's
   positions are the in-loop forecast (moved to start at the tracker's current
   estimate); the separation row at step k is a chance constraint whose margin
   grows with the forecast's spread: ‖p_A,k − p_B,k‖ ≥ d_plan + z_(1−δ)·σ_k, with
   σ_k the forecast's RMSE(t) (per axis), d_plan = ``plan_separation_m`` and δ =
   ``plan_delta`` (the margin kept within [``min_margin_m``, ``max_margin_m``]).
   The cost is the UAV model's tracking cost to its nominal path, so the plan
   leaves the path only as far and as long as the forecast requires, with
   horizontal and vertical freedom within the preset's limits.
2. **Tactical control** (every 0.1 s): VO-MPC over its 2 s horizon tracking the
   strategic plan instead of the nominal path, with the tracker's short-term
   intruder prediction, d_min and the Lemma-1 VO row — what the measured best
   reactive method (``vo-mpc-alert``) does, now with a reference that already
   avoids.

**Right of way.** The manned aircraft has it: the UAV gives way. The side of the
intruder the plan passes is chosen at the first plan of a conflict and kept
(the later plans linearise about the shifted previous plan, which stays in the
same homotopy class; a plan that falls short is made afresh from the nominal
path, and the side may change once: ``RiskMpcSettings.replan_shortfall_m``):
behind a crossing intruder (on the side it comes from, −v̂_B), to the right
in head-on and overtaking geometries (crossing angle within ``head_on_deg`` of
0° or 180°), where passing behind is not possible.
With ``RiskMpcSettings.vertical_pass_m`` the plan may also pass above or below the
intruder (the NMAC volume is 500 ft across but only ±100 ft high): it then keeps the
outside of a cylinder, and ``vertical_rule`` says when it takes the vertical way out
(docs/simulation.md, "Passing above or below").
Both layers are convex QPs (OSQP), or the same problems with IPOPT as the
reference.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal, get_args

import numpy as np
from scipy.stats import norm

from muas.control.base import (
    AvoidanceSettings,
    ControlProblem,
    ControlResult,
    IntruderForecast,
    PlanningController,
)
from muas.control.geometry import right_of
from muas.control.linearise import VoSideMemory, VoSideSettings
from muas.control.model import UavModel
from muas.control.qp import PiqpController
from muas.errors import MuasInputError
from muas.types import FloatArray

VerticalRule = Literal["fallback", "cheapest"]
VERTICAL_RULES: tuple[str, ...] = get_args(VerticalRule)


@dataclass(frozen=True)
class RiskMpcSettings:
    """How ``risk-mpc`` plans over the forecast."""

    plan_delta: float = 0.05
    """Per-step probability allowed that the intruder is farther off its forecast,
    across the separation normal, than the margin covers (margin z_(1−δ)·σ_k)."""
    position_delta: float = 0.005
    """Probability allowed that the intruder's surveillance error (``IntruderForecast.
    position_sigma_m``) across the separation normal is larger than its margin
    z_(1−δ)·σ. Per encounter, not per step: the error is shared by every step and every
    later forecast (ADS-B's is correlated over a minute), so the per-step ``plan_delta``
    would let one encounter in twenty through. The δ holds for the σ given, the monitor's
    mean over the three axes; against ADS-B's horizontal σ (37.8 m, 12 % more) the margin
    2.58 × 33.6 m is 2.29 σ, about 1 % of encounters per axis (measured as it is, session
    14: ADS-B NMACs 9 → 7 in 1 000)."""
    head_on_deg: float = 30.0
    """Geometries within this of head-on (or of same-direction) pass to the right;
    all others pass behind the intruder."""
    max_margin_m: float = 60.0
    """Cap on the chance-constraint margin, m: a forecast spread of hundreds of metres
    20 s ahead would otherwise push the plan far off its path for an event that the
    next forecasts (1 s later, nearer and tighter) will resolve."""
    min_margin_m: float = 0.0
    """Floor on the chance-constraint margin, m: a narrow per-window spread (tens of metres
    for a straight-flying intruder) would otherwise leave the plan no room for what the
    tracking layer and the intruder's next manoeuvre take from it (plans aimed at 160 m
    ended at 136–151 m with the per-window spread). 0: the margin is z·σ alone."""
    keep_side_m: float = 75.0
    """When the forecast already passes the intruder this far off the UAV's path at the
    closest approach (horizontally, m), the plan keeps that side (widens the miss) instead
    of the give-way side: turning to the give-way side there means crossing the intruder's
    path, and did so into 4 of the 5 NMACs of risk-mpc on 1 000 encounter-model encounters
    (misses of 125–220 m that the UAV closed to 14–51 m). Below it the give-way rule
    decides (the default suite's near-collisions, misses of 0–3 m, are all below)."""
    plan_separation_m: float = 160.0
    """Separation the strategic plan keeps from the forecast path, m (before the margin;
    at least d_min). 160 m is past the NMAC volume's 500 ft (152.4 m): the plan aims to
    stay out of an NMAC, the tactical layer still keeps d_min against the tracker."""
    replan_shortfall_m: float | None = 40.0
    """Fresh plans when a plan falls short: when a later plan (linearised about the previous
    one) falls short of the separation it needs (d_min + the margin) by more than this, m,
    the plan is also made from the nominal path on the kept side and on the other side; the
    one that falls short least on the kept side is followed, and the side changes (once per
    conflict) when the other side's falls short by at least this much less. The manned
    aircraft keeps the right of way: the give-way side is left only when it cannot be kept.
    None: every plan is linearised about the previous one and the side never changes (the
    behaviour before; measured against it on the same encounters: encounter-model NMACs
    5 → 2 of 1 000, none new; nuisance 1 → 2 of 1 000; default suite σ = 2 m success
    99.7 % both). 40 m, a quarter of the plan separation, was set once, not swept."""
    vertical_pass_m: float | None = None
    """Vertical separation of a plan that passes above or below the intruder, m (before a
    margin from the forecast's vertical spread, capped at ``max_margin_m`` scaled by
    ``vertical_pass_m / plan_separation_m``; where the margin one step ahead is already
    past that cap, the intruder's altitude is not known well enough and no plan passes
    above or below). None: the plan passes to a side only (the behaviour before). With a
    value, the plan keeps the outside of a cylinder instead of a sphere —
    ``plan_separation_m`` across or this much above or below, what an NMAC needs (500 ft
    across, ±100 ft) — and passes above or below as ``vertical_rule`` says."""
    vertical_rule: VerticalRule = "fallback"
    """When the plan passes above or below (with ``vertical_pass_m``): ``fallback``, when
    the plan on the horizontal side falls short of its separation by more than
    ``vertical_shortfall_m`` and one above or below falls short by no more than that (the
    manned aircraft's right of way: the UAV turns away where it can); ``cheapest``, at the
    first plan of a conflict, whichever of the side, above and below keeps its separation
    at the least tracking cost (a climb of tens of metres costs less than a turn of
    hundreds), later as ``fallback``."""
    vertical_shortfall_m: float = 10.0
    """See ``vertical_rule``, m."""
    no_crossing_m: float = 15.0
    """Where the aircraft are already this far apart vertically (m, the trackers'
    estimates), a plan above or below passes on the side the UAV is on: it does not climb
    or descend through the intruder's altitude (a forecast vertical rate, noisy over a
    10 s window, had chosen the far side and the UAV crossed the intruder's level) —
    unless it is below, less than ``vertical_pass_m`` above ``min_altitude_m``: then the
    ground closes that side and it may climb past."""
    min_altitude_m: float | None = 15.24
    """The lowest altitude a plan below the intruder may reach (z of the frame: height
    above ground in the encounter-model suites; 15.24 m = 50 ft, the models' lower
    scope), m; a plan below that goes lower is not taken. None: no floor."""
    level_when_unknown: bool = False
    """Where the intruder's altitude is not known well enough for a pass above or below
    (``vertical_pass_m``'s test), avoid it across only: the side plan's separation rows
    are horizontal and the tactical VO leans to a horizontal side (neither trades the
    separation across for a climb or descent away from an altitude it does not know).
    Needs ``vertical_pass_m`` (whose test says whether the altitude is known); without it
    nothing changes."""
    forecast_memory_s: float = 3.0
    """A forecast that swings away does not release the plan at once: each plan keeps its
    separation, step by step, from whichever of the forecasts made in the last this many
    seconds (each read at its age — on the monitor's clock, ``IntruderForecast.made_s``,
    where the forecast has it — and started at the tracker's current estimate, as the
    latest is) comes nearest the previous plan less its margin, s. The choice is made once
    per replan and serves every plan tried then (fresh, other side, above, below);
    horizontal where passes above or below are on. A weaving intruder's forecast, made
    inside one of its turns, extrapolates that turn away from the UAV's path for a few
    seconds; plans made from it alone returned to the path and met the intruder when it
    turned back (default suite σ = 1 m, 391 and 743: both pass now). 3 s, the monitor's
    ``release_s``, was set once, not swept. 0: the latest forecast only (the plans before
    session 17; a forecast with ``made_s`` is now planned when it is new by that time, not
    when its age fell, also with 0 — they differ only when the UAV avoids again after
    flying its path)."""
    tactical_vo: bool = True
    """The tactical layer is VO-MPC (True) or plain MPC (False)."""
    vo_side: VoSideSettings = field(default_factory=VoSideSettings)
    """When the tactical VO side, kept per conflict, may flip (hysteresis)."""

    def __post_init__(self) -> None:
        if not 0 < self.plan_delta < 0.5:
            raise MuasInputError(f"risk-mpc plan_delta must be in (0, 0.5), got {self.plan_delta}")
        if not 0 < self.position_delta < 0.5:
            raise MuasInputError(
                f"risk-mpc position_delta must be in (0, 0.5), got {self.position_delta}"
            )
        if not 0 <= self.head_on_deg < 90:
            raise MuasInputError(f"risk-mpc head_on_deg must be in [0, 90), got {self.head_on_deg}")
        if not self.plan_separation_m >= 0:
            raise MuasInputError(
                f"risk-mpc plan_separation_m must be >= 0, got {self.plan_separation_m}"
            )
        if not self.keep_side_m >= 0:
            raise MuasInputError(f"risk-mpc keep_side_m must be >= 0, got {self.keep_side_m}")
        if self.replan_shortfall_m is not None and not self.replan_shortfall_m > 0:
            raise MuasInputError(
                f"risk-mpc replan_shortfall_m must be > 0 or None, got {self.replan_shortfall_m}"
            )
        if not self.max_margin_m >= 0:
            raise MuasInputError(f"risk-mpc max_margin_m must be >= 0, got {self.max_margin_m}")
        if not 0 <= self.min_margin_m <= self.max_margin_m:
            raise MuasInputError(
                f"risk-mpc min_margin_m must be in [0, max_margin_m], got {self.min_margin_m}"
            )
        if self.vertical_pass_m is not None and not (
            self.vertical_pass_m > 0 and math.isfinite(self.vertical_pass_m)
        ):
            raise MuasInputError(
                f"risk-mpc vertical_pass_m must be > 0 or None, got {self.vertical_pass_m}"
            )
        if self.vertical_rule not in VERTICAL_RULES:
            raise MuasInputError(
                f"risk-mpc vertical_rule must be one of {', '.join(VERTICAL_RULES)}, "
                f"got {self.vertical_rule!r}"
            )
        if not self.no_crossing_m >= 0:
            raise MuasInputError(f"risk-mpc no_crossing_m must be >= 0, got {self.no_crossing_m}")
        if not self.vertical_shortfall_m >= 0:
            raise MuasInputError(
                f"risk-mpc vertical_shortfall_m must be >= 0, got {self.vertical_shortfall_m}"
            )
        if not (self.forecast_memory_s >= 0 and math.isfinite(self.forecast_memory_s)):
            raise MuasInputError(
                f"risk-mpc forecast_memory_s must be >= 0 s, got {self.forecast_memory_s}"
            )


def _interpolate(times: FloatArray, values: FloatArray, query: FloatArray) -> FloatArray:
    """Values (K, D) at times (K,) linearly interpolated at ``query`` (Q,); beyond the
    last time, the last segment continues."""
    out = np.empty((len(query), values.shape[1]))
    for i in range(values.shape[1]):
        out[:, i] = np.interp(query, times, values[:, i])
    beyond = query > times[-1]
    if beyond.any():
        slope = (values[-1] - values[-2]) / (times[-1] - times[-2])
        out[beyond] = values[-1] + (query[beyond] - times[-1])[:, None] * slope
    return out


def give_way_side(
    own_velocity: FloatArray, intruder_velocity: FloatArray, head_on_deg: float
) -> FloatArray:
    """Unit horizontal direction (3,) the UAV keeps from the intruder at the closest approach.

    Behind a crossing intruder (−v̂_B); to the right of the UAV's track when the
    crossing angle is within ``head_on_deg`` of head-on or of same-direction.
    """
    a = np.array([own_velocity[0], own_velocity[1], 0.0])
    b = np.array([intruder_velocity[0], intruder_velocity[1], 0.0])
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-6 or nb < 1e-6:
        side: FloatArray = right_of(a if na >= 1e-6 else np.array([1.0, 0.0, 0.0]))
        return side
    angle = math.degrees(math.acos(float(np.clip(a @ b / (na * nb), -1.0, 1.0))))
    if angle < head_on_deg or angle > 180.0 - head_on_deg:
        side = right_of(a)
        return side
    behind: FloatArray = -b / nb
    return behind


def plan_side(
    reference: FloatArray, intruder: FloatArray, step_s: float, settings: RiskMpcSettings
) -> FloatArray:
    """Unit horizontal direction (3,) the plan keeps the UAV from the intruder.

    ``reference`` (S, 6) the UAV's nominal states and ``intruder`` (S, 3) the forecast
    positions at the same times, ``step_s`` apart. At the forecast closest approach:
    where the intruder already passes at least ``keep_side_m`` off the path, the side it
    passes on (widen the miss); nearer, :func:`give_way_side`.
    """
    h = len(intruder) - 1
    k = int(np.argmin(np.linalg.norm(reference[:, :3] - intruder, axis=1)))
    k = min(max(k, 1), h - 1)
    offset = reference[k, :3] - intruder[k]
    offset[2] = 0.0
    miss = float(np.linalg.norm(offset))
    if miss >= settings.keep_side_m:
        kept: FloatArray = offset / miss
        return kept
    intruder_velocity = (intruder[k + 1] - intruder[k - 1]) / (2 * step_s)
    return give_way_side(reference[k, 3:], intruder_velocity, settings.head_on_deg)


UP: FloatArray = np.array([0.0, 0.0, 1.0])
DOWN: FloatArray = np.array([0.0, 0.0, -1.0])


def _is_vertical(side: FloatArray) -> bool:
    """Whether a plan's side (3,) is above or below the intruder (not a horizontal one)."""
    return abs(float(side[2])) > 0.5


def _shortfall(
    result: ControlResult,
    intruder: FloatArray,
    need: FloatArray,
    need_vertical: FloatArray | None = None,
) -> float:
    """How far a strategic plan falls short of the separation it needs, m (≤ 0: it keeps
    it): the largest need − distance to the forecast over the plan's steps 1..H; a plan
    that fell back (escape, shifted) counts as short by the whole need.

    With ``need_vertical`` (H,) the separation is a cylinder's outside: at each step the
    smaller of the horizontal deficit and the vertical one (in horizontal metres, scaled
    by need / need_vertical), so a plan that passes above or below compares with one that
    passes to a side."""
    if result.status != "optimal":
        return float(need.max())
    gap = result.plan_states[1:, :3] - intruder[1:]
    if need_vertical is None:
        return float(np.max(need - np.linalg.norm(gap, axis=1)))
    across = np.hypot(gap[:, 0], gap[:, 1])
    vertical = (need_vertical - np.abs(gap[:, 2])) * need / need_vertical
    return float(np.max(np.minimum(need - across, vertical)))


def _tracking_cost(result: ControlResult, reference: FloatArray, model: UavModel) -> float:
    """The strategic QP's tracking cost of a plan (its objective less the control term):
    Q_pos·‖Δp‖² + Q_vel·‖Δv‖² + w_z·Δv_z² summed over steps 1..H; inf for a fallback."""
    if result.status != "optimal":
        return math.inf
    error = result.plan_states[1:] - reference[1:]
    return float(
        model.position_weight * np.sum(error[:, :3] ** 2)
        + model.velocity_weight * np.sum(error[:, 3:] ** 2)
        + model.vertical_weight * np.sum(error[:, 5] ** 2)
    )


def make_planning_controller(
    method: str, solver: str, model: UavModel, settings: AvoidanceSettings
) -> PlanningController:
    # Imported here: muas.control's factory imports this module.
    from muas.control import make_planning_controller as make

    return make(method, solver, model, settings)


class RiskMpcController:
    """Strategic plan over the forecast + tactical VO-MPC; implements :class:`Controller`."""

    uses_forecast = True
    """The monitor passes its latest intruder forecast in each problem."""

    def __init__(
        self,
        model: UavModel,
        solver: str = "osqp",
        settings: AvoidanceSettings | None = None,
        risk: RiskMpcSettings | None = None,
    ) -> None:
        self._model = model
        self.solver = solver
        self.settings = settings or AvoidanceSettings()
        self.risk = risk or RiskMpcSettings()
        self._tactical = make_planning_controller(
            "vo-mpc" if self.risk.tactical_vo else "mpc", solver, model, self.settings
        )
        # The VO side is kept per conflict (hysteresis), as the strategic side is.
        self._tactical.side_memory = VoSideMemory(self.risk.vo_side)
        self._planners: dict[tuple[float, int], PlanningController] = {}
        self._force_failure = False
        self._z = float(norm.ppf(1.0 - self.risk.plan_delta))
        self._z_position = float(norm.ppf(1.0 - self.risk.position_delta))
        self.reset()

    @property
    def name(self) -> str:
        return f"risk-mpc/{self.solver}"

    @property
    def model(self) -> UavModel:
        return self._model

    @property
    def force_failure(self) -> bool:
        """Testing hook: treat every solve of both layers as failed."""
        return self._force_failure

    @force_failure.setter
    def force_failure(self, value: bool) -> None:
        self._force_failure = value
        self._tactical.force_failure = value
        for planner in self._planners.values():
            planner.force_failure = value

    def reset(self) -> None:
        self._tactical.reset()
        for planner in self._planners.values():
            planner.reset()
        self._plan_times: FloatArray | None = None
        """(H+1,) times of the plan's states, s from when it was made."""
        self._plan: FloatArray | None = None
        """(H+1, 6) the strategic plan's states."""
        self._plan_age_s = 0.0
        self._last_forecast_age = math.inf
        self._last_forecast_made: float | None = None
        self._side: FloatArray | None = None
        self._level = False
        """Whether the last plan avoided across only (``level_when_unknown``)."""
        self.plans = 0
        """Strategic plans made since the last reset (one per forecast planned; the
        alternatives of ``replan_shortfall_m`` not counted)."""
        self.plan_fallbacks = 0
        """Strategic plans that fell back (shifted or escape)."""
        self.side_changes = 0
        """Times the plan's side changed (``RiskMpcSettings.replan_shortfall_m``)."""
        self.fresh_plans = 0
        """Plans followed that were made from the nominal path (``replan_shortfall_m``)."""
        self.vertical_passes = 0
        """Times the plan's side became above or below the intruder (``vertical_rule``)."""
        self._clock_s = 0.0
        """Time since the last reset, s (one control step per solve)."""
        self._memory: list[tuple[float, IntruderForecast]] = []
        """Recent forecasts and when they were made, s (``IntruderForecast.made_s``, else
        ``_clock_s − age_s`` when first planned), for ``forecast_memory_s``."""
        self.remembered_rows = 0
        """Plan steps whose separation was kept from an earlier forecast than the latest
        (``forecast_memory_s``)."""

    def prepare(self, step_s: float, horizon: int) -> None:
        """Build the strategic planner for forecasts of ``horizon`` steps of ``step_s``
        (s) now, as a flight stack does at start-up, so that the first plan of a conflict
        does not pay for it (measured: 7–20 ms of that decision step, with campaigns
        beside it). Optional: a forecast of another shape gets its own planner when it
        comes."""
        self._planner(step_s, horizon)

    def _planner(self, step_s: float, horizon: int) -> PlanningController:
        key = (step_s, horizon)
        if key not in self._planners:
            model = replace(self._model, dt_s=step_s, horizon=horizon)
            planner: PlanningController
            if self.solver == "osqp":
                # The strategic QP is the same problem solved by an interior-point method:
                # OSQP's ADMM hit its iteration limit on it (PiqpController).
                planner = PiqpController(model, self.settings, vo=False)
            else:
                planner = make_planning_controller("mpc", self.solver, model, self.settings)
            planner.force_failure = self._force_failure
            self._planners[key] = planner
        return self._planners[key]

    def _aligned(
        self, forecast: IntruderForecast, age_s: float, estimate: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """A forecast made ``age_s`` ago, at the plan's steps from now: the intruder's
        positions (H+1, 3), m, started at the tracker's ``estimate`` (3,), and the
        separation margin (H,) its spread asks for at steps 1..H, m."""
        h = len(forecast.positions) - 1
        offsets: FloatArray = np.arange(h + 1, dtype=np.float64) * forecast.step_s
        # The forecast's samples are at ``offsets`` after it was made; now is ``age_s`` later.
        query = age_s + offsets
        intruder = _interpolate(offsets, forecast.positions, query)
        # Start at the tracker's current estimate (the forecast is up to 1 s old).
        intruder = intruder + (estimate - intruder[0])
        spread = np.interp(query, offsets, forecast.spread_m)
        extra = max(self.risk.plan_separation_m - self.settings.d_min_m, 0.0)
        bias = forecast.position_sigma_m
        if bias > 0.0:
            # The surveillance error is shared by every step and every later forecast: the
            # cap (for a spread the next forecasts will narrow) is on the forecast's own
            # part only, and the error's margin, at its per-encounter δ, is added to it in
            # quadrature (ADS-B: σ 33.6 m per axis as the monitor adds it; capped with the
            # rest, plans 220 m from an estimate 75–106 m off ended 130 m from the
            # intruder, EM ADS-B 835).
            own = np.sqrt(np.maximum(spread[1:] ** 2 - bias**2, 0.0))
            capped = np.clip(self._z * own, self.risk.min_margin_m, self.risk.max_margin_m)
            margin = extra + np.hypot(capped, self._z_position * bias)
        else:
            margin = extra + np.clip(
                self._z * spread[1:], self.risk.min_margin_m, self.risk.max_margin_m
            )
        return intruder, margin

    def _replan(self, problem: ControlProblem, forecast: IntruderForecast) -> None:
        assert problem.intruder_positions is not None
        h = len(forecast.positions) - 1
        step = forecast.step_s
        offsets: FloatArray = np.arange(h + 1, dtype=np.float64) * step
        query = forecast.age_s + offsets
        estimate = problem.intruder_positions[0]
        intruder, margin = self._aligned(forecast, forecast.age_s, estimate)
        reference = forecast.reference
        planner = self._planner(step, h)
        if self._plan is None or self._plan_times is None:
            guess = reference[1:, :3]
        else:
            guess = _interpolate(self._plan_times, self._plan, self._plan_age_s + offsets)[1:, :3]
        vertical = self._vertical_need(forecast, query, offsets)
        if self.risk.forecast_memory_s > 0:
            intruder, margin = self._remembered(
                forecast, estimate, guess, intruder, margin, vertical is not None
            )
        first = self._side is None
        if self._side is None:
            # The side is chosen at the first plan of a conflict and kept (hysteresis):
            # changed at most once, by ``replan_shortfall_m``.
            self._side = plan_side(reference, intruder, step, self.risk)
        need = self.settings.d_min_m + margin
        need_vertical = None if vertical is None else vertical[0]
        if vertical is not None and not vertical[1] and not _is_vertical(self._side):
            need_vertical = None  # the side-only planner's plan, exactly (a pass above or
            # below already made keeps its rows)

        level = self.risk.level_when_unknown and vertical is not None and not vertical[1]
        self._level = level

        def plan(side: FloatArray, around: FloatArray) -> ControlResult:
            if need_vertical is not None and _is_vertical(side):
                # Above or below: a vertical row where the guess or the nominal path is
                # within twice the horizontal separation of the intruder, the cylinder's
                # side (horizontal) elsewhere. Twice: a forecast that passes just outside
                # it horizontally and then turns in must find the UAV already above or
                # below, not level; the nominal too: a guess that turned away must be
                # free to come back.
                gap = around - intruder[1:]
                gap[:, 2] = 0.0
                across = np.linalg.norm(gap, axis=1)
                nominal = np.linalg.norm(reference[1:, :2] - intruder[1:, :2], axis=1)
                rows = np.minimum(across, nominal) < 2.0 * need
                normals = gap / np.maximum(across, 1e-9)[:, None]
                normals[rows] = side
                # What a pass has gained it keeps while the intruder is near: no step back
                # towards its altitude (the plan would otherwise give back all but the
                # needed separation over a level forecast, and an intruder that then
                # climbs into it takes the rest; EM 1542, 30.5 m above at 63 m across).
                held = side[2] * (problem.state[2] - intruder[1:, 2])
                vertical_rows = np.maximum(need_vertical, held)
                row_margin = np.where(rows, vertical_rows, need) - self.settings.d_min_m
            else:
                # Normals: from the intruder to the guess, biased to the side by the
                # separation needed, so that near the closest approach they point to it.
                direction = around - intruder[1:] + side * need[:, None]
                if level:
                    direction[:, 2] = 0.0
                normals = direction / np.maximum(np.linalg.norm(direction, axis=1), 1e-9)[:, None]
                row_margin = margin
            return planner.solve(
                ControlProblem(
                    problem.state,
                    reference,
                    intruder,
                    problem.velocity_covariance,
                    False,
                    separation_margin_m=row_margin,
                    separation_normals=normals,
                )
            )

        def short(result: ControlResult) -> float:
            return _shortfall(result, intruder, need, need_vertical)

        result = plan(self._side, guess)
        limit = self.risk.replan_shortfall_m
        if limit is not None and not first:
            shortfall = short(result)
            if shortfall > limit:
                # The kept plan cannot keep the separation: plans from the nominal path
                # (a fresh linearisation) on both sides, against it.
                kept = planner.memory()
                again = plan(self._side, reference[1:, :3])
                after_again = planner.memory()
                fresh = short(again)
                if fresh < shortfall:
                    result, shortfall, kept = again, fresh, after_again
                    self.fresh_plans += 1
                # Once per conflict: a side that flips is no side; above and below do not
                # flip (that would cross the intruder's altitude).
                if self.side_changes == 0 and not _is_vertical(self._side):
                    other = plan(-self._side, reference[1:, :3])
                    if short(other) <= shortfall - limit:
                        self._side = -self._side
                        self.side_changes += 1
                        result, kept = other, planner.memory()
                planner.restore(kept)  # the planner as the chosen plan left it
        if need_vertical is not None and not _is_vertical(self._side) and self.vertical_passes == 0:
            altitude = float(problem.state[2])
            above = altitude - float(intruder[0, 2])
            result = self._maybe_vertical(
                result, first, plan, short, guess, reference, planner, above, altitude
            )
        self.plans += 1
        self.plan_fallbacks += int(result.fallback)
        if result.status == "escape":
            return  # no plan to follow: keep the previous one (or the nominal path)
        self._plan = result.plan_states
        self._plan_times = offsets
        self._plan_age_s = 0.0

    def _remembered(
        self,
        forecast: IntruderForecast,
        estimate: FloatArray,
        guess: FloatArray,
        intruder: FloatArray,
        margin: FloatArray,
        across: bool,
    ) -> tuple[FloatArray, FloatArray]:
        """The intruder (H+1, 3) and margin (H,), m, a plan keeps its separation from with
        ``forecast_memory_s``: at each step 1..H, whichever of the latest forecast
        (``intruder``, ``margin``: its own) and the remembered ones (of the same shape, each
        started at the tracker's ``estimate`` (3,), m) comes nearest the ``guess`` (H, 3),
        m, less its margin (horizontally where ``across``: the cylinder's plans; else in
        3-D). Forgets the forecasts older than the memory and remembers the latest.

        Ages are on the monitor's clock where the forecasts carry it (the steps the
        controller was not called in count too); else on the controller's own, which
        counts only its solves."""
        h = len(forecast.positions) - 1
        timed = forecast.made_s is not None
        now = forecast.made_s + forecast.age_s if forecast.made_s is not None else self._clock_s
        made = now - forecast.age_s
        keep = self.risk.forecast_memory_s
        self._memory = [
            (t, f)
            for t, f in self._memory
            if 0.0 <= now - t <= keep + 1e-9
            and (f.made_s is not None) == timed
            and len(f.positions) == h + 1
            and f.step_s == forecast.step_s
            and abs(t - made) > 1e-9
            and f is not forecast  # the same forecast planned again (no plan to follow)
        ]
        choices = [(intruder, margin)] + [
            self._aligned(f, now - t, estimate) for t, f in self._memory
        ]
        self._memory.append((made, forecast))
        if len(choices) == 1:
            return intruder, margin
        positions = np.stack([c[0] for c in choices])  # (M, H+1, 3)
        margins = np.stack([c[1] for c in choices])  # (M, H)
        gap = guess[None] - positions[:, 1:]
        if across:
            gap = gap[..., :2]
        slack = np.linalg.norm(gap, axis=2) - margins  # (M, H)
        worst = np.argmin(slack, axis=0)  # (H,)
        self.remembered_rows += int(np.count_nonzero(worst))
        steps = np.arange(h)
        chosen = intruder.copy()
        chosen[1:] = positions[worst, steps + 1]
        return chosen, margins[worst, steps]

    def _vertical_need(
        self, forecast: IntruderForecast, query: FloatArray, offsets: FloatArray
    ) -> tuple[FloatArray, bool] | None:
        """The vertical separation (H,) a plan above or below keeps at steps 1..H, m: the
        ``vertical_pass_m`` and a margin z·σ_z from the forecast's vertical spread (its
        per-axis one where it has none), kept within the horizontal margin's bounds scaled
        like the volume; and whether the intruder's altitude is known well enough for such
        a pass. None without ``vertical_pass_m``."""
        height = self.risk.vertical_pass_m
        if height is None:
            return None
        sigma = (
            forecast.spread_m if forecast.vertical_spread_m is None else forecast.vertical_spread_m
        )
        spread = np.interp(query, offsets, sigma)[1:]
        scale = height / max(self.risk.plan_separation_m, self.settings.d_min_m)
        low, high = self.risk.min_margin_m * scale, self.risk.max_margin_m * scale
        # A pass above or below needs the intruder's altitude known now: where the margin
        # one step ahead is already past its cap, no plan goes above or below and the plan
        # is the side-only planner's (ADS-B's geometric altitude, GVA 2: σ 23 m, and the
        # monitor's per-axis mean 33.6 m, z·σ ≥ 38 m against a 15 m cap; passing 40 m
        # above or below it: NMAC 7 → 9 in 1 000).
        known = bool(self._z * spread[0] <= high)
        need: FloatArray = height + np.clip(self._z * spread, low, high)
        return need, known

    def _maybe_vertical(
        self,
        result: ControlResult,
        first: bool,
        plan: Callable[[FloatArray, FloatArray], ControlResult],
        short: Callable[[ControlResult], float],
        guess: FloatArray,
        reference: FloatArray,
        planner: PlanningController,
        above: float,
        altitude: float,
    ) -> ControlResult:
        """The plan above or below the intruder instead of ``result`` (the horizontal side's),
        as ``RiskMpcSettings.vertical_rule`` says; the side is then kept (changed once).
        ``above``: the UAV's height above the intruder now, ``altitude`` its own, m (the
        trackers' estimates)."""
        rule, tolerance = self.risk.vertical_rule, self.risk.vertical_shortfall_m
        shortfall = short(result)
        if not ((first and rule == "cheapest") or shortfall > tolerance):
            return result
        assert self._side is not None
        side = self._side
        kept = planner.memory()
        options = []
        floor = self.risk.min_altitude_m
        # Not through the intruder's altitude where the aircraft are already apart
        # vertically, unless the ground closes the side the UAV is on: a UAV less than
        # the vertical pass above the floor, under the intruder, may climb past it. (Not
        # judged from the plan below reaching the floor: that follows the intruder's
        # forecast vertical rate, noisy over a 10 s window, and sent a UAV 44 m above
        # the floor up through the intruder's level.)
        height = self.risk.vertical_pass_m or 0.0
        grounded = floor is not None and altitude - floor < height
        for face in (UP, DOWN):
            crossing = abs(above) >= self.risk.no_crossing_m and np.sign(above) != face[2]
            if crossing and not (grounded and face[2] > 0):
                continue
            candidate = plan(face, guess)
            if face[2] < 0 and floor is not None and candidate.plan_states[:, 2].min() < floor:
                continue  # not into the ground
            options.append((short(candidate), candidate, face, planner.memory()))
        if first and rule == "cheapest":
            options.append((shortfall, result, side, kept))
        if not options:
            planner.restore(kept)
            return result
        if first and rule == "cheapest":
            keeping = [o for o in options if o[0] <= tolerance]
            if keeping:
                costs = [_tracking_cost(o[1], reference, self._model) for o in keeping]
                best = keeping[int(np.argmin(costs))]
            else:
                best = min(options, key=lambda o: o[0])
        else:
            best = min(options, key=lambda o: o[0])
            if not (best[0] <= tolerance and best[0] < shortfall):
                best = (shortfall, result, side, kept)
        planner.restore(best[3])
        if _is_vertical(best[2]):
            self._side = best[2]
            self.vertical_passes += 1
        return best[1]

    def solve(self, problem: ControlProblem) -> ControlResult:
        """The tactical control; ``solve_time_s`` includes a strategic replan made in it."""
        started = time.perf_counter()
        problem.check(self._model.horizon)
        forecast = problem.forecast
        if forecast is not None and problem.intruder_positions is not None:
            fresh = forecast.age_s < self._last_forecast_age - 1e-9
            if forecast.made_s is not None:
                # A new forecast however many steps were skipped (also one at age 0 after
                # the last one seen at age 0).
                fresh = forecast.made_s != self._last_forecast_made
            self._last_forecast_age = forecast.age_s
            self._last_forecast_made = forecast.made_s
            if fresh or self._plan is None:
                self._replan(problem, forecast)
        tactical = replace(
            problem, forecast=None, separation_margin_m=None, separation_normals=None
        )
        if self._plan is not None and self._plan_times is not None:
            n, dt = self._model.horizon, self._model.dt_s
            query: FloatArray = self._plan_age_s + np.arange(n + 1, dtype=np.float64) * dt
            reference = _interpolate(self._plan_times, self._plan, query)
            tactical = replace(tactical, reference=reference)
        memory = self._tactical.side_memory
        if memory is not None:
            # Not over a pass above or below already made (held to its vertical side below).
            vertical_side = self._side is not None and _is_vertical(self._side)
            memory.level = self._level and not vertical_side
        if memory is not None and self._side is not None and _is_vertical(self._side):
            # A plan above or below: the tactical VO passes on the same side (its own lean,
            # from the line of sight a few metres off level, took the other one and climbed
            # into a pass planned below).
            memory.hold(self._side)
        self._plan_age_s += self._model.dt_s
        self._clock_s += self._model.dt_s
        result = self._tactical.solve(tactical)
        return replace(result, solve_time_s=time.perf_counter() - started)
