"""Are the probabilities right? Reliability and Brier score on simulated noisy encounters.

A synthetic world in which the truth is known: the own aircraft flies
straight at 20–30 m/s; the intruder flies a steady turn (±3 °/s) at
40–60 m/s, aimed to pass the own aircraft at a random miss distance (0–150 m,
random direction, ±20 m vertical) 8–14 s after the estimate. Both histories
are measured with N(0, σ²) noise at the predictor's step. A predictor
forecasts both, its RMSE(t) calibrated on a separate set of encounters from
the same world; each estimator gives P_c for the cones starting now. The
event is "the true paths come within D_s of each other within the cone's
Tc steps" (checked at 0.1 s). A calibrated estimator's P_c matches the
observed frequency of the event in every probability bin. With
``joint_steps`` = k the joint P_total is scored instead, against "within D_s
at the same time during the next k − 1 + Tc steps", the event it estimates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from muas.data.windows import DEFAULT_WINDOW
from muas.prediction.base import Predictor
from muas.prediction.calibration import calibrate
from muas.prediction.spread import WithSpread, fit_spread
from muas.risk.base import RiskEstimator
from muas.risk.encounter import path_from_forecast
from muas.types import FloatArray


@dataclass(frozen=True)
class EncounterWorld:
    """Distributions of the synthetic encounters."""

    noise_m: float = 5.0
    """Position measurement noise σ, m."""
    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon
    step_s: float = DEFAULT_WINDOW.step_s
    max_turn_dps: float = 3.0
    max_miss_m: float = 150.0


def _paths(
    world: EncounterWorld, n: int, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """True positions (n, T, 3) of own and intruder at 0.1 s over history + horizon, and times."""
    fine = 10  # samples per step for the truth
    total = world.history + world.horizon
    t = (np.arange(total * fine + 1) / fine - (world.history - 1)) * world.step_s  # 0 = now
    own_speed = rng.uniform(20, 30, n)
    own = np.zeros((n, t.size, 3))
    own[..., 0] = own_speed[:, None] * t
    own[..., 2] = 300.0
    meet = rng.uniform(8, 14, n)
    miss = rng.uniform(0, world.max_miss_m, n)
    miss_angle = rng.uniform(0, 2 * np.pi, n)
    meet_point = np.stack(
        [
            own_speed * meet + miss * np.cos(miss_angle),
            miss * np.sin(miss_angle),
            300.0 + rng.uniform(-20, 20, n),
        ],
        axis=-1,
    )
    speed = rng.uniform(40, 60, n)
    rate = np.radians(rng.uniform(-world.max_turn_dps, world.max_turn_dps, n))
    heading_at_meet = rng.uniform(0, 2 * np.pi, n)
    # Integrate the steady turn backwards and forwards from the meeting point.
    relative = t[None, :] - meet[:, None]
    heading = heading_at_meet[:, None] + rate[:, None] * relative
    safe_rate = np.where(np.abs(rate) > 1e-9, rate, 1.0)[:, None]
    east = np.where(
        np.abs(rate[:, None]) > 1e-9,
        speed[:, None] * (np.cos(heading_at_meet[:, None]) - np.cos(heading)) / safe_rate,
        speed[:, None] * relative * np.sin(heading_at_meet[:, None]),
    )
    north = np.where(
        np.abs(rate[:, None]) > 1e-9,
        speed[:, None] * (np.sin(heading) - np.sin(heading_at_meet[:, None])) / safe_rate,
        speed[:, None] * relative * np.cos(heading_at_meet[:, None]),
    )
    intruder = np.stack(
        [
            meet_point[:, None, 0] + east,
            meet_point[:, None, 1] + north,
            np.broadcast_to(meet_point[:, None, 2], east.shape),
        ],
        axis=-1,
    )
    return own, intruder, t


def simulate(world: EncounterWorld, n: int, rng: np.random.Generator) -> dict[str, FloatArray]:
    """Noisy histories (n, L, 3), true futures (n, H, 3), true separations at 0.1 s."""
    own, intruder, t = _paths(world, n, rng)
    fine = 10
    at_steps = np.arange(0, t.size, fine)
    history_index = at_steps[: world.history]
    future_index = at_steps[world.history : world.history + world.horizon]
    return {
        "own_history": own[:, history_index] + rng.normal(0, world.noise_m, (n, world.history, 3)),
        "intruder_history": intruder[:, history_index]
        + rng.normal(0, world.noise_m, (n, world.history, 3)),
        "own_future": own[:, future_index],
        "intruder_future": intruder[:, future_index],
        "distance": np.linalg.norm(own - intruder, axis=-1),  # (n, T) at 0.1 s
        "t": t,
    }


def reliability(
    world: EncounterWorld,
    predictor: Predictor,
    estimators: dict[str, RiskEstimator],
    n: int = 2000,
    cone_steps: int = 10,
    separation_m: float = 40.0,
    seed: int = 0,
    bins: int = 10,
    joint_steps: int | None = None,
    spread: str = "averaged",
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Brier scores and reliability bins of each estimator.

    ``joint_steps``: ``None`` scores P_c of the cones starting now (the
    event: within D_s during the next Tc steps); k scores P_total (the
    estimators' own k must be k), against the event during the next
    k − 1 + Tc steps. ``spread``: the predictor's RMSE(t) averaged over the
    calibration encounters (``averaged``), or each forecast's own spread fitted on
    them (``per-window``, :mod:`muas.prediction.spread`).

    Returns:
        ``scores`` (estimator, brier, mean_p, observed, n) and ``table``
        (estimator, bin_low, bin_high, mean_p, observed, count).
    """
    rng = np.random.default_rng(seed)
    train = simulate(world, n, rng)
    both_history = np.concatenate([train["own_history"], train["intruder_history"]])
    both_future = np.concatenate([train["own_future"], train["intruder_future"]])
    calibrated: Predictor = calibrate(predictor, both_history, both_future)
    if spread == "per-window":
        predicted = predictor.forecast(both_history).mean
        calibrated = WithSpread(predictor, fit_spread(both_history, both_future, predicted))
    elif spread != "averaged":
        raise ValueError(f"unknown spread {spread!r} (averaged, per-window)")
    test = simulate(world, n, rng)
    path_own, rmse_own = path_from_forecast(
        test["own_history"], calibrated.forecast(test["own_history"])
    )
    path_intruder, rmse_intruder = path_from_forecast(
        test["intruder_history"], calibrated.forecast(test["intruder_history"])
    )
    now = np.flatnonzero(np.isclose(test["t"], 0.0))[0]
    steps = cone_steps if joint_steps is None else joint_steps - 1 + cone_steps
    window = slice(now, now + steps * 10 + 1)
    event = test["distance"][:, window].min(axis=1) < separation_m
    scores, rows = [], []
    edges = np.linspace(0, 1, bins + 1)
    for name, estimator in estimators.items():
        estimate = estimator.estimate(path_own, rmse_own, path_intruder, rmse_intruder, rng)
        p = estimate.p_step if joint_steps is None else estimate.p_total
        scores.append(
            (name, float(np.mean((p - event) ** 2)), float(p.mean()), float(event.mean()), n)
        )
        which = np.clip(np.digitize(p, edges) - 1, 0, bins - 1)
        for k in range(bins):
            mask = which == k
            if mask.any():
                rows.append(
                    (
                        name,
                        edges[k],
                        edges[k + 1],
                        float(p[mask].mean()),
                        float(event[mask].mean()),
                        int(mask.sum()),
                    )
                )
    return (
        pd.DataFrame(scores, columns=["estimator", "brier", "mean_p", "observed", "n"]),
        pd.DataFrame(
            rows, columns=["estimator", "bin_low", "bin_high", "mean_p", "observed", "count"]
        ),
    )
