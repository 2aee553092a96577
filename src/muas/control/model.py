"""The UAV's model for avoidance: a double integrator with limits (paper §2.3.2; SPEC §6).

State ``[px, py, pz, vx, vy, vz]`` (m, m/s, ENU), control ``[ax, ay, az]``
(m/s²). Two presets: ``paper`` keeps the paper's numbers (|a| ≤ 100 m/s² per
axis, no speed limits given), ``default`` is a real small fixed-wing UAV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from muas.errors import MuasInputError
from muas.types import FloatArray

STATE_SIZE = 6
CONTROL_SIZE = 3
# Octagons inscribed in a disk of radius r have their faces at r·cos(22.5°):
# the linear rows of the QP then never allow more than the disk does.
OCTAGON_FACE = math.cos(math.pi / 8)


@dataclass(frozen=True)
class UavModel:
    """Dynamics, limits and tracking weights of the avoiding UAV.

    The horizontal limits are norms (a disk), the vertical ones bounds on
    the z component; an infinite value means no limit.
    """

    dt_s: float = 0.1
    """Control period and MPC step Δt, seconds (paper: 0.1)."""
    horizon: int = 20
    """N: MPC steps (paper: 20, i.e. 2 s)."""
    max_accel_axis_mps2: float = 100.0
    """Per-axis bound on the horizontal acceleration components (paper: 100)."""
    max_accel_horizontal_mps2: float = math.inf
    """Bound on the norm of the horizontal acceleration."""
    max_accel_vertical_mps2: float = 100.0
    """Bound on |az| (paper: 100)."""
    min_speed_mps: float = 0.0
    """Lowest horizontal speed (a fixed wing's stall margin); 0 for none."""
    max_speed_mps: float = math.inf
    """Highest horizontal speed."""
    max_climb_mps: float = math.inf
    """Highest climb rate."""
    max_descent_mps: float = math.inf
    """Highest descent rate (positive number)."""
    position_weight: float = 1000.0
    """Q for position error, per axis (paper: 1000)."""
    velocity_weight: float = 100.0
    """Q for velocity error, per axis (paper: 100)."""
    control_weight: float = 1e-6
    """R, per axis (paper: 1e-6)."""
    vertical_weight: float = 100.0
    """w_z: added to the vertical-speed weight, so that avoidance prefers turns to climbs."""
    velocity_noise_mps: float = 0.05
    """σ of the process noise on velocity per step, m/s (paper: ω ~ N(0, W))."""

    def __post_init__(self) -> None:
        if not (self.dt_s > 0 and math.isfinite(self.dt_s)):
            raise MuasInputError(f"UAV model dt must be a positive time, got {self.dt_s}")
        if not isinstance(self.horizon, int) or self.horizon < 2:
            raise MuasInputError(f"MPC horizon must be an integer >= 2, got {self.horizon!r}")
        for name in (
            "max_accel_axis_mps2",
            "max_accel_horizontal_mps2",
            "max_accel_vertical_mps2",
            "max_speed_mps",
            "max_climb_mps",
            "max_descent_mps",
        ):
            if not getattr(self, name) > 0:
                raise MuasInputError(f"UAV model {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_speed_mps < self.max_speed_mps:
            raise MuasInputError(
                f"UAV speeds must satisfy 0 <= min < max, got {self.min_speed_mps}, "
                f"{self.max_speed_mps}"
            )
        for name in ("position_weight", "velocity_weight", "control_weight", "vertical_weight"):
            if not (getattr(self, name) >= 0 and math.isfinite(getattr(self, name))):
                raise MuasInputError(f"UAV model {name} must be >= 0, got {getattr(self, name)}")
        if not self.velocity_noise_mps >= 0:
            raise MuasInputError(f"velocity noise must be >= 0, got {self.velocity_noise_mps}")

    @property
    def horizontal_accel_limit(self) -> float:
        """Radius of the horizontal acceleration disk the plant enforces."""
        return min(self.max_accel_horizontal_mps2, math.sqrt(2) * self.max_accel_axis_mps2)

    def with_horizon(self, horizon: int) -> UavModel:
        return replace(self, horizon=horizon)

    def check_speed(self, velocity: FloatArray, what: str) -> None:
        """Refuse a velocity (3,) the airframe cannot fly, naming ``what``."""
        horizontal = float(np.hypot(velocity[0], velocity[1]))
        if not np.all(np.isfinite(velocity)):
            raise MuasInputError(f"{what}: velocity must be finite, got {list(velocity)}")
        if horizontal > self.max_speed_mps + 1e-9 or horizontal < self.min_speed_mps - 1e-9:
            raise MuasInputError(
                f"{what}: horizontal speed {horizontal:.1f} m/s is outside the UAV's "
                f"{self.min_speed_mps:g}–{self.max_speed_mps:g} m/s"
            )
        if velocity[2] > self.max_climb_mps + 1e-9 or -velocity[2] > self.max_descent_mps + 1e-9:
            raise MuasInputError(
                f"{what}: vertical speed {velocity[2]:.1f} m/s is beyond the UAV's climb "
                f"{self.max_climb_mps:g} / descent {self.max_descent_mps:g} m/s"
            )


PAPER = UavModel()
"""The paper's settings (§2.3.4): |a| ≤ 100 m/s² per axis, Q, R, w_z as published."""

DEFAULT = UavModel(
    max_accel_axis_mps2=5.0,
    max_accel_horizontal_mps2=5.0,
    max_accel_vertical_mps2=3.0,
    min_speed_mps=5.0,
    max_speed_mps=35.0,
    max_climb_mps=5.0,
    max_descent_mps=5.0,
)
"""A small fixed-wing UAV (≈ 25 kg class): 0.5 g horizontal (a 27° bank), 0.3 g
vertical, 5–35 m/s airspeed, climb and descent ≤ 5 m/s."""

PRESETS: dict[str, UavModel] = {"paper": PAPER, "default": DEFAULT}


def uav_preset(name: str) -> UavModel:
    """``paper`` or ``default``."""
    if name not in PRESETS:
        raise MuasInputError(f"unknown UAV preset {name!r} (choose from {', '.join(PRESETS)})")
    return PRESETS[name]


@lru_cache(maxsize=64)
def transition(dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Exact discretisation of the double integrator: x⁺ = A x + B a (read-only arrays,
    cached per step: the plant asks for them every control period)."""
    a = np.eye(STATE_SIZE)
    a[:3, 3:] = dt_s * np.eye(3)
    b = np.vstack([0.5 * dt_s**2 * np.eye(3), dt_s * np.eye(3)])
    a.flags.writeable = False
    b.flags.writeable = False
    return a, b


def saturate_control(accel: FloatArray, model: UavModel) -> FloatArray:
    """Project accelerations (..., 3) onto the airframe's limits."""
    axis = model.max_accel_axis_mps2
    if np.shape(accel) == (3,):
        # One vector (every control period): the same operations on floats, without the
        # array calls' overhead (5 µs each, ten per step); the same numbers.
        x, y, z = np.asarray(accel, dtype=float).tolist()
        x, y = min(max(x, -axis), axis), min(max(y, -axis), axis)
        length, limit = float(np.hypot(x, y)), model.max_accel_horizontal_mps2
        factor = limit / max(length, 1e-12) if length > limit else 1.0
        vertical = model.max_accel_vertical_mps2
        return np.array([x * factor, y * factor, min(max(z, -vertical), vertical)])
    a = np.array(accel, dtype=float)
    a[..., :2] = np.clip(a[..., :2], -axis, axis)
    norm = np.hypot(a[..., 0], a[..., 1])
    limit = model.max_accel_horizontal_mps2
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-12), 1.0)
    a[..., :2] *= scale[..., None]
    a[..., 2] = np.clip(a[..., 2], -model.max_accel_vertical_mps2, model.max_accel_vertical_mps2)
    return a


def saturate_velocity(velocity: FloatArray, model: UavModel) -> FloatArray:
    """Project velocities (..., 3) onto the speed envelope (what the autopilot holds)."""
    if np.shape(velocity) == (3,):
        # One vector (every plant step): floats, the same numbers (see saturate_control).
        x, y, z = np.asarray(velocity, dtype=float).tolist()
        horizontal = float(np.hypot(x, y))
        held = min(max(horizontal, model.min_speed_mps), model.max_speed_mps)
        factor = held / max(horizontal, 1e-12) if horizontal > 1e-9 else 1.0
        return np.array(
            [x * factor, y * factor, min(max(z, -model.max_descent_mps), model.max_climb_mps)]
        )
    v = np.array(velocity, dtype=float)
    speed = np.hypot(v[..., 0], v[..., 1])
    target = np.clip(speed, model.min_speed_mps, model.max_speed_mps)
    scale = np.where(speed > 1e-9, target / np.maximum(speed, 1e-12), 1.0)
    v[..., :2] *= scale[..., None]
    v[..., 2] = np.clip(v[..., 2], -model.max_descent_mps, model.max_climb_mps)
    return v


def step_state(
    state: FloatArray, accel: FloatArray, model: UavModel, rng: np.random.Generator | None
) -> FloatArray:
    """The plant: one Δt of the double integrator with saturation and velocity noise.

    ``state`` (6,), ``accel`` (3,); ``rng`` None gives the noise-free step.
    """
    a_mat, b_mat = transition(model.dt_s)
    applied = saturate_control(accel, model)
    nxt = a_mat @ state + b_mat @ applied
    if rng is not None and model.velocity_noise_mps > 0:
        nxt[3:] += rng.normal(0.0, model.velocity_noise_mps, 3)
    nxt[3:] = saturate_velocity(nxt[3:], model)
    return nxt
