"""The paper's published figures, for side-by-side tables (Pan et al., Drones 2026, 10(2), 89)."""

from __future__ import annotations

# Table 2: {maneuver: {metric: {model: metres}}}; the paper's "LSTM-EKF" is our "ekf-lstm".
PAPER_TABLE2_MODELS = ("lstm", "cnn", "ekf", "ekf-lstm")
"""The paper's Table 2 columns, in its order."""
_T2_ROWS = {
    "s_turn": {
        "ADE": (145.79, 236.14, 249.57, 122.67),
        "FDE": (342.39, 773.98, 249.84, 221.28),
        "RMSE": (116.99, 180.90, 145.04, 95.75),
    },
    "dive": {
        "ADE": (69.69, 295.95, 277.49, 65.06),
        "FDE": (80.06, 269.51, 312.11, 15.14),
        "RMSE": (57.09, 225.66, 161.93, 42.89),
    },
    "circling": {
        "ADE": (59.12, 528.60, 267.31, 53.09),
        "FDE": (40.09, 808.91, 289.33, 30.77),
        "RMSE": (46.35, 387.17, 154.75, 39.40),
    },
    "roll": {
        "ADE": (168.21, 793.43, 224.34, 113.36),
        "FDE": (86.10, 362.34, 223.33, 8.24),
        "RMSE": (175.47, 1251.41, 129.53, 115.06),
    },
    "level": {
        "ADE": (45.03, 420.22, 339.81, 30.07),
        "FDE": (99.15, 304.55, 339.81, 44.16),
        "RMSE": (34.51, 369.51, 196.19, 30.04),
    },
    "average": {
        "ADE": (97.57, 454.87, 271.71, 76.85),
        "FDE": (129.56, 503.86, 282.88, 63.92),
        "RMSE": (86.08, 486.93, 157.49, 64.63),
    },
}
PAPER_TABLE2: dict[str, dict[str, dict[str, float]]] = {
    maneuver: {
        metric: dict(zip(PAPER_TABLE2_MODELS, values, strict=True))
        for metric, values in row.items()
    }
    for maneuver, row in _T2_ROWS.items()
}

# Table 3: {noise sigma m: {method: (min distance m, success %, mean collision probability %)}}
PAPER_TABLE3: dict[float, dict[str, tuple[float, float, float]]] = {
    0.5: {"mpc": (12.3, 91.2, 0.12), "vo-mpc": (15.6, 99.8, 0.04)},
    1.0: {"mpc": (10.2, 88.5, 0.65), "vo-mpc": (14.7, 96.5, 0.18)},
    2.0: {"mpc": (7.8, 75.3, 2.4), "vo-mpc": (12.4, 89.7, 0.82)},
}
