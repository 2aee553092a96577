"""``muas risk``: collision probability over an encounter of two trajectories."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import get_args

import click
import numpy as np
import pandas as pd

from muas.data import read_table
from muas.data.io import atomic_directory, check_output_directory
from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.registry import DEFAULT_PREFERENCE, PHYSICAL, PREDICTORS, build_predictor
from muas.reporting.figures import cones_figure, probability_figure, save_figure
from muas.risk import TdcEstimator, TdcSettings
from muas.risk.encounter import cones_at, encounter_risk
from muas.risk.tdc import Rule

log = logging.getLogger("muas")


def choose_predictor(model_dir: Path | None, name: str | None) -> Predictor:
    """The model directory's ``name`` (default: the registry's, e.g. ekf-lstm), or a
    physical prior; the risk of an encounter needs one of the two named."""
    if model_dir is None and name is None:
        raise MuasInputError(f"give --model-dir DIR or --predictor {'|'.join(PHYSICAL)}")
    return build_predictor(name, model_dir)


# The estimator's own defaults are the options' defaults (stated once, in TdcSettings).
_TDC = TdcSettings()


@click.command("risk")
@click.option("--data", required=True, type=click.Path(path_type=Path), help="Trajectory table.")
@click.option("--own", "own_id", required=True, help="traj_id of the own aircraft (the UAV).")
@click.option("--intruder", "intruder_id", required=True, help="traj_id of the intruder.")
@click.option("--model-dir", type=click.Path(path_type=Path), default=None, help="From muas train.")
@click.option(
    "--predictor",
    type=click.Choice(PREDICTORS),
    default=None,
    help="Which predictor (physical ones work without --model-dir; default with it: "
    f"{', else '.join(DEFAULT_PREFERENCE)}).",
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Report folder.")
@click.option(
    "--rule",
    type=click.Choice(get_args(Rule)),
    default=_TDC.rule,
    show_default=True,
    help="Conflict rule: the paper's, or same-time pairs.",
)
@click.option(
    "--trials", default=_TDC.trials, show_default=True, type=int, help="Monte Carlo trials."
)
@click.option(
    "--levels", default=_TDC.levels, show_default=True, type=int, help="Points per cone (N)."
)
@click.option(
    "--cone-steps",
    default=_TDC.cone_steps,
    show_default=True,
    type=int,
    help="Cone length Tc, steps.",
)
@click.option(
    "--joint-steps", default=_TDC.joint_steps, show_default=True, type=int, help="k for P_total."
)
@click.option(
    "--separation",
    "separation_m",
    default=_TDC.separation_m,
    show_default=True,
    type=float,
    help="D_s, m.",
)
@click.option(
    "--threshold",
    default=_TDC.alert_threshold,
    show_default=True,
    type=float,
    help="Alert threshold.",
)
@click.option("--seed", default=0, show_default=True, type=int, help="Monte Carlo seed.")
def risk(
    data: Path,
    own_id: str,
    intruder_id: str,
    model_dir: Path | None,
    predictor: str | None,
    out: Path,
    rule: str,
    trials: int,
    levels: int,
    cone_steps: int,
    joint_steps: int,
    separation_m: float,
    threshold: float,
    seed: int,
) -> None:
    """Collision probability of two trajectories over time, with trajectory dispersion cones.

    At every time both aircraft have a full history, each is forecast and the
    TDC estimator gives P_c (cones starting now) and P_total over the next k
    steps; an alert is raised when P_total exceeds the threshold. Writes
    risk.csv (t, p_step, p_total, alert, se_step, se_total, distance_m),
    risk.json (summary), figures/cones.png and figures/probability.png.

    \b
    Example:
      muas risk --data encounter.parquet --own uav --intruder c172 --predictor ctr --out risk/
    """
    check_output_directory(out, "risk.csv")
    settings = TdcSettings(
        trials=trials,
        levels=levels,
        cone_steps=cone_steps,
        joint_steps=joint_steps,
        separation_m=separation_m,
        alert_threshold=threshold,
        rule=rule,  # type: ignore[arg-type]
    )
    model = choose_predictor(model_dir, predictor)
    if model.horizon < settings.steps_needed:
        raise MuasInputError(
            f"the predictor forecasts {model.horizon} steps; cones of {cone_steps} steps over "
            f"{joint_steps} starts need {settings.steps_needed}"
        )
    table = read_table(data)
    rng = np.random.default_rng(seed)
    result = encounter_risk(table, own_id, intruder_id, model, model, TdcEstimator(settings), rng)
    estimate = result.estimate
    frame = pd.DataFrame(
        {
            "t": result.t,
            "p_step": estimate.p_step,
            "p_total": estimate.p_total,
            "alert": estimate.alert.astype(int),
            "se_step": estimate.se_step,
            "se_total": estimate.se_total,
            "distance_m": result.true_distance_m,
        }
    )
    worst = int(np.argmax(estimate.p_total))
    summary = {
        "own": own_id,
        "intruder": intruder_id,
        "predictor": model.name,
        "rule": rule,
        "settings": settings.__dict__,
        "times": len(frame),
        "first_alert_s": float(result.alert_times[0]) if len(result.alert_times) else None,
        "alerts": int(estimate.alert.sum()),
        "max_p_total": float(estimate.p_total.max()),
        "max_p_total_at_s": float(result.t[worst]),
        "min_distance_m": float(result.true_distance_m.min()),
    }
    at_worst = cones_at(result, worst, settings, 200, seed)
    cones = [
        (label, colour, *at_worst[label])
        for label, colour in (("own", "tab:blue"), ("intruder", "tab:red"))
    ]
    with atomic_directory(out, "risk.csv") as tmp:
        frame.to_csv(tmp / "risk.csv", index=False)
        (tmp / "risk.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
        title = f"cones at t = {result.t[worst]:g} s, P_c = {estimate.p_step[worst]:.2f}"
        save_figure(cones_figure(cones, title), tmp / "figures" / "cones.png")
        save_figure(
            probability_figure(
                result.t, estimate.p_step, estimate.p_total, threshold, result.true_distance_m
            ),
            tmp / "figures" / "probability.png",
        )
    first = summary["first_alert_s"]
    click.echo(
        f"{len(frame)} estimates; max P_total {summary['max_p_total']:.3f} at "
        f"{summary['max_p_total_at_s']:g} s; "
        + (f"first alert at {first:g} s" if first is not None else "no alert")
    )
    click.echo(f"wrote {out}")
