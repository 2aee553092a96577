"""Content fingerprints of trajectories: the same flight is recognised whatever its id.

A trajectory's fingerprint is the SHA-256 of its positions relative to its
first sample, rounded to the centimetre (int64, row-major): the same flight
under another id, or moved as a whole, has the same fingerprint; another
flight (another seed, another sampling) does not. ``muas train`` stores the
fingerprints of its training and validation trajectories in the model
directory, so that a campaign can refuse intruders the predictor learned from
(SPEC §9; :mod:`muas.simulation.provenance`).
"""

from __future__ import annotations

import hashlib

import numpy as np

from muas.data.table import POSITION_COLUMNS, TrajectoryTable
from muas.types import FloatArray


def trajectory_fingerprint(positions: FloatArray) -> str:
    """Fingerprint of positions (T, 3) metres (see the module docstring)."""
    relative = np.asarray(positions, dtype=float) - np.asarray(positions, dtype=float)[0]
    rounded = np.round(relative * 100.0).astype(np.int64)
    return hashlib.sha256(np.ascontiguousarray(rounded).tobytes()).hexdigest()


def table_fingerprints(table: TrajectoryTable, ids: set[str] | None = None) -> dict[str, str]:
    """id → fingerprint of each trajectory of ``table`` (only ``ids`` when given)."""
    out: dict[str, str] = {}
    for traj_id, frame in table.groups():
        if ids is None or str(traj_id) in ids:
            out[str(traj_id)] = trajectory_fingerprint(
                frame[list(POSITION_COLUMNS)].to_numpy(dtype=float)
            )
    return out
