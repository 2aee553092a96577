"""Campaigns: many encounters × noise levels × methods, on a process pool or Ray (SPEC §7–8).

Every run is a pure function of its :class:`Task` (the encounter, the method,
the noise level and a seed derived from the campaign seed, the encounter and
the noise level: every method meets the same measurement noise). So the rows
are identical whichever executor and job count. Finished runs are appended
to ``runs.checkpoint.jsonl`` as they arrive; a campaign started again on the
same folder with the same settings runs only what is missing.

The intruder's sensor (``sensor``, default the paper's white noise) and the
faults (``faults``, default none) are campaign settings: every run of the
campaign uses them, and they are part of the fingerprint (left out at their
defaults, so a campaign folder of an earlier version still resumes).
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing
import os
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from muas.data.io import atomic_path, check_output_directory
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError
from muas.prediction.registry import is_learned
from muas.safety.tracking import REPEAT_MOTION_M
from muas.simulation.encounters import Encounter, EncounterSampler, SuiteSettings
from muas.simulation.faults import NO_FAULT, FaultSettings
from muas.simulation.methods import Method, in_loop_predictor, parse_method, resolve_method
from muas.simulation.metrics import WELL_CLEAR_NAMES, WellClear
from muas.simulation.run import simulate, surveillance
from muas.simulation.sensors import Sensor, WhiteSensor
from muas.simulation.suites import TrafficDraw, TrafficSampler, TrafficSuiteSettings
from muas.simulation.wiring import SimulationSettings

log = logging.getLogger(__name__)

Executor = Literal["local", "ray"]
MARKER = "campaign.json"
CHECKPOINT = "runs.checkpoint.jsonl"
NOISE_LEVELS_M = (0.5, 1.0, 2.0)
"""The paper's noise levels σ (m): a campaign's default."""


@dataclass(frozen=True)
class CampaignSettings:
    """A campaign: which cells, how many encounters, where to run."""

    encounters: int = 100
    noise_levels: tuple[float, ...] = NOISE_LEVELS_M
    """σ of the position measurements, metres."""
    methods: tuple[str, ...] = ("mpc", "vo-mpc")
    seed: int = 0
    preset: str = "default"
    solver: str = "osqp"
    model_dir: str | None = None
    """A trained model folder for learned in-loop predictors (and the default predictor)."""
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    suite: SuiteSettings | TrafficSuiteSettings = field(default_factory=SuiteSettings)
    """The encounters: the default suite (:class:`SuiteSettings`) or an encounter-model
    suite (:class:`~muas.simulation.suites.TrafficSuiteSettings`)."""
    well_clear: WellClear = "suas"
    """Which loss-of-well-clear definition the DAA table reports (every run records all)."""
    risk_ratios: bool = False
    """Risk ratios against ``none`` are asked for: a method with base ``none`` must be flown."""
    sensor: Sensor = field(default_factory=WhiteSensor)
    """How the intruder is seen (:mod:`muas.simulation.sensors`): ``WhiteSensor()`` (the
    paper's, σ = the noise level) or ``AdsbSensor()``; the UAV's navigation is white."""
    faults: FaultSettings | None = None
    """Faults drawn per run (:mod:`muas.simulation.faults`); None: no faults."""

    @property
    def suite_name(self) -> str:
        """``default``, ``encounter-model`` or ``nuisance``."""
        return self.suite.name if isinstance(self.suite, TrafficSuiteSettings) else "default"

    def __post_init__(self) -> None:
        if not isinstance(self.encounters, int) or self.encounters < 1:
            raise MuasInputError(f"--encounters must be >= 1, got {self.encounters!r}")
        if not self.noise_levels:
            raise MuasInputError("--noise needs at least one level")
        for sigma in self.noise_levels:
            if not (math.isfinite(sigma) and 0 <= sigma <= 100):
                raise MuasInputError(f"noise levels must be in [0, 100] m, got {sigma}")
        if len(set(self.noise_levels)) != len(self.noise_levels):
            raise MuasInputError("--noise lists a level twice")
        if not self.methods:
            raise MuasInputError("--methods needs at least one method")
        parsed = [parse_method(m) for m in self.methods]
        if len({m.name for m in parsed}) != len(parsed):
            raise MuasInputError("--methods lists a method twice")
        if self.model_dir is None and any(m.predictor and is_learned(m.predictor) for m in parsed):
            raise MuasInputError("a learned in-loop predictor needs --model-dir")
        if self.well_clear not in WELL_CLEAR_NAMES:
            raise MuasInputError(
                f"unknown well-clear definition {self.well_clear!r} "
                f"(choose from {', '.join(WELL_CLEAR_NAMES)})"
            )
        if self.risk_ratios and not any(m.base == "none" for m in parsed):
            raise MuasInputError(
                "risk ratios need runs of the method none over the same encounters: "
                "add none to --methods"
            )

    def fingerprint(self) -> dict[str, Any]:
        """What must match for a resumed campaign to continue this one."""
        data = asdict(self)
        data.pop("encounters")  # more encounters may be added to a finished campaign
        # Settings added after the fingerprint's format was fixed are left out at their
        # defaults: a folder of an earlier version (white sensor, no faults) still resumes.
        if isinstance(self.sensor, WhiteSensor) and self.sensor == WhiteSensor():
            data.pop("sensor")
        if self.faults is None:
            data.pop("faults")
        monitor = data["simulation"]["monitor"]
        if monitor.get("release_horizontal_m") == 0.0:
            monitor.pop("release_horizontal_m")
        for key in ("intruder_sigma_m", "innovation_gate"):
            if monitor.get(key) is None:
                monitor.pop(key, None)
        if self.faults is None and monitor.get("repeat_motion_m") == REPEAT_MOTION_M:
            # Only a frozen-report fault repeats a report: without faults no run changes.
            # With faults it stays, so a faulted folder flown before frozen repeats were set
            # aside (they were fused) does not resume with runs that set them aside.
            monitor.pop("repeat_motion_m")
        if data["simulation"]["risk_mpc"].get("min_margin_m") == 0.0:
            data["simulation"]["risk_mpc"].pop("min_margin_m")
        if data["simulation"]["risk_mpc"].get("replan_shortfall_m", 0) is None:
            data["simulation"]["risk_mpc"].pop("replan_shortfall_m")
        if data["simulation"]["risk_mpc"].get("vertical_pass_m", 0) is None:
            # No pass above or below: its rule and tolerance change nothing (added later).
            for key in (
                "vertical_pass_m",
                "vertical_rule",
                "vertical_shortfall_m",
                "no_crossing_m",
                "min_altitude_m",
            ):
                data["simulation"]["risk_mpc"].pop(key, None)
        if data["simulation"]["risk_mpc"].get("level_when_unknown") is False:
            data["simulation"]["risk_mpc"].pop("level_when_unknown")  # added later, off
        if data["simulation"]["risk_mpc"].get("forecast_memory_s") == 0.0:
            # Added later (on since session 17): a folder flown before it resumes with 0.
            data["simulation"]["risk_mpc"].pop("forecast_memory_s")
        if data["simulation"].get("prior_spread") == "averaged":
            data["simulation"].pop("prior_spread")
        if data["simulation"].get("risk_mpc_separation_m", 0) is None:
            data["simulation"].pop("risk_mpc_separation_m")
        # The conflict volume's height and the discs' vertical scale, at the paper's sphere
        # and round discs (added later; folders flown before them still resume).
        if data["simulation"].get("risk_mpc_vertical_separation_m", 0) is None:
            data["simulation"].pop("risk_mpc_vertical_separation_m")
        if data["simulation"].get("risk_mpc_vertical_volume") == "ellipsoid":
            data["simulation"].pop("risk_mpc_vertical_volume")
        if data["simulation"].get("risk_mpc_joint_steps", 0) is None:
            data["simulation"].pop("risk_mpc_joint_steps")
        surveillance_k = data["simulation"].get("risk_mpc_surveillance_joint_steps", 0)
        white = isinstance(self.sensor, WhiteSensor) and monitor.get("intruder_sigma_m") is None
        if surveillance_k is None or white:
            # Added later; with the white sensor it changes nothing.
            data["simulation"].pop("risk_mpc_surveillance_joint_steps", None)
        if data["simulation"].get("risk_mpc_vertical_spread_scale") == 1.0:
            data["simulation"].pop("risk_mpc_vertical_spread_scale")
        tdc = monitor.get("tdc", {})
        if tdc.get("vertical_separation_m", 0) is None:
            tdc.pop("vertical_separation_m")
        if tdc.get("vertical_spread_scale") == 1.0:
            tdc.pop("vertical_spread_scale")
        if tdc.get("vertical_volume") == "ellipsoid":
            tdc.pop("vertical_volume")
        if isinstance(self.sensor, WhiteSensor) and monitor.get("sensor_error_in_risk"):
            monitor.pop("sensor_error_in_risk")  # no effect with the white sensor
        result: dict[str, Any] = json.loads(json.dumps(data, default=str))
        return result


@dataclass(frozen=True)
class Task:
    """One run of a campaign."""

    encounter: Encounter | TrafficDraw
    """The encounter, or (encounter-model suites) how the worker draws it."""
    index: int
    noise_sigma_m: float
    method: Method
    """Parsed and resolved once per campaign: its in-loop predictor is named."""
    seed: int
    settings: SimulationSettings
    solver: str
    model_dir: str | None
    sensor: Sensor = field(default_factory=WhiteSensor)
    """How the intruder is seen."""
    faults: FaultSettings | None = None
    """Faults drawn per run (None: none)."""

    @property
    def key(self) -> tuple[str, float, str]:
        return (self.encounter.name, self.noise_sigma_m, self.method.name)

    def drawn(self) -> Encounter:
        """The encounter itself (drawn here where the task carries a draw)."""
        if isinstance(self.encounter, TrafficDraw):
            return self.encounter.encounter()
        return self.encounter


def run_seed(seed: int, index: int, noise_sigma_m: float) -> int:
    """The seed of every method's run of encounter ``index`` at a noise level."""
    sequence = np.random.SeedSequence([seed, index, round(noise_sigma_m * 1000)])
    return int(sequence.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def _task_row(task: Task, encounter: Encounter | None = None) -> dict[str, Any]:
    """What identifies a run in its row: the encounter, its geometry, noise, method, seed.

    ``encounter``: the task's, already drawn (else drawn here)."""
    if encounter is None:
        try:
            encounter = task.drawn()
        except Exception:  # the draw itself failed: the row names the run without geometry
            encounter = None
    geometry = {} if encounter is None else encounter.geometry
    return {
        "encounter": task.encounter.name,
        "index": task.index,
        "kind": None if encounter is None else encounter.kind,
        "noise": task.noise_sigma_m,
        "method": task.method.name,
        "predictor": task.method.predictor,
        "seed": task.seed,
        **{f"geometry_{k}": v for k, v in geometry.items()},
    }


def run_task(task: Task) -> dict[str, Any]:
    """Fly one task; any exception becomes a failed row, never a crash."""
    try:
        encounter = task.drawn()
    except Exception as error:  # recorded like a failed run (a draw that cannot place)
        return {**_task_row(task), "error": f"{type(error).__name__}: {error}"}
    row = _task_row(task, encounter)
    try:
        predictor = in_loop_predictor(task.method, task.model_dir, task.settings.prior_spread)
        record = simulate(
            encounter,
            task.method,
            predictor,
            task.noise_sigma_m,
            task.seed,
            task.settings,
            task.solver,
            sensor=task.sensor,
            faults=task.faults,
        )
        row.update(record.metrics)
        row["error"] = None
    except Exception as error:  # recorded, counted and reported; the campaign goes on
        log.debug("run %s failed:\n%s", task.key, traceback.format_exc())
        row["error"] = f"{type(error).__name__}: {error}"
        if task.faults is not None:
            row.update(_planned_fault(task, encounter))
    return row


def _planned_fault(task: Task, encounter: Encounter) -> dict[str, Any]:
    """The fault a failed run had drawn (a failed run still counts in its fault's row)."""
    try:
        fault = surveillance(
            encounter, task.noise_sigma_m, task.seed, task.sensor, task.faults
        ).fault
    except Exception:  # the failure was here: no fault to report
        return {}
    return {
        "fault": NO_FAULT if fault is None else fault.kind,
        "fault_start_s": None if fault is None else fault.start_s,
        "fault_end_s": None if fault is None else fault.end_s,
    }


def make_tasks(settings: CampaignSettings, dataset: TrajectoryTable | None) -> list[Task]:
    """Every run of the campaign, in a fixed order.

    An encounter-model suite's runs carry a :class:`TrafficDraw` (drawn by the worker
    that flies it); the default suite's, the encounter (drawn here from the dataset)."""
    encounters: list[Encounter | TrafficDraw]
    if isinstance(settings.suite, TrafficSuiteSettings):
        # A bad model or layer, or a suite that cannot place an intruder, fails here (one
        # clear error before any run) rather than in every worker.
        TrafficSampler(settings.suite, 0.1, settings.preset).draw(0, settings.seed)
        encounters = [
            TrafficDraw(settings.suite, i, settings.seed, 0.1, settings.preset)
            for i in range(settings.encounters)
        ]
    else:
        sampler = EncounterSampler(0.1, settings.suite, dataset, settings.preset)
        encounters = [sampler.draw(i, settings.seed) for i in range(settings.encounters)]
    methods = [resolve_method(parse_method(m), settings.model_dir) for m in settings.methods]
    return [
        Task(
            encounter,
            i,
            sigma,
            method,
            run_seed(settings.seed, i, sigma),
            settings.simulation,
            settings.solver,
            settings.model_dir,
            settings.sensor,
            settings.faults,
        )
        for i, encounter in enumerate(encounters)
        for sigma in settings.noise_levels
        for method in methods
    ]


# -- executors --------------------------------------------------------------------------

OnRow = Callable[[dict[str, Any]], None]


def _failed_row(task: Task, error: str) -> dict[str, Any]:
    return {**_task_row(task), "error": error}


def run_local(
    tasks: Sequence[Task],
    jobs: int,
    on_row: OnRow,
    function: Callable[[Task], dict[str, Any]] = run_task,
    failed: Callable[[Task, str], dict[str, Any]] | None = None,
) -> None:
    """A process pool; a task whose worker dies is retried once, then recorded as failed
    (``failed``: the row of such a task; default, an encounter run's)."""
    failed_row = failed or _failed_row
    if jobs <= 1:
        for task in tasks:
            on_row(function(task))
        return
    attempts: dict[int, int] = {}
    pending = list(range(len(tasks)))
    # Spawned workers: forking a parent that has run PyTorch (a learned predictor
    # loaded to check --model-dir) deadlocks the children in its thread pools.
    context = multiprocessing.get_context("spawn")
    while pending:
        broken: list[int] = []
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures: dict[Future[dict[str, Any]], int] = {
                pool.submit(function, tasks[i]): i for i in pending
            }
            remaining = set(futures)
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for future in done:
                    i = futures[future]
                    try:
                        on_row(future.result())
                    except BrokenProcessPool:
                        broken.append(i)
        pending = []
        for i in broken:
            attempts[i] = attempts.get(i, 0) + 1
            if attempts[i] >= 2:
                on_row(failed_row(tasks[i], "worker died twice"))
            else:
                pending.append(i)
        if broken:
            log.warning("a worker died; retrying %d run(s)", len(pending))


def run_ray(
    tasks: Sequence[Task],
    jobs: int,
    address: str | None,
    on_row: OnRow,
    function: Callable[[Task], dict[str, Any]] = run_task,
    failed: Callable[[Task, str], dict[str, Any]] | None = None,
) -> None:
    """Ray tasks (a running cluster at ``address``, else a local one with ``jobs`` CPUs).

    Ray retries a task once when its worker dies (``max_retries=1``); ``function`` and
    ``failed`` as in :func:`run_local`.
    """
    failed_row = failed or _failed_row
    try:
        import ray
    except ImportError as error:  # an optional dependency
        raise MuasInputError("--executor ray needs Ray: pip install 'muas[cluster]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "logging_level": logging.WARNING,
        }
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=max(jobs, 1), **kwargs)
    try:
        remote = ray.remote(max_retries=1, retry_exceptions=False)(function)
        refs = {remote.remote(task): task for task in tasks}
        remaining = list(refs)
        while remaining:
            done, remaining = ray.wait(remaining, num_returns=1)
            for ref in done:
                try:
                    on_row(ray.get(ref))
                except ray.exceptions.RayError as error:
                    on_row(failed_row(refs[ref], f"worker died twice: {type(error).__name__}"))
    finally:
        if started_here:
            ray.shutdown()


# -- the campaign ---------------------------------------------------------------------------


def _read_checkpoint(path: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    if not path.exists():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by an interruption: that run is redone
    return rows


def prepare_folder(settings: CampaignSettings, out: Path) -> None:
    """Claim ``out`` for this campaign (``campaign.json``), or check that it already is."""
    check_output_directory(out, MARKER)
    marker = out / MARKER
    if marker.exists():
        previous = json.loads(marker.read_text(encoding="utf-8"))
        if previous.get("settings") != settings.fingerprint():
            raise MuasInputError(
                f"{out} holds a campaign with other settings; give a new --out or --fresh"
            )
        return
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(marker) as tmp:
        tmp.write_text(json.dumps({"settings": settings.fingerprint()}, indent=2))


def run_campaign(
    settings: CampaignSettings,
    out: Path,
    dataset: TrajectoryTable | None = None,
    executor: Executor = "local",
    jobs: int = 1,
    address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """Run (or resume) a campaign into ``out``; returns one row per run, in task order."""
    out = Path(out)
    prepare_folder(settings, out)
    tasks = make_tasks(settings, dataset)
    checkpoint = out / CHECKPOINT
    wanted = {task.key for task in tasks}
    done: dict[tuple[str, float, str], dict[str, Any]] = {}
    for row in _read_checkpoint(checkpoint):
        key = (row["encounter"], float(row["noise"]), row["method"])
        if key in wanted:
            done[key] = row
    todo = [task for task in tasks if task.key not in done]
    log.info("campaign: %d runs, %d already done", len(tasks), len(tasks) - len(todo))
    count = [len(tasks) - len(todo)]
    with checkpoint.open("a", encoding="utf-8") as sink:

        def on_row(row: dict[str, Any]) -> None:
            sink.write(json.dumps(row, default=_json_default) + "\n")
            sink.flush()
            os.fsync(sink.fileno())
            done[(row["encounter"], float(row["noise"]), row["method"])] = row
            count[0] += 1
            if progress is not None:
                progress(count[0], len(tasks))

        if executor == "ray":
            run_ray(todo, jobs, address, on_row)
        elif executor == "local":
            run_local(todo, jobs, on_row)
        else:
            raise MuasInputError(f"unknown executor {executor!r} (local, ray)")
    rows = [done[task.key] for task in tasks]
    return pd.DataFrame(rows)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to the checkpoint")
