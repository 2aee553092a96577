"""Several tables as one training set: ids kept apart, flags filled, steps checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from muas.data import TableError, TrajectoryTable, import_state_vectors
from muas.data.combine import combine_tables, source_names
from muas.data.windows import make_windows

from ..conftest import straight_frame


def _table(dt: float, n_points: int = 60, flagged: bool = False) -> TrajectoryTable:
    frame = straight_frame(n_traj=2, n_points=n_points, dt=dt)
    if flagged:
        frame = frame.assign(interpolated=np.arange(len(frame)) % 7 == 0)
    return TrajectoryTable.from_frame(frame)


def test_ids_are_prefixed_and_the_flag_is_filled() -> None:
    fine, real = _table(0.5), _table(1.0, n_points=40, flagged=True)
    combined = combine_tables([fine, real], ["generated", "adsb"], 1.0)
    assert combined.traj_ids == ["generated/T0", "generated/T1", "adsb/T0", "adsb/T1"]
    flags = combined.frame.groupby("traj_id", sort=False)["interpolated"]
    assert not flags.any()["generated/T0"]  # generated data are never bridged
    np.testing.assert_array_equal(
        combined.trajectory("adsb/T1")["interpolated"], real.trajectory("T1")["interpolated"]
    )
    np.testing.assert_array_equal(
        combined.positions("generated/T1"), fine.positions("T1")
    )  # each table keeps its own step: windows are cut at the model's step later
    assert [s["step_s"] for s in combined.metadata["sources"]] == [0.5, 1.0]
    assert combined.origin is None


def test_windows_of_the_combined_table_are_those_of_its_parts() -> None:
    fine, real = _table(0.5), _table(1.0, n_points=40)
    combined = combine_tables([fine, real], ["a", "b"], 1.0)
    count = len(make_windows(combined, 10, 20, 1.0))
    assert count == len(make_windows(fine, 10, 20, 1.0)) + len(make_windows(real, 10, 20, 1.0))
    assert count > 0


def test_generated_and_real_adsb_combine(small_dataset, adsb_dir: Path) -> None:  # type: ignore[no-untyped-def]
    real, _ = import_state_vectors([adsb_dir / "rega_zh.json.gz"])
    combined = combine_tables([small_dataset, real], ["jsbsim", "rega_zh"], 1.0)
    assert combined.n_trajectories == small_dataset.n_trajectories + real.n_trajectories
    assert combined.has_velocities == (small_dataset.has_velocities and real.has_velocities)
    assert combined.frame["interpolated"].dtype == bool
    assert combined.frame["interpolated"].any()  # the import bridged some gaps
    by_source = combined.frame["traj_id"].str.split("/").str[0].value_counts()
    assert by_source["jsbsim"] == len(small_dataset)
    assert by_source["rega_zh"] == len(real)
    # The aircraft address survives for the split (empty for generated rows), and the
    # real source's reporting step is listed with it.
    icao = combined.frame.groupby(combined.frame["traj_id"].str.split("/").str[0])["icao24"]
    assert set(icao.first()) == {"", str(real.frame["icao24"].iloc[0])}
    sources = {s["name"]: s for s in combined.metadata["sources"]}
    assert sources["rega_zh"]["report_step_s"] == pytest.approx(1.0, abs=0.1)
    assert "report_step_s" not in sources["jsbsim"]


def test_one_table_is_returned_as_it_is() -> None:
    table = _table(0.5)
    assert combine_tables([table], ["only"], 1.0) is table


def test_a_coarser_table_is_refused_by_name() -> None:
    with pytest.raises(TableError, match=r"^sparse: the data's step \(5 s\) is coarser"):
        combine_tables([_table(0.5), _table(5.0)], ["dense", "sparse"], 1.0)


def test_source_names(tmp_path: Path) -> None:
    a, b = tmp_path / "x" / "flights.parquet", tmp_path / "y" / "flights.parquet"
    assert source_names([a, b]) == ["flights-1", "flights-2"]
    assert source_names([a, tmp_path / "gen.csv"]) == ["flights", "gen"]
    with pytest.raises(TableError, match="given twice"):
        source_names([a, tmp_path / "x" / ".." / "x" / "flights.parquet"])
