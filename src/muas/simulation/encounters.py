"""Encounters: a UAV on its nominal path and a manned aircraft set to pass it closely.

An :class:`Encounter` carries the intruder's true positions at every control
step, so that a run is a pure function of (encounter, method, noise, seed)
and can be shipped to any worker. Intruders fly either a trajectory of the
six-degree-of-freedom dataset (rotated and moved so that, unmitigated, it
passes the UAV at a chosen miss distance and time) or a steady turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from muas.control.kinematics import KinematicIntruder
from muas.control.model import UavModel, uav_preset
from muas.data.resample import resample_table
from muas.data.table import POSITION_COLUMNS, TrajectoryTable
from muas.errors import MuasInputError
from muas.safety.paths import StraightPath
from muas.types import FloatArray

MAX_MANNED_SPEED_MPS = 150.0
"""Intruder speeds above this (≈ 290 kt, the low-altitude limit) are refused."""


@dataclass(frozen=True)
class Encounter:
    """One two-aircraft encounter at a fixed control step."""

    name: str
    own_position: FloatArray
    """(3,) UAV position at t = 0, metres ENU."""
    own_velocity: FloatArray
    """(3,) UAV nominal velocity (straight and level unless z ≠ 0), m/s."""
    intruder_positions: FloatArray
    """(T, 3) intruder's true positions at t = k·dt, k = 0..T−1."""
    dt_s: float
    preset: str = "default"
    kind: str = "straight"
    """Intruder kind: ``straight``, ``turn`` or a maneuver class of the dataset."""
    geometry: dict[str, float] = field(default_factory=dict)
    """Design values: crossing angle, miss, vertical offset, closing speed, t_cpa."""

    @property
    def duration_s(self) -> float:
        return (len(self.intruder_positions) - 1) * self.dt_s

    @property
    def steps(self) -> int:
        return len(self.intruder_positions) - 1

    @property
    def nominal(self) -> StraightPath:
        return StraightPath(self.own_position, self.own_velocity)

    @property
    def unmitigated_cpa_s(self) -> float:
        """Time (s) of the unmitigated closest approach: the design time ``t_cpa_s`` of
        the geometry where the suite drew one, else found by :meth:`unmitigated_miss`."""
        if "t_cpa_s" in self.geometry:
            return float(self.geometry["t_cpa_s"])
        return self.unmitigated_miss()[0]

    def unmitigated_miss(self) -> tuple[float, float]:
        """(time s, 3-D distance m) of closest approach if the UAV does not avoid."""
        t: FloatArray = np.arange(len(self.intruder_positions), dtype=np.float64) * self.dt_s
        own = self.nominal.states(t)[:, :3]
        distance = np.linalg.norm(own - self.intruder_positions, axis=1)
        i = int(np.argmin(distance))
        return float(t[i]), float(distance[i])


@dataclass(frozen=True)
class SuiteSettings:
    """The default encounter distribution (see docs/simulation.md for the rationale)."""

    warmup_s: float = 10.0
    """Seconds of flight before the encounter can start (fills the predictor's history)."""
    time_to_cpa_s: tuple[float, float] = (15.0, 25.0)
    """Time from the end of warm-up to the unmitigated closest approach."""
    after_cpa_s: float = 15.0
    own_speed_mps: tuple[float, float] = (18.0, 30.0)
    intruder_speed_mps: tuple[float, float] = (40.0, 70.0)
    """For steady-turn intruders (dataset intruders keep their own speed)."""
    turn_rate_dps: tuple[float, float] = (1.5, 3.0)
    miss_m: float = 3.0
    """Unmitigated horizontal miss drawn in [0, miss_m]."""
    vertical_offset_m: float = 3.0
    """Unmitigated vertical offset drawn in [−v, v]."""
    min_closing_mps: float = 40.0
    """Geometries closing slower than this are redrawn."""
    dataset_share: float = 0.5
    """Share of intruders flying dataset trajectories (the rest: steady turns)."""


def rotation_about_vertical(angle: float) -> FloatArray:
    """(3, 3) rotation by ``angle`` (rad, + left) about the vertical axis."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _heading(vector: FloatArray) -> float:
    return math.atan2(float(vector[1]), float(vector[0]))


def place_track(
    track: FloatArray, cpa_index: int, target: FloatArray, heading: float, start: int
) -> FloatArray:
    """Rotate ``track`` (T, 3) about its point ``cpa_index`` so that its heading there is
    ``heading`` (rad), move that point to ``target`` and keep samples from ``start`` on."""
    here = track[cpa_index]
    velocity = track[min(cpa_index + 1, len(track) - 1)] - track[max(cpa_index - 1, 0)]
    rotation = rotation_about_vertical(heading - _heading(velocity))
    placed: FloatArray = (track - here) @ rotation.T + target
    return placed[start:]


class EncounterSampler:
    """Draws reproducible encounters of the default suite."""

    def __init__(
        self,
        dt_s: float = 0.1,
        settings: SuiteSettings | None = None,
        dataset: TrajectoryTable | None = None,
        preset: str = "default",
    ) -> None:
        self.dt_s = dt_s
        self.settings = settings or SuiteSettings()
        self.preset = preset
        self.model: UavModel = uav_preset(preset)
        self._tracks: list[tuple[str, FloatArray]] = []
        if dataset is not None:
            for _, frame in resample_table(dataset, dt_s).groups():
                track = frame[list(POSITION_COLUMNS)].to_numpy(dtype=float)
                kind = str(frame["maneuver"].iloc[0]) if "maneuver" in frame.columns else "recorded"
                self._tracks.append((kind, track))

    def draw(self, index: int, seed: int) -> Encounter:
        """Encounter ``index`` of the suite with ``seed`` (the same pair, the same encounter)."""
        rng = np.random.default_rng([seed, index, 7919])
        for _ in range(100):
            encounter = self._try(index, rng)
            if encounter is not None:
                return encounter
        raise MuasInputError("could not draw an encounter meeting the closing-speed floor")

    def _try(self, index: int, rng: np.random.Generator) -> Encounter | None:
        s, dt = self.settings, self.dt_s
        t_cpa = s.warmup_s + rng.uniform(*s.time_to_cpa_s)
        steps = round((t_cpa + s.after_cpa_s) / dt)
        cpa_step = round(t_cpa / dt)
        own_heading = rng.uniform(-math.pi, math.pi)
        own_speed = rng.uniform(*s.own_speed_mps)
        own_v = own_speed * np.array([math.cos(own_heading), math.sin(own_heading), 0.0])
        own_p = np.array([0.0, 0.0, 300.0])
        crossing = math.radians(rng.uniform(0.0, 180.0)) * rng.choice([-1.0, 1.0])
        miss = rng.uniform(0.0, s.miss_m)
        vertical = rng.uniform(-s.vertical_offset_m, s.vertical_offset_m)
        intruder_heading = own_heading + math.pi - crossing  # crossing 0 = head-on
        use_dataset = bool(self._tracks) and rng.random() < s.dataset_share
        side = np.array([-math.sin(own_heading), math.cos(own_heading), 0.0])
        target = own_p + own_v * t_cpa + miss * rng.choice([-1.0, 1.0]) * side
        target[2] += vertical
        if use_dataset:
            kind, track = self._tracks[int(rng.integers(len(self._tracks)))]
            lo, hi = cpa_step, len(track) - 1 - (steps - cpa_step)
            if hi < lo:
                return None
            centre = int(rng.integers(lo, hi + 1))
            positions = place_track(track, centre, target, intruder_heading, centre - cpa_step)
            positions = positions[: steps + 1]
            turn = math.nan
        else:
            kind = "turn"
            speed = rng.uniform(*s.intruder_speed_mps)
            turn = rng.uniform(*s.turn_rate_dps) * rng.choice([-1.0, 1.0])
            heading_at_zero = intruder_heading  # heading at the closest approach
            velocity = speed * np.array([math.cos(heading_at_zero), math.sin(heading_at_zero), 0.0])
            relative = KinematicIntruder(np.zeros(3), velocity, turn)
            t: FloatArray = np.arange(steps + 1, dtype=np.float64) * dt - t_cpa
            positions = target + relative.positions(t)
        cpa_velocity = (positions[cpa_step + 1] - positions[cpa_step - 1]) / (2 * dt)
        closing = float(np.linalg.norm(cpa_velocity - own_v))
        if closing < s.min_closing_mps:
            return None
        geometry = {
            "crossing_deg": abs(math.degrees(crossing)),
            "miss_m": miss,
            "vertical_offset_m": vertical,
            "closing_mps": closing,
            "t_cpa_s": t_cpa,
            "own_speed_mps": own_speed,
            "intruder_speed_mps": float(np.linalg.norm(cpa_velocity[:2])),
            "turn_rate_dps": turn,
        }
        return Encounter(f"E{index:05d}", own_p, own_v, positions, dt, self.preset, kind, geometry)
