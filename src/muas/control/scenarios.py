"""Standard two-aircraft encounters with perfect information, for tests and benchmarks.

The intruder flies a constant velocity or a steady horizontal turn; the
controller sees its true future positions and the UAV's true state. This is
the controller's own test bench: the closed loop with noise, tracking,
learned prediction and risk alerts is :mod:`muas.simulation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muas.control.base import Controller, ControlProblem, ControlResult
from muas.control.kinematics import KinematicIntruder
from muas.control.model import step_state
from muas.types import FloatArray


@dataclass(frozen=True)
class StandardEncounter:
    """UAV on a straight nominal path and an intruder set to pass it closely."""

    name: str
    own_position: FloatArray
    own_velocity: FloatArray
    intruder: KinematicIntruder
    duration_s: float


def standard_encounter(
    name: str, time_to_cpa_s: float = 8.0, miss_m: float = 0.0
) -> StandardEncounter:
    """``head-on``, ``crossing`` (90° from the right), ``overtaking`` (from behind),
    and ``turning`` (a head-on intruder in a 3 °/s turn), meeting at ``time_to_cpa_s``."""
    own_v = np.array([20.0, 0.0, 0.0])
    own_p = np.array([0.0, 0.0, 300.0])
    meet = own_p + own_v * time_to_cpa_s + np.array([0.0, miss_m, 0.0])
    turn = 0.0
    if name == "head-on":
        v = np.array([-50.0, 0.0, 0.0])
    elif name == "crossing":
        v = np.array([0.0, 50.0, 0.0])
    elif name == "overtaking":
        v = np.array([45.0, 0.0, 0.0])
    elif name == "turning":
        v, turn = np.array([-50.0, 0.0, 0.0]), 3.0
    else:
        raise ValueError(f"unknown standard encounter {name!r}")
    intruder_probe = KinematicIntruder(np.zeros(3), v, turn)
    start = meet - intruder_probe.positions(np.array([time_to_cpa_s]))[0]
    return StandardEncounter(
        name, own_p, own_v, KinematicIntruder(start, v, turn), duration_s=2 * time_to_cpa_s
    )


@dataclass(frozen=True)
class FlownEncounter:
    """What :func:`fly` records: (T,) times and (T, 6)/(T, 3) paths."""

    t: FloatArray
    own: FloatArray
    intruder: FloatArray
    results: list[ControlResult]

    @property
    def separation_m(self) -> FloatArray:
        result: FloatArray = np.linalg.norm(self.own[:, :3] - self.intruder, axis=1)
        return result

    @property
    def solve_times_s(self) -> FloatArray:
        return np.array([r.solve_time_s for r in self.results])


def fly(
    controller: Controller,
    encounter: StandardEncounter,
    vo_active: bool = True,
    velocity_covariance: FloatArray | None = None,
) -> FlownEncounter:
    """Fly ``encounter`` with ``controller`` solving every step, noise free."""
    model = controller.model
    controller.reset()
    dt, n = model.dt_s, model.horizon
    steps = round(encounter.duration_s / dt)
    t: FloatArray = np.arange(steps + 1, dtype=np.float64) * dt
    intruder = encounter.intruder.positions(np.arange(steps + n + 1, dtype=np.float64) * dt)
    state = np.concatenate([encounter.own_position, encounter.own_velocity])
    own = [state]
    results = []
    w = np.zeros((3, 3)) if velocity_covariance is None else velocity_covariance
    for i in range(steps):
        future = (i + np.arange(n + 1)) * dt
        reference = np.column_stack(
            [
                encounter.own_position + future[:, None] * encounter.own_velocity,
                np.tile(encounter.own_velocity, (n + 1, 1)),
            ]
        )
        problem = ControlProblem(state, reference, intruder[i : i + n + 1], w, vo_active)
        result = controller.solve(problem)
        results.append(result)
        state = step_state(state, result.accel, model, None)
        own.append(state)
    return FlownEncounter(t, np.array(own), intruder[: steps + 1], results)
