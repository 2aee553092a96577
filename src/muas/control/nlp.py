"""MPC and VO-MPC as the paper solves them: a nonlinear program in CasADi + IPOPT (the reference).

The NLP keeps the exact nonlinear limits the QP approximates by octagons
and a linearised row — the disk of horizontal acceleration and the
horizontal speed band (a nonconvex annulus) — and the same Lemma-1 VO
half-spaces. IPOPT runs with the paper's settings (max_iter 1000, tol 1e-8,
acceptable objective change 1e-6).

The pathology and its fix. With the exact distance constraint
‖p_A,k − p_B,k‖ ≥ d_min, IPOPT hit its 1000-iteration limit (≈ 1 s here) on
most steps where the constraint could not be met in time: the nonconvex
term makes the Lagrangian Hessian indefinite, strongly so within a few
metres of the intruder, and IPOPT's inertia correction stalls (measured:
median 9.7 ms, max 1.05 s, 26 failed steps in one head-on with the default
UAV; a smaller slack penalty or ``mu_strategy adaptive`` did not help).
The fix is the sequential convexification the QP uses: the distance
constraint is replaced each step by its tangent half-space at the previous
plan (shifted by one step), n_kᵀ(p_A,k − p_B,k) ≥ d_min, which lies inside
the true feasible set, so no separation is given away. Separation rows are
soft with the same exact L1 penalty as the QP (always feasible: no
restoration phase), and the primal start is the shifted previous plan.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from muas.control.base import (
    AvoidanceSettings,
    ControlProblem,
    PlanningController,
    SolverFailure,
)
from muas.control.linearise import constraint_rows, localise
from muas.control.model import UavModel, transition
from muas.control.separation import chosen_separation
from muas.types import FloatArray

_INF = 1e20
_ACCEPTED = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


class IpoptController(PlanningController):
    """MPC (``vo=False``) or VO-MPC (``vo=True``) with CasADi + IPOPT (a :class:`Controller`)."""

    solver = "ipopt"

    def __init__(
        self, model: UavModel, settings: AvoidanceSettings | None = None, vo: bool = False
    ) -> None:
        super().__init__(model, settings or AvoidanceSettings(), vo)
        self._build()

    def _build(self) -> None:
        m, s = self._model, self.settings
        n = self._n = m.horizon
        u = ca.SX.sym("u", 3, n)
        x = ca.SX.sym("x", 6, n)
        slack_d = ca.SX.sym("sd", n)
        slack_v = ca.SX.sym("sv", n)
        x0 = ca.SX.sym("x0", 6)
        ref = ca.SX.sym("ref", 6, n)
        dist_normal = ca.SX.sym("n", 3, n)
        vo_normal = ca.SX.sym("m", 3, n)
        a_np, b_np = transition(m.dt_s)
        a_mat, b_mat = ca.DM(a_np), ca.DM(b_np)
        scale = m.position_weight if m.position_weight > 0 else 1.0
        weights = [m.position_weight] * 3 + [m.velocity_weight] * 2
        weights.append(m.velocity_weight + m.vertical_weight)
        q_mat = ca.diag(ca.DM(weights) / scale)
        cost = ca.SX(0)
        dyn, accel, speed, dist, vo = [], [], [], [], []
        previous = x0
        for k in range(n):
            err = x[:, k] - ref[:, k]
            cost += ca.mtimes([err.T, q_mat, err]) + m.control_weight / scale * ca.sumsqr(u[:, k])
            dyn.append(x[:, k] - (ca.mtimes(a_mat, previous) + ca.mtimes(b_mat, u[:, k])))
            previous = x[:, k]
            accel.append(u[0, k] ** 2 + u[1, k] ** 2)
            speed.append(x[3, k] ** 2 + x[4, k] ** 2)
            dist.append(ca.dot(dist_normal[:, k], x[:3, k]) + slack_d[k])
            vo.append(ca.dot(vo_normal[:, k], x[3:, k]) + slack_v[k])
        slacks = ca.vertcat(slack_d, slack_v)
        cost += s.slack_linear * ca.sum1(slacks) + s.slack_quadratic * ca.sumsqr(slacks)
        variables = ca.vertcat(ca.vec(u), ca.vec(x), slacks)
        parameters = ca.vertcat(x0, ca.vec(ref), ca.vec(dist_normal), ca.vec(vo_normal))
        constraints = ca.vertcat(*dyn, *accel, *speed, *dist, *vo)
        self._nlp = ca.nlpsol(
            "vo_mpc",
            "ipopt",
            {"x": variables, "p": parameters, "f": cost, "g": constraints},
            {
                "ipopt.max_iter": 1000,
                "ipopt.tol": 1e-8,
                "ipopt.acceptable_obj_change_tol": 1e-6,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "print_time": False,
                "error_on_fail": False,
            },
        )
        # Variable bounds: per-axis acceleration, vertical speed, slacks ≥ 0.
        lbx = np.full(11 * n, -_INF)
        ubx = np.full(11 * n, _INF)
        axis = m.max_accel_axis_mps2
        accel_bounds = np.tile([axis, axis, m.max_accel_vertical_mps2], n)
        lbx[: 3 * n], ubx[: 3 * n] = -accel_bounds, accel_bounds
        vz = 3 * n + np.arange(n) * 6 + 5
        lbx[vz] = -m.max_descent_mps if math.isfinite(m.max_descent_mps) else -_INF
        ubx[vz] = m.max_climb_mps if math.isfinite(m.max_climb_mps) else _INF
        lbx[9 * n :] = 0.0
        self._lbx, self._ubx = lbx, ubx
        horizontal_a = m.max_accel_horizontal_mps2
        self._lbg = np.concatenate(
            [
                np.zeros(6 * n),
                np.full(n, -_INF),
                np.full(n, m.min_speed_mps**2 if m.min_speed_mps > 0 else -_INF),
                np.full(n, -_INF),
                np.full(n, -_INF),
            ]
        )
        self._ubg = np.concatenate(
            [
                np.zeros(6 * n),
                np.full(n, horizontal_a**2 if math.isfinite(horizontal_a) else _INF),
                np.full(n, m.max_speed_mps**2 if math.isfinite(m.max_speed_mps) else _INF),
                np.full(n, _INF),
                np.full(n, _INF),
            ]
        )

    def _optimise(
        self, problem: ControlProblem, guess_states: FloatArray, guess_controls: FloatArray
    ) -> tuple[FloatArray, FloatArray, str, int, bool]:
        n = self._n
        local, guess, origin = localise(problem, guess_states)
        state, reference = local.state, local.reference
        rows = constraint_rows(
            local, guess, self._model, self.settings, self.vo, side_memory=self.side_memory
        )
        rows, rhs = chosen_separation(rows, local, problem, self.settings)
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        # Bounds the current velocity already violates become reachable ones (as in the QP).
        m = self._model
        reach = np.arange(1, n + 1) * m.dt_s
        vz = 3 * n + np.arange(n) * 6 + 5
        lbx[vz] = np.minimum(lbx[vz], state[5] + reach * m.max_accel_vertical_mps2)
        ubx[vz] = np.maximum(ubx[vz], state[5] - reach * m.max_accel_vertical_mps2)
        speed = float(np.hypot(state[3], state[4]))
        a_h = min(m.horizontal_accel_limit, 1e6)
        speed_rows = slice(7 * n, 8 * n)
        ubg[speed_rows] = np.maximum(ubg[speed_rows], np.maximum(speed - reach * a_h, 0) ** 2)
        if m.min_speed_mps > 0:
            lbg[speed_rows] = np.minimum(lbg[speed_rows], (speed + reach * a_h) ** 2)
        lbg[8 * n : 9 * n] = np.where(rows.distance_active, rhs, -_INF)
        lbg[9 * n :] = np.where(rows.vo_active, rows.vo_rhs, -_INF)
        params = np.concatenate(
            [state, reference[1:].ravel(), rows.distance_normal.ravel(), rows.vo_normal.ravel()]
        )
        start = np.concatenate([guess_controls.ravel(), guess[1:].ravel(), np.zeros(2 * n)])
        try:
            solution = self._nlp(x0=start, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError as error:  # CasADi reports IPOPT's own errors this way
            raise SolverFailure(f"IPOPT: {error}") from error
        stats = self._nlp.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", 0))
        if status not in _ACCEPTED:
            return guess_states, guess_controls, status, iterations, False
        z = np.asarray(solution["x"]).ravel()
        # CasADi's vec() is column-major: u is (3, N) stored column by column = row-major (N, 3).
        controls = z[: 3 * n].reshape(n, 3)
        states = np.vstack([state, z[3 * n : 9 * n].reshape(n, 6)])
        self.last_violation = rows.violation(states)
        return states + origin, controls, "solved", iterations, True
