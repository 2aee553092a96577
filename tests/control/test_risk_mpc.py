"""risk-mpc: the strategic plan over the forecast, the right of way, the contract."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from muas.control import DEFAULT, ControlProblem, IntruderForecast, make_controller
from muas.control.qp import PiqpController
from muas.control.risk_mpc import RiskMpcController, RiskMpcSettings, give_way_side, plan_side
from muas.errors import MuasInputError
from muas.prediction.priors import physical_predictor
from muas.simulation import Encounter, parse_method, simulate


def _reference(position: np.ndarray, velocity: np.ndarray, dt: float, n: int) -> np.ndarray:
    t = np.arange(n + 1) * dt
    return np.column_stack([position + t[:, None] * velocity, np.tile(velocity, (n + 1, 1))])


def test_give_way_side_is_behind_a_crossing_intruder_and_right_head_on() -> None:
    own = np.array([20.0, 0.0, 0.0])
    crossing = np.array([0.0, 50.0, 0.0])  # from the south, heading north
    np.testing.assert_allclose(give_way_side(own, crossing, 30.0), [0.0, -1.0, 0.0])
    head_on = np.array([-50.0, 2.0, 0.0])
    np.testing.assert_allclose(give_way_side(own, head_on, 30.0), [0.0, -1.0, 0.0])  # right of east
    overtaking = np.array([60.0, 1.0, 0.0])
    np.testing.assert_allclose(give_way_side(own, overtaking, 30.0), [0.0, -1.0, 0.0])
    from_north = np.array([0.0, -50.0, 0.0])
    np.testing.assert_allclose(give_way_side(own, from_north, 30.0), [0.0, 1.0, 0.0])


@pytest.mark.parametrize(
    ("miss_m", "keep_side_m", "expected"),
    [
        (-150.0, 75.0, [0.0, 1.0, 0.0]),  # passing clear on the right: keep it, widen the miss
        (150.0, 75.0, [0.0, -1.0, 0.0]),  # clear on the left: keep it
        (-30.0, 75.0, [0.0, -1.0, 0.0]),  # near: give way to the right, head-on
        (-150.0, math.inf, [0.0, -1.0, 0.0]),  # the give-way rule alone crosses its track
    ],
)
def test_the_plan_keeps_a_clear_side_and_gives_way_when_near(
    miss_m: float, keep_side_m: float, expected: list[float]
) -> None:
    # UAV east at 20 m/s; a head-on intruder at 50 m/s passing miss_m north of its path
    # (negative: south, on the UAV's right) about 17 s ahead.
    t = np.arange(21)[:, None] * 1.0
    reference = np.hstack(
        [t * [20.0, 0.0, 0.0] + [0.0, 0.0, 300.0], np.tile([20.0, 0, 0], (21, 1))]
    )
    intruder = np.array([1200.0, miss_m, 300.0]) + t * [-50.0, 0.0, 0.0]
    side = plan_side(reference, intruder, 1.0, RiskMpcSettings(keep_side_m=keep_side_m))
    np.testing.assert_allclose(side, expected, atol=0.1)  # CPA between 1 s samples


def test_the_controller_honours_the_contract_and_plans_from_the_forecast() -> None:
    model = DEFAULT
    controller = make_controller("risk-mpc", "osqp", model)
    assert isinstance(controller, RiskMpcController)
    assert controller.name == "risk-mpc/osqp"
    state = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    reference = _reference(state[:3], state[3:], model.dt_s, model.horizon)
    # No intruder, no forecast: it tracks its reference like MPC.
    result = controller.solve(ControlProblem(state, reference))
    assert result.status == "optimal"
    assert controller.plans == 0
    # A crossing intruder 10 s away, forecast over 20 s at 1 s with a growing spread.
    offsets = np.arange(21) * 1.0
    intruder = np.array([200.0, -500.0, 300.0]) + offsets[:, None] * np.array([0.0, 50.0, 0.0])
    forecast = IntruderForecast(
        age_s=0.0,
        step_s=1.0,
        positions=intruder,
        spread_m=2.0 * offsets,
        reference=_reference(state[:3], state[3:], 1.0, 20),
    )
    near = intruder[0] + np.arange(model.horizon + 1)[:, None] * model.dt_s * np.array([0, 50, 0])
    problem = ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)
    result = controller.solve(problem)
    assert controller.plans == 1
    assert result.status == "optimal"
    assert math.isfinite(result.min_planned_distance_m)
    # The same forecast a step later (older) is not planned again; a fresh one is.
    controller.solve(
        ControlProblem(
            state,
            reference,
            near,
            np.eye(3) * 0.01,
            True,
            forecast=IntruderForecast(0.1, 1.0, intruder, 2.0 * offsets, forecast.reference),
        )
    )
    assert controller.plans == 1
    controller.solve(problem)
    assert controller.plans == 2
    # Solver trouble never raises; reset forgets the plan.
    controller.force_failure = True
    failed = controller.solve(problem)
    assert failed.fallback
    controller.reset()
    controller.force_failure = False
    assert controller.plans == 0
    bad = IntruderForecast(0.0, 1.0, intruder, 2.0 * offsets[:-1], forecast.reference)
    with pytest.raises(MuasInputError, match="spread_m"):
        controller.solve(ControlProblem(state, reference, near, forecast=bad))


def _crossing(speed: float = 50.0, duration_s: float = 45.0) -> Encounter:
    # UAV east at 20 m/s; intruder from the south heading north, meeting at t = 30 s.
    steps = round(duration_s / 0.1)
    t = np.arange(steps + 1) * 0.1
    meet = np.array([600.0, 0.0, 300.0])
    intruder = meet + (t - 30.0)[:, None] * np.array([0.0, speed, 0.0])
    return Encounter(
        "crossing", np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]), intruder, 0.1
    )


def test_risk_mpc_gives_way_behind_a_crossing_aircraft_and_early() -> None:
    encounter = _crossing()
    ctr = physical_predictor("ctr")
    run = simulate(encounter, parse_method("risk-mpc"), ctr, 0.5, 0)
    gap = run.own[:, :3] - run.intruder
    i = int(np.argmin(np.linalg.norm(gap, axis=1)))
    assert run.metrics["min_distance_3d_m"] >= 25.0
    # At the closest approach the UAV is behind the intruder (the side it came from):
    # 290 m short of it along its path and 15–24 m south of it (measured with OSQP alone
    # and with the interior-point re-solve of its slow QPs).
    assert gap[i, 0] < -200.0
    assert gap[i, 1] < -10.0
    # It acted on the forecast: 5 s before the closest approach it is already off its path.
    before = i - 50
    assert np.linalg.norm(run.own[before, :3] - run.nominal[before]) > 10.0
    reactive = simulate(encounter, parse_method("vo-mpc-alert"), ctr, 0.5, 0)
    assert reactive.metrics["min_distance_3d_m"] < run.metrics["min_distance_3d_m"]


def test_settings_are_checked() -> None:
    with pytest.raises(MuasInputError, match="plan_delta"):
        RiskMpcSettings(plan_delta=0.7)
    with pytest.raises(MuasInputError, match="head_on_deg"):
        RiskMpcSettings(head_on_deg=95.0)
    with pytest.raises(MuasInputError, match="replan_shortfall_m must be > 0 or None, got 0"):
        RiskMpcSettings(replan_shortfall_m=0.0)


def test_a_controller_restored_from_its_memory_solves_as_before() -> None:
    # memory / restore: an alternative problem tried in between leaves no trace (with
    # the strategic planner's solver, an interior-point one that keeps no warm start).
    model = DEFAULT
    state = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    reference = _reference(state[:3], state[3:], model.dt_s, model.horizon)
    intruder = np.array([300.0, 0.0, 300.0]) + np.arange(model.horizon + 1)[:, None] * [-5.0, 0, 0]
    problem = ControlProblem(state, reference, intruder, np.eye(3) * 0.01, True)
    shifted = intruder + np.array([-260.0, 5.0, 0.0])  # 40 m ahead: the row binds
    other = ControlProblem(state, reference, shifted, np.eye(3) * 0.01, True)
    plain, tried = (PiqpController(model, vo=False) for _ in range(2))
    for controller in (plain, tried):
        controller.solve(problem)
    saved = tried.memory()
    tried.solve(other)
    tried.restore(saved)
    np.testing.assert_array_equal(
        tried.solve(problem).plan_states, plain.solve(problem).plan_states
    )
    assert not np.allclose(tried.solve(other).plan_states, plain.solve(problem).plan_states)


def _planned_miss(settings: RiskMpcSettings) -> float:
    """Closest distance of the strategic plan to a narrow (1 m spread) crossing forecast
    (the intruder meets the UAV's path 20 s ahead: time enough to reach the separation)."""
    model = DEFAULT
    controller = RiskMpcController(model, "osqp", risk=settings)
    state = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    reference = _reference(state[:3], state[3:], model.dt_s, model.horizon)
    offsets = np.arange(21) * 1.0
    intruder = np.array([400.0, -1000.0, 300.0]) + offsets[:, None] * np.array([0.0, 50.0, 0.0])
    forecast = IntruderForecast(
        0.0, 1.0, intruder, np.ones(21), _reference(state[:3], state[3:], 1.0, 20)
    )
    near = intruder[0] + np.arange(model.horizon + 1)[:, None] * model.dt_s * np.array([0, 50, 0])
    controller.solve(
        ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)
    )
    plan = controller._plan
    assert plan is not None
    return float(np.min(np.linalg.norm(plan[:, :3] - intruder, axis=1)))


def test_the_margin_floor_widens_a_plan_around_a_narrow_forecast() -> None:
    # With a 1 m spread the chance-constraint margin is ≈ 1.6 m: the plan aims at the plan
    # separation itself; a 40 m floor keeps it 40 m farther off.
    bare = _planned_miss(RiskMpcSettings())
    floored = _planned_miss(RiskMpcSettings(min_margin_m=40.0))
    assert bare >= 155.0
    assert floored >= bare + 35.0
    with pytest.raises(MuasInputError, match="min_margin_m"):
        RiskMpcSettings(min_margin_m=80.0)


def _encounter_model_run(index: int, risk: RiskMpcSettings, nmac: bool = False) -> dict[str, float]:
    """risk-mpc's run of one encounter of the encounter-model suite, as a campaign flies it
    (σ = 2 m, seed 0, 1000 trials); ``nmac``: ``risk-mpc:blend`` with NMAC alerting
    (``nmac_alerting()``) instead of ``risk-mpc`` with the defaults."""
    from muas.simulation.campaign import CampaignSettings, make_tasks, run_task
    from muas.simulation.suites import traffic_suite
    from muas.simulation.wiring import SimulationSettings, nmac_alerting, with_tdc

    simulation = replace(nmac_alerting() if nmac else SimulationSettings(), risk_mpc=risk)
    settings = CampaignSettings(
        encounters=index + 1,
        noise_levels=(2.0,),
        methods=("risk-mpc:blend" if nmac else "risk-mpc",),
        seed=0,
        simulation=with_tdc(simulation, trials=1000),
        suite=traffic_suite("encounter-model", None),
        risk_ratios=False,
    )
    (task,) = [t for t in make_tasks(settings, None) if t.index == index]
    row = run_task(task)
    return {key: float(row[key]) for key in ("nmac", "min_separation_h_m", "max_deviation_m")}


def test_fresh_plans_recover_a_plan_that_a_turning_intruder_has_made_short() -> None:
    # Encounter-model encounter 342: unmitigated the intruder passes 165 m off; the plan,
    # each linearised about the last, follows its forecasts 514 m aside and ends 5 m from
    # it (520 m and 6 m with session 18's solvers). Planned afresh from the nominal path
    # once a plan falls 40 m short, the UAV passes clear, off its path by less.
    kept = _encounter_model_run(342, RiskMpcSettings(replan_shortfall_m=None))
    fresh = _encounter_model_run(342, RiskMpcSettings())
    assert RiskMpcSettings().replan_shortfall_m == 40.0
    assert kept["nmac"]
    assert kept["min_separation_h_m"] < 20.0
    assert not fresh["nmac"]
    assert fresh["min_separation_h_m"] > 152.4
    assert fresh["max_deviation_m"] < kept["max_deviation_m"]


def _head_on_plan(
    settings: RiskMpcSettings,
    altitude_m: float = 300.0,
    intruder_altitude_m: float = 300.0,
    intruder_climb_mps: float = 0.0,
    vertical_spread_m: float | None = None,
    prepare: bool = False,
    spread_m: float = 1.0,
    position_sigma_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, RiskMpcController]:
    """The strategic plan (21, 6) against a narrow (1 m spread) head-on forecast that meets
    the UAV 18 s ahead, with the forecast (21, 3)."""
    model = DEFAULT
    controller = RiskMpcController(model, "osqp", risk=settings)
    if prepare:
        controller.prepare(1.0, 20)
    state = np.array([0.0, 0.0, altitude_m, 25.0, 0.0, 0.0])
    reference = _reference(state[:3], state[3:], model.dt_s, model.horizon)
    offsets = np.arange(21) * 1.0
    start = np.array([1350.0, 0.0, intruder_altitude_m])
    intruder = start + offsets[:, None] * np.array([-50.0, 0.0, intruder_climb_mps])
    vertical = None if vertical_spread_m is None else np.full(21, vertical_spread_m)
    forecast = IntruderForecast(
        0.0,
        1.0,
        intruder,
        np.full(21, spread_m),
        _reference(state[:3], state[3:], 1.0, 20),
        vertical,
        position_sigma_m,
    )
    near = intruder[0] + np.arange(model.horizon + 1)[:, None] * model.dt_s * [-50.0, 0, 0]
    controller.solve(
        ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)
    )
    assert controller._plan is not None
    return controller._plan, intruder, controller


def test_a_plan_may_pass_above_or_below_where_that_costs_less_than_a_turn() -> None:
    side, intruder, _ = _head_on_plan(RiskMpcSettings())
    gap = side[:, :3] - intruder
    k = int(np.argmin(np.hypot(gap[:, 0], gap[:, 1])))
    assert np.hypot(gap[k, 0], gap[k, 1]) >= 155.0  # to the right, past the plan separation
    # ``cheapest``: 40 m above or below costs less than 160 m aside (a turn of hundreds
    # of metres); where the aircraft are within the plan separation across, the plan is
    # at least the vertical pass (and its margin) above or below.
    vertical, intruder, controller = _head_on_plan(
        RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest")
    )
    assert controller.vertical_passes == 1
    gap = vertical[:, :3] - intruder
    across = np.hypot(gap[:, 0], gap[:, 1])
    assert across.min() < 60.0  # it no longer turns away
    assert np.all(np.abs(gap[across < 152.4, 2]) >= 40.0)
    nominal = _reference(np.array([0.0, 0.0, 300.0]), np.array([25.0, 0.0, 0.0]), 1.0, 20)
    off_path = np.linalg.norm(vertical[:, :3] - nominal[:, :3], axis=1)
    assert off_path.max() < 70.0  # against the side's 160 m and more
    assert np.linalg.norm(side[:, :3] - nominal[:, :3], axis=1).max() > 150.0
    # The intruder's altitude known to 5 m: above or below with a margin of 1.64 · 5 m;
    # to 23 m (ADS-B's geometric altitude, GVA 2): not above or below at all.
    known, intruder, controller = _head_on_plan(
        RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest"), vertical_spread_m=5.0
    )
    gap = known[:, :3] - intruder
    assert controller.vertical_passes == 1
    assert np.all(np.abs(gap[np.hypot(gap[:, 0], gap[:, 1]) < 152.4, 2]) >= 40.0 + 1.64 * 5)
    unknown, _, controller = _head_on_plan(
        RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest"), vertical_spread_m=23.0
    )
    assert controller.vertical_passes == 0
    np.testing.assert_array_equal(unknown, side)
    # ``fallback``: the side keeps its separation, so the plan is the side's, exactly.
    fallback, _, controller = _head_on_plan(RiskMpcSettings(vertical_pass_m=40.0))
    assert controller.vertical_passes == 0
    np.testing.assert_array_equal(fallback, side)


def test_a_surveillance_error_widens_the_plan_by_its_own_margin_past_the_cap() -> None:
    def miss(plan: np.ndarray, intruder: np.ndarray) -> float:
        return float(np.hypot(*(plan[:, :2] - intruder[:, :2]).T).min())

    # A forecast spread of 80 m: the margin is capped at 60 m. With 60 m of it the
    # intruder's position error (ADS-B-like, shared by every forecast), the forecast's own
    # part (53 m, margin 1.64 · 53 = 88 capped to 60) and the error's (2.58 · 60 = 155 m,
    # per encounter) add in quadrature: a plan 160 + 166 m off instead of 160 + 60 m.
    total = 80.0
    capped, intruder, _ = _head_on_plan(RiskMpcSettings(), spread_m=total)
    assert miss(capped, intruder) == pytest.approx(160.0 + 60.0, abs=5.0)
    shared, intruder, _ = _head_on_plan(RiskMpcSettings(), spread_m=total, position_sigma_m=60.0)
    expected = 160.0 + math.hypot(60.0, 2.5758 * 60.0)
    assert expected - 2.0 <= miss(shared, intruder) <= expected + 15.0
    with pytest.raises(MuasInputError, match="position_delta"):
        RiskMpcSettings(position_delta=0.5)


def test_a_prepared_controller_plans_exactly_as_one_built_at_its_first_conflict() -> None:
    plain, _, _ = _head_on_plan(RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest"))
    prepared, _, controller = _head_on_plan(
        RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest"), prepare=True
    )
    assert list(controller._planners) == [(1.0, 20)]  # the prepared one, used
    np.testing.assert_array_equal(prepared, plain)


def test_a_shortfall_against_a_cylinder_counts_the_better_of_across_and_above() -> None:
    from muas.control.base import ControlResult
    from muas.control.risk_mpc import _shortfall

    def result(gap: list[float]) -> ControlResult:
        states = np.zeros((2, 6))
        states[1, :3] = gap
        return ControlResult(np.zeros(3), states, np.zeros((1, 3)), "optimal", "solved", 0, 0, 0)

    intruder, need, height = np.zeros((2, 3)), np.array([160.0]), np.array([40.0])
    assert _shortfall(result([150.0, 0.0, 0.0]), intruder, need) == pytest.approx(10.0)
    assert _shortfall(result([150.0, 0.0, 0.0]), intruder, need, height) == pytest.approx(10.0)
    # 30 m above and 50 m aside: 10 m short of 40 m above, i.e. 40 m in horizontal metres.
    assert _shortfall(result([50.0, 0.0, 30.0]), intruder, need, height) == pytest.approx(40.0)
    assert _shortfall(result([50.0, 0.0, -45.0]), intruder, need, height) == pytest.approx(-20.0)
    # The sphere reads 30 m above and 150 m aside as kept; the cylinder does too (aside).
    assert _shortfall(result([150.0, 0.0, 60.0]), intruder, need) < 0
    with pytest.raises(MuasInputError, match="vertical_pass_m"):
        RiskMpcSettings(vertical_pass_m=0.0)
    with pytest.raises(MuasInputError, match="vertical_rule"):
        RiskMpcSettings(vertical_rule="always")  # type: ignore[arg-type]


def test_a_held_vo_side_leans_the_rows_to_the_planner_s_side() -> None:
    from muas.control.linearise import VoSideMemory

    memory = VoSideMemory()
    # Head-on, the intruder 3 m above, the UAV sinking towards it: the lean is clearly
    # downwards (below); held above, every row leans up, ⟂ the line of sight.
    position = np.array([[500.0, 0.0, 3.0], [495.0, 0.0, 3.0]])
    velocity = np.array([[70.0, 0.0, -10.0], [70.0, 0.0, -10.0]])
    assert np.all(memory.leans(position, velocity)[:, 2] < 0)
    memory.hold(np.array([0.0, 0.0, 1.0]))
    sides = memory.leans(position, velocity)
    assert np.all(sides[:, 2] > 0.99)
    np.testing.assert_allclose(np.sum(sides * position, axis=1), 0.0, atol=1e-9)


def test_passing_below_resolves_an_nmac_that_the_turn_left_127_m_across() -> None:
    # Encounter-model encounter 937: a 132° crossing alerted 14.7 s ahead. Turning behind,
    # the UAV passed 127 m across, level with the intruder (an NMAC), after 498 m of
    # deviation; planned below it, and with the tactical VO held to the same side, it
    # passes clear and leaves its path by far less.
    turned = _encounter_model_run(937, RiskMpcSettings(), nmac=True)
    below = _encounter_model_run(
        937, RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest"), nmac=True
    )
    assert turned["nmac"]
    assert 100.0 < turned["min_separation_h_m"] < 152.4
    assert not below["nmac"]
    assert below["max_deviation_m"] < 0.5 * turned["max_deviation_m"]


def test_a_vertical_pass_keeps_off_the_ground_and_does_not_cross_the_intruder_s_altitude() -> None:
    settings = RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest")
    # 20 m under an intruder at 50 m, below is the cheaper pass, but under 15 m: above,
    # through its altitude (the ground closes the near side).
    plan, intruder, controller = _head_on_plan(settings, 30.0, 50.0)
    free, _, _ = _head_on_plan(replace(settings, min_altitude_m=None), 30.0, 50.0)
    assert free[:, 2].min() < 15.24  # what the floor prevents
    gap = plan[:, :3] - intruder
    near = np.hypot(gap[:, 0], gap[:, 1]) < 152.4
    assert controller.vertical_passes == 1
    assert np.all(gap[near, 2] >= 40.0)
    # 20 m above an intruder forecast to climb 4 m/s: the pass below is the cheapest, but
    # it puts the UAV below an aircraft it is now above; above cannot be kept (90 m of
    # climb in 18 s), so the plan turns aside (and keeps out of the NMAC volume).
    crossing, intruder, _ = _head_on_plan(
        replace(settings, no_crossing_m=math.inf), 320.0, 300.0, 4.0
    )
    gap = crossing[:, :3] - intruder
    assert gap[np.hypot(gap[:, 0], gap[:, 1]) < 152.4, 2].max() <= -40.0  # what it prevents
    plan, intruder, controller = _head_on_plan(settings, 320.0, 300.0, 4.0)
    assert controller.vertical_passes == 0
    gap = plan[:, :3] - intruder
    assert np.all((np.hypot(gap[:, 0], gap[:, 1]) >= 152.4) | (np.abs(gap[:, 2]) >= 30.48))
    assert np.hypot(gap[:, 0], gap[:, 1]).min() > 100.0


def test_a_pass_above_keeps_the_height_it_has_gained_while_the_intruder_is_near() -> None:
    # The UAV 50 m above its path (climbed in an earlier plan of this conflict), a level
    # head-on intruder at the path's altitude 18 s ahead. Passing above needs 40 m: the
    # plan could give 10 m back, but an intruder that then climbs would take it from the
    # rest (EM 1542: 30.5 m above at 63 m across, an NMAC); it keeps 350 m while near.
    model = DEFAULT
    controller = RiskMpcController(
        model, "osqp", risk=RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest")
    )
    state = np.array([0.0, 0.0, 350.0, 25.0, 0.0, 0.0])
    path = np.array([0.0, 0.0, 300.0])
    offsets = np.arange(21) * 1.0
    intruder = np.array([1350.0, 0.0, 300.0]) + offsets[:, None] * np.array([-50.0, 0.0, 0.0])
    forecast = IntruderForecast(
        0.0, 1.0, intruder, np.full(21, 1.0), _reference(path, state[3:], 1.0, 20)
    )
    near = intruder[0] + np.arange(model.horizon + 1)[:, None] * model.dt_s * [-50.0, 0, 0]
    reference = _reference(path, state[3:], model.dt_s, model.horizon)
    controller.solve(
        ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)
    )
    assert controller.vertical_passes == 1
    plan = controller._plan
    assert plan is not None
    gap = plan[:, :3] - intruder
    within = np.hypot(gap[:, 0], gap[:, 1]) < 2 * 160.0
    assert within.any()
    assert plan[within, 2].min() >= 350.0 - 0.5


def test_an_altitude_not_known_is_avoided_across_only_when_asked() -> None:
    # The intruder estimated 20 m below the UAV, its altitude known only to 23 m (ADS-B's
    # geometric altitude): no pass above or below, and the side plan's tilted rows let it
    # climb 20 m "away" from an altitude it does not know; level_when_unknown keeps the
    # plan level and the whole separation across.
    settings = RiskMpcSettings(vertical_pass_m=40.0, vertical_rule="cheapest")
    tilted, intruder, _ = _head_on_plan(settings, intruder_altitude_m=280.0, vertical_spread_m=23.0)
    assert tilted[:, 2].max() > 315.0
    level, intruder, controller = _head_on_plan(
        replace(settings, level_when_unknown=True),
        intruder_altitude_m=280.0,
        vertical_spread_m=23.0,
    )
    assert controller.vertical_passes == 0
    np.testing.assert_allclose(level[:, 2], 300.0, atol=0.5)
    assert np.hypot(*(level[:, :2] - intruder[:, :2]).T).min() >= 160.0
    # The tactical VO is told to lean across too.
    assert controller._tactical.side_memory is not None
    assert controller._tactical.side_memory.level


def test_a_forecast_that_swings_away_releases_the_plan_only_after_the_memory() -> None:
    # A weaving intruder's forecast, made inside a turn, says for a few seconds that it
    # goes away. With ``forecast_memory_s`` the plan keeps its separation from the earlier
    # forecast (started where the intruder is now) until that forecast is older than the
    # memory; without it the plan returns to the path at once.
    model = DEFAULT
    state = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    reference = _reference(state[:3], state[3:], model.dt_s, model.horizon)
    offsets = np.arange(21) * 1.0
    start = np.array([400.0, -1000.0, 300.0])
    crossing = start + offsets[:, None] * np.array([0.0, 50.0, 0.0])  # meets the UAV at 20 s
    away = start + offsets[:, None] * np.array([50.0, 0.0, 0.0])  # 1 000 m south of the path
    near = start + np.zeros((model.horizon + 1, 3))

    def problem(positions: np.ndarray, age_s: float) -> ControlProblem:
        forecast = IntruderForecast(
            age_s, 1.0, positions, np.ones(21), _reference(state[:3], state[3:], 1.0, 20)
        )
        return ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)

    def clearance(controller: RiskMpcController) -> float:
        # The plan's distance from the crossing forecast started where the intruder is now
        # (a straight line: the same positions however old the forecast is).
        assert controller._plan is not None
        return float(np.min(np.linalg.norm(controller._plan[:, :3] - crossing, axis=1)))

    plans: dict[float, float] = {}
    for memory in (0.0, 3.0):
        controller = RiskMpcController(
            model, "osqp", risk=RiskMpcSettings(forecast_memory_s=memory)
        )
        for tenth in range(10):
            controller.solve(problem(crossing, tenth / 10))
        assert clearance(controller) >= 155.0
        controller.solve(problem(away, 0.0))  # made 1 s after the crossing one
        plans[memory] = clearance(controller)
        if memory:
            assert controller.remembered_rows > 0
            # More forecasts that go away, one a second: the crossing one (made at 0 s) is
            # kept clear of up to 3 s after it was made and has expired at 4 s.
            held = []
            for _ in range(3):
                for tenth in range(1, 10):
                    controller.solve(problem(away, tenth / 10))
                controller.solve(problem(away, 0.0))  # made at 2, 3 and 4 s
                held.append(clearance(controller) >= 150.0)
            assert held == [True, True, False]
    assert plans[0.0] < 100.0  # back to the path at once
    assert plans[3.0] >= 150.0  # still clear of the earlier forecast
    with pytest.raises(MuasInputError, match="forecast_memory_s must be >= 0 s, got -1"):
        RiskMpcSettings(forecast_memory_s=-1.0)

    # With the monitor's clock on the forecasts, ages count the steps the controller was
    # not called in (the UAV back on its path): 1 s later the crossing forecast is kept
    # clear of, 10 s later it has expired, however few solves came between.
    def timed(positions: np.ndarray, made_s: float) -> ControlProblem:
        forecast = IntruderForecast(
            0.0,
            1.0,
            positions,
            np.ones(21),
            _reference(state[:3], state[3:], 1.0, 20),
            made_s=made_s,
        )
        return ControlProblem(state, reference, near, np.eye(3) * 0.01, True, forecast=forecast)

    for later, kept in ((1.0, True), (10.0, False)):
        controller = RiskMpcController(model, "osqp")  # the default memory, 3 s
        controller.solve(timed(crossing, 0.0))
        controller.solve(timed(away, later))
        assert (clearance(controller) >= 150.0) is kept
    with pytest.raises(MuasInputError, match="made_s must be finite"):
        IntruderForecast(
            0.0, 1.0, crossing, np.ones(21), near[:21].repeat(2, 1), made_s=math.nan
        ).check()
