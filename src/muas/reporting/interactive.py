"""Interactive figures (plotly) for report.html: the same content as the PNGs, explorable.

Each function returns a :class:`plotly.graph_objects.Figure`; positions are
metres ENU, times seconds.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from muas.data.table import TrajectoryTable
from muas.risk.tdc import Cones
from muas.types import FloatArray

CLASS_COLOURS = {
    "level": "#1f77b4",
    "circling": "#ff7f0e",
    "s_turn": "#2ca02c",
    "dive": "#d62728",
    "roll": "#9467bd",
}
MODEL_COLOURS = {  # one per name of muas.prediction.registry.PREDICTORS (a test checks)
    "cv": "#7f7f7f",
    "ctr": "#bcbd22",
    "blend": "#8c564b",
    "ekf": "#17becf",
    "cnn": "#ff7f0e",
    "lstm": "#2ca02c",
    "ekf-lstm": "#d62728",
}
METHOD_COLOURS = {  # one per muas.simulation.BASE_METHODS name (a test checks)
    "none": "#7f7f7f",
    "mpc": "#1f77b4",
    "vo-mpc": "#2ca02c",
    "vo-mpc-alert": "#ff7f0e",
    "mpc-long": "#9467bd",
    "risk-mpc": "#d62728",
}
RATIO_CAP = 10.0
"""Upper end of the drawn risk-ratio intervals (a bootstrap bound can be +inf)."""
_EVENTS = {"nmac": "NMAC", "lowc": "loss of well clear"}
_SCENE = {
    "xaxis_title": "east [m]",
    "yaxis_title": "north [m]",
    "zaxis_title": "up [m]",
    "aspectmode": "data",
}


def _layout(figure: go.Figure, title: str, three_d: bool = True) -> go.Figure:
    figure.update_layout(
        title=title,
        height=520,
        margin={"l": 10, "r": 10, "t": 40, "b": 10},
        legend={"font": {"size": 10}},
        template="plotly_white",
    )
    if three_d:
        figure.update_layout(scene=_SCENE)
    return figure


def samples_3d(table: TrajectoryTable, per_class: int = 2) -> go.Figure:
    """A few trajectories of every maneuver class."""
    figure = go.Figure()
    frame = table.frame
    classes = sorted(frame["maneuver"].dropna().unique()) if "maneuver" in frame else [""]
    for label in classes:
        ids = sorted(frame.loc[frame["maneuver"] == label, "traj_id"].unique())[:per_class]
        for k, traj_id in enumerate(ids):
            xyz = table.positions(traj_id)
            figure.add_trace(
                go.Scatter3d(
                    x=xyz[:, 0],
                    y=xyz[:, 1],
                    z=xyz[:, 2],
                    mode="lines",
                    name=str(label),
                    legendgroup=str(label),
                    showlegend=k == 0,
                    line={"color": CLASS_COLOURS.get(str(label), "#333"), "width": 4},
                )
            )
    return _layout(figure, "Generated six-degree-of-freedom trajectories (JSBSim)")


def prediction_3d(
    history: FloatArray, truth: FloatArray, forecasts: Mapping[str, FloatArray], title: str
) -> go.Figure:
    """History (L, 3), true future (H, 3) and each model's forecast (H, 3)."""
    figure = go.Figure()
    figure.add_trace(
        go.Scatter3d(
            x=history[:, 0],
            y=history[:, 1],
            z=history[:, 2],
            mode="lines+markers",
            name="history",
            line={"color": "black", "width": 4},
            marker={"size": 2},
        )
    )
    future = np.vstack([history[-1:], truth])
    figure.add_trace(
        go.Scatter3d(
            x=future[:, 0],
            y=future[:, 1],
            z=future[:, 2],
            mode="lines+markers",
            name="truth",
            line={"color": "black", "width": 4, "dash": "dash"},
            marker={"size": 2},
        )
    )
    for name, path in forecasts.items():
        p = np.vstack([history[-1:], path])
        figure.add_trace(
            go.Scatter3d(
                x=p[:, 0],
                y=p[:, 1],
                z=p[:, 2],
                mode="lines",
                name=name,
                line={"color": MODEL_COLOURS.get(name, "#333"), "width": 3},
            )
        )
    return _layout(figure, title)


def _ring(centre: FloatArray, basis: FloatArray, radius: float, n: int = 32) -> FloatArray:
    angle = np.linspace(0, 2 * np.pi, n)
    ring: FloatArray = centre + radius * (
        np.cos(angle)[:, None] * basis[0] + np.sin(angle)[:, None] * basis[1]
    )
    return ring


def cones_3d(
    cones: Mapping[str, tuple[Cones, FloatArray]], colours: Mapping[str, str], title: str
) -> go.Figure:
    """Dispersion cones (single cones) as translucent surfaces with their forecast paths."""
    figure = go.Figure()
    for label, (cone, path) in cones.items():
        colour = colours.get(label, "#333")
        levels = cone.radius.shape[-1]
        rings = [cone.vertex[None, :].repeat(32, axis=0)] + [
            _ring(
                cone.vertex + cone.length * (i + 1) / levels * cone.axis,
                cone.basis,
                float(cone.radius[i]),
            )
            for i in range(levels)
        ]
        grid = np.stack(rings)  # (levels + 1, 32, 3)
        figure.add_trace(
            go.Surface(
                x=grid[..., 0],
                y=grid[..., 1],
                z=grid[..., 2],
                opacity=0.25,
                showscale=False,
                colorscale=[[0, colour], [1, colour]],
                name=f"{label} cone",
                showlegend=True,
            )
        )
        figure.add_trace(
            go.Scatter3d(
                x=path[:, 0],
                y=path[:, 1],
                z=path[:, 2],
                mode="lines",
                name=f"{label} forecast",
                line={"color": colour, "width": 5},
            )
        )
    return _layout(figure, title)


def probability_2d(
    t: FloatArray,
    p_step: FloatArray,
    p_total: FloatArray,
    threshold: float,
    distance_m: FloatArray | None = None,
) -> go.Figure:
    """P_c and P_total over time with the threshold (like the paper's Figure 11)."""
    figure = go.Figure()
    figure.add_trace(go.Scatter(x=t, y=p_step, mode="lines+markers", name="P_c (now)"))
    figure.add_trace(go.Scatter(x=t, y=p_total, mode="lines", name="P_total (next k steps)"))
    figure.add_hline(
        y=threshold,
        line_dash="dash",
        line_color="red",
        annotation_text=f"alert threshold {threshold:g}",
    )
    if distance_m is not None:
        figure.add_trace(
            go.Scatter(
                x=t,
                y=distance_m,
                mode="lines",
                name="true separation [m]",
                yaxis="y2",
                line={"color": "grey"},
            )
        )
        figure.update_layout(
            yaxis2={"title": "separation [m]", "overlaying": "y", "side": "right", "type": "log"}
        )
    figure.update_layout(
        xaxis_title="time [s]", yaxis_title="probability", yaxis_range=[-0.02, 1.02]
    )
    return _layout(figure, "Collision probability over time (TDC)", three_d=False)


def avoidance_3d(
    own: FloatArray, nominal: FloatArray, intruder: FloatArray, avoiding: np.ndarray, title: str
) -> go.Figure:
    """Flown, nominal and intruder paths (T, 3) with the avoidance stretch (like Figure 12)."""
    figure = go.Figure()
    figure.add_trace(
        go.Scatter3d(
            x=nominal[:, 0],
            y=nominal[:, 1],
            z=nominal[:, 2],
            mode="lines",
            name="UAV nominal",
            line={"color": "black", "width": 2, "dash": "dash"},
        )
    )
    figure.add_trace(
        go.Scatter3d(
            x=own[:, 0],
            y=own[:, 1],
            z=own[:, 2],
            mode="lines",
            name="UAV flown",
            line={"color": "#1f77b4", "width": 4},
        )
    )
    masked = np.where(avoiding[:, None], own, np.nan)
    figure.add_trace(
        go.Scatter3d(
            x=masked[:, 0],
            y=masked[:, 1],
            z=masked[:, 2],
            mode="lines",
            name="avoiding",
            line={"color": "#ff7f0e", "width": 8},
        )
    )
    figure.add_trace(
        go.Scatter3d(
            x=intruder[:, 0],
            y=intruder[:, 1],
            z=intruder[:, 2],
            mode="lines",
            name="intruder",
            line={"color": "#d62728", "width": 4},
        )
    )
    i = int(np.argmin(np.linalg.norm(own - intruder, axis=1)))
    pair = np.stack([own[i], intruder[i]])
    figure.add_trace(
        go.Scatter3d(
            x=pair[:, 0],
            y=pair[:, 1],
            z=pair[:, 2],
            mode="lines+markers",
            name=f"closest {np.linalg.norm(pair[0] - pair[1]):.1f} m",
            line={"color": "magenta", "width": 3},
        )
    )
    return _layout(figure, title)


def separation_2d(
    t: FloatArray, distance_m: FloatArray, collision_m: float, p_step: FloatArray
) -> go.Figure:
    figure = go.Figure()
    figure.add_trace(go.Scatter(x=t, y=distance_m, mode="lines", name="3-D separation [m]"))
    figure.add_hline(
        y=collision_m,
        line_dash="dash",
        line_color="red",
        annotation_text=f"collision {collision_m:g} m",
    )
    finite = np.isfinite(p_step)
    figure.add_trace(
        go.Scatter(
            x=t[finite],
            y=p_step[finite],
            mode="lines",
            name="P_c",
            yaxis="y2",
            line={"color": "green"},
        )
    )
    figure.update_layout(
        xaxis_title="time [s]",
        yaxis_title="separation [m]",
        yaxis_type="log",
        yaxis2={"title": "P_c", "overlaying": "y", "side": "right", "range": [-0.02, 1.02]},
    )
    return _layout(figure, "Separation and collision probability during the encounter", False)


def _rgba(colour: str, alpha: float) -> str:
    r, g, b = (int(colour[k : k + 2], 16) for k in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha})"


def convergence_2d(convergence: pd.DataFrame) -> go.Figure:
    """Each risk ratio against the number of encounters with its 95 % interval (shaded),
    one panel per event (NMAC, loss of well clear), from
    :func:`muas.simulation.daa.risk_ratio_convergence`'s frame (``noise, method, event,
    encounters, ratio, lo, hi``). Points whose ratio is undefined (``none`` had no event
    yet) are left out; interval ends above :data:`RATIO_CAP` are drawn at the cap."""
    figure = make_subplots(
        rows=1, cols=len(_EVENTS), subplot_titles=[f"risk ratio, {t}" for t in _EVENTS.values()]
    )
    most = int(convergence["encounters"].max()) if len(convergence) else 1
    noises = sorted(set(convergence["noise"])) if len(convergence) else []
    for col, event in enumerate(_EVENTS, start=1):
        # The reference (ratio 1 = no better than flying without avoidance) as a trace,
        # so every panel has one even before any ratio is defined.
        figure.add_trace(
            go.Scatter(
                x=[0, most],
                y=[1.0, 1.0],
                mode="lines",
                name="none (ratio 1)",
                legendgroup="reference",
                showlegend=col == 1,
                line={"color": "black", "width": 1, "dash": "dot"},
                hoverinfo="skip",
            ),
            row=1,
            col=col,
        )
        part = convergence[convergence["event"] == event]
        for (noise, method), line in part.groupby(["noise", "method"], sort=False):
            finite = line[np.isfinite(line["ratio"].to_numpy(dtype=float))].sort_values(
                "encounters"
            )
            colour = METHOD_COLOURS.get(str(method).partition(":")[0], "#333333")
            name = str(method) if len(noises) < 2 else f"{method}, σ = {noise:g} m"
            x = finite["encounters"].to_numpy(dtype=float)
            lo = np.minimum(finite["lo"].to_numpy(dtype=float), RATIO_CAP)
            hi = np.minimum(finite["hi"].to_numpy(dtype=float), RATIO_CAP)
            figure.add_trace(
                go.Scatter(
                    x=np.concatenate([x, x[::-1]]),
                    y=np.concatenate([hi, lo[::-1]]),
                    fill="toself",
                    mode="lines",
                    line={"width": 0},
                    fillcolor=_rgba(colour, 0.18),
                    name=f"{name} 95 %",
                    legendgroup=name,
                    showlegend=False,
                    hoverinfo="skip",
                ),
                row=1,
                col=col,
            )
            figure.add_trace(
                go.Scatter(
                    x=x,
                    y=finite["ratio"].to_numpy(dtype=float),
                    customdata=np.stack([lo, hi], axis=1),
                    mode="lines+markers",
                    name=name,
                    legendgroup=name,
                    showlegend=col == 1,
                    line={"color": colour},
                    hovertemplate="%{x} encounters: %{y:.2f} [%{customdata[0]:.2f}, "
                    "%{customdata[1]:.2f}]<extra>" + name + "</extra>",
                ),
                row=1,
                col=col,
            )
        figure.update_xaxes(title_text="encounters (paired with none)", row=1, col=col)
        figure.update_yaxes(title_text="risk ratio vs none", rangemode="tozero", row=1, col=col)
    figure = _layout(
        figure, "Risk ratios against none as encounters accumulate (95 % intervals)", False
    )
    figure.update_layout(height=440, margin={"t": 80})
    return figure


__all__ = [
    "METHOD_COLOURS",
    "avoidance_3d",
    "cones_3d",
    "convergence_2d",
    "prediction_3d",
    "probability_2d",
    "samples_3d",
    "separation_2d",
]


def airspace_top_view(frame: pd.DataFrame, title: str, every_s: float = 5.0) -> go.Figure:
    """Top view of an airspace run with a time slider: every aircraft's position each
    ``every_s`` seconds (UAVs blue, manned aircraft red), the UAVs' flown tracks faint.

    ``frame``: a trajectory table frame with ``traj_id``, ``t``, ``x``, ``y``, ``z`` and
    ``role`` (``unmanned`` / ``manned``), as ``muas airspace`` writes it."""
    times = np.unique(frame["t"].to_numpy())
    shown = times[np.isclose(np.mod(times + 1e-9, every_s), 0.0, atol=1e-6)]
    if len(shown) == 0:
        shown = times[:1]
    figure = go.Figure()
    for traj_id, track in frame[frame["role"] == "unmanned"].groupby("traj_id", sort=True):
        figure.add_trace(
            go.Scatter(
                x=track["x"],
                y=track["y"],
                mode="lines",
                name=str(traj_id),
                line={"color": "rgba(31, 119, 180, 0.25)", "width": 1},
                showlegend=False,
                hoverinfo="skip",
            )
        )
    n_static = len(figure.data)

    def markers(t: float) -> list[go.Scatter]:
        now = frame[np.isclose(frame["t"], t)]
        traces = []
        for role, colour, label in (
            ("unmanned", "#1f77b4", "UAV"),
            ("manned", "#d62728", "manned"),
        ):
            sub = now[now["role"] == role]
            traces.append(
                go.Scatter(
                    x=sub["x"],
                    y=sub["y"],
                    mode="markers",
                    name=label,
                    marker={"color": colour, "size": 8 if role == "unmanned" else 10},
                    text=[
                        f"{i} · {z:.0f} m" for i, z in zip(sub["traj_id"], sub["z"], strict=True)
                    ],
                    hoverinfo="text",
                )
            )
        return traces

    for trace in markers(float(shown[0])):
        figure.add_trace(trace)
    moving = list(range(n_static, n_static + 2))
    figure.frames = [go.Frame(data=markers(float(t)), traces=moving, name=f"{t:g}") for t in shown]
    figure.update_layout(
        sliders=[
            {
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "steps": [
                    {
                        "label": f"{t:g}",
                        "method": "animate",
                        "args": [[f"{t:g}"], {"mode": "immediate", "frame": {"duration": 0}}],
                    }
                    for t in shown
                ],
            }
        ],
        xaxis={"title": "east [m]", "scaleanchor": "y"},
        yaxis={"title": "north [m]"},
    )
    return _layout(figure, title, three_d=False)
