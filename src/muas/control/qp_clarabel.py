"""The same QP as :mod:`muas.control.qp`, solved by Clarabel (an interior-point method).

OSQP (ADMM) is fast on the 2 s tactical problems, where it warm-starts from
the previous plan, but on ``risk-mpc``'s strategic plan (1 s × 20 s) with
separation rows that cannot all be met in time it ran into its iteration
limit (measured: 1 000–4 000 iterations, 25–110 ms, many unsolved). An
interior-point method's iteration count hardly depends on the conditioning
or on a good start. Same variables, cost and rows as
:class:`~muas.control.qp.OsqpController`; only the solve differs.
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from muas.control.base import AvoidanceSettings, SolverFailure
from muas.control.model import UavModel
from muas.control.qp import OsqpController
from muas.types import FloatArray

_FINITE = 1e29
"""Bounds at or beyond this magnitude are infinite (the QP writes ±1e30)."""
_SOLVED = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}


class ClarabelController(OsqpController):
    """MPC or VO-MPC as the sparse QP of :class:`OsqpController`, solved by Clarabel."""

    solver = "clarabel"

    def __init__(
        self,
        model: UavModel,
        settings: AvoidanceSettings | None = None,
        vo: bool = False,
        tolerance: float = 1e-7,
        max_iter: int = 100,
    ) -> None:
        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False
        self._settings.max_iter = max_iter
        self._settings.tol_gap_abs = self._settings.tol_gap_rel = tolerance
        self._settings.tol_feas = tolerance
        super().__init__(model, settings, vo)

    def _setup_solver(self) -> None:
        # Nothing persists between solves: an interior-point method starts afresh.
        self._p_upper = sp.triu(self._p_mat, format="csc")

    def _solve_qp(
        self,
        q: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        a_values: FloatArray,
        warm: FloatArray,
    ) -> tuple[FloatArray | None, str, int, bool]:
        a = self._a_csc.copy()
        a.data = np.asarray(a_values, dtype=float)
        a = a.tocsr()
        equal = np.isclose(lower, upper) & (np.abs(upper) < _FINITE)
        has_upper = ~equal & (upper < _FINITE)
        has_lower = ~equal & (lower > -_FINITE)
        blocks = [a[equal], a[has_upper], -a[has_lower]]
        b = np.concatenate([upper[equal], upper[has_upper], -lower[has_lower]])
        cones = [
            clarabel.ZeroConeT(int(equal.sum())),
            clarabel.NonnegativeConeT(int(has_upper.sum() + has_lower.sum())),
        ]
        matrix = sp.vstack(blocks, format="csc")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(b))):
            raise SolverFailure("Clarabel: non-finite problem data")
        try:
            solver = clarabel.DefaultSolver(self._p_upper, q, matrix, b, cones, self._settings)
            solution = solver.solve()
        except (ValueError, RuntimeError) as error:
            raise SolverFailure(f"Clarabel: {error}") from error
        ok = solution.status in _SOLVED
        status = "solved" if ok else str(solution.status)
        x = np.asarray(solution.x, dtype=float) if ok else None
        return x, status, int(solution.iterations), ok
