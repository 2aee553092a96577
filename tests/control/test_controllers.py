"""Avoidance controllers: one conformance test for all, then what each must keep."""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest
from scipy.stats import norm

from muas.control import (
    DEFAULT,
    METHODS,
    PAPER,
    SOLVERS,
    AvoidanceSettings,
    Controller,
    ControlProblem,
    make_controller,
    rollout,
    uav_preset,
)
from muas.control.geometry import lemma1_margin, outside_cone, vo_rows
from muas.control.linearise import (
    VoSideMemory,
    VoSideSettings,
    constraint_rows,
    intruder_velocities,
)
from muas.control.model import UavModel, saturate_control, saturate_velocity, step_state
from muas.control.scenarios import FlownEncounter, KinematicIntruder, fly, standard_encounter
from muas.errors import MuasInputError
from muas.safety.tracking import KalmanTracker

ALL = [(m, s) for m in METHODS for s in SOLVERS]
ENCOUNTERS = ("head-on", "crossing", "overtaking", "turning")
D_MIN = AvoidanceSettings().d_min_m


def _reference(position: np.ndarray, velocity: np.ndarray, model: UavModel) -> np.ndarray:
    t = np.arange(model.horizon + 1) * model.dt_s
    return np.column_stack([position + t[:, None] * velocity, np.tile(velocity, (len(t), 1))])


def _within_limits(accel: np.ndarray, model: UavModel, tol: float = 1e-6) -> bool:
    return bool(np.allclose(saturate_control(accel, model), accel, atol=tol))


@cache
def _flown(method: str, solver: str, preset: str, encounter: str) -> FlownEncounter:
    controller = make_controller(method, solver, uav_preset(preset))
    return fly(controller, standard_encounter(encounter))


@pytest.mark.parametrize(("method", "solver"), ALL)
def test_every_controller_honours_the_contract(method: str, solver: str) -> None:
    model = DEFAULT
    controller = make_controller(method, solver, model)
    assert isinstance(controller, Controller)
    assert controller.name == f"{method}/{solver}"
    # Off the reference by 10 m to the side: the controller steers back within its limits.
    state = np.array([0.0, 10.0, 300.0, 20.0, 0.0, 0.0])
    reference = _reference(np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]), model)
    result = controller.solve(ControlProblem(state, reference))
    assert result.status == "optimal"
    assert result.plan_states.shape == (model.horizon + 1, 6)
    assert result.plan_controls.shape == (model.horizon, 3)
    assert _within_limits(result.accel, model, 1e-3)
    assert result.accel[1] < -1.0  # towards y = 0
    # The plan obeys the double integrator it was planned with.
    np.testing.assert_allclose(
        rollout(state, result.plan_controls, model), result.plan_states, atol=1e-3
    )
    assert math.isinf(result.min_planned_distance_m)
    # Wrong shapes are refused with the field's name; solver trouble never raises.
    with pytest.raises(MuasInputError, match="reference"):
        controller.solve(ControlProblem(state, reference[:-1]))
    controller.force_failure = True
    failed = controller.solve(ControlProblem(state, reference))
    assert failed.fallback
    assert failed.fallbacks == 1
    assert _within_limits(failed.accel, model)
    controller.reset()
    controller.force_failure = False
    assert controller.solve(ControlProblem(state, reference)).fallbacks == 0


@pytest.mark.parametrize("encounter", ENCOUNTERS)
@pytest.mark.parametrize("solver", ["osqp", "ipopt"])
def test_vo_mpc_keeps_d_min_with_the_small_uav(solver: str, encounter: str) -> None:
    flown = _flown("vo-mpc", solver, "default", encounter)
    assert flown.separation_m.min() >= D_MIN - 0.1
    # ADMM may hit its iteration limit on a switching step; the shifted plan covers it.
    assert flown.results[-1].fallbacks <= 0.05 * len(flown.results)


@pytest.mark.parametrize("encounter", ENCOUNTERS)
def test_mpc_keeps_d_min_with_the_papers_accelerations(encounter: str) -> None:
    flown = _flown("mpc", "osqp", "paper", encounter)
    assert flown.separation_m.min() >= D_MIN - 0.1


def test_plain_mpc_with_a_2_s_horizon_is_too_late_for_the_small_uav() -> None:
    # The measured reason for VO-MPC: 2 s ahead of a 70 m/s closure, 5 m/s² moves 10 m.
    flown = _flown("mpc", "osqp", "default", "head-on")
    assert flown.separation_m.min() < D_MIN - 5
    longer = fly(
        make_controller("mpc", "osqp", DEFAULT.with_horizon(40)), standard_encounter("head-on")
    )
    assert longer.separation_m.min() > flown.separation_m.min() + 5


@pytest.mark.parametrize("encounter", ENCOUNTERS)
def test_qp_and_ipopt_fly_the_same_vo_mpc_path(encounter: str) -> None:
    qp = _flown("vo-mpc", "osqp", "default", encounter)
    nlp = _flown("vo-mpc", "ipopt", "default", encounter)
    # Stated tolerance: 8 m anywhere on a ~320 m path (octagons vs disks, linearised vs
    # exact speed band, OSQP's eps_rel 1e-3 vs IPOPT's 1e-8); measured 1–6 m.
    assert np.abs(qp.own[:, :3] - nlp.own[:, :3]).max() < 8.0
    assert abs(qp.separation_m.min() - nlp.separation_m.min()) < 0.5


@pytest.mark.parametrize("method", ["mpc", "vo-mpc"])
def test_a_qp_osqp_is_slow_on_goes_to_the_interior_point_method(method: str) -> None:
    # Head-on, near the closest approach the separation rows bind and ADMM takes
    # hundreds to thousands of iterations (measured up to 2 255): past the cap the same
    # QP is solved by PIQP, so no step pays for OSQP's tail and the flight is the same.
    from muas.control.qp import OsqpController

    vo = method == "vo-mpc"
    capped = OsqpController(DEFAULT, vo=vo)
    alone = OsqpController(DEFAULT, vo=vo, interior_point_after=None)
    flown = {c: fly(c, standard_encounter("head-on")) for c in (capped, alone)}
    iterations = {c: np.array([r.iterations for r in f.results]) for c, f in flown.items()}
    assert alone.interior_point_solves == 0
    assert iterations[alone].max() > 600
    assert capped.interior_point_solves > 0
    # OSQP's 200 iterations plus PIQP's (tens): never OSQP's tail.
    assert iterations[capped].max() < 300
    for f in flown.values():
        assert all(r.status == "optimal" and not r.fallback for r in f.results)
    separation = {c: f.separation_m.min() for c, f in flown.items()}
    assert abs(separation[capped] - separation[alone]) < 0.5
    # OSQP's eps_rel 1e-3 against PIQP's 1e-9 on a ~320 m path: measured 0.5 m (mpc)
    # and 2.0 m (vo-mpc), well inside the 8 m stated between OSQP and IPOPT above.
    assert np.abs(flown[capped].own[:, :3] - flown[alone].own[:, :3]).max() < 4.0
    with pytest.raises(ValueError, match="interior_point_after"):
        OsqpController(DEFAULT, interior_point_after=0)


def test_the_interior_point_answer_carries_osqp_duals_and_refuses_nan() -> None:
    # What PIQP hands back to OSQP: a solution and duals in OSQP's convention
    # (P z + q + Aᵀy = 0), so that OSQP, warm started from them, stops at once.
    from muas.control.base import SolverFailure
    from muas.control.qp import OsqpController

    recorded = []

    class Recording(OsqpController):
        def _solve_qp(self, q, lower, upper, a_values, warm):  # type: ignore[no-untyped-def]
            result = super()._solve_qp(q, lower, upper, a_values, warm)
            recorded.append((result[2], q.copy(), lower.copy(), upper.copy(), a_values.copy()))
            return result

    controller = Recording(DEFAULT, vo=True)
    fly(controller, standard_encounter("head-on"))
    _, q, lower, upper, values = max(recorded, key=lambda r: r[0])  # the hardest QP
    x, duals, status, _ = controller._interior_point(q, lower, upper, values)
    assert status == "solved"
    assert x is not None
    assert duals is not None
    a = controller._a_csc.copy()
    a.data = values
    residual = controller._p_mat @ x + q + a.T @ duals
    assert np.abs(residual).max() < 1e-6 * max(1.0, np.abs(q).max())
    rows = a @ x
    assert np.all(rows >= lower - 1e-5)
    assert np.all(rows <= upper + 1e-5)
    solver = controller._osqp()
    solver.update(q=q, l=lower, u=upper, Ax=values)
    solver.warm_start(x=x, y=duals)
    # Measured: 5 (its first check); from the same x with zero duals: not in 200.
    assert solver.solve(raise_error=False).info.iter <= 25
    broken = lower.copy()
    broken[len(broken) // 2] = np.nan
    with pytest.raises(SolverFailure, match="non-finite"):
        controller._interior_point(q, broken, upper, values)


def _vo_problem(model: UavModel) -> tuple[ControlProblem, np.ndarray]:
    encounter = standard_encounter("head-on", time_to_cpa_s=10.0, miss_m=5.0)
    intruder = encounter.intruder.positions(np.arange(model.horizon + 1) * model.dt_s)
    state = np.concatenate([encounter.own_position, encounter.own_velocity])
    reference = _reference(encounter.own_position, encounter.own_velocity, model)
    w = np.diag([1.0, 1.0, 0.25])
    return ControlProblem(state, reference, intruder, w, True), intruder


@pytest.mark.parametrize("solver", ["osqp", "ipopt"])
def test_the_plan_satisfies_the_small_uavs_bounds(solver: str) -> None:
    model = DEFAULT
    problem, _ = _vo_problem(model)
    result = make_controller("vo-mpc", solver, model).solve(problem)
    assert result.status == "optimal"
    plan = result.plan_states
    for accel in result.plan_controls:
        assert np.hypot(accel[0], accel[1]) <= model.max_accel_horizontal_mps2 + 1e-3
        assert abs(accel[2]) <= model.max_accel_vertical_mps2 + 1e-3
    speed = np.hypot(plan[1:, 3], plan[1:, 4])
    assert speed.min() >= model.min_speed_mps - 1e-3
    assert speed.max() <= model.max_speed_mps + 1e-3
    assert np.abs(plan[1:, 5]).max() <= model.max_climb_mps + 1e-3
    # The VO cannot be met in the first steps at 5 m/s²: the slack says by how much.
    assert result.vo_violation_mps > 0.1


@pytest.mark.parametrize("solver", ["osqp", "ipopt"])
def test_the_plan_satisfies_the_vo_half_space(solver: str) -> None:
    model = PAPER  # enough authority to leave the cone within one step
    problem, intruder = _vo_problem(model)
    result = make_controller("vo-mpc", solver, model).solve(problem)
    assert result.status == "optimal"
    plan, state = result.plan_states, problem.state
    for accel in result.plan_controls:
        assert np.abs(accel).max() <= model.max_accel_axis_mps2 + 1e-3
    # Independent check: every planned relative velocity is outside the collision cone.
    intruder_v = np.gradient(intruder, model.dt_s, axis=0)
    radius = AvoidanceSettings().vo_radius_m
    assert outside_cone(intruder[1:] - plan[1:, :3], plan[1:, 3:] - intruder_v[1:], radius).all()
    assert result.vo_violation_mps <= AvoidanceSettings().solver_margin
    # It started inside the cone: the plan had to change the velocity.
    start = outside_cone(intruder[:1] - state[None, :3], (state[3:] - intruder_v[0])[None], radius)
    assert not start[0]


def test_lemma1_margin_is_the_gaussian_quantile() -> None:
    normals = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    w = np.diag([4.0, 1.0, 9.0])
    kappa = lemma1_margin(normals, w, delta=0.1)
    sigma = np.sqrt([4.0, 0.36 * 1 + 0.64 * 9])
    np.testing.assert_allclose(kappa, norm.ppf(0.9) * sigma, rtol=1e-9)
    # Monte Carlo: with E[nᵀv] = κ, nᵀv < 0 happens with probability δ.
    rng = np.random.default_rng(0)
    v = rng.multivariate_normal(kappa[0] * normals[0], w, 200_000)
    assert abs(np.mean(v @ normals[0] < 0) - 0.1) < 0.005


def test_vo_half_space_is_tangent_to_the_cone_and_gives_way_right() -> None:
    r = np.array([[100.0, 0.0, 0.0]])
    v = np.array([[30.0, 0.0, 0.0]])  # straight at the intruder, no lean
    normals, active = vo_rows(r, v, 25.0)
    assert active[0]
    alpha = math.asin(25.0 / 100.0)
    angle = math.acos(normals[0] @ r[0] / 100.0)
    assert angle == pytest.approx(math.pi / 2 + alpha)
    assert normals[0, 1] < 0  # heading east, the right is −y
    # Leaning left: the left tangent plane is chosen.
    normals_left, _ = vo_rows(r, np.array([[30.0, 2.0, 0.0]]), 25.0)
    assert normals_left[0, 1] > 0
    # Diverging: no row.
    assert not vo_rows(r, -v, 25.0)[1][0]


def test_fallback_shifts_the_previous_plan_then_escapes() -> None:
    model = DEFAULT
    controller = make_controller("vo-mpc", "osqp", model)
    encounter = standard_encounter("head-on")
    state = np.concatenate([encounter.own_position, encounter.own_velocity])
    intruder = encounter.intruder.positions(np.arange(model.horizon + 1) * model.dt_s + 5.0)
    reference = _reference(encounter.own_position, encounter.own_velocity, model)
    problem = ControlProblem(state, reference, intruder, np.eye(3), True)
    first = controller.solve(problem)
    controller.force_failure = True
    shifted = controller.solve(problem)
    assert shifted.status == "shifted"
    np.testing.assert_allclose(shifted.accel, first.plan_controls[1], atol=1e-2)
    statuses = [controller.solve(problem).status for _ in range(model.horizon)]
    assert statuses[-1] == "escape"
    escape = controller.solve(problem)
    assert escape.fallbacks == model.horizon + 2
    # The escape turns away from an intruder ahead (right of the line of sight) at full authority.
    assert escape.accel[1] < 0
    assert np.hypot(*escape.accel[:2]) == pytest.approx(model.horizontal_accel_limit)
    # A late solve (deadline missed) is a fallback too.
    late = make_controller("mpc", "osqp", model, AvoidanceSettings(deadline_s=1e-9))
    late.solve(problem)
    assert late.solve(problem).solver_status.startswith("late")


def test_a_failing_solver_never_stops_an_encounter() -> None:
    controller = make_controller("vo-mpc", "osqp", DEFAULT)
    controller.force_failure = True
    flown = fly(controller, standard_encounter("head-on"))
    assert flown.results[-1].fallbacks == len(flown.results)
    assert {r.status for r in flown.results} == {"escape"}
    assert flown.separation_m.min() > 10.0  # the escape manoeuvre alone clears a collision


def test_turning_intruder_keeps_its_speed_and_turns_at_its_rate() -> None:
    intruder = KinematicIntruder(np.zeros(3), np.array([50.0, 0.0, 2.0]), turn_rate_dps=3.0)
    t = np.arange(0, 30.01, 0.01)
    positions = intruder.positions(t)
    velocity = np.gradient(positions, t, axis=0)
    np.testing.assert_allclose(np.hypot(velocity[:, 0], velocity[:, 1])[5:-5], 50.0, rtol=1e-4)
    heading = np.degrees(np.arctan2(velocity[-5, 1], velocity[-5, 0]))
    assert heading == pytest.approx(3.0 * t[-5], abs=0.05)
    assert positions[-1, 2] == pytest.approx(60.0)


def test_plant_saturates_and_presets_are_documented() -> None:
    state = np.array([0.0, 0.0, 0.0, 34.0, 0.0, 0.0])
    nxt = step_state(state, np.array([50.0, 50.0, 50.0]), DEFAULT, None)
    assert np.hypot(nxt[3], nxt[4]) <= DEFAULT.max_speed_mps + 1e-9
    assert nxt[5] == pytest.approx(DEFAULT.max_accel_vertical_mps2 * DEFAULT.dt_s)
    assert PAPER.max_accel_axis_mps2 == 100.0
    assert PAPER.horizon == 20
    assert PAPER.position_weight == 1000.0
    assert PAPER.control_weight == 1e-6
    with pytest.raises(MuasInputError, match="horizon"):
        UavModel(horizon=1)
    with pytest.raises(MuasInputError, match="speeds"):
        UavModel(min_speed_mps=40.0, max_speed_mps=35.0)
    with pytest.raises(MuasInputError, match="unknown UAV preset"):
        uav_preset("glider")
    with pytest.raises(MuasInputError, match="unknown solver"):
        make_controller("mpc", "gurobi")


# -- the VO side with hysteresis ------------------------------------------------


def _noisy_head_on_rows(memory: VoSideMemory | None, steps: int = 100) -> list[np.ndarray]:
    """Sides used at the first VO row over ``steps`` control steps of a straight head-on
    (2 m lateral miss, 70 m/s closure, from 900 m), both aircraft measured with σ = 2 m
    and tracked by the monitor's Kalman tracker (the controller sees the estimates)."""
    model, settings = DEFAULT, AvoidanceSettings()
    dt, offsets = model.dt_s, np.arange(model.horizon + 1) * model.dt_s
    rng = np.random.default_rng(3)
    own_tracker, intruder_tracker = KalmanTracker(dt, 2.0, 3.0), KalmanTracker(dt, 2.0, 3.0)
    sides = []
    for i in range(steps + 20):
        t = i * dt
        own = own_tracker.update(np.array([20.0 * t, 0.0, 300.0]) + rng.normal(0, 2.0, 3))
        intruder = intruder_tracker.update(
            np.array([900.0 - 50.0 * t, 2.0, 300.0]) + rng.normal(0, 2.0, 3)
        )
        if i < 20:
            continue  # the trackers settle
        guess = np.column_stack(
            [own[:3] + offsets[:, None] * own[3:], np.tile(own[3:], (model.horizon + 1, 1))]
        )
        problem = ControlProblem(
            own,
            guess.copy(),
            intruder[:3] + offsets[:, None] * intruder[3:],
            own_tracker.velocity_covariance + intruder_tracker.velocity_covariance,
            vo_active=True,
        )
        rows = constraint_rows(problem, guess, model, settings, True, side_memory=memory)
        assert rows.vo_active[0]
        # The side is the normal's part across the line of sight (n = cos α·ŵ − sin α·r̂).
        axis = problem.intruder_positions[1] - guess[1, :3]
        axis /= np.linalg.norm(axis)
        lean = rows.vo_normal[0] - (rows.vo_normal[0] @ axis) * axis
        sides.append(lean / np.linalg.norm(lean))
    return sides


def _flips(sides: list[np.ndarray]) -> int:
    return sum(int(a @ b < 0) for a, b in itertools.pairwise(sides))


def test_vo_side_memory_keeps_one_side_through_noise_where_the_lean_rule_flips() -> None:
    # σ = 2 m makes the tracked lateral relative velocity ~1 m/s of noise on a
    # 70 m/s closure with no true lean: the per-step rule follows the noise.
    assert _flips(_noisy_head_on_rows(None)) >= 2
    memory = VoSideMemory()
    sides = _noisy_head_on_rows(memory)
    assert len(sides) == 100
    assert _flips(sides) == 0
    assert memory.flips == 0
    # One side throughout, the right of the line of sight (−y, flying east): no
    # lean to tell from the noise, so it gives way to the right.
    assert min(float(side @ [0.0, -1.0, 0.0]) for side in sides) > 0.9


def test_vo_side_memory_flips_only_on_a_clear_and_lasting_lean() -> None:
    settings = VoSideSettings(flip_ratio=0.1, flip_steps=5)
    memory = VoSideMemory(settings)
    r = np.tile([100.0, 0.0, 0.0], (3, 1))  # intruder ahead, approaching at 50 m/s

    def lean(lateral_y: float) -> np.ndarray:
        return memory.leans(r, np.tile([50.0, lateral_y, 0.0], (3, 1)))[0]

    # First choice: a lean under 0.1 · 50 m/s is noise, give way to the right (−y here) ...
    assert lean(2.0)[1] == pytest.approx(-1.0)
    memory.reset()
    # ... a clear lean is kept.
    assert lean(-8.0)[1] == pytest.approx(-1.0)
    # Clearly on the other side (6 m/s > 0.1 · 50 m/s) for 4 steps: kept ...
    for _ in range(4):
        assert lean(6.0)[1] == pytest.approx(-1.0)
    assert lean(-1.0)[1] == pytest.approx(-1.0)  # ... an agreeing step restarts the count
    for _ in range(4):
        assert lean(6.0)[1] == pytest.approx(-1.0)
    # A lean on the other side but under the threshold never flips it.
    for _ in range(20):
        assert lean(4.0)[1] == pytest.approx(-1.0)
    assert memory.flips == 0
    # The 5th clear step in a row flips it.
    for _ in range(4):
        lean(6.0)
    assert lean(6.0)[1] == pytest.approx(1.0)
    assert memory.flips == 1
    memory.reset()
    assert memory.side is None
    assert memory.flips == 0
    assert lean(8.0)[1] == pytest.approx(1.0)


def test_vo_side_memory_is_forgotten_once_the_conflict_is_over() -> None:
    memory = VoSideMemory(VoSideSettings(flip_steps=2))
    ahead = np.tile([100.0, 0.0, 0.0], (3, 1))
    memory.leans(ahead, np.tile([50.0, -3.0, 0.0], (3, 1)))
    assert memory.side is not None
    memory.leans(ahead, np.tile([-50.0, 3.0, 0.0], (3, 1)))  # diverging: one step, kept
    assert memory.side is not None
    memory.leans(ahead, np.tile([-50.0, 3.0, 0.0], (3, 1)))
    assert memory.side is None


def test_a_level_memory_leans_to_a_horizontal_side_perpendicular_to_the_line_of_sight() -> None:
    """An intruder 600 m ahead and 20 m above closing with a vertical lean (the UAV climbing
    towards an altitude it may not know): the paper's lean is mostly vertical; a level
    memory takes the horizontal part of the lean, still ⟂ the line of sight."""
    relative_position = np.array([[600.0, 10.0, 20.0]] * 4)
    relative_velocity = np.array([[60.0, 8.0, 12.0]] * 4)
    free = VoSideMemory().leans(relative_position, relative_velocity)
    memory = VoSideMemory()
    memory.level = True
    level = memory.leans(relative_position, relative_velocity)
    axis = relative_position / np.linalg.norm(relative_position, axis=1, keepdims=True)
    assert free[0, 2] > 0.8  # mostly the vertical lean
    np.testing.assert_allclose(np.linalg.norm(level, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(level * axis, axis=1), 0.0, atol=1e-12)
    assert np.all(np.abs(level[:, 2]) < 0.05)  # horizontal but for the line of sight's tilt
    assert np.all(level[:, 1] > 0.99)  # the lean's own horizontal side (left, +y)
    # A side remembered while the altitude was known is levelled once it is not.
    remembered = VoSideMemory()
    remembered.leans(relative_position, relative_velocity)
    assert remembered.side is not None
    assert remembered.side[2] > 0.8
    remembered.level = True
    again = remembered.leans(relative_position, relative_velocity)
    assert np.all(np.abs(again[:, 2]) < 0.05)
    assert remembered.side is not None
    assert abs(remembered.side[2]) < 0.05


def test_without_a_memory_the_rows_are_the_papers() -> None:
    # side_memory=None (the default) takes each step's own lean; a memory only
    # acts (and learns) where the VO rows are on.
    model, settings = DEFAULT, AvoidanceSettings()
    problem, intruder = _vo_problem(model)
    guess = _reference(problem.state[:3], problem.state[3:], model)
    plain = constraint_rows(problem, guess, model, settings, True)
    expected, _ = vo_rows(
        intruder[1:] - guess[1:, :3],
        guess[1:, 3:] - intruder_velocities(intruder, model.dt_s)[1:],
        settings.vo_radius_m,
    )
    np.testing.assert_array_equal(plain.vo_normal, expected)
    memory = VoSideMemory()
    off = ControlProblem(
        problem.state, problem.reference, intruder, problem.velocity_covariance, False
    )
    constraint_rows(off, guess, model, settings, True, side_memory=memory)
    assert memory.side is None
    # Noise-free, the memory's first choice is the rule's side (this head-on
    # passes 5 m abeam: to the right); the rows differ only where a step's own
    # lean is too small to trust and the remembered side stands in for it.
    remembered = constraint_rows(problem, guess, model, settings, True, side_memory=memory)
    assert memory.side is not None
    assert np.sum(remembered.vo_normal * plain.vo_normal, axis=1).min() > 0.999


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"flip_ratio": 0.0}, "flip_ratio must be in \\(0, 1\\), got 0.0"),
        ({"flip_ratio": 1.5}, "flip_ratio must be in \\(0, 1\\)"),
        ({"flip_steps": 0}, "flip_steps must be >= 1, got 0"),
        ({"flip_steps": 2.5}, "flip_steps must be an integer"),
    ],
)
def test_bad_vo_side_settings(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(MuasInputError, match=message):
        VoSideSettings(**kwargs)  # type: ignore[arg-type]


def test_one_vector_saturates_exactly_as_a_batch() -> None:
    # The (3,) fast path of the plant's saturation gives the batch path's numbers, bit for
    # bit: inside, outside and on the limits, zero, tiny and NaN.
    rng = np.random.default_rng(0)
    vectors = np.concatenate(
        [
            rng.normal(0.0, 10.0, (2000, 3)),
            rng.normal(0.0, 1.0, (200, 3)),
            [[0.0, 0.0, 0.0], [1e-13, 0.0, 0.0], [30.0, 40.0, 0.0], [np.nan, 1.0, 1.0]],
        ]
    )
    for saturate in (saturate_control, saturate_velocity):
        batch = saturate(vectors, DEFAULT)
        single = np.stack([saturate(v, DEFAULT) for v in vectors])
        np.testing.assert_array_equal(single, batch)
        assert np.isnan(single[-1, 0])
        assert np.any(batch != vectors)  # some were projected
