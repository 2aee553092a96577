"""Collision risk over an encounter of two recorded trajectories: ``muas risk``.

At every time both aircraft have a full history (L steps at the predictor's
step), each is forecast from its own past, and the estimator turns the two
forecasts into P_c (cones starting now) and P_total (cones starting 0..k−1
steps ahead). All times are estimated in one batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muas.data.resample import resample_table
from muas.data.table import POSITION_COLUMNS, TableError, TrajectoryTable
from muas.data.windows import at_step
from muas.errors import MuasInputError
from muas.prediction.base import Forecast, Predictor
from muas.risk.base import RiskEstimate, RiskEstimator
from muas.risk.tdc import Cones, TdcSettings, build_cones, sample_cones
from muas.types import FloatArray


@dataclass(frozen=True)
class EncounterRisk:
    """Risk at every estimated time of an encounter."""

    t: FloatArray
    """(m,) seconds: times of the estimates (the last history sample)."""
    estimate: RiskEstimate
    path_own: FloatArray
    """(m, H+1, 3): own position now and forecast, metres."""
    path_intruder: FloatArray
    rmse_own: FloatArray
    """(m, H+1): per-axis RMSE, 0 now."""
    rmse_intruder: FloatArray
    true_distance_m: FloatArray
    """(m,): true 3-D separation at each time."""

    @property
    def alert_times(self) -> FloatArray:
        result: FloatArray = self.t[self.estimate.alert]
        return result


def _track(table: TrajectoryTable, traj_id: str, step_s: float) -> tuple[FloatArray, FloatArray]:
    single = table.replace_frame(table.trajectory(traj_id), f"trajectory {traj_id!r}")
    at_step(single, step_s)  # refuses data coarser than the predictor's step
    # Onto multiples of the step, so that both aircraft share time stamps.
    single = resample_table(single, step_s)
    return single.frame["t"].to_numpy(), single.frame[list(POSITION_COLUMNS)].to_numpy(dtype=float)


def path_from_forecast(history: FloatArray, forecast: Forecast) -> tuple[FloatArray, FloatArray]:
    """Paths (n, H+1, 3) starting at the last history sample, with RMSE (n, H+1) (0 now),
    or (n, H+1, 2) horizontal and vertical where the forecast gives a vertical spread."""
    path = np.concatenate([history[:, -1:], forecast.mean], axis=1)
    spread = forecast.rmse
    if forecast.vertical_rmse is not None:
        spread = np.stack([forecast.rmse, forecast.vertical_rmse], axis=-1)
    rmse = np.concatenate([np.zeros((len(history), 1, *spread.shape[2:])), spread], axis=1)
    return path, rmse


def encounter_risk(
    table: TrajectoryTable,
    own_id: str,
    intruder_id: str,
    own_predictor: Predictor,
    intruder_predictor: Predictor,
    estimator: RiskEstimator,
    rng: np.random.Generator,
) -> EncounterRisk:
    """Risk of ``own_id`` and ``intruder_id`` at every time they share a full history.

    Raises:
        MuasInputError: unknown ids, the same id twice, no common time span,
            or too short a common span for one history.
    """
    if own_id == intruder_id:
        raise MuasInputError(f"--own and --intruder are the same trajectory ({own_id!r})")
    step = own_predictor.step_s
    if not np.isclose(intruder_predictor.step_s, step):
        raise MuasInputError("own and intruder predictors must share a time step")
    t_own, own = _track(table, own_id, step)
    t_intruder, intruder = _track(table, intruder_id, step)
    start, end = max(t_own[0], t_intruder[0]), min(t_own[-1], t_intruder[-1])
    if end < start:
        raise TableError(
            f"trajectories {own_id!r} ({t_own[0]:g}..{t_own[-1]:g} s) and {intruder_id!r} "
            f"({t_intruder[0]:g}..{t_intruder[-1]:g} s) have no common time span"
        )
    grid = np.round(np.arange(start, end + step / 2, step) / step).astype(int)
    own = own[np.searchsorted(np.round(t_own / step).astype(int), grid)]
    intruder = intruder[np.searchsorted(np.round(t_intruder / step).astype(int), grid)]
    length = max(own_predictor.history, intruder_predictor.history)
    if len(grid) < length:
        raise TableError(
            f"the common span of {own_id!r} and {intruder_id!r} is {len(grid)} steps; "
            f"a risk estimate needs a history of {length} steps"
        )
    index = np.arange(length - 1, len(grid))
    windows = index[:, None] + np.arange(-length + 1, 1)[None, :]
    own_history, intruder_history = own[windows], intruder[windows]
    path_own, rmse_own = path_from_forecast(own_history, own_predictor.forecast(own_history))
    path_intruder, rmse_intruder = path_from_forecast(
        intruder_history, intruder_predictor.forecast(intruder_history)
    )
    estimate = estimator.estimate(path_own, rmse_own, path_intruder, rmse_intruder, rng)
    distance: FloatArray = np.linalg.norm(own[index] - intruder[index], axis=-1)
    return EncounterRisk(
        t=grid[index] * step,
        estimate=estimate,
        path_own=path_own,
        path_intruder=path_intruder,
        rmse_own=rmse_own,
        rmse_intruder=rmse_intruder,
        true_distance_m=distance,
    )


def cones_at(
    result: EncounterRisk, index: int, settings: TdcSettings, samples: int, seed: int
) -> dict[str, tuple[Cones, FloatArray, FloatArray]]:
    """The ``own`` and ``intruder`` cones starting at estimate ``index`` (for figures):
    each (single cone, forecast path (S, 3), sampled points (samples, N, 3))."""
    cones = {}
    for label, path, rmse in (
        ("own", result.path_own[index], result.rmse_own[index]),
        ("intruder", result.path_intruder[index], result.rmse_intruder[index]),
    ):
        batch = build_cones(path[None], rmse[None], 0, settings)
        points = sample_cones(batch, samples, np.random.default_rng(seed))[0]
        single = Cones(
            batch.vertex[0], batch.axis[0], batch.length[0], batch.radius[0], batch.basis[0]
        )
        cones[label] = (single, path, points)
    return cones
