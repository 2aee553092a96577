"""Static figures (matplotlib, PNG) for papers and the report.

Figures are built on :class:`matplotlib.figure.Figure` directly, not pyplot,
so no global figure state is touched and nothing needs a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from muas.data.io import atomic_path
from muas.data.table import TrajectoryTable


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
