"""Encounter suites of the DAA evaluation (SPEC §9): ``encounter-model`` and ``nuisance``.

The intruder is a track of an MIT Lincoln Laboratory uncorrelated encounter
model (:mod:`muas.data.encounter_model`, conditioned on an altitude layer, the
lowest by default), placed as DAA validation places it: rotated about the
vertical and moved so that, if the UAV flies its nominal path unmitigated, the
horizontal closest approach happens at a drawn time ``t_cpa`` with a drawn
horizontal miss and vertical offset. The miss vector is perpendicular to the
relative horizontal velocity at ``t_cpa``, so ``t_cpa`` is where the horizontal
range is smallest (exactly for straight tracks; a turning or accelerating
intruder can pass a little closer, within metres, at a nearby time).

``nuisance`` is the same traffic (the same draws for the same seed and
index, only the miss differs) with horizontal misses of 500–3 000 ft: nothing
needs to happen, and any alert or manoeuvre is a cost.

An encounter is a pure function of (settings, index, seed), so campaigns stay
reproducible whatever the executor.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Literal

import numpy as np

from muas.control.model import uav_preset
from muas.data.encounter_model import EncounterModel, load_encounter_model, sample_track
from muas.data.units import FOOT_M
from muas.errors import MuasInputError
from muas.simulation.encounters import Encounter, rotation_about_vertical
from muas.simulation.metrics import closest_approach
from muas.types import FloatArray

SuiteName = Literal["default", "encounter-model", "nuisance"]
SUITE_NAMES: tuple[SuiteName, ...] = ("default", "encounter-model", "nuisance")
"""``muas campaign --suite`` names (SPEC §9)."""
DEFAULT_ENCOUNTER_MODEL = "fwse-1200exclude"
"""Fixed-wing single-engine aircraft with ADS-B out, not squawking 1200."""
_STREAM = 104729
"""Separates these suites' random streams from the default suite's."""


@dataclass(frozen=True)
class TrafficSuiteSettings:
    """An encounter-model suite: UAV mission, intruder model and closest-approach draws."""

    name: Literal["encounter-model", "nuisance"] = "encounter-model"
    """Which suite (only a label: the draws below define it)."""
    model: str = DEFAULT_ENCOUNTER_MODEL
    """The encounter model: a shipped name or a file path (``--encounter-model``)."""
    model_sha256: str = ""
    """Content hash of the model file (filled by :func:`traffic_suite`; part of the
    campaign fingerprint, so a changed file is a different campaign)."""
    altitude_layer: int = 1
    """The model's altitude layer the intruder track starts in (1 = lowest)."""
    horizontal_miss_ft: tuple[float, float] = (0.0, 2000.0)
    """Unmitigated horizontal miss, drawn uniformly in this range, ft."""
    vertical_miss_ft: tuple[float, float] = (-250.0, 250.0)
    """Unmitigated vertical offset (intruder minus UAV) at t_cpa, uniform, ft."""
    own_altitude_ft: tuple[float, float] = (50.0, 400.0)
    """UAV mission altitude (flat ground at 0), uniform, ft AGL."""
    own_speed_mps: tuple[float, float] = (18.0, 30.0)
    """UAV ground speed, uniform (straight and level)."""
    warmup_s: float = 10.0
    """Seconds before the approach counts: fills the predictor's 10 s of history."""
    time_to_cpa_s: tuple[float, float] = (30.0, 40.0)
    """Time from the end of warm-up to the unmitigated closest approach, uniform, s."""
    after_cpa_s: float = 10.0
    """Seconds flown after t_cpa."""
    min_relative_speed_mps: float = 10.0
    """Geometries whose horizontal relative speed at t_cpa is below this are redrawn
    (a slow overtake has no defined closest approach within the run)."""
    min_intruder_height_m: float = 0.0
    """Placements that take the intruder below this height (the ground) are redrawn."""
    min_start_range_m: float = 4000.0 * FOOT_M
    """Placements whose unmitigated horizontal range at the end of warm-up is below this
    (DO-365's DMOD, 4 000 ft) are redrawn: every encounter starts outside every
    well-clear range test."""
    miss_tolerance: tuple[float, float] = (15.0, 0.05)
    """(metres, share of the miss): placements whose realised unmitigated horizontal
    closest approach differs from the drawn miss by more than the larger of the two
    (a sharply turning intruder) are redrawn."""

    def __post_init__(self) -> None:
        for field_name in (
            "horizontal_miss_ft",
            "vertical_miss_ft",
            "own_altitude_ft",
            "own_speed_mps",
            "time_to_cpa_s",
        ):
            lo, hi = getattr(self, field_name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise MuasInputError(
                    f"suite {field_name} must be an increasing pair, got {(lo, hi)}"
                )
        if self.horizontal_miss_ft[0] < 0:
            raise MuasInputError("suite horizontal miss must be >= 0 ft")
        if self.own_speed_mps[0] <= 0 or self.own_altitude_ft[0] < 0:
            raise MuasInputError("suite UAV speed must be > 0 and altitude >= 0")
        if self.warmup_s < 0 or self.after_cpa_s < 0 or self.time_to_cpa_s[0] <= 0:
            raise MuasInputError("suite warm-up, time to CPA and after-CPA must be positive")
        if self.altitude_layer < 1:
            raise MuasInputError(f"altitude layer must be >= 1, got {self.altitude_layer}")


def traffic_suite(name: str, model: str | None = None) -> TrafficSuiteSettings:
    """The named DAA suite's settings with ``model`` (default :data:`DEFAULT_ENCOUNTER_MODEL`),
    checked now: an unknown name or a file that is not a model is a :class:`MuasInputError`."""
    spec = model or DEFAULT_ENCOUNTER_MODEL
    loaded = load_encounter_model(spec)
    digest = hashlib.sha256(loaded.path.read_bytes()).hexdigest()
    if name == "encounter-model":
        base = TrafficSuiteSettings()
    elif name == "nuisance":
        base = TrafficSuiteSettings(name="nuisance", horizontal_miss_ft=(500.0, 3000.0))
    else:
        raise MuasInputError(f"suite {name!r} does not draw from an encounter model")
    described = loaded.name if model is None else str(spec)
    settings = replace(base, model=described, model_sha256=digest)
    if settings.altitude_layer > loaded.n_layers:
        raise MuasInputError(f"{spec}: has {loaded.n_layers} altitude layers, suite needs layer 1")
    return settings


def check_suite_name(name: str) -> SuiteName:
    """``name`` if it is a suite (:data:`SUITE_NAMES`), else a :class:`MuasInputError`."""
    if name not in SUITE_NAMES:
        raise MuasInputError(f"unknown suite {name!r} (choose from {', '.join(SUITE_NAMES)})")
    return name


class TrafficSampler:
    """Draws reproducible encounters of an encounter-model suite."""

    def __init__(
        self, settings: TrafficSuiteSettings, dt_s: float = 0.1, preset: str = "default"
    ) -> None:
        self.settings = settings
        self.dt_s = dt_s
        self.preset = preset
        uav_preset(preset)  # an unknown preset fails here
        self.model: EncounterModel = load_encounter_model(settings.model)
        if settings.altitude_layer > self.model.n_layers:
            raise MuasInputError(
                f"{settings.model}: has {self.model.n_layers} altitude layers, "
                f"not {settings.altitude_layer}"
            )

    def draw(self, index: int, seed: int) -> Encounter:
        """Encounter ``index`` of the suite with ``seed`` (the same pair, the same encounter)."""
        rng = np.random.default_rng([seed, index, _STREAM])
        for _ in range(200):
            encounter = self._try(index, rng)
            if encounter is not None:
                return encounter
        raise MuasInputError(
            f"could not place an intruder of {self.settings.model} in encounter {index} "
            "(relative speed or ground clearance never met)"
        )

    def _try(self, index: int, rng: np.random.Generator) -> Encounter | None:
        s, dt = self.settings, self.dt_s
        # Every draw is made whether or not the try is kept, in a fixed order, so
        # the two suites share their traffic: only the miss maps ``u`` differently.
        own_heading = rng.uniform(-math.pi, math.pi)
        own_speed = rng.uniform(*s.own_speed_mps)
        own_altitude = rng.uniform(*s.own_altitude_ft) * FOOT_M
        t_cpa = s.warmup_s + rng.uniform(*s.time_to_cpa_s)
        u_miss = rng.random()
        vertical = rng.uniform(*s.vertical_miss_ft) * FOOT_M
        intruder_heading = rng.uniform(-math.pi, math.pi)
        side = 1.0 if rng.random() < 0.5 else -1.0
        steps = round((t_cpa + s.after_cpa_s) / dt)
        cpa_step = round(t_cpa / dt)
        t_cpa = cpa_step * dt  # the closest approach at a sample
        track = sample_track(self.model, rng, steps * dt, altitude_layer=s.altitude_layer, dt_s=dt)
        positions, velocities = track.positions_m[: steps + 1], track.velocities_mps[: steps + 1]
        if len(positions) < steps + 1:
            return None
        miss = s.horizontal_miss_ft[0] + u_miss * (
            s.horizontal_miss_ft[1] - s.horizontal_miss_ft[0]
        )
        miss *= FOOT_M
        own_v = own_speed * np.array([math.cos(own_heading), math.sin(own_heading), 0.0])
        own_p = np.array([0.0, 0.0, own_altitude])
        v_cpa = velocities[cpa_step]
        rotation = rotation_about_vertical(intruder_heading - math.atan2(v_cpa[1], v_cpa[0]))
        rotated: FloatArray = (positions - positions[cpa_step]) @ rotation.T
        intruder_v = rotation @ v_cpa
        relative_v = intruder_v[:2] - own_v[:2]
        relative_speed = float(np.linalg.norm(relative_v))
        if relative_speed < s.min_relative_speed_mps:
            return None
        normal = side * np.array([-relative_v[1], relative_v[0]]) / relative_speed
        target = own_p + own_v * t_cpa
        target[:2] += miss * normal
        target[2] += vertical
        placed: FloatArray = rotated + target
        if float(placed[:, 2].min()) < s.min_intruder_height_m:
            return None
        times: FloatArray = np.arange(steps + 1, dtype=np.float64) * dt
        relative = placed - (own_p + times[:, None] * own_v)
        warm = round(s.warmup_s / dt)
        if float(np.hypot(*relative[warm, :2])) < s.min_start_range_m:
            return None
        realised = closest_approach(times, relative)
        if abs(realised.horizontal_m - miss) > max(s.miss_tolerance[0], s.miss_tolerance[1] * miss):
            return None
        own_dir, intruder_dir = own_v[:2] / own_speed, intruder_v[:2]
        intruder_speed = float(np.linalg.norm(intruder_dir))
        crossing = (
            math.degrees(math.acos(float(np.clip(own_dir @ intruder_dir / intruder_speed, -1, 1))))
            if intruder_speed > 0
            else math.nan
        )
        geometry = {
            "crossing_deg": crossing,
            "miss_m": miss,
            "vertical_offset_m": vertical,
            "closing_mps": float(np.linalg.norm(intruder_v - own_v)),
            "t_cpa_s": t_cpa,
            "own_speed_mps": own_speed,
            "own_altitude_m": own_altitude,
            "intruder_speed_mps": intruder_speed,
            "intruder_vertical_rate_mps": float(intruder_v[2]),
            "initial_range_m": float(np.linalg.norm(placed[0, :2] - own_p[:2])),
            "unmitigated_miss_h_m": realised.horizontal_m,
            "unmitigated_t_cpa_h_s": realised.time_horizontal_s,
            "altitude_layer": float(track.altitude_layer),
        }
        return Encounter(
            encounter_name(index), own_p, own_v, placed, dt, self.preset, self.model.name, geometry
        )


def encounter_name(index: int) -> str:
    """The name of encounter ``index`` of an encounter-model suite."""
    return f"E{index:05d}"


@lru_cache(maxsize=8)
def _sampler(settings: TrafficSuiteSettings, dt_s: float, preset: str) -> TrafficSampler:
    # One per process and suite: loading the encounter model is the costly part.
    return TrafficSampler(settings, dt_s, preset)


@dataclass(frozen=True)
class TrafficDraw:
    """Encounter ``index`` of an encounter-model suite, drawn where it is flown.

    A campaign's runs carry this instead of the encounter: the worker draws it
    (:meth:`encounter`), so preparing 10⁵ encounters is not an hour of the parent's
    one core before the first run, the draws run in parallel, and a resumed campaign
    draws only the encounters it still has to fly. The draw is the same
    :meth:`TrafficSampler.draw`, so the encounter is the one the parent would have
    drawn."""

    settings: TrafficSuiteSettings
    index: int
    seed: int
    dt_s: float = 0.1
    preset: str = "default"

    @property
    def name(self) -> str:
        return encounter_name(self.index)

    def encounter(self) -> Encounter:
        return _sampler(self.settings, self.dt_s, self.preset).draw(self.index, self.seed)


__all__ = [
    "DEFAULT_ENCOUNTER_MODEL",
    "SUITE_NAMES",
    "SuiteName",
    "TrafficDraw",
    "TrafficSampler",
    "TrafficSuiteSettings",
    "check_suite_name",
    "traffic_suite",
]
