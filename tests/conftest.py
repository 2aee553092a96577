"""Shared fixtures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="session")
def small_dataset():  # type: ignore[no-untyped-def]
    """20 JSBSim trajectories (4 per class, 50 s), shared by every stage's tests."""
    from muas.data.generate import GenerationSettings, generate_dataset

    table, _ = generate_dataset(GenerationSettings(per_class=4, seed=5, duration_s=50.0))
    return table


@pytest.fixture
def adsb_dir() -> Path:
    """Folder of real ADS-B samples (see fixtures/adsb/README.md)."""
    return FIXTURES / "adsb"


def straight_frame(n_traj: int = 2, n_points: int = 20, dt: float = 0.5) -> pd.DataFrame:
    """A valid trajectory table frame: straight, level tracks."""
    t = np.arange(n_points) * dt
    rows = []
    for k in range(n_traj):
        rows.append(
            pd.DataFrame(
                {
                    "traj_id": f"T{k}",
                    "t": t,
                    "x": 10.0 * k + 30.0 * t,
                    "y": -5.0 * t,
                    "z": 300.0 + 0.0 * t,
                    "maneuver": "level",
                    "role": "manned",
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


@pytest.fixture
def frame() -> pd.DataFrame:
    return straight_frame()


def run_muas(*args: str, timeout_s: float = 300) -> subprocess.CompletedProcess[str]:
    """``muas ARGS`` in a fresh interpreter, as a user runs it (output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "muas.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
