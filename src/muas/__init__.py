"""muas: manned-unmanned aircraft safety.

Trajectory prediction, collision-risk estimation and avoidance control for a
UAV that shares airspace with manned aircraft, after Pan et al., "Fusing Deep
Learning and Predictive Control for Safe Operation of Manned-Unmanned Aircraft
Systems", Drones 2026, 10(2), 89.

The package is split by pipeline stage, imports flowing one way::

    data -> prediction -> risk -> control -> simulation -> reporting -> cli

Importing :mod:`muas` does no work: stages are imported on use.
"""

from muas.errors import MuasError, MuasInputError

__version__ = "0.1.0"

__all__ = ["MuasError", "MuasInputError", "__version__"]
