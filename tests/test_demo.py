"""The demo end to end, at a small size."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from muas.data import read_table
from muas.reporting.demo import DemoSettings, run_demo


def test_demo_writes_every_stage(tmp_path: Path) -> None:
    stages: list[str] = []
    result = run_demo(DemoSettings(out_dir=tmp_path / "demo", per_class=3, epochs=2), stages.append)
    out = result.out_dir
    assert len(stages) == 4
    assert read_table(out / "maneuvers.parquet").n_trajectories == 15
    table2 = pd.read_csv(out / "table2.csv")
    assert set(table2["model"]) == {"cv", "ctr", "ekf", "cnn", "lstm", "ekf-lstm"}
    assert "average" in set(table2["maneuver"])
    risk = pd.read_csv(out / "risk.csv")
    assert risk["p_total"].between(0, 1).all()
    assert (out / "figures" / "probability.png").is_file()
    assert len(list((out / "figures").glob("samples_*.png"))) == 5
    text = result.summary.read_text()
    assert "Table 2" in text
    assert "closest approach" in text
