"""Data stage: the trajectory table, ADS-B import, resampling, frames.

Public API::

    from muas.data import read_table, write_table, TrajectoryTable
    from muas.data import import_state_vectors, AdsbImportSettings
"""

from muas.data.adsb import AdsbImportSettings, AdsbImportSummary, import_state_vectors
from muas.data.adsb_read import AdsbInputError
from muas.data.geo import GeodeticOrigin, enu_to_geodetic, geodetic_to_enu
from muas.data.resample import median_step, resample_table, split_at_gaps, with_velocities
from muas.data.summary import TableSummary, summarize
from muas.data.table import (
    TableError,
    TrajectoryTable,
    read_table,
    validate_frame,
    write_table,
)

__all__ = [
    "AdsbImportSettings",
    "AdsbImportSummary",
    "AdsbInputError",
    "GeodeticOrigin",
    "TableError",
    "TableSummary",
    "TrajectoryTable",
    "enu_to_geodetic",
    "geodetic_to_enu",
    "import_state_vectors",
    "median_step",
    "read_table",
    "resample_table",
    "split_at_gaps",
    "summarize",
    "validate_frame",
    "with_velocities",
    "write_table",
]
