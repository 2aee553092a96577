"""OSQP against other QP solvers on the closed loop's own MPC / VO-MPC problems.

Flies default-suite encounters (σ = 2 m, ``ctr`` in the loop) with the OSQP
controller, records every QP it solves (P, q, A, l, u and the warm start, as
the loop hands them to OSQP), then solves the same problems with each solver
that is installed and prints, per solver: the median, p95 and max solve time
and how far its plan is from a tightly solved reference (Clarabel at 1e-10):
the largest control difference over the plan and the difference of the
applied first control, in m/s².

OSQP is timed as the loop used it before session 18 (one solver object, updated
and warm started problem after problem, up to 4 000 iterations; the loop now hands
a QP to PIQP after 200, muas.control.qp); the others are set up per problem, as a
drop-in replacement without their own warm start would be.

    python benchmarks/qp_solvers.py [--method vo-mpc] [--encounters 4] [--problems 1000]

Solvers: osqp, clarabel, piqp (muas' dependencies); proxsuite, daqp when
installed (``pip install proxsuite daqp``; not muas dependencies).
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

import muas.control.qp as qp
from muas.prediction.priors import physical_predictor
from muas.simulation import EncounterSampler, parse_method, simulate

Problem = dict[str, Any]


def capture(method: str, encounters: int) -> list[Problem]:
    """The QPs the loop's OSQP controller solved (only those it solved)."""
    problems: list[Problem] = []
    original = qp.OsqpController._solve_qp

    def recording(
        self: qp.OsqpController, q: Any, lower: Any, upper: Any, values: Any, warm: Any
    ) -> Any:
        result = original(self, q, lower, upper, values, warm)
        a = self._a_csc.copy()
        a.data = values.copy()
        problems.append(
            {
                "P": self._p_mat,
                "q": q.copy(),
                "A": a,
                "l": lower.copy(),
                "u": upper.copy(),
                "warm": warm.copy(),
                "x": result[0],
                "ok": result[3],
            }
        )
        return result

    qp.OsqpController._solve_qp = recording  # type: ignore[method-assign,assignment]
    try:
        sampler, predictor = EncounterSampler(), physical_predictor("ctr")
        for index in range(encounters):
            simulate(sampler.draw(index, 0), parse_method(method), predictor, 2.0, index)
    finally:
        qp.OsqpController._solve_qp = original  # type: ignore[method-assign]
    return [p for p in problems if p["ok"]]


def _infinite(values: np.ndarray) -> np.ndarray:
    out = values.copy()
    out[out >= 1e29] = np.inf
    out[out <= -1e29] = -np.inf
    return out


def _split(p: Problem) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
    """Equality rows (l = u) and the two-sided inequality rows, with ±inf bounds."""
    a, lower, upper = p["A"].tocsc(), _infinite(p["l"]), _infinite(p["u"])
    equal = lower == upper
    rows = np.flatnonzero(~equal & (np.isfinite(lower) | np.isfinite(upper)))
    return a[np.flatnonzero(equal)], upper[equal], a[rows], lower[rows], upper[rows]


def clarabel_solve(p: Problem, tight: bool = False) -> np.ndarray:
    import clarabel

    a_eq, b_eq, a_in, lower, upper = _split(p)
    has_upper, has_lower = np.isfinite(upper), np.isfinite(lower)
    a = sp.vstack([a_eq, a_in[has_upper], -a_in[has_lower]]).tocsc()
    b = np.concatenate([b_eq, upper[has_upper], -lower[has_lower]])
    cones = [
        clarabel.ZeroConeT(a_eq.shape[0]),
        clarabel.NonnegativeConeT(int(has_upper.sum() + has_lower.sum())),
    ]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if tight:
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(sp.triu(p["P"]).tocsc(), p["q"], a, b, cones, settings)
    return np.asarray(solver.solve().x)


def osqp_sequence(problems: list[Problem]) -> tuple[list[np.ndarray], list[float]]:
    """OSQP with the loop's settings (qp.py): one object, updated and warm started."""
    import osqp

    first = problems[0]
    solver = osqp.OSQP()
    solver.setup(
        first["P"].copy(),
        first["q"].copy(),
        first["A"].tocsc().copy(),
        first["l"].copy(),
        first["u"].copy(),
        eps_abs=1e-4,
        eps_rel=1e-3,
        max_iter=4000,
        polishing=False,
        check_termination=5,
        adaptive_rho_interval=25,
        warm_starting=True,
        verbose=False,
    )
    plans, times = [], []
    for p in problems:
        started = time.perf_counter()
        solver.update(q=p["q"], l=p["l"], u=p["u"], Ax=p["A"].tocsc().data)
        solver.warm_start(x=p["warm"])
        result = solver.solve(raise_error=False)
        times.append(time.perf_counter() - started)
        plans.append(np.asarray(result.x))
    return plans, times


def _per_problem(solve: Callable[[Problem], np.ndarray]) -> Callable[[list[Problem]], Any]:
    def run(problems: list[Problem]) -> tuple[list[np.ndarray], list[float]]:
        plans, times = [], []
        for p in problems:
            started = time.perf_counter()
            plans.append(solve(p))
            times.append(time.perf_counter() - started)
        return plans, times

    return run


def piqp_solve(p: Problem) -> np.ndarray:
    import piqp

    a_eq, b_eq, a_in, lower, upper = _split(p)
    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.setup(p["P"].tocsc(), p["q"], a_eq.tocsc(), b_eq, a_in.tocsc(), lower, upper)
    solver.solve()
    return np.asarray(solver.result.x)


def proxqp_solve(p: Problem) -> np.ndarray:
    import proxsuite

    a_eq, b_eq, a_in, lower, upper = _split(p)
    problem = proxsuite.proxqp.sparse.QP(p["P"].shape[0], a_eq.shape[0], a_in.shape[0])
    problem.settings.eps_abs = 1e-4
    problem.settings.verbose = False
    problem.init(
        p["P"].tocsc(),
        p["q"],
        a_eq.tocsc(),
        b_eq,
        a_in.tocsc(),
        np.maximum(lower, -1e20),
        np.minimum(upper, 1e20),
    )
    problem.solve(p["warm"], None, None)
    return np.asarray(problem.results.x)


def daqp_solve(p: Problem) -> np.ndarray:
    import daqp

    sense = np.zeros(len(p["l"]), dtype=np.int32)
    sense[p["l"] == p["u"]] = 5  # an equality row
    x, *_ = daqp.solve(p["P"].toarray(), p["q"], p["A"].toarray(), p["u"], p["l"], sense)
    return np.asarray(x)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="vo-mpc")
    parser.add_argument("--encounters", type=int, default=4)
    parser.add_argument("--problems", type=int, default=1000)
    args = parser.parse_args()
    problems = capture(args.method, args.encounters)[: args.problems]
    reference = [clarabel_solve(p, tight=True) for p in problems]
    n_controls = 3 * (problems[0]["P"].shape[0] // 11)
    solvers: dict[str, Callable[[list[Problem]], Any]] = {
        "osqp (the loop's)": osqp_sequence,
        "clarabel": _per_problem(clarabel_solve),
    }
    for name, module, solve in (
        ("piqp (sparse)", "piqp", piqp_solve),
        ("proxqp (sparse)", "proxsuite", proxqp_solve),
        ("daqp (dense)", "daqp", daqp_solve),
    ):
        if importlib.util.find_spec(module) is not None:
            solvers[name] = _per_problem(solve)
    print(f"{args.method}: {len(problems)} QPs from {args.encounters} encounters (σ = 2 m, ctr)")
    print(
        "| solver | median ms | p95 ms | max ms | plan: max / median max|u − u*| | "
        "applied u₀: median / max |u₀ − u₀*| |"
    )
    print("|---|---|---|---|---|---|")
    for name, run in solvers.items():
        plans, times = run(problems)
        ms = np.asarray(times) * 1e3
        plan = np.array(
            [
                np.abs(x[:n_controls] - r[:n_controls]).max()
                for x, r in zip(plans, reference, strict=True)
            ]
        )
        first = np.array(
            [np.abs(x[:3] - r[:3]).max() for x, r in zip(plans, reference, strict=True)]
        )
        print(
            f"| {name} | {np.median(ms):.3f} | {np.percentile(ms, 95):.2f} | {ms.max():.2f} | "
            f"{plan.max():.2g} / {np.median(plan):.2g} | "
            f"{np.median(first):.2g} / {first.max():.2g} |"
        )


if __name__ == "__main__":
    main()
