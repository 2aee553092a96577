"""MPC and VO-MPC as a sparse QP solved by OSQP (the default solver).

Variables z = [u_0..u_{N−1}, x_1..x_N, s_dist (N), s_vo (N)]. The matrices are
built once with a fixed sparsity pattern; each step only the vectors and the
linearised rows' coefficients are updated (``Ax``), and the solver is warm
started from the previous plan shifted by one step. Positions are expressed
relative to the UAV's current position, which keeps the problem well scaled
wherever the encounter happens.

Tolerances: eps_abs 1e-4, eps_rel 1e-3. Residuals stay below 0.05 m (or m/s) in
closed loop (measured), covered by ``AvoidanceSettings.solver_margin``; 1e-4 on
both costs 3× the iterations for no change in outcome. ρ is updated every 25
iterations (a fixed interval: OSQP's default times itself, which made runs
machine-dependent). Separation rows are soft with an L1 plus quadratic
penalty large enough that the solver only gives separation away when no
feasible plan exists, which keeps the QP feasible and well conditioned when
a constraint cannot be met in time.

OSQP gets ``interior_point_after`` (200) iterations; a QP it has not solved by then is
solved afresh by PIQP, an interior-point method whose iteration count hardly depends on
the conditioning. ADMM converges slowly exactly where the separation rows are active
near the closest approach (measured on the bench encounters: 10–20 iterations at the
median, 800–2 255 at the tail, 4–11 ms), so the cap bounds the decision time where it
matters (the same QP, a more accurate answer) and leaves every other step OSQP's. OSQP's
next solve starts from PIQP's answer and duals. ``interior_point_after=None`` is OSQP
alone up to ``max_iter`` (the behaviour before session 18); with a cap, ``max_iter``
applies only where it is the smaller.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np
import osqp
import piqp
import scipy.sparse as sp
from numpy.typing import NDArray

from muas.control.base import (
    AvoidanceSettings,
    ControlProblem,
    PlanningController,
    SolverFailure,
)
from muas.control.linearise import constraint_rows, localise
from muas.control.model import OCTAGON_FACE, UavModel, transition
from muas.control.separation import chosen_separation
from muas.types import FloatArray

_INF = 1e30
_FINITE = 1e29
"""Bounds at or beyond this magnitude are infinite (the QP writes ±1e30)."""
_SOLVED = 1


def _bound(value: float) -> float:
    return _INF if not math.isfinite(value) else value


class _QpLayout:
    """The QP's fixed part for one model and settings: P, A's pattern and base values,
    the base bounds and the index arrays of the rows each step updates (attributes
    named as :class:`OsqpController` reads them)."""

    def _u(self, k: int) -> int:
        return 3 * k

    def _x(self, k: int) -> int:
        """Column of x_k, k = 1..N."""
        return 3 * self._n + 6 * (k - 1)

    def __init__(self, model: UavModel, settings: AvoidanceSettings) -> None:
        m, s = model, settings
        n = self._n = m.horizon
        n_var = self._n_var = 11 * n
        scale = m.position_weight if m.position_weight > 0 else 1.0
        weights = np.array([m.position_weight] * 3 + [m.velocity_weight] * 2)
        weights = np.append(weights, m.velocity_weight + m.vertical_weight) / scale
        self._state_weights = weights
        diag = np.zeros(n_var)
        diag[: 3 * n] = 2 * m.control_weight / scale
        diag[3 * n : 9 * n] = np.tile(2 * weights, n)
        diag[9 * n :] = 2 * s.slack_quadratic
        p_mat = sp.diags(diag, format="csc")

        a_mat, b_mat = transition(m.dt_s)
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        self._lower: list[float] = []
        self._upper: list[float] = []

        def entry(row: int, col: int, value: float) -> int:
            rows.append(row)
            cols.append(col)
            vals.append(value)
            return len(vals) - 1

        def new_row(lower: float, upper: float) -> int:
            self._lower.append(lower)
            self._upper.append(upper)
            return len(self._lower) - 1

        # Dynamics: x_{k+1} − A x_k − B u_k = 0 (x_0 enters the bounds).
        self._dyn_rows = []
        for k in range(n):
            for i in range(6):
                r = new_row(0.0, 0.0)
                self._dyn_rows.append(r)
                entry(r, self._x(k + 1) + i, 1.0)
                for j in range(3):
                    if b_mat[i, j] != 0:
                        entry(r, self._u(k) + j, -b_mat[i, j])
                if k > 0:
                    for j in range(6):
                        if a_mat[i, j] != 0:
                            entry(r, self._x(k) + j, -a_mat[i, j])
        # Acceleration: per-axis box, horizontal octagon inside the disk.
        face_a = _bound(m.max_accel_horizontal_mps2 * OCTAGON_FACE)
        axis_a = min(m.max_accel_axis_mps2, face_a)
        diag_v = 1 / math.sqrt(2)
        for k in range(n):
            for j, limit in enumerate((axis_a, axis_a, m.max_accel_vertical_mps2)):
                entry(new_row(-limit, limit), self._u(k) + j, 1.0)
            for sign in (1.0, -1.0):
                r = new_row(-face_a, face_a)
                entry(r, self._u(k), diag_v)
                entry(r, self._u(k) + 1, sign * diag_v)
        # Velocity: octagon below the top speed, vertical bounds, linearised minimum speed.
        # Each row remembers its direction and the acceleration available along it,
        # so that a state estimate already outside a bound widens that bound to what
        # the UAV can reach (max deceleration) instead of making the QP infeasible.
        face_v = _bound(m.max_speed_mps * OCTAGON_FACE)
        self._speed_entries: list[tuple[int, int]] = []
        self._speed_rows = []
        velocity_rows: list[tuple[int, int, tuple[float, float, float], float]] = []
        for k in range(1, n + 1):
            vx = self._x(k) + 3
            for direction, reach in (((1.0, 0.0, 0.0), axis_a), ((0.0, 1.0, 0.0), axis_a)):
                r = new_row(-face_v, face_v)
                entry(r, vx + int(direction[1]), 1.0)
                velocity_rows.append((r, k, direction, reach))
            for sign in (1.0, -1.0):
                r = new_row(-face_v, face_v)
                entry(r, vx, diag_v)
                entry(r, vx + 1, sign * diag_v)
                velocity_rows.append((r, k, (diag_v, sign * diag_v, 0.0), face_a))
            r = new_row(-_bound(m.max_descent_mps), _bound(m.max_climb_mps))
            entry(r, vx + 2, 1.0)
            velocity_rows.append((r, k, (0.0, 0.0, 1.0), m.max_accel_vertical_mps2))
            r = new_row(m.min_speed_mps if m.min_speed_mps > 0 else -_INF, _INF)
            self._speed_rows.append(r)
            self._speed_entries.append((entry(r, vx, 1.0), entry(r, vx + 1, 0.0)))
        self._vel_rows = np.array([row for row, _, _, _ in velocity_rows])
        self._vel_dirs = np.array([d for _, _, d, _ in velocity_rows])
        self._vel_reach = np.array(
            [min(reach, 1e6) * k * m.dt_s for _, k, _, reach in velocity_rows]
        )
        self._speed_reach = np.arange(1, n + 1) * m.dt_s * min(face_a, axis_a, 1e6)
        # Separation: n_kᵀ p_k + s_k ≥ rhs; VO: m_kᵀ v_k + s'_k ≥ rhs'; slacks ≥ 0.
        self._dist_rows, self._vo_rows = [], []
        self._dist_entries: list[list[int]] = []
        self._vo_entries: list[list[int]] = []
        for k in range(1, n + 1):
            r = new_row(-_INF, _INF)
            self._dist_rows.append(r)
            self._dist_entries.append([entry(r, self._x(k) + j, 1.0) for j in range(3)])
            entry(r, 9 * n + k - 1, 1.0)
            r = new_row(-_INF, _INF)
            self._vo_rows.append(r)
            self._vo_entries.append([entry(r, self._x(k) + 3 + j, 1.0) for j in range(3)])
            entry(r, 10 * n + k - 1, 1.0)
        for col in range(9 * n, 11 * n):
            entry(new_row(0.0, _INF), col, 1.0)

        n_rows = len(self._lower)
        # The CSC data array lists the entries in its own order: ``_ids`` maps each
        # slot back to its entry, so that Ax updates in place.
        ids = np.arange(1, len(vals) + 1, dtype=float)
        pattern = sp.csc_matrix((ids, (rows, cols)), shape=(n_rows, n_var))
        pattern.sort_indices()
        self._ids = pattern.data.astype(int) - 1
        self._values = np.asarray(vals, dtype=float)
        a_csc = pattern.copy()
        a_csc.data = self._values[self._ids]
        self._lower_base = np.asarray(self._lower)
        self._upper_base = np.asarray(self._upper)
        self._a_mat = a_mat
        self._speed_slots = np.array(self._speed_entries)
        self._dist_slots = np.array(self._dist_entries)
        self._vo_slots = np.array(self._vo_entries)
        self._dyn_first = np.array(self._dyn_rows[:6])
        self._dist_index = np.array(self._dist_rows)
        self._vo_index = np.array(self._vo_rows)
        self._speed_index = np.array(self._speed_rows)
        self._q_base = np.zeros(n_var)
        self._q_base[9 * n :] = s.slack_linear
        self._p_mat, self._a_csc = p_mat, a_csc
        # Lists and entries needed only while building; the rest is shared by every
        # controller of this model and settings, so nothing of it may be written.
        for name in (
            "_lower", "_upper", "_dyn_rows", "_speed_entries", "_speed_rows", "_dist_rows",
            "_vo_rows", "_dist_entries", "_vo_entries",
        ):  # fmt: skip
            delattr(self, name)
        # (P and A stay writable: PIQP's setup refuses read-only arrays. Nothing writes
        # them: OSQP gets copies, PIQP reads P and a copy of A.)
        for value in vars(self).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False


@lru_cache(maxsize=32)
def _qp_layout(model: UavModel, settings: AvoidanceSettings) -> _QpLayout:
    """The shared :class:`_QpLayout` of ``model`` and ``settings`` (its dense arrays
    read-only, P and A never written)."""
    return _QpLayout(model, settings)


class OsqpController(PlanningController):
    """MPC (``vo=False``) or VO-MPC (``vo=True``) with OSQP; implements :class:`Controller`."""

    solver = "osqp"

    # The fixed part of the QP, from the shared :class:`_QpLayout` (never written).
    _n: int
    _n_var: int
    _state_weights: FloatArray
    _p_mat: Any
    _a_csc: Any
    _ids: NDArray[np.int64]
    _values: FloatArray
    _lower_base: FloatArray
    _upper_base: FloatArray
    _q_base: FloatArray
    _a_mat: FloatArray
    _dyn_first: NDArray[np.int64]
    _speed_slots: NDArray[np.int64]
    _dist_slots: NDArray[np.int64]
    _vo_slots: NDArray[np.int64]
    _dist_index: NDArray[np.int64]
    _vo_index: NDArray[np.int64]
    _speed_index: NDArray[np.int64]
    _vel_rows: NDArray[np.int64]
    _vel_dirs: FloatArray
    _vel_reach: FloatArray
    _speed_reach: FloatArray
    _solver: osqp.OSQP | None
    """Set up at construction and at a reset, unless it is still unused (:meth:`_fresh_solver`)."""
    _solver_used: bool

    def __init__(
        self,
        model: UavModel,
        settings: AvoidanceSettings | None = None,
        vo: bool = False,
        eps_abs: float = 1e-4,
        eps_rel: float = 1e-3,
        max_iter: int = 4000,
        interior_point_after: int | None = 200,
    ) -> None:
        super().__init__(model, settings or AvoidanceSettings(), vo)
        if interior_point_after is not None and interior_point_after < 1:
            raise ValueError(f"interior_point_after must be ≥ 1, got {interior_point_after}")
        # Checked here with a ValueError (OSQP's own setup raises its own exception type).
        if not (eps_abs >= 0 and eps_rel >= 0 and eps_abs + eps_rel > 0):
            raise ValueError(f"eps_abs, eps_rel must be ≥ 0, not both 0; got {eps_abs}, {eps_rel}")
        if max_iter < 1:
            raise ValueError(f"max_iter must be ≥ 1, got {max_iter}")
        self.eps_abs, self.eps_rel = eps_abs, eps_rel
        self.max_iter = max_iter
        self.interior_point_after = interior_point_after
        self.interior_point_solves = 0
        """QPs handed to PIQP since construction: OSQP did not solve them within the cap
        (or stopped otherwise unsolved)."""
        self._build()
        self._fresh_solver()

    def reset(self) -> None:
        """Forget the plan and restart OSQP (its duals and ρ), so runs repeat exactly."""
        super().reset()
        self._fresh_solver()

    def _fresh_solver(self) -> None:
        """A freshly set-up OSQP, outside any decision step: set up again only where the
        current one has solved since its setup (a controller built and then reset twice
        before its first solve, as a run's monitor does, set OSQP up three times)."""
        if self._solver is None or self._solver_used:
            self._solver = self._setup_solver()
            self._solver_used = False

    def _build(self) -> None:
        # The matrices, bounds and index arrays depend only on the model and the settings
        # (frozen): built once per process and shared, never written (a run builds up to
        # three controllers; this was most of their construction).
        self.__dict__.update(vars(_qp_layout(self._model, self.settings)))
        self._solver, self._solver_used = None, False

    def _osqp(self) -> osqp.OSQP:
        """This controller's OSQP, for a solve (it is then no longer fresh)."""
        if self._solver is None:
            self._solver = self._setup_solver()
        self._solver_used = True
        return self._solver

    def _setup_solver(self) -> osqp.OSQP:
        solver = osqp.OSQP()
        # Copies: OSQP's setup keeps and scales the arrays it is given.
        solver.setup(
            self._p_mat.copy(),
            self._q_base.copy(),
            self._a_csc.copy(),
            self._lower_base.copy(),
            self._upper_base.copy(),
            eps_abs=self.eps_abs,
            eps_rel=self.eps_rel,
            max_iter=self.max_iter
            if self.interior_point_after is None
            else min(self.max_iter, self.interior_point_after),
            polishing=False,
            check_termination=5,
            # A fixed ρ-update interval: OSQP's default (0) times itself, which
            # makes the iterates, and so campaigns, depend on the machine's speed.
            adaptive_rho_interval=25,
            warm_starting=True,
            verbose=False,
        )
        return solver

    # -- one step --------------------------------------------------------------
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

        q = self._q_base.copy()
        q[3 * n : 9 * n] = -2 * (reference[1:] * self._state_weights).ravel()
        lower = self._lower_base.copy()
        upper = self._upper_base.copy()
        first = self._a_mat @ state
        lower[self._dyn_first] = upper[self._dyn_first] = first
        values = self._values.copy()
        values[self._speed_slots] = rows.speed_direction[:, :2]
        values[self._dist_slots] = rows.distance_normal
        values[self._vo_slots] = rows.vo_normal
        # Bounds the current velocity already violates become reachable ones.
        current = self._vel_dirs @ state[3:]
        upper[self._vel_rows] = np.maximum(upper[self._vel_rows], current - self._vel_reach)
        lower[self._vel_rows] = np.minimum(lower[self._vel_rows], current + self._vel_reach)
        along = rows.speed_direction[:, :2] @ state[3:5]
        lower[self._speed_index] = np.minimum(lower[self._speed_index], along + self._speed_reach)
        lower[self._dist_index] = np.where(rows.distance_active, rhs, -_INF)
        lower[self._vo_index] = np.where(rows.vo_active, rows.vo_rhs, -_INF)
        warm = np.zeros(self._n_var)
        warm[: 3 * n] = guess_controls.ravel()
        warm[3 * n : 9 * n] = guess[1:].ravel()
        x, status, iterations, ok = self._solve_qp(q, lower, upper, values[self._ids], warm)
        if not ok or x is None:
            return guess_states, guess_controls, status, iterations, False
        z = np.asarray(x)
        controls = z[: 3 * n].reshape(n, 3)
        states = np.vstack([state, z[3 * n : 9 * n].reshape(n, 6)])
        self.last_violation = rows.violation(states)
        return states + origin, controls, "solved", iterations, True

    def _solve_qp(
        self,
        q: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        a_values: FloatArray,
        warm: FloatArray,
    ) -> tuple[FloatArray | None, str, int, bool]:
        """Solve min ½zᵀPz + qᵀz, l ≤ Az ≤ u with this step's data (A's CSC values in
        ``a_values``); returns (z or None, the solver's status, iterations, solved).
        Iterations are OSQP's plus PIQP's where PIQP solved it again."""
        try:
            solver = self._osqp()
            solver.update(q=q, l=lower, u=upper, Ax=a_values)
            solver.warm_start(x=warm)
            result = solver.solve(raise_error=False)
        except ValueError as error:  # OSQP refuses data it cannot use (non-finite, ...)
            raise SolverFailure(f"OSQP: {error}") from error
        ok = result.info.status_val == _SOLVED
        iterations = int(result.info.iter)
        if not ok and self.interior_point_after is not None:
            self.interior_point_solves += 1
            x, duals, status, more = self._interior_point(q, lower, upper, a_values)
            if x is not None and duals is not None:
                # OSQP starts its next solve from this answer, not from its own
                # unfinished iterate (whose duals cost the following steps iterations).
                solver.warm_start(x=x, y=duals)
            return x, status, iterations + more, x is not None
        status = "solved" if ok else str(result.info.status)
        return (np.asarray(result.x) if ok else None), status, iterations, ok

    def _interior_point(
        self, q: FloatArray, lower: FloatArray, upper: FloatArray, a_values: FloatArray
    ) -> tuple[FloatArray | None, FloatArray | None, str, int]:
        """The same QP solved by PIQP from scratch: (z or None, OSQP-convention duals y
        (rows,) or None, status, iterations); PIQP's default tolerances (1e-8 / 1e-9).

        Rows with l = u are PIQP's equalities (the dynamics), rows with one finite bound
        its two-sided inequalities (±1e30 becomes ±inf); rows free on both sides (the
        separation rows of inactive steps) are left out, as PIQP asks.

        Raises:
            SolverFailure: non-finite data (NaN anywhere, or an infinite cost or equality),
                or PIQP refused it."""
        a = self._a_csc.copy()
        a.data = np.asarray(a_values, dtype=np.float64)
        a_rows = a.tocsr()
        lower_inf = np.where(lower <= -_FINITE, -np.inf, lower)
        upper_inf = np.where(upper >= _FINITE, np.inf, upper)
        equal = lower == upper
        inequal = ~equal & (np.isfinite(lower_inf) | np.isfinite(upper_inf))
        finite = (
            np.all(np.isfinite(q))
            and np.all(np.isfinite(a.data))
            and np.all(np.isfinite(upper[equal]))
            and not (np.isnan(lower).any() or np.isnan(upper).any())
        )
        if not finite:
            # PIQP would ignore a NaN bound and report the QP solved.
            raise SolverFailure("PIQP: non-finite problem data")
        solver = piqp.SparseSolver()
        solver.settings.verbose = False
        try:
            solver.setup(
                self._p_mat,
                q,
                a_rows[equal].tocsc(),
                upper[equal],
                a_rows[inequal].tocsc(),
                lower_inf[inequal],
                upper_inf[inequal],
            )
            status = solver.solve()
        except (ValueError, RuntimeError) as error:
            raise SolverFailure(f"PIQP: {error}") from error
        iterations = int(solver.result.info.iter)
        if status != piqp.PIQP_SOLVED:
            return None, None, f"PIQP: {status.name}", iterations
        # OSQP's duals (P z + q + Aᵀy = 0): PIQP's y on the equalities, z_u − z_l on the
        # inequalities, 0 on the rows left out.
        duals = np.zeros(len(lower))
        duals[equal] = solver.result.y
        duals[inequal] = np.asarray(solver.result.z_u) - np.asarray(solver.result.z_l)
        return np.asarray(solver.result.x, dtype=np.float64), duals, "solved", iterations


class PiqpController(OsqpController):
    """The QP of :class:`OsqpController` solved by PIQP alone, afresh each step.

    For ``risk-mpc``'s strategic plan (1 s × 20 s, separation rows that often cannot all
    be met in time), where OSQP's ADMM ran into its iteration limit (measured: 1 000–4 000
    iterations, 25–110 ms, many unsolved). An interior-point method's iteration count
    hardly depends on the conditioning or on a good start. Same variables, cost and rows;
    only the solve differs. (Clarabel solved it until session 18; with PIQP the largest
    decision steps are 0.5–0.74× as long with the same outcomes,
    benchmarks/results/2026-12-24-session18.md.) PIQP runs at its default tolerances;
    OSQP's settings do not apply.
    """

    solver = "piqp"

    def __init__(
        self, model: UavModel, settings: AvoidanceSettings | None = None, vo: bool = False
    ) -> None:
        super().__init__(model, settings, vo, interior_point_after=None)

    def _fresh_solver(self) -> None:
        # Nothing persists between solves: an interior-point method starts afresh.
        pass

    def _solve_qp(
        self,
        q: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        a_values: FloatArray,
        warm: FloatArray,
    ) -> tuple[FloatArray | None, str, int, bool]:
        x, _, status, iterations = self._interior_point(q, lower, upper, a_values)
        return x, status, iterations, x is not None
