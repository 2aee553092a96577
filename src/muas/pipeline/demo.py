"""``muas demo``: the pipeline end to end on small embedded defaults, ending in report.html.

Stages, each writing under the output folder:

1. a real ADS-B sample (bundled) imported into a trajectory table;
2. a small JSBSim maneuver dataset (all five classes) with sample figures;
3. the predictors trained (default preset) and evaluated on held-out
   trajectories: Table 2;
4. collision risk over an encounter: a UAV straight and level and a
   generated S-turning aircraft passing it (dispersion cones, Figures 9, 11);
5. one closed-loop avoidance (Figure 12);
6. a small campaign: Table 3 (both of the paper's methods, three noise levels);
7. a short encounter-model campaign (MIT LL model, σ = 2 m): the DAA table with
   risk ratios of ``vo-mpc-alert`` and ``risk-mpc`` against ``none``, and their
   convergence;
8. report.html, self-contained, with everything above.

A stage whose settings, seed and inputs have not changed since the last run
in the same folder is reused (its key is kept in ``.cache/``), unless
``fresh``. The campaign also resumes run by run.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from muas.control import DEFAULT
from muas.data import TrajectoryTable, read_table
from muas.data.generate import GenerationSettings
from muas.data.windows import DEFAULT_WINDOW
from muas.errors import MuasInputError
from muas.pipeline.cache import StageCache
from muas.pipeline.files import write_text
from muas.pipeline.stages import (
    Progress,
    adsb_stage,
    airspace_stage,
    avoidance_stage,
    campaign_stage,
    daa_stage,
    dataset_stage,
    held_out_intruders,
    models_stage,
    risk_stage,
)
from muas.prediction.pipeline import TrainingPlan
from muas.reporting.demo_page import (
    AirspaceView,
    DaaResults,
    DemoPage,
    PredictionExample,
    demo_report_html,
)
from muas.reporting.tables import table2_markdown, table3_markdown
from muas.risk import Cones, TdcSettings
from muas.safety import NOISE_SIGMA_M
from muas.simulation import (
    NOISE_LEVELS_M,
    CampaignSettings,
    EncounterSampler,
    paired_counts,
    parse_method,
)
from muas.simulation.airspace_campaign import TrafficSpec
from muas.simulation.suites import DEFAULT_ENCOUNTER_MODEL, TrafficSuiteSettings, traffic_suite
from muas.simulation.wiring import SimulationSettings, with_tdc

log = logging.getLogger("muas")
Stage = Callable[[str], None]
STAGES = 9
AIRSPACE_METHODS = ("none", "risk-mpc")
"""The demo's airspace methods (MVP and ORCA need the airspace extra; docs/airspace.md)."""


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs (defaults: about 4 minutes on 2 cores)."""

    out_dir: Path = Path("muas-demo")
    """Where every stage writes."""
    seed: int = 0
    """Seed of every random stage."""
    per_class: int = 6
    """Generated trajectories per maneuver class."""
    epochs: int = 20
    """Training epochs (early stopping may end sooner)."""
    encounters: int = 30
    """Campaign encounters per (noise, method) cell."""
    noise_levels: tuple[float, ...] = NOISE_LEVELS_M
    """Campaign measurement noise σ, metres."""
    methods: tuple[str, ...] = ("mpc", "vo-mpc")
    """The paper's two methods (VO within 75 m); see docs/simulation.md for the variants."""
    daa_encounters: int = 20
    """Encounters per method of the encounter-model (DAA) campaign."""
    daa_noise: float = 2.0
    """Its measurement noise σ, metres."""
    daa_methods: tuple[str, ...] = ("none", "vo-mpc-alert", "risk-mpc")
    """Its methods; ``none`` (the risk ratios' reference) must be among them."""
    trials: int = 1000
    """TDC Monte Carlo trials (paper: 1000)."""
    airspace: TrafficSpec = field(
        default_factory=lambda: TrafficSpec(n_uavs=6, n_manned=3, area_km=4.0, duration_s=180.0)
    )
    """The shared airspace flown by ``none`` and ``risk-mpc`` (docs/airspace.md)."""
    jobs: int = field(default_factory=lambda: max(1, len(os.sched_getaffinity(0))))
    """Campaign worker processes (does not change the result)."""

    def __post_init__(self) -> None:
        if self.encounters < 1:
            raise MuasInputError(f"demo encounters must be >= 1, got {self.encounters}")
        if self.daa_encounters < 1:
            raise MuasInputError(f"demo DAA encounters must be >= 1, got {self.daa_encounters}")
        if not any(parse_method(m).base == "none" for m in self.daa_methods):
            raise MuasInputError(
                "the demo's DAA methods must include none (the risk ratios' reference), "
                f"got {list(self.daa_methods)}"
            )


@dataclass(frozen=True)
class DemoResult:
    """Paths the demo wrote."""

    out_dir: Path
    summary: Path
    report: Path
    reused: tuple[str, ...]
    """Stages taken from an earlier run."""


def run_demo(
    settings: DemoSettings,
    stage: Stage | None = None,
    fresh: bool = False,
    progress: Progress | None = None,
) -> DemoResult:
    """Run every stage (reusing unchanged ones); ``stage`` hears each stage's name."""
    announce = stage or (lambda name: log.info("%s", name))
    out = settings.out_dir
    if fresh and out.exists():
        for name in (".cache", "campaign", "daa", "run", "models", "figures", "airspace"):
            shutil.rmtree(out / name, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    cache = StageCache(out)
    reused: list[str] = []
    lines = ["# muas demo", ""]
    data_dir = out / "report_data"

    def begin(number: int, name: str, record: dict[str, Any] | None) -> bool:
        if record is not None:
            reused.append(name)
        announce(f"{number}/{STAGES} {name}" + (" (reused)" if record is not None else ""))
        return record is None

    # 1. ADS-B ------------------------------------------------------------------------------
    key = cache.key("adsb")
    record = cache.load("adsb", key, [out / "adsb_sample.parquet"])
    if begin(1, "importing a real ADS-B sample", record):
        record = adsb_stage(out)
        cache.store("adsb", key, record)
    assert record is not None
    adsb_lines = list(record["lines"])
    lines += ["## ADS-B import (real OpenSky sample)", "", *[f"- {x}" for x in adsb_lines], ""]

    # 2. dataset ---------------------------------------------------------------------------
    generation = GenerationSettings(per_class=settings.per_class, seed=settings.seed)
    key = cache.key("dataset", asdict(generation))
    record = cache.load("dataset", key, [out / "maneuvers.parquet"])
    if begin(2, "generating a JSBSim maneuver dataset", record):
        dataset, record = dataset_stage(out, generation, settings.seed)
        cache.store("dataset", key, record)
    else:
        dataset = read_table(out / "maneuvers.parquet")
    assert record is not None
    dataset_key = key
    lines += ["## Dataset", "", *[f"- {x}" for x in record["lines"]], ""]

    # 3. predictors and Table 2 ------------------------------------------------------------
    plan = TrainingPlan(epochs=settings.epochs, seed=settings.seed)
    key = cache.key("models", dataset_key, asdict(plan))
    outputs = [out / "models", out / "table2.csv", data_dir / "prediction.npz"]
    record = cache.load("models", key, outputs)
    if begin(3, "training and evaluating the predictors (Table 2)", record):
        record = models_stage(out, dataset, plan)
        cache.store("models", key, record)
    models_key = key
    table2_frame = pd.read_csv(out / "table2.csv")
    lines += [table2_markdown(table2_frame), ""]

    # Intruders of the closed-loop stages come from the test split only: never from the
    # trajectories the in-loop predictor trained or was validated on (SPEC §9).
    intruders = held_out_intruders(dataset, out / "models")

    # 4. risk over one encounter -------------------------------------------------------------
    tdc = TdcSettings(rule="time-aligned", trials=settings.trials)
    key = cache.key("risk", models_key, asdict(tdc))
    record = cache.load("risk", key, [out / "risk.csv", data_dir / "cones.npz"])
    if begin(4, "estimating collision risk over an encounter (cones)", record):
        record = risk_stage(out, dataset, settings.seed, tdc)
        cache.store("risk", key, record)
    assert record is not None
    lines += [
        "## Collision risk (TDC, time-aligned rule, EKF-LSTM forecasts)",
        "",
        f"- closest approach {record['closest_m']:.0f} m at {record['closest_s']:g} s",
        f"- first alert at {record['first_alert_s']:g} s"
        if record["first_alert_s"] is not None
        else "- no alert",
        "",
    ]

    # 5. one closed-loop avoidance ----------------------------------------------------------
    simulation = with_tdc(SimulationSettings(), trials=settings.trials)
    key = cache.key(
        "avoidance", models_key, dataset_key, "test-split", asdict(simulation), settings.seed
    )
    record = cache.load("avoidance", key, [out / "run" / "trajectory.parquet"])
    if begin(5, "flying one encounter closed-loop (VO-MPC)", record):
        record = avoidance_stage(out, intruders, settings.seed, simulation)
        cache.store("avoidance", key, record)
    assert record is not None
    avoidance = record
    lines += [
        f"## Closed-loop avoidance (one encounter, σ = {NOISE_SIGMA_M:g} m)",
        "",
        f"- {avoidance['method']}: minimum 3-D separation {avoidance['min_distance_3d_m']:.1f} m "
        f"(unmitigated {avoidance['unmitigated_m']:.1f} m)",
        "",
    ]

    table3_runs = settings.encounters * len(settings.noise_levels) * len(settings.methods)
    total_runs = table3_runs + settings.daa_encounters * len(settings.daa_methods)

    def report(offset: int) -> Progress | None:
        """Both campaigns on one count: ``progress(done, total_runs)``."""
        if progress is None:
            return None
        sink = progress
        return lambda done, _total: sink(offset + done, total_runs)

    # 6. campaign: Table 3 ----------------------------------------------------------------------
    campaign = CampaignSettings(
        encounters=settings.encounters,
        noise_levels=settings.noise_levels,
        methods=settings.methods,
        seed=settings.seed,
        model_dir=str((out / "models").resolve()),
        simulation=simulation,
    )
    key = cache.key(
        "campaign",
        models_key,
        dataset_key,
        "test-split",
        campaign.fingerprint(),
        settings.encounters,
    )
    campaign_dir = out / "campaign"
    record = cache.load("campaign", key, [campaign_dir / "table3.csv"])
    if begin(6, f"running a campaign: {settings.encounters} encounters per cell (Table 3)", record):
        # The campaign resumes run by run; only other settings (not more encounters)
        # make it start again.
        started = cache.key(
            "campaign", models_key, dataset_key, "test-split", campaign.fingerprint()
        )
        record = campaign_stage(
            campaign_dir, campaign, intruders, cache, started, settings.jobs, report(0)
        )
        cache.store("campaign", key, record)
    runs = pd.read_parquet(campaign_dir / "runs.parquet")
    table = pd.read_csv(campaign_dir / "table3.csv")
    paired = paired_counts(runs)
    lines += [table3_markdown(table, paired), ""]

    # 7. encounter-model campaign: the DAA table --------------------------------------------
    suite = traffic_suite("encounter-model")
    daa_campaign = CampaignSettings(
        encounters=settings.daa_encounters,
        noise_levels=(settings.daa_noise,),
        methods=settings.daa_methods,
        seed=settings.seed,
        model_dir=str((out / "models").resolve()),
        simulation=simulation,
        suite=suite,
        risk_ratios=True,
    )
    key = cache.key("daa", models_key, daa_campaign.fingerprint(), settings.daa_encounters)
    daa_dir = out / "daa"
    record = cache.load("daa", key, [daa_dir / "daa.csv", daa_dir / "daa_convergence.csv"])
    title = (
        f"running an encounter-model campaign: {settings.daa_encounters} encounters per "
        "method (DAA)"
    )
    if begin(7, title, record):
        started = cache.key("daa", models_key, daa_campaign.fingerprint())
        record = daa_stage(
            daa_dir, daa_campaign, cache, started, settings.jobs, report(table3_runs)
        )
        cache.store("daa", key, record)
    daa = DaaResults(
        table=pd.read_csv(daa_dir / "daa.csv"),
        convergence=pd.read_csv(daa_dir / "daa_convergence.csv"),
        encounters=settings.daa_encounters,
        suite=suite,
    )
    lines += [*daa_summary(daa), ""]

    # 8. shared airspace ---------------------------------------------------------------------
    spec = settings.airspace
    airspace_dir = out / "airspace"
    key = cache.key("airspace", asdict(spec), settings.seed, settings.trials)
    record = cache.load(
        "airspace",
        key,
        [airspace_dir / "airspace.csv", airspace_dir / "trajectories-risk-mpc.parquet"],
    )
    airspace_title = (
        f"{spec.n_uavs} UAVs and {spec.n_manned} manned aircraft (MIT LL encounter model "
        f"{spec.model}) in {spec.area_km:g} km × {spec.area_km:g} km for {spec.duration_s:g} s"
    )
    if begin(8, f"flying a shared airspace: {airspace_title}", record):
        record = airspace_stage(
            airspace_dir, spec, AIRSPACE_METHODS, settings.seed, settings.trials
        )
        cache.store("airspace", key, record)
    airspace_table = pd.read_csv(airspace_dir / "airspace.csv")
    airspace = AirspaceView(
        table=airspace_table,
        trajectories=read_table(airspace_dir / "trajectories-risk-mpc.parquet").frame,
        title=airspace_title[0].upper() + airspace_title[1:],
    )
    lines += ["## Shared airspace", "", f"- {airspace_title}"]
    for row in airspace_table.to_dict("records"):
        lines.append(
            f"- {row['method']}: NMAC with manned {int(row['nmac_manned'])}, between UAVs "
            f"{int(row['nmac_uav'])}, collisions "
            f"{int(row['collisions_manned']) + int(row['collisions_uav'])}, alerts "
            f"{row['alerts_per_fh']:.1f} per flight hour"
        )
    lines.append("")

    # 9. report ---------------------------------------------------------------------------------
    announce(f"9/{STAGES} writing report.html")
    page = demo_page(
        out,
        settings,
        dataset,
        table2_frame,
        table,
        paired,
        adsb_lines,
        avoidance,
        tdc,
        simulation,
        daa,
        airspace,
    )
    report_path = write_text(out / "report.html", demo_report_html(page))
    summary = write_text(out / "summary.md", "\n".join(lines) + "\n")
    return DemoResult(out_dir=out, summary=summary, report=report_path, reused=tuple(reused))


def _pct(value: float, lo: float, hi: float, digits: int = 1) -> str:
    if not np.isfinite(value):
        return "–"
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def daa_summary(daa: DaaResults) -> list[str]:
    """summary.md's DAA lines: one per (noise, method) of daa.csv."""
    suite: TrafficSuiteSettings = daa.suite
    lines = [
        f"## Detect and avoid (encounter-model suite, model {suite.model}, "
        f"{daa.encounters} encounters per method: a small sample)",
        "",
        "Rates in % with Clopper–Pearson 95 % intervals; risk ratios (RR) against `none` over "
        "the same encounters with paired-bootstrap 95 % intervals (daa/daa.md).",
        "",
    ]
    for r in daa.table.to_dict("records"):
        ratios = "".join(
            f", RR {label} "
            + _pct(r[f"risk_ratio_{key}"], r[f"risk_ratio_{key}_lo"], r[f"risk_ratio_{key}_hi"], 2)
            for key, label in (("nmac", "NMAC"), ("lowc", "LoWC"))
            if str(r["method"]).partition(":")[0] != "none"
        )
        lines.append(
            f"- σ = {r['noise']:g} m, {r['method']} (n = {r['n']}): "
            f"NMAC {_pct(r['nmac_pct'], r['nmac_lo_pct'], r['nmac_hi_pct'])} %, "
            f"LoWC {_pct(r['lowc_pct'], r['lowc_lo_pct'], r['lowc_hi_pct'])} %{ratios}, "
            f"alert {r['alert_pct']:.0f} %, nuisance alert {r['nuisance_alert_pct']:.0f} % "
            f"(of {r['nuisance_n']}), median alert lead {r['median_alert_lead_s']:.1f} s, "
            f"mean max deviation {r['mean_deviation_m']:.1f} m"
        )
    return lines


def demo_page(
    out: Path,
    settings: DemoSettings,
    dataset: TrajectoryTable,
    table2_frame: pd.DataFrame,
    table: pd.DataFrame,
    paired: pd.DataFrame,
    adsb_lines: list[str],
    avoidance: dict[str, Any],
    tdc: TdcSettings,
    simulation: SimulationSettings,
    daa: DaaResults | None = None,
    airspace: AirspaceView | None = None,
) -> DemoPage:
    """The page's content, read back from the stages' files under ``out``."""
    examples = np.load(out / "report_data" / "prediction.npz")
    predictions = {
        label: PredictionExample(
            examples[f"{label}|history"],
            examples[f"{label}|truth"],
            {
                k.split("|")[2]: examples[k]
                for k in examples.files
                if k.startswith(f"{label}|model|")
            },
        )
        for label in sorted({k.split("|")[0] for k in examples.files})
    }
    cones_data = np.load(out / "report_data" / "cones.npz")
    cones = {
        label: (
            Cones(
                *(
                    cones_data[f"{label}|{name}"]
                    for name in ("vertex", "axis", "length", "radius", "basis")
                )
            ),
            cones_data[f"{label}|path"],
        )
        for label in ("UAV", "intruder")
    }
    track = read_table(out / "run" / "trajectory.parquet").frame
    t = track.loc[track["traj_id"] == "uav", "t"].to_numpy()
    nominal = EncounterSampler(dataset=dataset).draw(0, settings.seed).nominal.states(t)[:, :3]
    return DemoPage(
        dataset=dataset,
        adsb_lines=adsb_lines,
        table2=table2_frame,
        predictions=predictions,
        history_s=DEFAULT_WINDOW.history * DEFAULT_WINDOW.step_s,
        horizon_s=DEFAULT_WINDOW.horizon * DEFAULT_WINDOW.step_s,
        cones=cones,
        cones_t_s=float(cones_data["t"][0]),
        risk=pd.read_csv(out / "risk.csv"),
        alert_threshold=tdc.alert_threshold,
        track=track,
        nominal=nominal,
        avoidance_title=avoidance["title"],
        collision_distance_m=simulation.collision_distance_m,
        encounters=settings.encounters,
        table3=table,
        paired=paired,
        settings=report_settings(settings, tdc, simulation),
        pngs=sorted(str(p.relative_to(out)) for p in (out / "figures").glob("*.png")),
        daa=daa,
        airspace=airspace,
    )


def report_settings(
    settings: DemoSettings, tdc: TdcSettings, simulation: SimulationSettings
) -> dict[str, str]:
    """The settings table that closes the page."""
    generation = GenerationSettings(per_class=settings.per_class, seed=settings.seed)
    avoidance = simulation.avoidance
    return {
        "seed": str(settings.seed),
        "dataset": f"{settings.per_class} trajectories per class (JSBSim "
        f"{', '.join(generation.aircraft)}, {generation.duration_s:g} s at {generation.dt_s:g} s)",
        "training": f"default preset, {settings.epochs} epochs",
        "TDC": f"rule {tdc.rule}, D_s {tdc.separation_m:g} m, threshold {tdc.alert_threshold:g},"
        f" {tdc.trials} trials, k = {tdc.joint_steps}, Tc = {tdc.cone_steps}",
        "UAV (default preset)": f"|a_h| ≤ {DEFAULT.max_accel_horizontal_mps2:g} m/s², "
        f"|a_z| ≤ {DEFAULT.max_accel_vertical_mps2:g} m/s², speed "
        f"{DEFAULT.min_speed_mps:g}–{DEFAULT.max_speed_mps:g} m/s, N = {DEFAULT.horizon}",
        "avoidance": f"d_min {avoidance.d_min_m:g} m, VO radius "
        f"{avoidance.vo_radius_m:g} m, δ {avoidance.delta:g}, "
        f"collision distance {simulation.collision_distance_m:g} m",
        "campaign": f"{settings.encounters} encounters × noise {list(settings.noise_levels)} × "
        f"methods {list(settings.methods)}",
        "DAA campaign": f"suite encounter-model (model {DEFAULT_ENCOUNTER_MODEL}), "
        f"{settings.daa_encounters} encounters × noise [{settings.daa_noise:g}] × "
        f"methods {list(settings.daa_methods)}, well clear suas",
    }
