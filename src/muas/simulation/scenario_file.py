"""Scenario files (SPEC §7): one encounter in TOML, read and validated at the edge."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from muas.control.kinematics import KinematicIntruder
from muas.control.model import uav_preset
from muas.data.table import POSITION_COLUMNS, read_table
from muas.errors import MuasInputError
from muas.safety.monitor import NOISE_SIGMA_M
from muas.simulation.encounters import MAX_MANNED_SPEED_MPS, Encounter, rotation_about_vertical
from muas.types import FloatArray

_SCENARIO_KEYS: dict[str, set[str]] = {
    "own": {"position", "velocity", "preset"},
    "intruder": {
        "position",
        "velocity",
        "turn_rate_dps",
        "trajectory",
        "traj_id",
        "offset",
        "rotate_deg",
    },
    "sim": {"duration_s", "noise_sigma_m", "seed"},
}


@dataclass(frozen=True)
class Scenario:
    """One encounter read from a TOML file, with its simulation settings."""

    encounter: Encounter
    noise_sigma_m: float
    seed: int


def _vector(table: dict[str, Any], key: str, where: str) -> FloatArray:
    value = table.get(key)
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise MuasInputError(f"{where}: {key} must be a list of three numbers, got {value!r}")
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise MuasInputError(f"{where}: {key} must be finite")
    return array


def _number(table: dict[str, Any], key: str, default: float, where: str) -> float:
    value = table.get(key, default)
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise MuasInputError(f"{where}: {key} must be a number, got {value!r}")
    return float(value)


def load_scenario(path: str | Path, dt_s: float = 0.1) -> Scenario:
    """Read and validate a scenario file; every problem is one :class:`MuasInputError`."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as error:
        raise MuasInputError(f"{path}: no such scenario file") from error
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise MuasInputError(f"{path}: not a TOML file ({error})") from error
    for section in document:
        if section not in _SCENARIO_KEYS:
            raise MuasInputError(
                f"{path}: unknown section [{section}] (allowed: own, intruder, sim)"
            )
    for section, keys in _SCENARIO_KEYS.items():
        table = document.get(section)
        if not isinstance(table, dict):
            raise MuasInputError(f"{path}: missing section [{section}]")
        unknown = sorted(set(table) - keys)
        if unknown:
            raise MuasInputError(
                f"{path}: unknown key(s) {', '.join(unknown)} in [{section}] "
                f"(allowed: {', '.join(sorted(keys))})"
            )
    own, intruder, sim = document["own"], document["intruder"], document["sim"]
    preset = own.get("preset", "default")
    if preset not in ("default", "paper"):
        raise MuasInputError(f"{path}: [own] preset must be default or paper, got {preset!r}")
    model = uav_preset(preset)
    own_p = _vector(own, "position", f"{path} [own]")
    own_v = _vector(own, "velocity", f"{path} [own]")
    model.check_speed(own_v, f"{path} [own]")
    duration = _number(sim, "duration_s", 40.0, f"{path} [sim]")
    if not 1.0 <= duration <= 3600.0:
        raise MuasInputError(f"{path} [sim]: duration_s must be in [1, 3600] s, got {duration}")
    noise = _number(sim, "noise_sigma_m", NOISE_SIGMA_M, f"{path} [sim]")
    if not 0 <= noise <= 100:
        raise MuasInputError(f"{path} [sim]: noise_sigma_m must be in [0, 100] m, got {noise}")
    seed = sim.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise MuasInputError(f"{path} [sim]: seed must be a non-negative integer, got {seed!r}")
    steps = round(duration / dt_s)
    t: FloatArray = np.arange(steps + 1, dtype=np.float64) * dt_s
    where = f"{path} [intruder]"
    if "trajectory" in intruder:
        if {"position", "velocity", "turn_rate_dps"} & set(intruder):
            raise MuasInputError(f"{where}: give either trajectory or position/velocity, not both")
        positions, kind = _recorded_intruder(path, intruder, t, where)
    else:
        for key in ("offset", "rotate_deg", "traj_id"):
            if key in intruder:
                raise MuasInputError(f"{where}: {key} only applies with trajectory = ...")
        position = _vector(intruder, "position", where)
        velocity = _vector(intruder, "velocity", where)
        speed = float(np.linalg.norm(velocity))
        if speed > MAX_MANNED_SPEED_MPS:
            raise MuasInputError(
                f"{where}: speed {speed:.0f} m/s is beyond a manned aircraft at low altitude "
                f"(at most {MAX_MANNED_SPEED_MPS:.0f} m/s)"
            )
        turn = _number(intruder, "turn_rate_dps", 0.0, where)
        if abs(turn) > 30:
            raise MuasInputError(f"{where}: turn_rate_dps must be within ±30 °/s, got {turn}")
        positions = KinematicIntruder(position, velocity, turn).positions(t)
        kind = "turn" if turn else "straight"
    encounter = Encounter(path.stem, own_p, own_v, positions, dt_s, preset, kind)
    return Scenario(encounter, noise, int(seed))


def _recorded_intruder(
    path: Path, intruder: dict[str, Any], t: FloatArray, where: str
) -> tuple[FloatArray, str]:
    file = Path(str(intruder["trajectory"]))
    if not file.is_absolute():
        file = path.parent / file
    table = read_table(file)
    ids = table.traj_ids
    traj_id = str(intruder.get("traj_id", ids[0] if len(ids) == 1 else ""))
    if traj_id not in ids:
        raise MuasInputError(f"{where}: traj_id {traj_id!r} is not in {file} (has {len(ids)})")
    frame = table.trajectory(traj_id)
    times = frame["t"].to_numpy() - frame["t"].iloc[0]
    if times[-1] < t[-1] - 1e-9:
        raise MuasInputError(
            f"{where}: trajectory {traj_id!r} lasts {times[-1]:.1f} s, shorter than the "
            f"scenario's {t[-1]:.1f} s"
        )
    xyz = frame[list(POSITION_COLUMNS)].to_numpy(dtype=float)
    track = np.column_stack([np.interp(t, times, xyz[:, i]) for i in range(3)])
    offset = _vector(intruder, "offset", where) if "offset" in intruder else np.zeros(3)
    angle = math.radians(_number(intruder, "rotate_deg", 0.0, where))
    placed: FloatArray = (track - track[0]) @ rotation_about_vertical(angle).T + track[0] + offset
    speed = np.linalg.norm(np.diff(placed, axis=0), axis=1) / (t[1] - t[0])
    if speed.max() > MAX_MANNED_SPEED_MPS:
        raise MuasInputError(
            f"{where}: trajectory {traj_id!r} reaches {speed.max():.0f} m/s, beyond "
            f"{MAX_MANNED_SPEED_MPS:.0f} m/s"
        )
    kind = str(frame["maneuver"].iloc[0]) if "maneuver" in frame.columns else "recorded"
    return placed, kind
