"""The pipeline's stage cache and writers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.pipeline import DemoSettings, StageCache
from muas.pipeline.files import write_csv, write_json, write_npz, write_parquet, write_text
from muas.simulation import NOISE_LEVELS_M


def test_a_stage_is_reused_only_under_its_key_with_its_outputs(tmp_path: Path) -> None:
    cache = StageCache(tmp_path)
    key = cache.key("models", {"epochs": 2})
    assert key == StageCache.key("models", {"epochs": 2})
    assert key != StageCache.key("models", {"epochs": 3})
    output = tmp_path / "table2.csv"
    assert cache.load("models", key, [output]) is None
    cache.store("models", key, {"lines": ["a"]})
    assert cache.load("models", key, [output]) is None  # its output is missing
    output.write_text("x")
    assert cache.load("models", key, [output]) == {"key": key, "lines": ["a"]}
    assert cache.load("models", StageCache.key("other"), [output]) is None


def test_writers_create_folders_and_leave_no_temporary_files(tmp_path: Path) -> None:
    folder = tmp_path / "a" / "b"
    frame = pd.DataFrame({"x": [1.0, 2.5], "name": ["σ", "–"]})
    write_text(folder / "t.md", "σ – m\n")
    write_json(folder / "m.json", {"d": 1.5})
    write_csv(frame, folder / "t.csv")
    write_parquet(frame, folder / "t.parquet")
    write_npz(folder / "a.npz", {"a|b": np.arange(3.0)})
    assert (folder / "t.md").read_text(encoding="utf-8") == "σ – m\n"
    assert json.loads((folder / "m.json").read_text()) == {"d": 1.5}
    pd.testing.assert_frame_equal(pd.read_csv(folder / "t.csv"), frame)
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "t.parquet"), frame)
    assert np.load(folder / "a.npz")["a|b"].tolist() == [0.0, 1.0, 2.0]
    assert sorted(p.name for p in folder.iterdir()) == [
        "a.npz",
        "m.json",
        "t.csv",
        "t.md",
        "t.parquet",
    ]


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_text("old")
    with pytest.raises(ValueError, match="Object arrays"):
        write_npz(path, {"a": np.array([object()])})  # no pickles
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_the_demo_campaign_uses_the_library_noise_levels() -> None:
    assert DemoSettings().noise_levels == NOISE_LEVELS_M
