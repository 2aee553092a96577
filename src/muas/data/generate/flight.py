"""One JSBSim flight: trim, fly a maneuver with the autopilot, record, check.

JSBSim facts this module relies on (SPEC §3): ``JSBSIM_DEBUG=0`` must be set
before the first ``FGFDMExec``; some models write CSV logs into the working
directory unless output is disabled (the caller gives each worker its own);
a ground impact raises nothing (we watch ``position/h-agl-ft``); trim can
raise ``TrimFailureError``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import jsbsim
import numpy as np
from numpy.typing import NDArray

from muas.data.generate.aircraft import airframe as get_airframe
from muas.data.generate.autopilot import AircraftState, Autopilot
from muas.data.generate.maneuvers import MANEUVERS, Entry, FlightHistory
from muas.data.units import FOOT_M, KNOT_MPS

FLIGHT_MODEL_RATE_HZ = 60.0
"""JSBSim integration rate; 60 Hz flies these GA models as well as 120 Hz at half the cost."""
CONTROL_EVERY = 2
"""Autopilot update every this many flight-model steps (30 Hz)."""
MIN_HEIGHT_M = 150.0
"""Lowest height above ground a trajectory may reach."""


class FlightRejected(Exception):
    """A flight that left the envelope or did not perform its maneuver."""


@dataclass(frozen=True)
class FlightSpec:
    """Everything that determines one flight (plain data: it crosses processes)."""

    aircraft: str
    maneuver: str
    params: dict[str, float]
    entry: Entry
    lat_deg: float
    lon_deg: float
    wind_north_mps: float
    wind_east_mps: float
    turbulence_severity: int
    """0 none, 1 light, 2 moderate (MIL-F-8785C Dryden in JSBSim)."""
    random_seed: int
    duration_s: float
    dt_s: float


@dataclass
class FlightRecord:
    """Output of one flight at ``dt_s``: geodetic positions and ENU-aligned velocities."""

    t: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    height_m: NDArray[np.float64]
    velocity_enu_mps: NDArray[np.float64]
    """Shape (n, 3): east, north, up."""
    facts: dict[str, Any] = field(default_factory=dict)


_READ = {
    "bank": "attitude/phi-rad",
    "pitch": "attitude/theta-rad",
    "heading": "attitude/psi-rad",
    "p": "velocities/p-rad_sec",
    "q": "velocities/q-rad_sec",
    "h": "position/h-sl-ft",
    "agl": "position/h-agl-ft",
    "hdot": "velocities/h-dot-fps",
    "vc": "velocities/vc-kts",
    "vt": "velocities/vt-fps",
    "beta": "aero/beta-rad",
    "qbar": "aero/qbar-psf",
    "nz": "accelerations/n-pilot-z-norm",
    "lat": "position/lat-geod-deg",
    "lon": "position/long-gc-deg",
    "vn": "velocities/v-north-fps",
    "ve": "velocities/v-east-fps",
    "vd": "velocities/v-down-fps",
}
_PSF_PA = 47.880258


def _new_fdm(model: str) -> Any:
    # JSBSim reads JSBSIM_DEBUG when the first executive is built; 0 silences its console.
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    if not fdm.load_model(model):
        raise FlightRejected(f"JSBSim could not load {model}")
    fdm.disable_output()
    fdm.set_dt(1.0 / FLIGHT_MODEL_RATE_HZ)
    return fdm


def fly(spec: FlightSpec) -> FlightRecord:
    """Fly ``spec``; raises :class:`FlightRejected` with the reason on any failure."""
    airframe = get_airframe(spec.aircraft)
    maneuver = MANEUVERS[spec.maneuver](spec.params, spec.entry, airframe)
    fdm = _new_fdm(airframe.model)
    fdm["simulation/randomseed"] = spec.random_seed
    fdm["ic/h-sl-ft"] = spec.entry.altitude_m / FOOT_M
    fdm["ic/vc-kts"] = spec.entry.speed_mps / KNOT_MPS
    fdm["ic/psi-true-deg"] = math.degrees(spec.entry.heading_rad)
    fdm["ic/lat-geod-deg"] = spec.lat_deg
    fdm["ic/long-gc-deg"] = spec.lon_deg
    fdm["ic/gamma-deg"] = 0.0
    if not fdm.run_ic():
        raise FlightRejected("JSBSim rejected the initial conditions")
    fdm["propulsion/set-running"] = -1
    fdm["fcs/mixture-cmd-norm"] = 1.0
    try:
        fdm.do_trim(1)
    except Exception as exc:  # jsbsim.TrimFailureError, and others on odd entries
        raise FlightRejected(f"trim failed: {exc}") from exc
    # Wind and turbulence after trim, so the trim is in still air as a pilot's entry would be.
    fdm["atmosphere/wind-north-fps"] = spec.wind_north_mps / FOOT_M
    fdm["atmosphere/wind-east-fps"] = spec.wind_east_mps / FOOT_M
    if spec.turbulence_severity > 0:
        fdm["atmosphere/turb-type"] = 3
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = (
            15.0 * spec.turbulence_severity
        )
        fdm["atmosphere/turbulence/milspec/severity"] = spec.turbulence_severity
    else:
        fdm["atmosphere/turb-type"] = 0

    manager = fdm.get_property_manager()
    nodes = {key: manager.get_node(path) for key, path in _READ.items()}
    write = {
        name: manager.get_node(f"fcs/{name}-cmd-norm")
        for name in ("aileron", "elevator", "rudder", "throttle")
    }
    pilot = Autopilot(
        airframe,
        trim_pitch_rad=nodes["pitch"].get_double_value(),
        trim_throttle=fdm["fcs/throttle-cmd-norm"],
    )
    stall = 1.1 * airframe.stall_kts
    n_steps = round(spec.duration_s * FLIGHT_MODEL_RATE_HZ)
    control_dt = CONTROL_EVERY / FLIGHT_MODEL_RATE_HZ
    n_control = n_steps // CONTROL_EVERY + 1
    history = np.empty((n_control, 7))
    track: list[tuple[float, ...]] = []
    heading_unwrapped = 0.0
    last_heading = None
    # One pass per control step (30 Hz): read, check, control, then advance the
    # flight model CONTROL_EVERY steps. The track is recorded at the control
    # rate, which bounds the finest output step at 1/30 s.
    for k in range(n_control):
        values = {key: node.get_double_value() for key, node in nodes.items()}
        t = k * control_dt
        track.append(
            (
                t,
                values["lat"],
                values["lon"],
                values["h"] * FOOT_M,
                values["ve"] * FOOT_M,
                values["vn"] * FOOT_M,
                -values["vd"] * FOOT_M,
            )
        )
        if values["agl"] * FOOT_M < MIN_HEIGHT_M:
            raise FlightRejected(f"below {MIN_HEIGHT_M:.0f} m above ground at t={t:.1f} s")
        if not stall <= values["vc"] <= airframe.vne_kts:
            raise FlightRejected(f"airspeed {values['vc']:.0f} kt left the envelope at t={t:.1f} s")
        load = -values["nz"]
        if not airframe.min_load_factor <= load <= airframe.max_load_factor:
            raise FlightRejected(f"load factor {load:.2f} g beyond the limits at t={t:.1f} s")
        heading = values["heading"]
        if last_heading is not None:
            heading_unwrapped += math.atan2(
                math.sin(heading - last_heading), math.cos(heading - last_heading)
            )
        else:
            heading_unwrapped = heading
        last_heading = heading
        state = AircraftState(
            bank_rad=values["bank"],
            pitch_rad=values["pitch"],
            heading_rad=heading,
            roll_rate_rps=values["p"],
            pitch_rate_rps=values["q"],
            altitude_m=values["h"] * FOOT_M,
            climb_rate_mps=values["hdot"] * FOOT_M,
            airspeed_mps=values["vc"] * KNOT_MPS,
            true_airspeed_mps=values["vt"] * FOOT_M,
            sideslip_rad=values["beta"],
            dynamic_pressure_pa=values["qbar"] * _PSF_PA,
            load_factor=load,
        )
        history[k] = (
            t,
            state.bank_rad,
            state.pitch_rad,
            heading_unwrapped,
            state.altitude_m,
            state.airspeed_mps,
            load,
        )
        if k == n_control - 1:
            break
        controls = pilot.update(state, maneuver.command(t, state), control_dt)
        write["aileron"].set_double_value(controls.aileron)
        write["elevator"].set_double_value(controls.elevator)
        write["rudder"].set_double_value(controls.rudder)
        write["throttle"].set_double_value(controls.throttle)
        for _ in range(CONTROL_EVERY):
            fdm.run()
    samples = np.array(track)
    if not np.isfinite(samples).all():
        raise FlightRejected("non-finite state")
    recorded = FlightHistory(*history.T)
    reason = maneuver.check(recorded)
    if reason is not None:
        raise FlightRejected(reason)
    return _resample(samples, spec.dt_s, recorded)


def _resample(track: NDArray[np.float64], dt_s: float, history: FlightHistory) -> FlightRecord:
    t_model = track[:, 0]
    grid = np.arange(0.0, t_model[-1] + 1e-9, dt_s)
    columns = [np.interp(grid, t_model, track[:, j]) for j in range(1, 7)]
    facts = {
        "altitude_change_m": float(np.ptp(history.altitude_m)),
        "heading_change_deg": float(math.degrees(history.heading_rad[-1] - history.heading_rad[0])),
        "max_bank_deg": float(math.degrees(np.abs(history.bank_rad).max())),
        "max_load_factor": float(history.load_factor.max()),
        "speed_range_mps": (float(history.airspeed_mps.min()), float(history.airspeed_mps.max())),
    }
    return FlightRecord(
        t=grid,
        lat_deg=columns[0],
        lon_deg=columns[1],
        height_m=columns[2],
        velocity_enu_mps=np.column_stack(columns[3:6]),
        facts=facts,
    )
