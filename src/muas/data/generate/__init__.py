"""Six-degree-of-freedom maneuver dataset with JSBSim (SPEC §3, ``muas generate``)."""

from muas.data.generate.aircraft import AIRFRAMES, Airframe
from muas.data.generate.dataset import GenerationReport, GenerationSettings, generate_dataset
from muas.data.generate.maneuvers import MANEUVERS

__all__ = [
    "AIRFRAMES",
    "MANEUVERS",
    "Airframe",
    "GenerationReport",
    "GenerationSettings",
    "generate_dataset",
]
