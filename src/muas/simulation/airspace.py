"""Shared airspace: every UAV runs its own safety logic against every aircraft it sees.

One run flies an :class:`~muas.simulation.airspace_scenario.AirspaceScenario`
with one method for all UAVs, at the control step (0.1 s):

- **Sensors and tracks.** Each UAV measures its own position (navigation) and the
  position of every aircraft within ``sensor_range_m`` (white noise σ, drawn
  independently for each observer: no shared truth) and tracks each with the
  monitor's constant-acceleration Kalman filter (:class:`~muas.safety.fleet.BatchTracks`).
- **Assessment (1 Hz)**, as ``risk-mpc``'s monitor: both aircraft of every tracked
  pair with a full history are forecast by the in-loop predictor (``ctr`` with its
  prior spread; the first 5 s faded in from the trackers' extrapolation), pairs whose
  cones provably cannot conflict are set aside exactly (P = 0 without sampling:
  :meth:`~muas.risk.tdc.TdcEstimator.impossible`, so the cost grows with the close
  pairs, not with N²), the rest get the time-aligned TDC event probability, and each
  pair's alert filter (persistence, hysteresis, immediate above 0.5) raises or
  clears its alert.
- **Methods** (the same for every UAV of a run):

  - ``none``: every UAV flies its route (the alerts are still computed and counted);
  - ``risk-mpc``: a UAV with an alert up plans over the forecasts of every aircraft
    that can conflict with it (:class:`~muas.control.multi.MultiPlanner`, chance
    constraints with the forecast's spread, at most ``max_intruders``), giving way to
    manned aircraft (behind a crossing one, to the right head-on) and following the
    UAV rule against other UAVs; the plan is followed at 10 Hz (its accelerations plus
    a PD law on its states). Unlike the single-intruder ``risk-mpc`` there is no
    tactical VO-MPC layer under the plan;
  - ``mvp``: BlueSky's state-based detection and Modified Voltage Potential
    resolution on the UAV's tracks (:class:`~muas.control.resolvers.MvpResolver`), at 1 Hz;
  - ``orca``: ORCA (RVO2) on the UAV's tracks
    (:class:`~muas.control.resolvers.OrcaResolver`), at 1 Hz.

  A UAV returns to its route ``release_s`` after its last alert (or conflict).
- **Events** (truth), per pair of a UAV with any other aircraft: closest approach,
  NMAC (500 ft / 100 ft), loss of well clear (sUAS: 2000 ft / 250 ft) and collision
  (3-D distance below ``collision_distance_m``), each counted once per encounter (the
  pair re-arms once it is outside the well-clear volume again), per flight hour of the
  UAVs.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.stats import norm

from muas.control import DEFAULT
from muas.control.geometry import right_of
from muas.control.model import UavModel, saturate_control, saturate_velocity, transition
from muas.control.multi import MultiPlanner, side_normals
from muas.control.resolvers import MvpResolver, OrcaResolver, ResolverSettings
from muas.control.risk_mpc import RiskMpcSettings, give_way_side
from muas.errors import MuasInputError
from muas.prediction.priors import physical_predictor
from muas.risk.base import RiskEstimate
from muas.risk.encounter import path_from_forecast
from muas.risk.tdc import TdcEstimator, TdcSettings
from muas.safety.alerting import AlertFilterSettings, FilteredAlert
from muas.safety.fleet import AgeGains, BatchTracks, blend_near_term, turn_extrapolations
from muas.simulation.airspace_scenario import UAV_RULES, AirspaceScenario, UavRule
from muas.simulation.metrics import (
    NMAC_HORIZONTAL_M,
    NMAC_VERTICAL_M,
    SUAS_HORIZONTAL_M,
    SUAS_VERTICAL_M,
)
from muas.types import FloatArray

AIRSPACE_METHODS: tuple[str, ...] = ("none", "risk-mpc", "mvp", "orca")


@dataclass(frozen=True)
class AirspaceSettings:
    """How the UAVs see, assess and avoid in an airspace run."""

    noise_sigma_m: float = 2.0
    """σ of every position measurement (navigation and surveillance), m."""
    sensor_range_m: float = 3000.0
    """Each UAV tracks the aircraft within this 3-D distance, m."""
    uav_rule: UavRule = "cooperative"
    """Between two UAVs: ``cooperative`` (both plan around each other, on consistent
    sides) or ``right-hand`` (only the UAV that has the other on its right, or both
    head-on, gives way)."""
    tdc: TdcSettings = field(
        default_factory=lambda: TdcSettings(
            rule="time-aligned", joint="event", trials=1000, separation_m=160.0
        )
    )
    """The risk estimate (``risk-mpc``'s: time-aligned rule, one event over k windows),
    alerting on D_s = 160 m, the separation the plan keeps: in shared airspace the event
    that counts is the NMAC (500 ft = 152.4 m horizontally), and an alert on the paper's
    40 m let aircraft forecast to pass 50–150 m off fly by without a plan
    (docs/airspace.md)."""
    alert: AlertFilterSettings = field(
        default_factory=lambda: AlertFilterSettings(immediate_threshold=0.5)
    )
    screen_trials: int = 100
    """Trials of a first Monte Carlo pass over the pairs not proved apart; only pairs with a
    conflict in it get the full ``tdc.trials``, the others are taken as P = 0. At 100
    trials a pair at the alert threshold (P = 0.1) shows no conflict with probability
    0.9¹⁰⁰ = 3·10⁻⁵, and one that shows none has P < 3 % at 95 % confidence: the alert
    decisions are the same, at a tenth of the cost (most close pairs of a busy airspace
    are at P = 0). 0: every pair gets the full trials."""
    near_term_s: float = 5.0
    """The forecasts' first seconds from the trackers (``MonitorSettings.near_term_s``)."""
    risk_mpc: RiskMpcSettings = field(default_factory=RiskMpcSettings)
    """The plan's separation, chance-constraint δ and margins, right of way."""
    max_intruders: int = 6
    """Aircraft in one plan at most (the nearest at their forecast closest approach)."""
    plan_gain: float = 1.0
    """k_p of the PD law that follows the plan (k_d = 2√k_p), 1/s²."""
    resolver: ResolverSettings = field(default_factory=ResolverSettings)
    """MVP's and ORCA's protected zone and look-ahead."""
    velocity_gain: float = 1.0
    """How fast a UAV takes up MVP's or ORCA's velocity command, 1/s."""
    release_s: float = 3.0
    tracking_gain: float = 0.25
    """k_p of the route-following law (the monitor's), 1/s²."""
    collision_distance_m: float = 10.0
    plan_threads: int = 1
    """Threads that solve the UAVs' plans of one assessment side by side (``risk-mpc``;
    the same plans whatever the number). 1 in campaigns, whose workers already fill the
    cores."""
    warmup_s: float = 10.0
    """Events and flight hours count from this time on, s: the monitors' warm-up, the
    predictor's 10 s of history before its first assessment (an aircraft that meets a UAV
    before any monitor can have assessed it says nothing about a method)."""

    def __post_init__(self) -> None:
        if self.uav_rule not in UAV_RULES:
            raise MuasInputError(
                f"unknown UAV rule {self.uav_rule!r} (choose from {', '.join(UAV_RULES)})"
            )
        if not self.noise_sigma_m >= 0:
            raise MuasInputError(f"noise sigma must be >= 0 m, got {self.noise_sigma_m}")
        if not self.sensor_range_m > 0:
            raise MuasInputError(f"sensor range must be > 0 m, got {self.sensor_range_m}")
        if isinstance(self.screen_trials, bool) or not 0 <= self.screen_trials <= self.tdc.trials:
            raise MuasInputError(
                f"screen trials must be in [0, {self.tdc.trials}], got {self.screen_trials}"
            )
        if not (self.warmup_s >= 0 and math.isfinite(self.warmup_s)):
            raise MuasInputError(f"the warm-up must be >= 0 s, got {self.warmup_s}")
        if isinstance(self.plan_threads, bool) or self.plan_threads < 1:
            raise MuasInputError(f"plan threads must be >= 1, got {self.plan_threads}")
        if isinstance(self.max_intruders, bool) or self.max_intruders < 1:
            raise MuasInputError(f"max intruders must be >= 1, got {self.max_intruders}")


def check_method(name: str) -> str:
    if name not in AIRSPACE_METHODS:
        raise MuasInputError(
            f"unknown airspace method {name!r} (choose from {', '.join(AIRSPACE_METHODS)})"
        )
    return name


@dataclass
class PairEvents:
    """What happened between one UAV and one other aircraft (truth)."""

    min_distance_m: float = math.inf
    min_horizontal_m: float = math.inf
    nmac: int = 0
    lowc: int = 0
    collisions: int = 0
    inside_nmac: bool = False
    inside_lowc: bool = False
    inside_collision: bool = False


@dataclass
class _RunState:
    """What a run's monitors and controllers keep between steps (all UAVs)."""

    own_history: FloatArray
    """(N, L, 3) each UAV's filtered positions at the predictor's step."""
    last_alert: FloatArray
    """(N,) when each UAV last had an alert (or a conflict) up, s."""
    rng: np.random.Generator
    """The risk estimate's random numbers."""
    pair_history: dict[tuple[int, int], FloatArray] = field(default_factory=dict)
    """(observer, aircraft) → (L, 3) the observer's track of it at the predictor's step."""
    history_count: dict[tuple[int, int], int] = field(default_factory=dict)
    filters: dict[tuple[int, int], FilteredAlert] = field(default_factory=dict)
    alert_up: dict[tuple[int, int], bool] = field(default_factory=dict)
    plans: dict[int, tuple[float, FloatArray, FloatArray]] = field(default_factory=dict)
    """UAV → (when made, states (H+1, 6), controls (H, 3)) of its plan."""
    commands: dict[int, FloatArray] = field(default_factory=dict)
    """UAV → MVP's or ORCA's velocity command (3,)."""
    counters: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("alerts", "avoid", "plans", "failures", "mc", "pruned", "screened"), 0
        )
    )


@dataclass
class AirspaceResult:
    """One airspace run: per-pair events, per-UAV costs and the trajectories."""

    method: str
    settings: AirspaceSettings
    scenario: AirspaceScenario
    pairs: dict[tuple[str, str], PairEvents]
    """(UAV name, other aircraft's name) → events."""
    uav_positions: FloatArray
    """(T+1, N, 3) true UAV positions."""
    nominal_positions: FloatArray
    """(T+1, N, 3) where each UAV's route had it."""
    alerts: int
    """Alerts raised (a pair's alert rising), all UAVs."""
    avoid_steps: int
    """UAV-steps spent off the route-following law."""
    plans: int
    plan_failures: int
    wall_s: float
    assessed_pairs: int
    """Pair assessments with a Monte Carlo (not proved apart)."""
    pruned_pairs: int
    """Pair assessments proved apart (P = 0 without sampling)."""
    screened_pairs: int = 0
    """Pair assessments that went through the screening pass (``screen_trials``)."""
    step_time_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(T+1,) wall time of each step (every sensor, track, monitor and controller), s."""

    @property
    def flight_hours(self) -> float:
        counted = max(self.scenario.duration_s - self.settings.warmup_s, 0.0)
        return len(self.scenario.uavs) * counted / 3600.0

    def summary(self) -> dict[str, Any]:
        """One row of the method table (counts, per flight hour, costs)."""
        manned = [p for (_, other), p in self.pairs.items() if not other.startswith("uav")]
        uavs = [p for (_, other), p in self.pairs.items() if other.startswith("uav")]
        deviation = np.linalg.norm(self.uav_positions - self.nominal_positions, axis=-1)
        hours = self.flight_hours
        row: dict[str, Any] = {"method": self.method, "flight_hours": hours}
        for label, group in (("manned", manned), ("uav", uavs)):
            for event in ("nmac", "lowc", "collisions"):
                count = int(sum(getattr(p, event) for p in group))
                row[f"{event}_{label}"] = count
                row[f"{event}_{label}_per_fh"] = count / hours
        row.update(
            {
                "min_distance_manned_m": min((p.min_distance_m for p in manned), default=None),
                "min_distance_uav_m": min((p.min_distance_m for p in uavs), default=None),
                "alerts": self.alerts,
                "alerts_per_fh": self.alerts / hours,
                "mean_deviation_m": float(deviation.mean()),
                "max_deviation_m": float(deviation.max()),
                "avoid_share": self.avoid_steps / max(deviation.size, 1),
                "plans": self.plans,
                "plan_failures": self.plan_failures,
                "wall_s": self.wall_s,
                "real_time_factor": self.scenario.duration_s / max(self.wall_s, 1e-9),
                "median_step_ms": float(np.median(self.step_time_s) * 1e3)
                if len(self.step_time_s)
                else None,
                "max_step_ms": float(np.max(self.step_time_s) * 1e3)
                if len(self.step_time_s)
                else None,
                "assessed_pairs": self.assessed_pairs,
                "pruned_pairs": self.pruned_pairs,
                "screened_pairs": self.screened_pairs,
            }
        )
        return row


class _Routes:
    """All UAVs' routes evaluated at once: states (N, 6) at time t."""

    def __init__(self, scenario: AirspaceScenario) -> None:
        width = max(len(u.waypoints) for u in scenario.uavs)
        n = len(scenario.uavs)
        self.points = np.zeros((n, width, 3))
        self.arrival = np.full((n, width), np.inf)
        self.count = np.zeros(n, dtype=np.int64)
        for i, uav in enumerate(scenario.uavs):
            w = np.asarray(uav.waypoints, dtype=float)
            self.points[i, : len(w)] = w
            self.points[i, len(w) :] = w[-1]
            lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
            self.arrival[i, : len(w)] = np.concatenate([[0.0], np.cumsum(lengths)]) / uav.speed_mps
            self.count[i] = len(w)
        self.speed = np.array([u.speed_mps for u in scenario.uavs])

    def states(self, t: float | FloatArray, uav: int | None = None) -> FloatArray:
        """(N, 6) at one time, or (N, K, 6) at times (K,); one UAV's (6,) or (K, 6)."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        rows = np.arange(len(self.points))[:, None] if uav is None else np.array([[uav]])
        arrival = self.arrival[rows[:, 0]]
        leg = (arrival[:, None, :] <= times[None, :, None]).sum(axis=-1) - 1  # (N, K)
        leg = np.clip(leg, 0, self.count[rows] - 2)
        start = self.points[rows, leg]
        end = self.points[rows, leg + 1]
        direction = end - start
        length = np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-9)
        velocity = direction / length * self.speed[rows][..., None]
        position = start + velocity * (times[None, :] - self.arrival[rows, leg])[..., None]
        result: FloatArray = np.concatenate([position, velocity], axis=-1)
        if uav is not None:
            result = result[0]
        return result[..., 0, :] if np.ndim(t) == 0 else result


def _uav_name(i: int) -> str:
    return f"uav-{i:03d}"


class AirspaceRun:
    """One run of one method over a scenario (see the module docstring)."""

    def __init__(
        self,
        scenario: AirspaceScenario,
        method: str,
        settings: AirspaceSettings | None = None,
        model: UavModel = DEFAULT,
    ) -> None:
        scenario.check()
        self.scenario = scenario
        self.method = check_method(method)
        self.settings = settings or AirspaceSettings()
        if self.settings.warmup_s >= scenario.duration_s:
            raise MuasInputError(
                f"the warm-up ({self.settings.warmup_s:g} s) must be shorter than the "
                f"scenario ({scenario.duration_s:g} s)"
            )
        self.model = model
        s = self.settings
        self.predictor = physical_predictor("ctr")
        self.estimator = TdcEstimator(s.tdc)
        self.screen = TdcEstimator(replace(s.tdc, trials=max(s.screen_trials, 1)))
        if self.predictor.horizon < s.tdc.steps_needed:
            raise MuasInputError("the predictor's horizon is shorter than the TDC needs")
        self.history = self.predictor.history
        self.ratio = round(self.predictor.step_s / scenario.dt_s)
        self.routes = _Routes(scenario)
        self.plan_model = replace(model, dt_s=self.predictor.step_s, horizon=self.predictor.horizon)
        self.planner = MultiPlanner(self.plan_model) if method == "risk-mpc" else None
        self.mvp = MvpResolver(model, s.resolver) if method == "mvp" else None
        self.orca = OrcaResolver(model, s.resolver) if method == "orca" else None
        self._z = float(norm.ppf(1.0 - s.risk_mpc.plan_delta))
        self._inside: set[tuple[str, str]] = set()
        self._pool: ThreadPoolExecutor | None = None

    # -- the run ----------------------------------------------------------------------
    def run(self) -> AirspaceResult:
        threads = self.settings.plan_threads
        if self.planner is None or threads <= 1:
            return self._run()
        with ThreadPoolExecutor(threads) as pool:
            self._pool = pool
            try:
                return self._run()
            finally:
                self._pool = None

    def _run(self) -> AirspaceResult:
        started = time.perf_counter()
        sc, s, model = self.scenario, self.settings, self.model
        n, steps, dt = len(sc.uavs), sc.steps, sc.dt_s
        noise_rng = np.random.default_rng([sc.seed, 1])
        risk_rng = np.random.default_rng([sc.seed, 2])
        process_rng = np.random.default_rng([sc.seed, 3])
        gains = AgeGains(dt, max(s.noise_sigma_m, 1e-3), 3.0)
        own_tracks = BatchTracks(gains)
        pair_tracks = BatchTracks(gains)
        run = _RunState(np.zeros((n, self.history, 3)), np.full(n, -np.inf), risk_rng)
        counters = run.counters
        a_mat, b_mat = transition(dt)
        state = self.routes.states(0.0)
        state_hist = np.zeros((steps + 1, n, 3))
        nominal_hist = np.zeros((steps + 1, n, 3))
        events: dict[tuple[str, str], PairEvents] = {}
        flights = sc.manned
        starts = np.array([f.start_step for f in flights], dtype=np.int64)
        ends = np.array([f.end_step for f in flights], dtype=np.int64)
        step_times = np.zeros(steps + 1)
        for i in range(steps + 1):
            step_started = time.perf_counter()
            t = i * dt
            nominal = self.routes.states(t)
            state_hist[i], nominal_hist[i] = state[:, :3], nominal[:, :3]
            active = np.flatnonzero((starts <= i) & (ends > i))
            manned_p = np.array([flights[j].positions[i - starts[j]] for j in active]).reshape(
                -1, 3
            )
            # Every aircraft: UAVs are ids 0..N−1, manned flight j is id N + j.
            ids = np.concatenate([np.arange(n), n + active])
            positions = np.vstack([state[:, :3], manned_p])
            if t >= s.warmup_s:
                self._events(ids, positions, n, events)
            # Sensors: own navigation and each UAV's surveillance, independent noise.
            own = own_tracks.step(
                [(k, k) for k in range(n)],
                state[:, :3] + noise_rng.normal(0, s.noise_sigma_m, (n, 3)),
            )
            tree = cKDTree(positions)
            seen = tree.query_ball_point(state[:, :3], s.sensor_range_m)
            keys = [(o, int(ids[j])) for o in range(n) for j in sorted(seen[o]) if ids[j] != o]
            index = {int(a): k for k, a in enumerate(ids)}
            truth = np.array([positions[index[b]] for _, b in keys]).reshape(-1, 3)
            measured = truth + noise_rng.normal(0, s.noise_sigma_m, truth.shape)
            tracked = pair_tracks.step(keys, measured)
            if i % self.ratio == 0:
                self._assess(t, own, keys, tracked, nominal, i, run)
            accel = self._control(t, own, nominal, run)
            nxt = state @ a_mat.T + saturate_control(accel, model) @ b_mat.T
            if model.velocity_noise_mps > 0:
                nxt[:, 3:] += process_rng.normal(0.0, model.velocity_noise_mps, (n, 3))
            nxt[:, 3:] = saturate_velocity(nxt[:, 3:], model)
            state = nxt
            step_times[i] = time.perf_counter() - step_started
        return AirspaceResult(
            method=self.method,
            settings=s,
            scenario=sc,
            pairs=events,
            uav_positions=state_hist,
            nominal_positions=nominal_hist,
            alerts=counters["alerts"],
            avoid_steps=counters["avoid"],
            plans=counters["plans"],
            plan_failures=counters["failures"],
            wall_s=time.perf_counter() - started,
            assessed_pairs=counters["mc"],
            pruned_pairs=counters["pruned"],
            screened_pairs=counters["screened"],
            step_time_s=step_times,
        )

    def _name(self, aircraft: int) -> str:
        n = len(self.scenario.uavs)
        return _uav_name(aircraft) if aircraft < n else self.scenario.manned[aircraft - n].name

    def _events(
        self,
        ids: NDArray[np.int_],
        positions: FloatArray,
        n: int,
        events: dict[tuple[str, str], PairEvents],
    ) -> None:
        """Update every close pair's events (pairs with a UAV, within the well-clear reach),
        at this step's sample (0.1 s apart: a grazing event between two samples is missed)."""
        tree = cKDTree(positions[:, :2])
        reach = SUAS_HORIZONTAL_M + 2 * 200.0 * self.scenario.dt_s
        close = tree.query_pairs(reach, output_type="ndarray")
        close = close[(ids[close[:, 0]] < n) | (ids[close[:, 1]] < n)]
        updated: set[tuple[str, str]] = set()
        for a, b in close:
            ia, ib = int(ids[a]), int(ids[b])
            if ia >= n:  # the UAV first
                ia, ib, a, b = ib, ia, b, a
            key = (_uav_name(ia), self._name(ib))
            if ib < n and ia > ib:
                key = (_uav_name(ib), _uav_name(ia))
            record = events.setdefault(key, PairEvents())
            updated.add(key)
            gap = positions[a] - positions[b]
            horizontal = float(math.hypot(gap[0], gap[1]))
            vertical = abs(float(gap[2]))
            distance = math.hypot(horizontal, vertical)
            record.min_distance_m = min(record.min_distance_m, distance)
            record.min_horizontal_m = min(record.min_horizontal_m, horizontal)
            nmac = horizontal < NMAC_HORIZONTAL_M and vertical < NMAC_VERTICAL_M
            lowc = horizontal < SUAS_HORIZONTAL_M and vertical < SUAS_VERTICAL_M
            collision = distance < self.settings.collision_distance_m
            record.nmac += int(nmac and not record.inside_nmac)
            record.collisions += int(collision and not record.inside_collision)
            record.lowc += int(lowc and not record.inside_lowc)
            # A pair re-arms each event once it is outside the well-clear volume.
            record.inside_lowc = lowc
            record.inside_nmac = (record.inside_nmac or nmac) and lowc
            record.inside_collision = (record.inside_collision or collision) and lowc
        # Pairs that left the reach are outside the well-clear volume: they re-arm.
        for key in self._inside - updated:
            record = events[key]
            record.inside_lowc = record.inside_nmac = record.inside_collision = False
        self._inside = {key for key in updated if events[key].inside_lowc}

    # -- assessment -------------------------------------------------------------------
    def _assess(
        self,
        t: float,
        own: FloatArray,
        keys: list[tuple[int, int]],
        tracked: FloatArray,
        nominal: FloatArray,
        step: int,
        run: _RunState,
    ) -> None:
        """The 1 Hz assessment of every tracked pair, then the method's decision."""
        s = self.settings
        own_history, pair_history, history_count = (
            run.own_history,
            run.pair_history,
            run.history_count,
        )
        filters, alert_up, last_alert, counters = (
            run.filters,
            run.alert_up,
            run.last_alert,
            run.counters,
        )
        own_history[:] = np.concatenate([own_history[:, 1:], own[:, None, :3]], axis=1)
        filled = min(step // self.ratio + 1, self.history)
        live = set(keys)
        for key in list(pair_history):
            if key not in live:  # the aircraft left the sensor's range: the track is gone
                del pair_history[key], history_count[key]
                filters.pop(key, None)
                alert_up.pop(key, None)
        for k, key in enumerate(keys):
            buffer = pair_history.get(key)
            if buffer is None:
                buffer = pair_history[key] = np.zeros((self.history, 3))
                history_count[key] = 0
            buffer[:-1] = buffer[1:]
            buffer[-1] = tracked[k, :3]
            history_count[key] += 1
        ready = [k for k, key in enumerate(keys) if history_count[key] >= self.history]
        if filled < self.history or not ready:
            self._decide(t, own, keys, tracked, [], None, None, nominal, run)
            return
        observers = np.array([keys[k][0] for k in ready])
        windows = np.stack(
            [own_history[observers], np.stack([pair_history[keys[k]] for k in ready])], axis=1
        )  # (P, 2, L, 3)
        flat = windows.reshape(-1, self.history, 3)
        forecast = self.predictor.forecast(flat)
        path, rmse = path_from_forecast(flat, forecast)
        states = np.stack([own[observers], tracked[ready]], axis=1).reshape(-1, 9)
        times = np.arange(path.shape[1], dtype=np.float64) * self.predictor.step_s
        path = blend_near_term(
            path, turn_extrapolations(states, times), self.predictor.step_s, s.near_term_s
        )
        path = path.reshape(len(ready), 2, *path.shape[1:])
        rmse = rmse.reshape(len(ready), 2, *rmse.shape[1:])
        apart = self.estimator.impossible(path[:, 0], rmse[:, 0], path[:, 1], rmse[:, 1])
        p_total = np.zeros(len(ready))
        possible = np.flatnonzero(~apart)  # every pair that can conflict: the plan's intruders
        risky = possible
        counters["pruned"] += int(apart.sum())
        if len(risky) and s.screen_trials:
            first = self.screen.estimate(
                path[risky, 0], rmse[risky, 0], path[risky, 1], rmse[risky, 1], run.rng
            )
            counters["screened"] += len(risky)
            risky = risky[first.p_total > 0]
        counters["mc"] += len(risky)
        if len(risky):
            estimate = self.estimator.estimate(
                path[risky, 0], rmse[risky, 0], path[risky, 1], rmse[risky, 1], run.rng
            )
            p_total[risky] = estimate.p_total
        for r, k in enumerate(ready):
            key = keys[k]
            if key not in filters:
                if p_total[r] <= 0.0:
                    continue  # nothing to filter yet: P = 0 leaves a fresh filter down
                filters[key] = FilteredAlert(s.alert)
            single = RiskEstimate.from_probabilities(
                p_total[r : r + 1, None], s.tdc.trials, s.alert.on_threshold, p_total[r : r + 1]
            )
            up = filters[key].update(single)
            if up and not alert_up.get(key, False):
                counters["alerts"] += 1
            alert_up[key] = up
            if up:
                last_alert[key[0]] = t
        candidates = [(ready[int(r)], int(r)) for r in possible]
        self._decide(t, own, keys, tracked, candidates, path, rmse, nominal, run)

    def _decide(
        self,
        t: float,
        own: FloatArray,
        keys: list[tuple[int, int]],
        tracked: FloatArray,
        candidates: list[tuple[int, int]],
        path: FloatArray | None,
        rmse: FloatArray | None,
        nominal: FloatArray,
        run: _RunState,
    ) -> None:
        """The method's decision at an assessment: plans (risk-mpc), velocity commands
        (mvp, orca); none decides nothing. ``candidates``: (track row, assessed row) of the
        pairs that can conflict."""
        s, n = self.settings, len(self.scenario.uavs)
        alert_up, last_alert, plans, commands, counters = (
            run.alert_up,
            run.last_alert,
            run.plans,
            run.commands,
            run.counters,
        )
        if self.method == "risk-mpc":
            alerted = {key[0] for key, up in alert_up.items() if up}
            closing = set()
            for k, _ in candidates:
                uav = keys[k][0]
                relative = tracked[k, :3] - own[uav, :3]
                if float(relative @ (tracked[k, 3:6] - own[uav, 3:6])) < 0.0:
                    closing.add(uav)
            for uav in range(n):
                # Back to the route once no alert has been up for release_s and the UAV is
                # closing on no aircraft that can still conflict (the monitor's rule).
                quiet = t - last_alert[uav] >= s.release_s
                if uav not in alerted and quiet and uav not in closing:
                    plans.pop(uav, None)
            by_uav: dict[int, list[tuple[int, int]]] = {}
            for k, r in candidates:
                by_uav.setdefault(keys[k][0], []).append((k, r))
            problems = []
            for uav in sorted(alerted | set(plans)):
                problem = self._problem(t, uav, own, keys, by_uav.get(uav, []), path, rmse, run)
                if problem is not None:
                    problems.append((uav, problem))
            # The UAVs' plans are independent: solved side by side when threads are given
            # (the solver releases the GIL), the same plans in the same order either way.
            planner = self.planner
            assert planner is not None
            if self._pool is not None and len(problems) > 1:
                results = list(self._pool.map(lambda a: planner.plan(*a), [a for _, a in problems]))
            else:
                results = [planner.plan(*a) for _, a in problems]
            for (uav, _), result in zip(problems, results, strict=True):
                counters["plans"] += 1
                if not result.ok:
                    counters["failures"] += 1
                    continue  # keep the previous plan (or the route)
                plans[uav] = (t, result.states, result.controls)
        elif self.method in ("mvp", "orca"):
            for uav in range(n):
                rows = np.array([k for k, key in enumerate(keys) if key[0] == uav], dtype=int)
                others = tracked[rows, :6] if len(rows) else np.zeros((0, 6))
                own_state = own[uav, :6]
                if self.mvp is not None:
                    command, conflict = self.mvp.resolve(own_state, others)
                else:
                    assert self.orca is not None
                    preferred = self._route_velocity(own_state, nominal[uav])
                    command, conflict = self.orca.resolve(own_state, others, preferred)
                if conflict:
                    # An alert: the UAV enters resolution (a conflict episode starts).
                    counters["alerts"] += int(uav not in commands)
                    if command is not None:
                        commands[uav] = command
                    last_alert[uav] = t
                elif t - last_alert[uav] >= s.release_s:
                    commands.pop(uav, None)

    def _route_velocity(self, own: FloatArray, nominal: FloatArray) -> FloatArray:
        """The velocity the route-following law steers to (ORCA's preferred velocity)."""
        kp = self.settings.tracking_gain
        wanted: FloatArray = nominal[3:] + math.sqrt(kp) * 0.5 * (nominal[:3] - own[:3])
        return saturate_velocity(wanted, self.model)

    def _problem(
        self,
        t: float,
        uav: int,
        own: FloatArray,
        keys: list[tuple[int, int]],
        mine: list[tuple[int, int]],
        path: FloatArray | None,
        rmse: FloatArray | None,
        run: _RunState,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """One UAV's plan problem around every aircraft in ``mine`` that can conflict with
        it (the arguments of :meth:`MultiPlanner.plan`); None: no plan to make (and none
        kept when no aircraft is left in it)."""
        s, n = self.settings, len(self.scenario.uavs)
        plans = run.plans
        if path is None or rmse is None:
            return None
        horizon = self.plan_model.horizon
        times: FloatArray = t + np.arange(horizon + 1, dtype=np.float64) * self.plan_model.dt_s
        reference = self.routes.states(times, uav)
        chosen: list[tuple[float, FloatArray, FloatArray, FloatArray]] = []
        for k, r in mine:
            other = keys[k][1]
            intruder = path[r, 1]
            gap = np.linalg.norm(reference[:, :3] - intruder, axis=1)
            c = int(np.argmin(gap))
            c = min(max(c, 1), horizon - 1)
            offset = reference[c, :3] - intruder[c]
            offset[2] = 0.0
            miss = float(np.linalg.norm(offset))
            v_int = (intruder[c + 1] - intruder[c - 1]) / (2 * self.plan_model.dt_s)
            v_own = reference[c, 3:]
            if other >= n:  # manned: give way
                side = give_way_side(v_own, v_int, s.risk_mpc.head_on_deg)
            else:
                rule_side = self._uav_side(v_own, v_int, s)
                if rule_side is None:
                    continue  # the right-hand rule: this UAV stands on
                side = rule_side
            if miss >= s.risk_mpc.keep_side_m:
                side = offset / miss  # already passing clear: widen the miss on its side
            spread = rmse[r, 1, 1:] if rmse.ndim == 3 else rmse[r, 1, 1:, 0]
            margin = np.clip(self._z * spread, s.risk_mpc.min_margin_m, s.risk_mpc.max_margin_m)
            separation = max(s.risk_mpc.plan_separation_m, 0.0) + margin
            chosen.append((float(gap.min()), intruder, side, separation))
        chosen.sort(key=lambda item: item[0])
        chosen = chosen[: s.max_intruders]
        if not chosen:
            plans.pop(uav, None)
            return None
        intruders = np.stack([c[1] for c in chosen])
        sides = np.stack([c[2] for c in chosen])
        separation = np.stack([c[3] for c in chosen])
        previous = plans.get(uav)
        if previous is None:
            guess = reference[1:, :3]
        else:
            made, states, _ = previous
            offsets = t - made + np.arange(1, horizon + 1) * self.plan_model.dt_s
            grid = np.arange(horizon + 1) * self.plan_model.dt_s
            guess = np.column_stack([np.interp(offsets, grid, states[:, d]) for d in range(3)])
        normals = side_normals(guess, intruders[:, 1:], sides, separation)
        return own[uav, :6], reference, intruders, separation, normals

    def _uav_side(
        self, v_own: FloatArray, v_other: FloatArray, s: AirspaceSettings
    ) -> FloatArray | None:
        """The side this UAV keeps from another UAV (unit, horizontal), or None to stand on.

        Head-on (or overtaking): both to the right. Crossing: the UAV that has the other
        on its right gives way and passes behind it; the other passes ahead
        (``cooperative``) or stands on (``right-hand``)."""
        a = np.array([v_own[0], v_own[1], 0.0])
        b = np.array([v_other[0], v_other[1], 0.0])
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        if na < 1e-6 or nb < 1e-6:
            return right_of(a if na >= 1e-6 else np.array([1.0, 0.0, 0.0]))
        angle = math.degrees(math.acos(float(np.clip(a @ b / (na * nb), -1.0, 1.0))))
        head_on = s.risk_mpc.head_on_deg
        if angle < head_on or angle > 180.0 - head_on:
            return right_of(a)
        # The other comes from the right when it moves leftwards across my track.
        from_right = float(a[0] * b[1] - a[1] * b[0]) > 0
        if from_right:
            behind: FloatArray = -b / nb
            return behind
        if s.uav_rule == "right-hand":
            return None
        ahead: FloatArray = b / nb
        return ahead

    # -- control ----------------------------------------------------------------------
    def _control(
        self,
        t: float,
        own: FloatArray,
        nominal: FloatArray,
        run: _RunState,
    ) -> FloatArray:
        """Every UAV's acceleration (N, 3): its route, its plan or its velocity command."""
        s = self.settings
        plans, commands, counters = run.plans, run.commands, run.counters
        kp = s.tracking_gain
        error = nominal - own[:, :6]
        accel = kp * error[:, :3] + 2 * math.sqrt(kp) * error[:, 3:]
        grid = np.arange(self.plan_model.horizon + 1) * self.plan_model.dt_s
        for uav, (made, states, controls) in plans.items():
            age = t - made
            target = np.array([np.interp(age, grid, states[:, d]) for d in range(6)])
            k = min(int(age / self.plan_model.dt_s), len(controls) - 1)
            gain = s.plan_gain
            accel[uav] = (
                controls[k]
                + gain * (target[:3] - own[uav, :3])
                + 2 * math.sqrt(gain) * (target[3:] - own[uav, 3:6])
            )
        for uav, command in commands.items():
            accel[uav] = s.velocity_gain * (command - own[uav, 3:6])
            # Hold the route's height (MVP's and ORCA's resolutions are horizontal here).
            accel[uav, 2] = kp * error[uav, 2] + 2 * math.sqrt(kp) * error[uav, 5]
        counters["avoid"] += len(plans) + len(commands)
        return accel


def fly_airspace(
    scenario: AirspaceScenario, method: str, settings: AirspaceSettings | None = None
) -> AirspaceResult:
    """Fly ``scenario`` with ``method`` for every UAV (see :class:`AirspaceRun`)."""
    return AirspaceRun(scenario, method, settings).run()


__all__ = [
    "AIRSPACE_METHODS",
    "AirspaceResult",
    "AirspaceRun",
    "AirspaceSettings",
    "PairEvents",
    "check_method",
    "fly_airspace",
]
