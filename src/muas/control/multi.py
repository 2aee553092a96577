"""One plan around several aircraft: the strategic layer of ``risk-mpc`` for shared airspace.

:class:`MultiPlanner` solves the problem of ``risk-mpc``'s strategic plan
(:mod:`muas.control.risk_mpc`) with any number of intruders at once: the UAV's
double integrator at the predictor's step (1 s) over its horizon (20 s), the
model's tracking cost to the nominal path, the airframe's acceleration and
speed limits, and for every intruder m and step k one linearised, softened
separation row

    n_mkᵀ (p_k − q_mk) + s_mk ≥ d_mk,    s_mk ≥ 0,

with q_mk the intruder's forecast, d_mk = d_plan + margin_mk the chance
constraint's separation (the margin grows with the forecast's spread) and n_mk
the unit normal on the side the UAV keeps from that intruder (its right of way).
The positions are condensed (p_k is linear in the controls), so the QP has
3·H + M·H variables and is solved by Clarabel, an interior-point method
(OSQP's ADMM hit its iteration limit on the single-intruder version of this
problem, :class:`muas.control.qp.PiqpController`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from muas.control.model import OCTAGON_FACE, UavModel
from muas.errors import MuasInputError
from muas.types import FloatArray

_SOLVED = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}


@dataclass(frozen=True)
class PlanResult:
    """A strategic plan: states at the plan's steps and how it was obtained."""

    states: FloatArray
    """(H+1, 6) planned [p, v] at 0, Δ, ..., H·Δ from now."""
    controls: FloatArray
    """(H, 3) planned accelerations, m/s²."""
    ok: bool
    """The solver solved it (else ``states`` hold the velocity: no plan)."""
    status: str
    solve_time_s: float
    max_slack_m: float
    """Largest separation given up (softened rows), m; 0 when every row is met."""


@dataclass(frozen=True)
class MultiPlanSettings:
    """Weights of the softened separation rows."""

    slack_linear: float = 1e3
    """L1 penalty per metre of separation given up (relative to the position weight 1)."""
    slack_quadratic: float = 1e2
    """Quadratic penalty per m² given up."""

    def __post_init__(self) -> None:
        if not (self.slack_linear > 0 and self.slack_quadratic > 0):
            raise MuasInputError("multi-plan slack weights must be > 0")


class MultiPlanner:
    """The strategic plan around M intruders at once (M ≥ 0), at ``model.dt_s`` steps."""

    def __init__(self, model: UavModel, settings: MultiPlanSettings | None = None) -> None:
        self.model = model
        self.settings = settings or MultiPlanSettings()
        h, dt = model.horizon, model.dt_s
        # p_k = p0 + k·dt·v0 + Σ_{j<k} dt²(k − j − ½) u_j;  v_k = v0 + Σ_{j<k} dt·u_j.
        k = np.arange(1, h + 1)[:, None]
        j = np.arange(h)[None, :]
        below = j < k
        self._gp = np.where(below, dt**2 * (k - j - 0.5), 0.0)  # (H, H)
        self._gv = np.where(below, dt, 0.0)
        self._steps = np.arange(1, h + 1, dtype=np.float64) * dt
        m = model
        eye3 = np.eye(3)
        self._gp3 = np.kron(self._gp, eye3)  # (3H, 3H): positions from controls
        self._gv3 = np.kron(self._gv, eye3)
        scale = m.position_weight if m.position_weight > 0 else 1.0
        self._wp = m.position_weight / scale
        vertical = m.velocity_weight + m.vertical_weight
        self._wv = np.tile([m.velocity_weight, m.velocity_weight, vertical], h) / scale
        wu = max(m.control_weight / scale, 1e-9)
        self._p_uu = 2 * (
            self._wp * self._gp3.T @ self._gp3
            + self._gv3.T @ (self._wv[:, None] * self._gv3)
            + wu * np.eye(3 * h)
        )
        # Accelerations: |u_x|, |u_y| ≤ axis, |u_x ± u_y|/√2 ≤ octagon face, |u_z| ≤ vertical;
        # velocities: the same octagon under the top speed, and the climb / descent limits.
        face_a = m.max_accel_horizontal_mps2 * OCTAGON_FACE
        axis_a = min(m.max_accel_axis_mps2, face_a)
        diag = 1 / math.sqrt(2)
        per_step = np.array(
            [[1, 0, 0], [0, 1, 0], [0, 0, 1], [diag, diag, 0], [diag, -diag, 0]], dtype=float
        )
        select = np.kron(np.eye(h), per_step)  # (5H, 3H)
        acc_limits = np.tile([axis_a, axis_a, m.max_accel_vertical_mps2, face_a, face_a], h)
        face_v = m.max_speed_mps * OCTAGON_FACE
        self._vel_select = select
        self._vel_top = np.tile([face_v, face_v, m.max_climb_mps, face_v, face_v], h)
        self._vel_bottom = np.tile([face_v, face_v, m.max_descent_mps, face_v, face_v], h)
        self._vel_reach = np.repeat(self._steps, 5) * np.tile(
            [axis_a, axis_a, m.max_accel_vertical_mps2, face_a, face_a], h
        )
        velocity = select @ self._gv3
        self._static = np.vstack([select, -select, velocity, -velocity])
        self._acc_bounds = np.concatenate([acc_limits, acc_limits])
        self._solver_settings = clarabel.DefaultSettings()
        self._solver_settings.verbose = False
        self._solver_settings.max_iter = 100
        self._cost: dict[int, sp.csc_matrix] = {}

    def _cost_matrix(self, n_int: int) -> sp.csc_matrix:
        """The upper triangle of P (CSC) for ``n_int`` intruders, built once per count
        (read-only: the solver copies it)."""
        cached = self._cost.get(n_int)
        if cached is None:
            n_u, n_s = 3 * self.model.horizon, n_int * self.model.horizon
            p_mat = np.zeros((n_u + n_s, n_u + n_s))
            p_mat[:n_u, :n_u] = self._p_uu
            p_mat[n_u:, n_u:] = np.eye(n_s) * (2 * self.settings.slack_quadratic)
            cached = self._cost[n_int] = sp.triu(sp.csc_matrix(p_mat), format="csc")
        return cached

    def plan(
        self,
        state: FloatArray,
        reference: FloatArray,
        intruders: FloatArray,
        separation: FloatArray,
        normals: FloatArray,
    ) -> PlanResult:
        """Plan from ``state`` (6,) along ``reference`` (H+1, 6) around ``intruders``.

        Args:
            intruders: (M, H+1, 3) forecast positions at the plan's steps, m.
            separation: (M, H) separation d_mk kept at steps 1..H, m.
            normals: (M, H, 3) unit normals of the rows (the side kept), steps 1..H.
        """
        started = time.perf_counter()
        st = self.settings
        h, n_int = self.model.horizon, intruders.shape[0]
        x0 = np.asarray(state, dtype=np.float64)
        ref = np.asarray(reference, dtype=np.float64)[1:]
        p_free = (x0[:3] + self._steps[:, None] * x0[3:]).reshape(-1)  # (3H,)
        v_free = np.tile(x0[3:], h)
        n_u, n_s = 3 * h, n_int * h
        # Cost ½ zᵀ P z + qᵀ z over z = [u (3H), s (M·H)]; P depends only on M.
        p_upper = self._cost_matrix(n_int)
        q_u = self._wp * self._gp3.T @ (p_free - ref[:, :3].reshape(-1)) + self._gv3.T @ (
            self._wv * (v_free - ref[:, 3:].reshape(-1))
        )
        q = np.concatenate([2 * q_u, np.full(n_s, st.slack_linear)])
        # Velocity rows: a state already outside a bound (the plant saturates, the estimate
        # is noisy) widens it to what braking reaches, instead of an infeasible QP.
        free = self._vel_select @ v_free
        top = np.maximum(self._vel_top, free - self._vel_reach) - free
        bottom = np.maximum(self._vel_bottom, -free - self._vel_reach) + free
        n_static = self._static.shape[0]
        a_mat = np.zeros((n_static + 2 * n_s, n_u + n_s))
        a_mat[:n_static, :n_u] = self._static
        b = np.concatenate([self._acc_bounds, top, bottom, np.zeros(2 * n_s)])
        # Separation: −(n_mkᵀ G_k) u − s_mk ≤ n_mkᵀ (p_free,k − q_mk) − d_mk;  −s ≤ 0.
        if n_int:
            normals = np.asarray(normals, dtype=np.float64)
            a_mat[n_static : n_static + n_s, :n_u] = -np.einsum(
                "mkd,kdu->mku", normals, self._gp3.reshape(h, 3, n_u)
            ).reshape(n_s, n_u)
            a_mat[n_static : n_static + n_s, n_u:] = -np.eye(n_s)
            a_mat[n_static + n_s :, n_u:] = -np.eye(n_s)
            gap = np.einsum("mkd,mkd->mk", normals, p_free.reshape(h, 3)[None] - intruders[:, 1:])
            b[n_static : n_static + n_s] = gap.reshape(-1) - np.asarray(separation).reshape(-1)
        finite = np.isfinite(b)
        a_csc = sp.csc_matrix(a_mat[finite])
        b = b[finite]
        cones = [clarabel.NonnegativeConeT(len(b))]
        try:
            solver = clarabel.DefaultSolver(p_upper, q, a_csc, b, cones, self._solver_settings)
            solution = solver.solve()
            ok = solution.status in _SOLVED
            status = "solved" if ok else str(solution.status)
        except (ValueError, RuntimeError) as error:  # the solver itself failed
            ok, status, solution = False, f"exception: {error}", None
        if ok and solution is not None:
            z = np.asarray(solution.x, dtype=np.float64)
            controls = z[:n_u].reshape(h, 3)
            slack = z[n_u:]
        else:
            controls = np.zeros((h, 3))
            slack = np.zeros(n_s)
        flat = controls.reshape(-1)
        positions = (p_free + self._gp3 @ flat).reshape(h, 3)
        velocities = (v_free + self._gv3 @ flat).reshape(h, 3)
        states = np.vstack([x0, np.column_stack([positions, velocities])])
        return PlanResult(
            states=states,
            controls=controls,
            ok=ok,
            status=status,
            solve_time_s=time.perf_counter() - started,
            max_slack_m=float(slack.max()) if len(slack) else 0.0,
        )


def side_normals(
    guess: FloatArray, intruders: FloatArray, sides: FloatArray, separation: FloatArray
) -> FloatArray:
    """Row normals (M, H, 3): from each intruder's forecast to the guess, biased to the side
    kept by the separation needed, so that near the closest approach they point to that side
    (as ``risk-mpc``'s single-intruder plan).

    ``guess`` (H, 3) the UAV's positions at steps 1..H, ``intruders`` (M, H, 3) at the
    same steps, ``sides`` (M, 3) unit horizontal directions, ``separation`` (M, H)."""
    direction = guess[None] - intruders + sides[:, None, :] * separation[..., None]
    norm = np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-9)
    result: FloatArray = direction / norm
    return result


__all__ = ["MultiPlanSettings", "MultiPlanner", "PlanResult", "side_normals"]
