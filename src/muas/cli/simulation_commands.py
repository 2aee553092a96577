"""``muas simulate`` and ``muas campaign``: closed-loop encounters."""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
from pathlib import Path

import click
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from muas.cli.progress import progress_bar
from muas.control.risk_mpc import VerticalRule
from muas.data import read_table, write_table
from muas.data.io import atomic_directory, atomic_path, check_output_directory
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.priors import check_spread_kind
from muas.prediction.registry import is_learned
from muas.prediction.store import load_bundle
from muas.reporting.figures import avoidance_figure, save_figure
from muas.reporting.tables import table3_markdown
from muas.risk import TdcSettings
from muas.safety import NOISE_SIGMA_M
from muas.simulation import (
    BASE_METHODS,
    NOISE_LEVELS_M,
    CampaignSettings,
    SimulationSettings,
    load_scenario,
    paired_counts,
    parse_method,
    resolve_method,
    run_campaign,
    table3,
)
from muas.simulation import simulate as simulate_run
from muas.simulation.campaign import CHECKPOINT, MARKER, prepare_folder
from muas.simulation.daa import (
    daa_fault_markdown,
    daa_fault_table,
    daa_markdown,
    daa_table,
    risk_ratio_convergence,
    risk_reliability,
)
from muas.simulation.encounters import Encounter
from muas.simulation.faults import FAULT_KINDS, NO_FAULT, FaultSettings
from muas.simulation.methods import Method, in_loop_predictor
from muas.simulation.metrics import WELL_CLEAR_NAMES
from muas.simulation.provenance import DEFAULT_INTRUDER_SEED_OFFSET, check_intruders_unseen
from muas.simulation.run import record_table
from muas.simulation.scenario_file import Scenario
from muas.simulation.sensors import SENSOR_NAMES, sensor_from_name
from muas.simulation.suites import check_suite_name, traffic_suite
from muas.simulation.table3 import TABLE3_COLUMNS
from muas.simulation.wiring import (
    alert_on_threshold,
    nmac_alerting,
    risk_tdc_settings,
    vertical_passes,
    with_tdc,
)

_CAMPAIGN = CampaignSettings()

log = logging.getLogger("muas")

_SPREAD_OPTION = click.option(
    "--spread",
    default="averaged",
    show_default=True,
    help="Spread of an in-loop physical predictor: averaged (the prior RMSE(t) of "
    "generated GA maneuvers), per-window (each forecast's own, fitted on "
    "encounter-model traffic) or per-window-hv (its own horizontal and vertical "
    "spreads); a learned predictor's come from its --model-dir.",
)
"""``--spread``, shared by ``simulate`` and ``campaign``."""

_RISK_VOLUME_OPTION = click.option(
    "--risk-volume",
    type=click.Choice(["sphere", "nmac"]),
    default="sphere",
    show_default=True,
    help="What risk-mpc's alert asks about: sphere (within D_s = 40 m over 19 s, with the "
    "--spread given) or nmac (within the NMAC volume, 500 ft across and ±100 ft high, over "
    "15 s (19 s with --sensor adsb), with each forecast's own horizontal and vertical "
    "spreads: --spread "
    "per-window-hv; docs/evaluation.md). The paper's methods keep the paper's risk.",
)
"""``--risk-volume``, shared by ``simulate`` and ``campaign``."""

_VERTICAL_PASS_OPTION = click.option(
    "--vertical-pass",
    type=click.Choice(["off", "fallback", "cheapest"]),
    default="off",
    show_default=True,
    help="Whether risk-mpc's plan may pass 40 m above or below the intruder instead of "
    "turning aside: off (aside only), fallback (when aside falls short of its separation) "
    "or cheapest (whichever of aside, above and below keeps it at the least cost; never "
    "through the intruder's altitude, never under 15 m). docs/evaluation.md.",
)
"""``--vertical-pass``, shared by ``simulate`` and ``campaign``."""


def _loop_settings(spread: str, risk_volume: str, vertical_pass: str = "off") -> SimulationSettings:
    """The loop's settings from ``--spread``, ``--risk-volume`` and ``--vertical-pass``."""
    kind = check_spread_kind(spread.strip())
    if risk_volume == "sphere":
        settings = SimulationSettings(prior_spread=kind)
    elif kind not in ("averaged", "per-window-hv"):
        raise MuasInputError(
            f"--risk-volume nmac uses the per-window-hv spread; --spread {kind} contradicts it"
        )
    else:
        settings = nmac_alerting()
    rules: dict[str, VerticalRule] = {"fallback": "fallback", "cheapest": "cheapest"}
    if vertical_pass == "off":
        return settings
    return vertical_passes(settings, rules[vertical_pass])


SIMULATE_METHOD = "risk-mpc:blend"
"""``muas simulate``'s method without ``--method`` and ``--model-dir``: the loop measured
best on every suite (with NMAC alerting and vertical passes, below), docs/evaluation.md."""


def simulate_loop(
    method: str | None,
    model_dir: Path | None,
    spread: str | None,
    risk_volume: str | None,
    vertical_pass: str | None,
) -> tuple[Method, SimulationSettings, dict[str, str]]:
    """``muas simulate``'s method and loop settings, each option left out taking the best
    measured choice that fits the ones given: ``risk-mpc:blend`` (``risk-mpc`` with the
    directory's predictor under ``--model-dir``); for ``risk-mpc`` with a physical
    predictor, NMAC alerting with each forecast's own spreads and plans free to pass above
    or below (``cheapest``); else the paper's 40 m sphere with the averaged spread and no
    vertical pass. (``muas campaign`` keeps those as its defaults: its risk settings reach
    every method's rows, and Table 3 is the paper's reading.) Returns the resolved method,
    the settings and the choices made, by option name.

    Raises:
        MuasInputError: ``--risk-volume nmac`` or a vertical pass for a method other than
            ``risk-mpc``, or ``nmac`` with a spread other than ``per-window-hv``.
    """
    name = method if method is not None else ("risk-mpc" if model_dir else SIMULATE_METHOD)
    parsed = resolve_method(parse_method(name), model_dir)
    spread = None if spread is None else check_spread_kind(spread.strip())
    if parsed.controller != "risk-mpc":
        # One method here (a campaign flies several, and keeps these for risk-mpc's rows).
        if risk_volume == "nmac":
            raise MuasInputError(
                f"--risk-volume nmac is risk-mpc's alert; {parsed.name} keeps the paper's risk"
            )
        if vertical_pass not in (None, "off"):
            raise MuasInputError(
                f"--vertical-pass {vertical_pass} is risk-mpc's plan; {parsed.name} has none"
            )
    if risk_volume == "nmac" and spread not in (None, "per-window-hv"):
        raise MuasInputError(
            f"--risk-volume nmac uses the per-window-hv spread; --spread {spread} contradicts it"
        )
    physical = parsed.predictor is not None and not is_learned(parsed.predictor)
    nmac_fits = parsed.controller == "risk-mpc" and physical and spread in (None, "per-window-hv")
    volume = risk_volume or ("nmac" if nmac_fits else "sphere")
    chosen_spread = spread or ("per-window-hv" if volume == "nmac" else "averaged")
    vertical = vertical_pass or ("cheapest" if volume == "nmac" else "off")
    settings = _loop_settings(chosen_spread, volume, vertical)
    choices = {"risk_volume": volume, "spread": settings.prior_spread, "vertical_pass": vertical}
    return parsed, settings, choices


def default_scenario() -> Scenario:
    """SPEC §7's example: a head-on at 70 m/s closing, 5 m miss, 40 s, the default σ."""
    t = np.arange(401)[:, None] * 0.1
    intruder = np.array([1500.0, 5.0, 300.0]) + t * np.array([-50.0, 0.0, 0.0])
    own = (np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]))
    return Scenario(Encounter("head-on", *own, intruder, 0.1), noise_sigma_m=NOISE_SIGMA_M, seed=0)


@click.command("simulate")
@click.option(
    "--scenario",
    type=click.Path(path_type=Path),
    default=None,
    help="Encounter TOML file (SPEC §7); default: a head-on at 70 m/s closing.",
)
@click.option(
    "--method",
    default=None,
    help=f"One of {', '.join(BASE_METHODS)} (vo-mpc is the paper's), optionally :PREDICTOR. "
    f"Default: {SIMULATE_METHOD}, the best measured (risk-mpc with the directory's "
    "predictor under --model-dir); docs/evaluation.md.",
)
@click.option("--noise", type=float, default=None, help="Measurement σ (m); overrides the file.")
@click.option("--seed", type=int, default=None, help="Noise seed; overrides the file.")
@click.option("--solver", type=click.Choice(["osqp", "ipopt"]), default="osqp", show_default=True)
@click.option("--model-dir", type=click.Path(path_type=Path), default=None, help="From muas train.")
@click.option(
    "--sensor",
    default="white",
    show_default=True,
    help=f"How the intruder is seen: {', '.join(SENSOR_NAMES)} (as in muas campaign).",
)
@click.option(
    "--faults",
    is_flag=True,
    help="Draw at most one fault as a campaign run does (probability 0.75, any kind).",
)
@click.option(
    "--fault",
    "fault_kind",
    default=None,
    help=f"Inject one fault of this kind ({', '.join(FAULT_KINDS)}): start and duration "
    "drawn as in campaigns from the seed.",
)
@click.option(
    "--spread",
    default=None,
    help="As in muas campaign (averaged, per-window, per-window-hv). Default: per-window-hv "
    "with the NMAC risk volume, else averaged.",
)
@click.option(
    "--risk-volume",
    type=click.Choice(["sphere", "nmac"]),
    default=None,
    help="As in muas campaign (risk-mpc only). Default: nmac for risk-mpc with a physical "
    "predictor and --spread per-window-hv or none given (the best measured), else sphere.",
)
@click.option(
    "--vertical-pass",
    type=click.Choice(["off", "fallback", "cheapest"]),
    default=None,
    help="As in muas campaign (risk-mpc only). Default: cheapest with the NMAC risk volume "
    "(the best measured), else off.",
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Run folder.")
def simulate(
    scenario: Path | None,
    method: str | None,
    noise: float | None,
    seed: int | None,
    solver: str,
    model_dir: Path | None,
    sensor: str,
    faults: bool,
    fault_kind: str | None,
    spread: str | None,
    risk_volume: str | None,
    vertical_pass: str | None,
    out: Path,
) -> None:
    """Fly one encounter closed-loop and draw the avoidance (like the paper's Figure 12).

    Writes metrics.json, trajectory.parquet (both aircraft with the per-step
    risk and mode) and avoidance.png.

    \b
    Example:
      muas simulate --scenario head-on.toml --method vo-mpc-alert --noise 2 --out run/
      muas simulate --sensor adsb --fault track-lost --seed 3 --out lost/
    """
    sensor_settings = sensor_from_name(sensor.strip())
    fault_settings = simulate_faults(faults, fault_kind)
    parsed, settings, choices = simulate_loop(method, model_dir, spread, risk_volume, vertical_pass)
    chosen = default_scenario() if scenario is None else load_scenario(scenario)
    sigma = chosen.noise_sigma_m if noise is None else noise
    if not (math.isfinite(sigma) and 0 <= sigma <= 100):
        raise MuasInputError(f"--noise must be in [0, 100] m, got {sigma}")
    run_seed = chosen.seed if seed is None else seed
    predictor = in_loop_predictor(parsed, model_dir, settings.prior_spread)
    # After every option is checked: it makes OUT's parent folders.
    check_output_directory(out, "metrics.json")
    record = simulate_run(
        chosen.encounter,
        parsed,
        predictor,
        sigma,
        run_seed,
        settings,
        solver,
        sensor=sensor_settings,
        faults=fault_settings,
    )
    metrics = {
        "scenario": str(scenario) if scenario else "default head-on",
        "method": parsed.name,
        "predictor": predictor.name,
        **choices,
        "solver": solver,
        "noise_sigma_m": sigma,
        "seed": run_seed,
        "sensor": sensor_settings.name,
        "collision_distance_m": settings.collision_distance_m,
        "d_min_m": settings.avoidance.d_min_m,
        "separation_threshold_m": risk_tdc_settings(parsed, settings).separation_m,
        "unmitigated_miss_m": chosen.encounter.unmitigated_miss()[1],
        **record.metrics,
    }
    with atomic_directory(out, "metrics.json") as tmp:
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        write_table(record_table(record), tmp / "trajectory.parquet")
        figure = avoidance_figure(
            record.t,
            record.own[:, :3],
            record.intruder,
            record.nominal,
            np.array([m == "avoid" for m in record.mode]),
            record.p_total,
            alert_on_threshold(parsed, settings),
            settings.collision_distance_m,
            f"{parsed.name} · σ = {sigma:g} m · min 3-D separation "
            f"{record.metrics['min_distance_3d_m']:.1f} m",
        )
        save_figure(figure, tmp / "avoidance.png")
    verdict = "resolved" if record.metrics["success"] else "NOT resolved"
    fault = record.metrics.get("fault")
    injected = ""
    if fault not in (None, NO_FAULT):
        start, end = record.metrics["fault_start_s"], record.metrics["fault_end_s"]
        injected = f", fault {fault} {start:.1f}–{end:.1f} s"
    click.echo(
        f"{verdict}: min separation {record.metrics['min_distance_3d_m']:.1f} m (3-D), "
        f"alert at {record.metrics['alert_time_s']} s, {record.metrics['fallbacks']} fallbacks"
        f"{injected}; wrote {out}"
    )


def simulate_faults(faults: bool, kind: str | None) -> FaultSettings | None:
    """``--faults`` (a campaign's draw) or ``--fault KIND`` (one of that kind, surely)."""
    if kind is None:
        return FaultSettings() if faults else None
    if faults:
        raise MuasInputError("give --faults or --fault KIND, not both")
    name = kind.strip()
    if name not in FAULT_KINDS:
        raise MuasInputError(f"unknown --fault {name!r} (choose from {', '.join(FAULT_KINDS)})")
    return FaultSettings(probability=1.0, kinds=(name,))


def _floats(text: str, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as error:
        raise MuasInputError(f"{what} must be comma-separated numbers, got {text!r}") from error


def convergence_figure(convergence: pd.DataFrame) -> Figure:
    """Each risk ratio against the number of encounters, with its 95 % interval."""
    figure = Figure(figsize=(7.0, 3.6))
    events = [e for e in ("nmac", "lowc") if (convergence["event"] == e).any()] or ["nmac"]
    for k, event in enumerate(events):
        axes = figure.add_subplot(1, len(events), k + 1)
        part = convergence[convergence["event"] == event]
        for (noise, method), line in part.groupby(["noise", "method"], sort=False):
            finite = line[np.isfinite(line["ratio"])]
            label = f"{method} σ={noise:g}"
            axes.plot(finite["encounters"], finite["ratio"], marker=".", label=label)
            upper = np.minimum(finite["hi"].to_numpy(dtype=float), 10.0)
            axes.fill_between(finite["encounters"], finite["lo"], upper, alpha=0.2)
        axes.axhline(1.0, color="grey", linewidth=0.8)
        axes.set_xlabel("encounters")
        axes.set_ylabel(f"risk ratio ({'NMAC' if event == 'nmac' else 'LoWC'})")
        axes.set_ylim(bottom=0.0)
        if len(part):
            axes.legend(fontsize=7)
    figure.tight_layout()
    return figure


def write_campaign_outputs(
    runs: pd.DataFrame,
    out: Path,
    settings: CampaignSettings | None = None,
    notes: tuple[str, ...] = (),
) -> pd.DataFrame:
    """table3.csv, table3.md, runs.parquet and the DAA files (daa.csv, daa.md,
    daa_reliability.csv, daa_convergence.csv and .png; with faults daa_faults.csv),
    each written atomically.

    The DAA tables are computed first, so that a campaign whose risk ratios cannot be
    computed writes nothing but its checkpoint."""
    settings = settings or CampaignSettings()
    daa = daa_table(runs, settings.well_clear, require_none=settings.risk_ratios)
    scores, reliability = risk_reliability(runs, settings.simulation.monitor.tdc.separation_m)
    convergence = risk_ratio_convergence(runs, settings.well_clear)
    faults = daa_fault_table(runs, settings.well_clear)
    table = table3(runs)
    paired = paired_counts(runs)
    with atomic_path(out / "table3.csv") as tmp:
        columns = list(TABLE3_COLUMNS) + [c for c in table.columns if c not in TABLE3_COLUMNS]
        table[columns].to_csv(tmp, index=False)
    with atomic_path(out / "table3.md") as tmp:
        tmp.write_text(table3_markdown(table, paired), encoding="utf-8")
    with atomic_path(out / "runs.parquet") as tmp:
        runs.to_parquet(tmp, index=False)
    with atomic_path(out / "daa.csv") as tmp:
        daa.to_csv(tmp, index=False)
    if len(reliability):
        reliability = reliability.merge(scores, on="noise", suffixes=("", "_all"))
    with atomic_path(out / "daa_reliability.csv") as tmp:
        reliability.to_csv(tmp, index=False)
    with atomic_path(out / "daa_convergence.csv") as tmp:
        convergence.to_csv(tmp, index=False)
    save_figure(convergence_figure(convergence), out / "daa_convergence.png")
    if settings.faults is not None:
        with atomic_path(out / "daa_faults.csv") as tmp:
            faults.to_csv(tmp, index=False)
    with atomic_path(out / "daa.md") as tmp:
        tmp.write_text(
            daa_markdown(daa, scores, reliability, settings.suite_name, notes)
            + daa_fault_markdown(faults),
            encoding="utf-8",
        )
    return table


@click.command("campaign")
@click.option(
    "--encounters",
    type=int,
    default=_CAMPAIGN.encounters,
    show_default=True,
    help="Encounters per cell.",
)
@click.option(
    "--noise",
    default=",".join(f"{v:g}" for v in NOISE_LEVELS_M),
    show_default=True,
    help="Noise levels σ (m).",
)
@click.option(
    "--methods", default=",".join(_CAMPAIGN.methods), show_default=True, help="Methods (SPEC §8)."
)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Report folder.")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("--address", default=None, help="Ray cluster address (default: start a local one).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    default=None,
    help="Intruder trajectories (default: generate a small JSBSim set into OUT).",
)
@click.option("--model-dir", type=click.Path(path_type=Path), default=None, help="From muas train.")
@click.option("--solver", type=click.Choice(["osqp", "ipopt"]), default="osqp", show_default=True)
@click.option(
    "--trials",
    type=int,
    default=TdcSettings().trials,
    show_default=True,
    help="TDC Monte Carlo trials.",
)
@click.option(
    "--suite",
    default="default",
    show_default=True,
    help="Encounters: default (Table 3's), encounter-model or nuisance (SPEC §9).",
)
@click.option(
    "--encounter-model",
    default=None,
    help="Intruder model of the encounter-model and nuisance suites: a shipped name or a "
    "file (default fwse-1200exclude).",
)
@click.option(
    "--well-clear",
    default="suas",
    show_default=True,
    help=f"Loss-of-well-clear definition of daa.csv: {', '.join(WELL_CLEAR_NAMES)}.",
)
@click.option(
    "--risk-ratios/--no-risk-ratios",
    default=None,
    help="Fly none and report risk ratios against it (default: on for the encounter-model "
    "and nuisance suites, off for the default suite).",
)
@click.option(
    "--training-data",
    type=click.Path(path_type=Path),
    default=None,
    help="The table --model-dir was trained on: intruders from --data are checked against "
    "its train/val trajectories by content.",
)
@click.option(
    "--sensor",
    default="white",
    show_default=True,
    help=f"How the intruder is seen: {', '.join(SENSOR_NAMES)} (white: the paper's N(0, σ²) at "
    "10 Hz; adsb: 1 Hz reports, 0.5–1.5 s latency, dropouts, NACp 8 correlated error). The "
    "UAV's navigation stays white at σ.",
)
@click.option(
    "--faults",
    is_flag=True,
    help="Draw at most one fault per run (track lost, outliers, frozen or NaN reports, a "
    "failing solver or predictor) and write daa_faults.csv.",
)
@_SPREAD_OPTION
@_RISK_VOLUME_OPTION
@_VERTICAL_PASS_OPTION
@click.option("--fresh", is_flag=True, help="Discard finished runs in OUT and start again.")
def campaign(
    encounters: int,
    noise: str,
    methods: str,
    out: Path,
    executor: str,
    jobs: int | None,
    address: str | None,
    seed: int,
    data: Path | None,
    model_dir: Path | None,
    solver: str,
    trials: int,
    suite: str,
    encounter_model: str | None,
    well_clear: str,
    risk_ratios: bool | None,
    training_data: Path | None,
    sensor: str,
    faults: bool,
    spread: str,
    risk_volume: str,
    vertical_pass: str,
    fresh: bool,
) -> None:
    """Run many randomised encounters per (noise, method) cell: Table 3 and the DAA table.

    Runs are checkpointed as they finish; the same command on the same OUT
    resumes without redoing finished runs. Writes table3.csv, table3.md,
    runs.parquet (one row per run, with its geometry and metrics), daa.csv,
    daa.md, daa_reliability.csv and daa_convergence.csv / .png (SPEC §9).

    \b
    Example:
      muas campaign --encounters 200 --noise 0.5,1,2 --methods mpc,vo-mpc,vo-mpc-alert \\
          --out table3/ --jobs 2
      muas campaign --suite encounter-model --encounters 100 --noise 2 \\
          --methods none,mpc,vo-mpc-alert --out daa/
      muas campaign --suite encounter-model --sensor adsb --faults --encounters 100 \\
          --noise 2 --methods none,vo-mpc-alert --out faults/
    """
    check_output_directory(out, MARKER)
    if jobs is not None and jobs < 1:
        raise MuasInputError(f"--jobs must be >= 1, got {jobs}")
    suite_name = check_suite_name(suite.strip())
    sensor_settings = sensor_from_name(sensor.strip())
    if well_clear not in WELL_CLEAR_NAMES:
        raise MuasInputError(
            f"unknown --well-clear {well_clear!r} (choose from {', '.join(WELL_CLEAR_NAMES)})"
        )
    if suite_name == "default":
        if encounter_model is not None:
            raise MuasInputError(
                "--encounter-model is for --suite encounter-model or nuisance; "
                "the default suite does not use it"
            )
        suite_settings = _CAMPAIGN.suite
    else:
        if data is not None:
            raise MuasInputError(
                f"--data gives the default suite's intruders; --suite {suite_name} draws them "
                "from --encounter-model"
            )
        suite_settings = traffic_suite(suite_name, encounter_model)
    asked = suite_name != "default" if risk_ratios is None else risk_ratios
    method_list = tuple(m.strip() for m in methods.split(",") if m.strip())
    notes: list[str] = []
    if asked and method_list and not any(parse_method(m).base == "none" for m in method_list):
        method_list = ("none", *method_list)
        notes.append("`none` was added to the methods: risk ratios are over its runs")
        click.echo("added none to the methods: risk ratios need its runs")
    simulation = with_tdc(_loop_settings(spread, risk_volume, vertical_pass), trials=trials)
    settings = CampaignSettings(
        encounters=encounters,
        noise_levels=_floats(noise, "--noise"),
        methods=method_list,
        seed=seed,
        solver=solver,
        model_dir=None if model_dir is None else str(model_dir.resolve()),
        simulation=simulation,
        suite=suite_settings,
        well_clear=well_clear,
        risk_ratios=asked,
        sensor=sensor_settings,
        faults=FaultSettings() if faults else None,
    )
    if model_dir is not None:
        bundle = load_bundle(model_dir)  # a bad --model-dir fails now, with its message
        if simulation.prior_spread != "averaged":
            # Every run would fail on a directory without per-window spreads: say it once.
            for name in method_list:
                learned = resolve_method(parse_method(name), model_dir).predictor
                if learned is not None and is_learned(learned) and learned in bundle.predictors:
                    bundle.predictor(learned, simulation.prior_spread)
    if training_data is not None and model_dir is None:
        raise MuasInputError("--training-data is checked against --model-dir; give both")
    dataset = None
    if suite_name == "default":
        dataset = _intruder_dataset(data, out, seed, write=False, use_cache=not fresh)
        if model_dir is not None:
            training = None if training_data is None else read_table(training_data)
            checked = check_intruders_unseen(dataset, model_dir, training)
            if not checked:
                log.warning(
                    "%s stores trajectory ids only: the intruders could not be checked by "
                    "content against its training data (give --training-data)",
                    model_dir,
                )
    if fresh and (out / MARKER).exists():
        shutil.rmtree(out)
    prepare_folder(settings, out)
    if suite_name == "default" and data is None:
        _intruder_dataset(data, out, seed, write=True, table=dataset)
    workers = jobs or max(1, len(os.sched_getaffinity(0)))
    total = encounters * len(settings.noise_levels) * len(method_list)
    with progress_bar("campaign", total) as advance:
        seen = [0]

        def progress(done: int, _total: int) -> None:
            advance(done - seen[0])
            seen[0] = done

        runs = run_campaign(settings, out, dataset, executor, workers, address, progress)  # type: ignore[arg-type]
    table = write_campaign_outputs(runs, out, settings, tuple(notes))
    failed = int(runs["error"].notna().sum())
    for row in table.itertuples(index=False):
        click.echo(
            f"σ={row.noise:g} m  {row.method:<16} success {row.success_rate_pct:5.1f} % "
            f"[{row.success_ci_low_pct:.1f}–{row.success_ci_high_pct:.1f}]  "
            f"min distance {row.min_distance_m:6.1f} m  "
            f"mean P_c {row.mean_collision_prob_pct:.2f} %"
            f"  n={row.n}"
        )
    if failed:
        click.echo(f"{failed} run(s) failed with an error; see the error column of runs.parquet")
    click.echo(f"wrote {out / 'table3.md'} and {out / 'daa.md'}")


def _intruder_dataset(
    data: Path | None,
    out: Path,
    seed: int,
    write: bool = True,
    table: TrajectoryTable | None = None,
    use_cache: bool = True,
) -> TrajectoryTable:
    """The default suite's intruder trajectories: ``--data``, else a small JSBSim set
    generated with ``seed + DEFAULT_INTRUDER_SEED_OFFSET`` (never the trajectories of
    ``muas generate --seed SEED``), cached in OUT/intruders.parquet when ``write``."""
    if data is not None:
        return read_table(data)
    cached = out / "intruders.parquet"
    if use_cache and cached.exists():
        return read_table(cached)
    if table is None:
        from muas.data.generate import GenerationSettings, generate_dataset

        log.info("generating intruder trajectories (4 per class)")
        table, _ = generate_dataset(
            GenerationSettings(per_class=4, seed=seed + DEFAULT_INTRUDER_SEED_OFFSET)
        )
    if write:
        out.mkdir(parents=True, exist_ok=True)
        write_table(table, cached)
    return table


__all__ = ["CHECKPOINT", "campaign", "simulate"]
