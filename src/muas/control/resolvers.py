"""The field's conflict-resolution methods, run on what one UAV's sensors see.

Two baselines of the airspace comparison (docs/airspace.md), each a velocity
command for one UAV from its own state and the tracked states of the aircraft
around it:

- :class:`MvpResolver`: the Modified Voltage Potential of BlueSky (TU Delft), driven
  headless as a library: BlueSky's own state-based conflict detection
  (``bluesky.traffic.asas.statebased.StateBased.detect``) and its MVP resolution
  (``bluesky.traffic.asas.mvp.MVP.MVP``) are called on a traffic object holding
  the UAV and its tracks (positions turned into latitude / longitude about a fixed
  origin, since BlueSky works in geodetic coordinates), and the resolution vectors
  are summed and applied as BlueSky's ``MVP.resolve`` does (horizontal
  resolutions, heading and speed; speed capped to the UAV's envelope).
- :class:`OrcaResolver`: optimal reciprocal collision avoidance (van den Berg et
  al., RVO2, PyPI ``pyrvo``): a 2-D simulator with the UAV and its tracks as
  agents, one step, the UAV's new velocity. ORCA assumes every agent takes half
  of the avoidance; a manned aircraft does not, so against one the UAV makes half
  of the change ORCA reasons about (stated, not corrected: it is ORCA as fielded).

BlueSky and pyrvo are imported when a resolver is built (BlueSky takes seconds to
import and prints to stdout; its output is captured).
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from muas.control.model import UavModel
from muas.data.geo import GeodeticOrigin, enu_to_geodetic
from muas.errors import MuasInputError
from muas.types import FloatArray

ORIGIN = GeodeticOrigin(52.0, 4.4)
"""Where the local frame is placed for BlueSky's geodetic functions (any flat-earth
origin gives the same distances to 10⁻³ over a 10 km area)."""


@dataclass(frozen=True)
class ResolverSettings:
    """What both baselines protect and how far they look."""

    protected_radius_m: float = 160.0
    """Horizontal radius of the protected zone (BlueSky's rpz; ORCA's combined radius),
    m: the separation ``risk-mpc``'s plan keeps, past the NMAC volume's 152.4 m."""
    protected_height_m: float = 100.0 * 0.3048 * 1.5
    """Half-height of the protected zone (BlueSky's hpz), m: 1.5 × the NMAC volume's 100 ft."""
    lookahead_s: float = 20.0
    """Conflict look-ahead (BlueSky's dtlookahead; ORCA's time horizon), s: the
    predictor's horizon, as ``risk-mpc`` plans over."""
    margin: float = 1.01
    """BlueSky's resolution factor (asas_marh, its default 1.01)."""

    def __post_init__(self) -> None:
        for name in ("protected_radius_m", "protected_height_m", "lookahead_s", "margin"):
            if not getattr(self, name) > 0:
                raise MuasInputError(f"resolver {name} must be > 0, got {getattr(self, name)}")


def _quiet_import(module: str) -> Any:
    """Import a module whose import prints (BlueSky's does), capturing what it prints."""
    import importlib

    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return importlib.import_module(module)
    except ImportError:
        raise MuasInputError(
            f"the mvp and orca methods need {module.split('.')[0]}: "
            "pip install -c constraints.txt -e '.[airspace]'"
        ) from None


class MvpResolver:
    """BlueSky's state-based detection and MVP resolution for one UAV."""

    name = "mvp"

    def __init__(self, model: UavModel, settings: ResolverSettings | None = None) -> None:
        self.model = model
        self.settings = settings or ResolverSettings()
        statebased = _quiet_import("bluesky.traffic.asas.statebased")
        mvp = _quiet_import("bluesky.traffic.asas.mvp")
        self._detect = statebased.StateBased.detect
        self._mvp = mvp.MVP.MVP
        # MVP.MVP reads only these two attributes of its instance.
        self._self = SimpleNamespace(resofach=self.settings.margin, resofacv=self.settings.margin)

    def resolve(self, own: FloatArray, others: FloatArray) -> tuple[FloatArray | None, bool]:
        """Velocity command (3,) for the UAV at ``own`` [p, v] (6,) against ``others``
        [p, v] (n, 6); None where no conflict is detected (fly the route). Also returns
        whether a conflict was detected."""
        if len(others) == 0:
            return None, False
        s = self.settings
        states = np.vstack([own[None, :6], others[:, :6]])
        n = len(states)
        geodetic = enu_to_geodetic(states[:, :3], ORIGIN)
        traffic = SimpleNamespace(
            ntraf=n,
            id=[str(i) for i in range(n)],
            lat=geodetic[:, 0],
            lon=geodetic[:, 1],
            alt=states[:, 2],
            trk=np.degrees(np.arctan2(states[:, 3], states[:, 4])) % 360.0,
            gs=np.hypot(states[:, 3], states[:, 4]),
            gseast=states[:, 3],
            gsnorth=states[:, 4],
            vs=states[:, 5],
        )
        rpz = np.full(n, s.protected_radius_m)
        hpz = np.full(n, s.protected_height_m)
        look = np.full(n, s.lookahead_s)
        with warnings.catch_warnings():  # BlueSky's detection uses numpy.matrix
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            pairs, _, _, _, qdr, dist, _, tcpa, tlos = self._detect(
                None, traffic, traffic, rpz, hpz, look
            )
        conf = SimpleNamespace(rpz=rpz, hpz=hpz, dtlookahead=look)
        dv = np.zeros(3)
        found = False
        for (a, b), q, d, tc, tl in zip(pairs, qdr, dist, tcpa, tlos, strict=True):
            if a != "0":
                continue  # the UAV resolves its own conflicts only
            found = True
            with np.errstate(invalid="ignore", divide="ignore"):  # its unused vertical part
                dv_mvp, _ = self._mvp(self._self, traffic, traffic, conf, q, d, tc, tl, 0, int(b))
            dv_mvp = np.asarray(dv_mvp, dtype=float)
            dv_mvp[2] *= 0.5  # as MVP.resolve (cooperative vertical halving; unused here)
            dv -= dv_mvp
        if not found:
            return None, False
        # MVP.resolve with horizontal resolutions (heading and speed), its default.
        new = own[3:6] + dv
        speed = math.hypot(new[0], new[1])
        capped = float(np.clip(speed, self.model.min_speed_mps, self.model.max_speed_mps))
        scale = capped / speed if speed > 1e-9 else 1.0
        return np.array([new[0] * scale, new[1] * scale, own[5]]), True


class OrcaResolver:
    """ORCA (RVO2) velocity for one UAV among its tracks, horizontal."""

    name = "orca"

    def __init__(self, model: UavModel, settings: ResolverSettings | None = None) -> None:
        self.model = model
        self.settings = settings or ResolverSettings()
        self._rvo = _quiet_import("pyrvo")

    def resolve(
        self, own: FloatArray, others: FloatArray, preferred: FloatArray
    ) -> tuple[FloatArray | None, bool]:
        """Velocity command (3,) for the UAV at ``own`` [p, v] (6,) wanting ``preferred``
        (3,) among ``others`` [p, v] (n, 6) at the UAV's altitude band; None where ORCA
        keeps the preferred velocity (no neighbour constrains it)."""
        s = self.settings
        close = np.abs(others[:, 2] - own[2]) < s.protected_height_m if len(others) else []
        others = others[close] if len(others) else others
        if len(others) == 0:
            return None, False
        sim = self._rvo.RVOSimulator()
        sim.set_time_step(1.0)
        reach = s.lookahead_s * (self.model.max_speed_mps + 150.0)
        radius = 0.5 * s.protected_radius_m  # each agent's: the pair keeps their sum
        sim.set_agent_defaults(
            reach, 16, s.lookahead_s, s.lookahead_s, radius, self.model.max_speed_mps, [0.0, 0.0]
        )
        uav = sim.add_agent([float(own[0]), float(own[1])])
        sim.set_agent_velocity(uav, [float(own[3]), float(own[4])])
        sim.set_agent_pref_velocity(uav, [float(preferred[0]), float(preferred[1])])
        for other in others:
            agent = sim.add_agent([float(other[0]), float(other[1])])
            velocity = [float(other[3]), float(other[4])]
            sim.set_agent_velocity(agent, velocity)
            sim.set_agent_pref_velocity(agent, velocity)
            sim.set_agent_max_speed(agent, max(math.hypot(velocity[0], velocity[1]) * 1.5, 1.0))
        sim.do_step()
        v = sim.get_agent_velocity(uav)
        new = np.array([v.x, v.y, preferred[2]])
        changed = float(np.hypot(new[0] - preferred[0], new[1] - preferred[1])) > 1e-3
        return (new if changed else None), changed


__all__ = ["ORIGIN", "MvpResolver", "OrcaResolver", "ResolverSettings"]
