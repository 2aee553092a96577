"""Static figures (matplotlib, PNG) for papers and the report.

Figures are built on :class:`matplotlib.figure.Figure` directly, not pyplot,
so no global figure state is touched and nothing needs a display.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from muas.data.io import atomic_path
from muas.data.table import TrajectoryTable
from muas.data.windows import Windows
from muas.risk.tdc import Cones
from muas.types import FloatArray


def save_figure(figure: Figure, path: Path, dpi: int = 120) -> Path:
    """Write ``figure`` as PNG atomically."""
    FigureCanvasAgg(figure)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    return path


def class_sample_figure(table: TrajectoryTable, maneuver: str, n: int = 4, seed: int = 0) -> Figure:
    """3-D plot of up to ``n`` trajectories of one maneuver class, each from its start."""
    frame = table.frame
    ids = sorted(frame.loc[frame["maneuver"] == maneuver, "traj_id"].unique())
    rng = np.random.default_rng(seed)
    chosen = [ids[i] for i in sorted(rng.choice(len(ids), size=min(n, len(ids)), replace=False))]
    figure = Figure(figsize=(5.5, 4.5))
    axes = figure.add_subplot(projection="3d")
    for traj_id in chosen:
        positions = table.positions(traj_id)
        relative = positions - positions[0] * np.array([1.0, 1.0, 0.0])
        axes.plot(relative[:, 0], relative[:, 1], relative[:, 2], linewidth=1.2, label=traj_id)
        axes.scatter(*relative[0], s=12)
    axes.set_xlabel("east from start [m]")
    axes.set_ylabel("north from start [m]")
    axes.set_zlabel("up [m]")
    axes.set_title(f"{maneuver}: {len(chosen)} of {len(ids)} trajectories")
    axes.legend(fontsize=6, loc="upper left")
    return figure


def plot_class_samples(
    table: TrajectoryTable, out_dir: Path, per_class: int = 4, seed: int = 0
) -> list[Path]:
    """One PNG per maneuver class, ``out_dir/samples_<class>.png``."""
    if "maneuver" not in table.frame.columns:
        return []
    paths = []
    for maneuver in sorted(table.frame["maneuver"].unique()):
        figure = class_sample_figure(table, str(maneuver), per_class, seed)
        paths.append(save_figure(figure, Path(out_dir) / f"samples_{maneuver}.png"))
    return paths


def prediction_figure(
    history: FloatArray,
    truth: FloatArray,
    forecasts: Mapping[str, FloatArray],
    title: str,
) -> Figure:
    """3-D plot of one window: history, true future and every model's forecast (like Figs. 4–8).

    Args:
        history: (L, 3) metres; truth: (H, 3); forecasts: model -> (H, 3).
    """
    origin = history[-1] * np.array([1.0, 1.0, 0.0])
    figure = Figure(figsize=(6.0, 4.8))
    axes = figure.add_subplot(projection="3d")
    h, f = history - origin, truth - origin
    axes.plot(h[:, 0], h[:, 1], h[:, 2], color="black", linewidth=2, label="history")
    axes.plot(f[:, 0], f[:, 1], f[:, 2], color="black", linestyle="--", linewidth=2, label="truth")
    for name, predicted in forecasts.items():
        p = predicted - origin
        axes.plot(p[:, 0], p[:, 1], p[:, 2], linewidth=1.3, label=name)
    axes.set_xlabel("east [m]")
    axes.set_ylabel("north [m]")
    axes.set_zlabel("up [m]")
    axes.set_title(title)
    axes.legend(fontsize=7, loc="upper left")
    return figure


def representative_window(errors: FloatArray) -> int:
    """Index of the window whose error is the median one: a typical case, not a chosen one."""
    order = np.argsort(errors)
    return int(order[len(order) // 2])


def representative_windows(forecasts: Mapping[str, FloatArray], windows: Windows) -> dict[str, int]:
    """Per maneuver class, the window with the median constant-velocity error of its class
    (the first model's when there is no ``cv``)."""
    labels = windows.maneuvers.astype(str)
    reference = forecasts.get("cv", next(iter(forecasts.values())))
    chosen = {}
    for label in sorted(set(labels)):
        index = np.flatnonzero(labels == label)
        errors = np.linalg.norm(reference[index] - windows.future[index], axis=-1).mean(axis=1)
        chosen[label] = int(index[representative_window(errors)])
    return chosen


def prediction_figures(
    forecasts: Mapping[str, FloatArray], windows: Windows, folder: Path
) -> list[Path]:
    """One :func:`prediction_figure` per maneuver class, ``folder/prediction_<class>.png``,
    of the :func:`representative_windows`."""
    paths = []
    for label, i in representative_windows(forecasts, windows).items():
        figure = prediction_figure(
            windows.history[i],
            windows.future[i],
            {name: f[i] for name, f in forecasts.items()},
            f"{label or 'all'}: window from {windows.traj_ids[i]}",
        )
        paths.append(save_figure(figure, Path(folder) / f"prediction_{label or 'all'}.png"))
    return paths


def _circle(centre: FloatArray, basis: FloatArray, radius: float, n: int = 24) -> FloatArray:
    angle = np.linspace(0, 2 * np.pi, n)
    result: FloatArray = (
        centre
        + radius * np.cos(angle)[:, None] * basis[0]
        + radius * np.sin(angle)[:, None] * basis[1]
    )
    return result


def cones_figure(
    cones: Sequence[tuple[str, str, Cones, FloatArray, FloatArray]], title: str
) -> Figure:
    """3-D plot of dispersion cones (like the paper's Figure 9).

    Args:
        cones: (label, colour, cone (single), forecast path (S, 3), samples (T, N, 3)).
    """
    figure = Figure(figsize=(6.5, 5.0))
    axes = figure.add_subplot(projection="3d")
    for label, colour, cone, path, samples in cones:
        axes.plot(
            path[:, 0], path[:, 1], path[:, 2], color=colour, linewidth=2, label=f"{label} forecast"
        )
        levels = cone.radius.shape[-1]
        for i in range(0, levels, max(1, levels // 8)):
            centre = cone.vertex + cone.length * (i + 1) / levels * cone.axis
            ring = _circle(centre, cone.basis, float(cone.radius[i]))
            axes.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=colour, alpha=0.35, linewidth=0.8)
        tip = cone.vertex + cone.length * cone.axis
        for k in range(0, 24, 6):
            rim = _circle(tip, cone.basis, float(cone.radius[-1]))[k]
            axes.plot(*np.stack([cone.vertex, rim]).T, color=colour, alpha=0.35, linewidth=0.8)
        points = samples[: min(len(samples), 60)].reshape(-1, 3)
        axes.scatter(points[:, 0], points[:, 1], points[:, 2], s=1, color=colour, alpha=0.3)
    axes.set_xlabel("east [m]")
    axes.set_ylabel("north [m]")
    axes.set_zlabel("up [m]")
    axes.set_title(title)
    axes.legend(fontsize=7, loc="upper left")
    return figure


def probability_figure(
    t: FloatArray,
    p_step: FloatArray,
    p_total: FloatArray,
    threshold: float,
    distance_m: FloatArray | None = None,
) -> Figure:
    """Collision probability over time with the alert threshold and alert steps (like Figure 11)."""
    figure = Figure(figsize=(7.0, 3.8))
    axes = figure.add_subplot()
    axes.plot(t, p_step, marker=".", linewidth=1, label="P_c (cones starting now)")
    axes.plot(t, p_total, linewidth=1.5, label="P_total (next k steps)")
    alert = p_total > threshold
    axes.scatter(t[alert], p_total[alert], color="red", s=14, zorder=3, label="alert")
    axes.axhline(
        threshold, color="red", linestyle="--", linewidth=1, label=f"threshold {threshold:g}"
    )
    axes.set_xlabel("time [s]")
    axes.set_ylabel("probability")
    axes.set_ylim(-0.02, 1.02)
    if distance_m is not None:
        twin = axes.twinx()
        twin.plot(t, distance_m, color="grey", linewidth=1, alpha=0.6)
        twin.set_ylabel("true separation [m]", color="grey")
    axes.legend(fontsize=7, loc="upper left")
    return figure


def avoidance_figure(
    t: FloatArray,
    own: FloatArray,
    intruder: FloatArray,
    nominal: FloatArray,
    avoiding: NDArray[np.bool_],
    p_total: FloatArray,
    threshold: float,
    collision_distance_m: float,
    title: str = "",
) -> Figure:
    """Top view of both paths with the avoidance stretch, separation and the risk the
    alert acts on over time (like the paper's Figure 12): P_total (T,) with the alert's
    ``threshold``. Positions (T, 3) metres; ``avoiding`` (T,)."""
    figure = Figure(figsize=(11.0, 4.2))
    top, right = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1.0]})
    top.plot(nominal[:, 0], nominal[:, 1], "k--", linewidth=0.8, label="UAV nominal")
    top.plot(own[:, 0], own[:, 1], color="tab:blue", linewidth=1.2, label="UAV flown")
    if avoiding.any():
        masked = np.where(avoiding[:, None], own[:, :2], np.nan)
        top.plot(masked[:, 0], masked[:, 1], color="tab:orange", linewidth=2.5, label="avoiding")
    top.plot(intruder[:, 0], intruder[:, 1], color="tab:red", linewidth=1.2, label="intruder")
    i = int(np.argmin(np.linalg.norm(own - intruder, axis=1)))
    top.plot(
        [own[i, 0], intruder[i, 0]],
        [own[i, 1], intruder[i, 1]],
        "m:",
        linewidth=1.5,
        label="closest approach",
    )
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.legend(fontsize=7)
    top.set_title(title, fontsize=9)
    distance = np.linalg.norm(own - intruder, axis=1)
    right.plot(t, distance, color="tab:blue", label="3-D separation")
    right.axhline(
        collision_distance_m,
        color="red",
        linestyle="--",
        linewidth=1,
        label=f"collision {collision_distance_m:g} m",
    )
    right.set_yscale("log")
    right.set_xlabel("time [s]")
    right.set_ylabel("separation [m]")
    twin = right.twinx()
    finite = np.isfinite(p_total)
    twin.plot(t[finite], p_total[finite], color="tab:green", linewidth=1, label="P_total")
    twin.axhline(threshold, color="tab:green", linestyle=":", linewidth=1)
    twin.set_ylim(-0.02, 1.02)
    twin.set_ylabel("P_total (alert threshold dotted)", color="tab:green")
    right.legend(fontsize=7, loc="upper right")
    return figure
